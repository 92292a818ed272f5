//! Criterion benchmarks of handfit (the per-frame latency targets, BENCHMARKS.md), one binary with a module per area:
//!
//! | module | ids |
//! |---|---|
//! | [`truncate`] | `truncate/{two,five}_finger`, `truncate_reference/{two,five}_finger` |
//! | [`step`] | `step/*`, `step_ekf/*`, `step_estimate/*` (two and five fingers), `step_hyp/two_finger` |
//! | [`smoother`] | `smoother/{two,five}_finger` |
//! | [`vision`] | `vision/features_{320x240,640x480}`, `vision/silhouette_320x240`, `vision/rough_320x240`, `vision/spans_320x240`, `pipeline/*` |
//!
//! Shared setup (the paper's synthetic experiment for both presets) lives in [`setup`] and
//! runs outside every timed closure; the vision module draws its own rendered sequence.
//!
//! ```text
//! cargo bench --bench handfit -- --warm-up-time 1 --measurement-time 3
//! cargo bench --bench handfit -- step/            # one area
//! cargo bench --bench handfit -- 'vision/|pipeline/'
//! ```

use criterion::{criterion_group, criterion_main};

mod setup;
mod smoother;
mod step;
mod truncate;
mod vision;

criterion_group!(benches, truncate::benches, step::benches, smoother::benches, vision::benches);
criterion_main!(benches);
