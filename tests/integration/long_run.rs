//! Long runs with the scale free: the belief about the scale and the absolute lengths stays
//! honest (the long version: `cargo run --release --example long_run`, 20,000 frames).

use handfit::core::constraints::ConstraintSet;
use handfit::core::gaussian::Gaussian;
use handfit::core::model::HandModel;
use handfit::core::sim::{paper_hand_shape, RoughPrior, SimConfig, Simulator};
use handfit::core::tracker::{Tracker, TrackerConfig};
use statrs::distribution::{ChiSquared, ContinuousCDF};

/// NEES of (scale, every absolute length) at the last of `frames` frames of the paper's
/// setup with the default tracker and the scale free.
fn last_frame_nees(seed: u64, frames: usize) -> f64 {
    let model = HandModel::two_finger();
    let l = model.layout();
    let cons = ConstraintSet::paper_table1(&l).unwrap();
    let shape = paper_hand_shape(35.0).unwrap();
    let mut sim = Simulator::new(&model, &cons, &shape, SimConfig { seed, ..SimConfig::default() }).unwrap();
    let truth0 = sim.truth_at(0);
    let Gaussian { mean, cov } = RoughPrior::default().build(&model, &cons, truth0.as_slice(), &shape).unwrap();
    let mut tracker = Tracker::new(model, cons, mean, cov, TrackerConfig::default()).unwrap();
    let mut truth = truth0;
    for _ in 0..frames {
        let f = sim.next_frame();
        tracker.advance(&f.observation).unwrap();
        truth = f.truth;
    }
    tracker.estimate().scale_length_nees(&truth).unwrap()
}

/// Before the cuts of the recursion moved the scale direction with the mean and before the
/// shape's random walk, 4,000 frames gave 25.9, 44.8, 69.3, 65.6 and 108.7 on these seeds:
/// the scale drifted (z up to +3) and the lengths' ratios were claimed to a few hundredths
/// of a pixel. Now: 4.9, 2.6, 9.2, 22.3, 6.6.
#[test]
fn scale_and_lengths_stay_consistent_over_four_thousand_frames_with_the_scale_free() {
    let dim = 1 + HandModel::two_finger().layout().shape_dim();
    let chi = ChiSquared::new(dim as f64).unwrap();
    let (lo, hi) = (chi.inverse_cdf(0.005), chi.inverse_cdf(0.995));
    for seed in 11..=15 {
        let nees = last_frame_nees(seed, 4_000);
        println!("seed {seed}: NEES of (scale, lengths) {nees:.1}, 99 % interval [{lo:.1}, {hi:.1}]");
        assert!((lo..=hi).contains(&nees), "seed {seed}: NEES {nees:.1} outside [{lo:.1}, {hi:.1}]");
    }
}
