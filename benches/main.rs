//! Criterion benchmarks of handfit (issue 7), one binary with a module per area:
//!
//! | module | ids |
//! |---|---|
//! | [`truncate`] | `truncate/{two,five}_finger`, `truncate_reference/{two,five}_finger` |
//! | [`step`] | `step/*`, `step_ekf/*`, `step_estimate/*` (two and five fingers), `step_hyp/two_finger` |
//!
//! Shared setup (the paper's synthetic experiment for both presets) lives in [`setup`] and
//! runs outside every timed closure. The vision ids (`vision/features_320x240`,
//! `vision/features_640x480`, `vision/rough_320x240`, `pipeline/frame_320x240`) will come as
//! a `vision` module with its own `benches` function added to the group below.
//!
//! ```text
//! cargo bench --bench handfit -- --warm-up-time 1 --measurement-time 3
//! cargo bench --bench handfit -- step/            # one area
//! ```

use criterion::{criterion_group, criterion_main};

mod setup;
mod step;
mod truncate;

criterion_group!(benches, truncate::benches, step::benches);
criterion_main!(benches);
