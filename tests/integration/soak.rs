//! Soak: 10,000 frames of random motion: the tracker stays finite and inside its constraints.

use crate::common::*;
use handfit::core::sim::MotionConfig;
use handfit::core::tracker::Tracker;

#[test]
fn ten_thousand_frames_stay_finite_spd_and_inside_the_bounds() {
    let AtTruth { model, cons, mut sim, mean, cov, config } = start_at_truth(99, MotionConfig::default());
    let l = model.layout();
    let mut tracker = Tracker::new(model, cons.clone(), mean, cov, config).unwrap();
    let mut worst_outside: f64 = 0.0;
    for k in 0..10_000 {
        let f = sim.next_frame();
        tracker.advance(&f.observation).unwrap();
        let m = tracker.mean();
        assert!(m.iter().all(|v| v.is_finite()), "frame {k}: non-finite mean");
        if k % 50 == 0 || k > 9_990 {
            let p = tracker.cov();
            assert_eq!(p, p.transpose(), "frame {k}: covariance not symmetric");
            assert!(p.clone().cholesky().is_some(), "frame {k}: covariance not positive definite");
            // Shape inside its bounds widened by 2σ.
            for c in cons.iter().filter(|c| c.indices.iter().all(|&i| i >= l.shape().start)) {
                let v = c.value(m.as_slice());
                let sd: f64 = c.terms().map(|(i, a)| a * a * p[(i, i)]).sum::<f64>().sqrt();
                let out = (c.lower - 2.0 * sd - v).max(v - c.upper - 2.0 * sd);
                worst_outside = worst_outside.max(out);
                assert!(out <= 0.0, "frame {k}: {} = {v} outside [{}, {}] ± 2σ ({sd})", c.label, c.lower, c.upper);
            }
        }
    }
    println!("soak: worst shape excursion beyond bounds ± 2σ: {worst_outside}");
}
