//! `smoother/{two,five}_finger`: one `FixedLagSmoother::step` (the filter's step, the
//! window's Gauss–Newton from the filter's trajectory, the latest state's Laplace covariance
//! and, the window being full, the marginalisation of its first frame) with the default
//! lag of 10, on frames streamed from the simulator after the warm-up.

use std::hint::black_box;
use std::time::{Duration, Instant};

use criterion::{Criterion, SamplingMode};
use handfit::core::gaussian::Gaussian;
use handfit::core::observation::Observation;
use handfit::core::sim::{ObservedEntries, RoughPrior, SimConfig, Simulator};
use handfit::core::tracker::{FixedLagSmoother, SmootherConfig, UpdateMethod};

use crate::setup::{tracker_config, Hand, SEED, STREAM, TRUE_NOISE, WARM_UP};

/// A smoother after [`WARM_UP`] frames of the paper's experiment (as `setup::scenario`) and
/// the next [`STREAM`] observations.
fn warmed_up(hand: Hand) -> (FixedLagSmoother, Vec<Observation>) {
    let model = hand.model();
    let l = model.layout();
    let cons = hand.constraints();
    let shape = hand.shape();
    let sim_cfg =
        SimConfig { seed: SEED, noise: TRUE_NOISE, observed: ObservedEntries::paper(), ..SimConfig::default() };
    let mut sim = Simulator::new(&model, &cons, &shape, sim_cfg).expect("simulator");
    let truth0 = sim.truth_at(0);
    let Gaussian { mut mean, cov } =
        RoughPrior::default().build(&model, &cons, truth0.as_slice(), &shape).expect("prior");
    for i in l.pose().chain(l.velocity()) {
        mean[i] = truth0[i];
    }
    let config = tracker_config(UpdateMethod::default(), 1);
    let mut s = FixedLagSmoother::new(model, cons, mean, cov, config, SmootherConfig::default()).expect("smoother");
    for _ in 0..WARM_UP {
        s.step(&sim.next_frame().observation).expect("warm-up step");
    }
    let frames = (0..STREAM).map(|_| sim.next_frame().observation).collect();
    (s, frames)
}

/// `smoother/two_finger`, `smoother/five_finger`.
pub fn benches(c: &mut Criterion) {
    let mut group = c.benchmark_group("smoother");
    group.sampling_mode(SamplingMode::Flat);
    group.sample_size(10);
    for hand in [Hand::Two, Hand::Five] {
        let (start, frames) = warmed_up(hand);
        let mut s = start.clone();
        let mut next = 0;
        group.bench_function(hand.id(), |b| {
            b.iter_custom(|iters| {
                let mut total = Duration::ZERO;
                for _ in 0..iters {
                    if next == frames.len() {
                        s = start.clone();
                        next = 0;
                    }
                    let t = Instant::now();
                    black_box(s.step(black_box(&frames[next])).expect("smoother step"));
                    total += t.elapsed();
                    next += 1;
                }
                total
            })
        });
    }
    group.finish();
}
