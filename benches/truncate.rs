//! Distribution truncation (DESIGN.md §6): the rank-one sequential form against the paper's
//! eigendecomposition form, on the Gaussian a tracker predicts after the warm-up.

use std::hint::black_box;

use criterion::{BatchSize, Criterion};
use handfit::core::truncation::{truncate_reference, truncate_sequential, TruncationWorkspace, DEFAULT_SKIP};

use crate::setup::{predicted_gaussian, Hand};

/// Samples of the reference form (milliseconds per call; criterion's default 100 would
/// stretch the measurement far past `--measurement-time`).
const REFERENCE_SAMPLES: usize = 20;

/// `truncate/*` and `truncate_reference/*`.
pub fn benches(c: &mut Criterion) {
    let inputs: Vec<_> =
        [Hand::Two, Hand::Five].map(|hand| (hand, hand.constraints(), predicted_gaussian(hand))).into();

    let mut group = c.benchmark_group("truncate");
    for (hand, cons, (mean, cov)) in &inputs {
        let mut ws = TruncationWorkspace::default();
        let mut acted = Vec::with_capacity(cons.len());
        group.bench_function(hand.id(), |b| {
            b.iter_batched_ref(
                || (mean.clone(), cov.clone()),
                |(m, p)| truncate_sequential(m, p, black_box(cons), DEFAULT_SKIP, &mut ws, &mut acted),
                BatchSize::SmallInput,
            )
        });
    }
    group.finish();

    let mut group = c.benchmark_group("truncate_reference");
    group.sample_size(REFERENCE_SAMPLES);
    for (hand, cons, (mean, cov)) in &inputs {
        group.bench_function(hand.id(), |b| {
            b.iter(|| truncate_reference(black_box(mean), black_box(cov), black_box(cons), DEFAULT_SKIP))
        });
    }
    group.finish();
}
