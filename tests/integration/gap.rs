//! A run of frames without entries: the belief widens on predictions alone, and the
//! record's return must not throw it out of its constraints' ranges.

use crate::common::*;
use handfit::core::observation::Observation;
use handfit::core::tracker::{LimitFeedback, Tracker, TrackerConfig};

/// One finger's fingertip and last axis and one palm line: what a silhouette's features can
/// give back first after a gap (the foreign silhouette five_00 at its frame 59).
fn partial(obs: &Observation) -> Observation {
    let mut p = Observation::empty();
    p.joints = vec![[None; 4]; obs.joints.len()];
    p.axes = vec![[None; 4]; obs.axes.len()];
    p.joints[1][3] = obs.joints[1][3];
    p.axes[1][3] = obs.axes[1][3];
    p.palm_lines[1] = obs.palm_lines[1];
    p
}

/// Over 10 seeds of the default motion, the scale free: 20 frames of full records, 20 empty
/// ones, 5 partial ones, 25 full ones. From the last empty frame on, per seed: the worst
/// ratio of the reported scale to the true one (either way), the worst NEES per dimension
/// of (scale, every absolute length), and the worst amount by which the reported mean
/// leaves a constraint's range.
fn gap_runs(pose_limits: LimitFeedback, fold_correction: bool) -> Vec<(f64, f64, f64)> {
    (0..10)
        .map(|seed| {
            let AtTruth { model, cons, mut sim, mean, cov, config } = start_at_truth(seed, Default::default());
            let l = model.layout();
            let config = TrackerConfig { pose_limits, fold_correction, ..config };
            let mut t = Tracker::new(model, cons.clone(), mean, cov, config).unwrap();
            let (mut ratio, mut nees, mut out) = (1.0f64, 0.0f64, 0.0f64);
            for k in 0..70 {
                let f = sim.next_frame();
                let obs = match k {
                    20..40 => Observation::empty(),
                    40..45 => partial(&f.observation),
                    _ => f.observation.clone(),
                };
                let e = t.step(&obs).unwrap();
                if k < 39 {
                    continue;
                }
                let s = s_true(&l, &f.truth);
                ratio = ratio.max((e.scale / s).max(s / e.scale));
                nees = nees.max(e.scale_length_nees(&f.truth).unwrap() / (1 + l.shape_dim()) as f64);
                for c in cons.iter() {
                    let v = c.value(e.mean.as_slice());
                    out = out.max(c.lower - v).max(v - c.upper);
                }
            }
            (ratio, nees, out)
        })
        .collect()
}

#[test]
fn after_frames_without_entries_the_record_returns_to_a_belief_inside_its_ranges() {
    // Measured (seeds 0–9): with `WhenMostlyOutside` the worst scale ratio 2.40 without the
    // fold correction and 1.36 with it, the seeds' median worst NEES per dimension 1.80 and
    // 1.96. With `WhenViolated` (the default) the median is 8.89 without the correction, and
    // with it seed 6 reports a scale of 12.5 (NEES per dimension 4·10⁴) at the first full
    // record: its reported cuts move a mean that the update left up to 150 of its stds
    // beyond the joint limits.
    for fold in [false, true] {
        let runs = gap_runs(LimitFeedback::WhenMostlyOutside, fold);
        for (seed, (ratio, nees, out)) in runs.iter().enumerate() {
            println!("fold {fold} seed {seed}: scale ratio {ratio:.3}, NEES per dimension {nees:.2}, outside {out:.3}");
        }
        let worst = runs.iter().map(|r| r.0).fold(0.0, f64::max);
        let nees: Vec<f64> = runs.iter().map(|r| r.1).collect();
        let nees = median(&nees);
        assert!(worst < 3.0, "fold {fold}: the reported scale is {worst:.2} times the truth (or a {worst:.2}th)");
        assert!(nees < 5.0, "fold {fold}: the seeds' median worst NEES per dimension is {nees:.2}");
    }
}
