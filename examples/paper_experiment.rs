//! The paper's synthetic experiment (§6–7): two hands whose `r_0_3` is 35 and 40 px start
//! from the same rough shape; after 55 frames each estimate is near its own truth.
//!
//! Run: `cargo run --release --example paper_experiment`

use handfit::core::constraints::ConstraintSet;
use handfit::core::gaussian::Gaussian;
use handfit::core::model::HandModel;
use handfit::core::sim::{paper_hand_shape, RoughPrior, SimConfig, Simulator};
use handfit::core::tracker::{ObsNoise, ProcessNoise, Tracker, TrackerConfig};

fn main() -> Result<(), handfit::core::CoreError> {
    let model = HandModel::two_finger();
    let l = model.layout();
    let cons = ConstraintSet::paper_table1(&l)?;
    let truth_noise = ObsNoise { position: 1.0, angle: 0.01, offset: 1.0 };
    println!("hand   scale  r_0_3 start      r_0_3 after 55 frames   truth   s·r_0_3 (scale-free)");
    for r03 in [35.0, 40.0] {
        for fixed in [true, false] {
            let shape = paper_hand_shape(r03).expect("a finite r_0_3");
            let mut sim = Simulator::new(
                &model,
                &cons,
                &shape,
                SimConfig { seed: 7, noise: truth_noise, ..SimConfig::default() },
            )?;
            let first = sim.next_frame();
            let Gaussian { mut mean, cov } =
                RoughPrior::default().build(&model, &cons, first.truth.as_slice(), &shape)?;
            for i in l.velocity() {
                mean[i] = first.truth[i];
            }
            let config = TrackerConfig {
                obs_noise: truth_noise.scaled_variance(2.0),
                process_noise: ProcessNoise {
                    translation: 0.2,
                    quaternion: 0.002,
                    angle: 0.06,
                    ..ProcessNoise::default()
                },
                fixed_scale: fixed.then_some(1.0),
                ..TrackerConfig::default()
            };
            let start = (mean[l.r(0, 3)], cov[(l.r(0, 3), l.r(0, 3))].sqrt());
            let mut tracker = Tracker::new(model.clone(), cons.clone(), mean, cov, config)?;
            tracker.update(&first.observation)?;
            let mut est = tracker.estimate();
            for frame in sim.by_ref().take(55) {
                est = tracker.step(&frame.observation)?;
            }
            let sf = est.scale_free_of("r_0_3").expect("r_0_3 is a shape entry");
            println!(
                "{r03:>4}   {:<5}  {:5.1} ± {:4.1}      {:6.2} ± {:4.2} (2σ)      {r03:5.1}   {:6.2} ± {:4.2}",
                if fixed { "fixed" } else { "free" },
                start.0,
                2.0 * start.1,
                est.get("r_0_3").unwrap_or(f64::NAN),
                2.0 * est.std_of("r_0_3").unwrap_or(f64::NAN),
                sf.value,
                2.0 * sf.std,
            );
        }
    }
    Ok(())
}
