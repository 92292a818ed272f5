use handfit_core::constraints::ConstraintSet;
use handfit_core::gaussian::Gaussian;
use handfit_core::model::HandModel;
use handfit_core::prior::RoughPrior;
use nalgebra::DVector;

use crate::error::VisionError;
use crate::guided::GuidedConfig;
use crate::rough::RoughConfig;

use super::*;
use handfit_core::sim::paper_hand_shape;

fn pipeline(config: PipelineConfig) -> (Pipeline, DVector<f64>) {
    let model = HandModel::two_finger();
    let cons = ConstraintSet::paper_table1(&model.layout()).expect("table 1");
    let layout = model.layout();
    let mut pose = DVector::zeros(layout.dim());
    pose[layout.tx()] = 160.0;
    pose[layout.ty()] = 200.0;
    pose[layout.q(0)] = 0.8f64.sqrt();
    let shape = paper_hand_shape(35.0).expect("shape");
    let Gaussian { mut mean, mut cov } =
        RoughPrior::default().build(&model, &cons, pose.as_slice(), &shape).expect("prior");
    // A learnt shape: the truth, narrowed well below the prior.
    for (i, v) in layout.shape().zip(&shape) {
        mean[i] = *v;
        cov[(i, i)] *= 0.01;
    }
    let p = Pipeline::with_prior(model, cons, mean.clone(), cov, config).expect("pipeline");
    (p, mean)
}

#[test]
fn a_restart_keeps_the_scale_free_shape_with_inflated_capped_variances() {
    let config = PipelineConfig {
        recovery: RecoveryConfig { keep_shape: Some(4.0), ..RecoveryConfig::default() },
        ..PipelineConfig::default()
    };
    let (p, learnt) = pipeline(config);
    let layout = p.model().layout();
    // A restart belief at scale 0.5 (the tracker's is 0.8) with the prior's shape.
    let mut state = learnt.clone();
    state[layout.q(0)] = 0.5f64.sqrt();
    let reset = p.belief_around(&state).expect("belief");
    let Gaussian { mean, cov } = p.keep_shape(reset.clone());
    let tracker_cov = p.tracker().expect("tracker").cov();
    for i in layout.shape() {
        // s·r kept: 0.8 r_old = 0.5 r_new.
        assert!((0.5 * mean[i] - 0.8 * learnt[i]).abs() < 1e-9, "entry {i}");
        let k2 = (0.8f64 / 0.5).powi(2);
        let want = (4.0 * k2 * tracker_cov[(i, i)]).min(reset.cov[(i, i)]);
        assert!((cov[(i, i)] - want).abs() <= 1e-9 * want, "entry {i}: {} vs {want}", cov[(i, i)]);
        assert!(cov[(i, i)] <= reset.cov[(i, i)] * (1.0 + 1e-12));
        for j in layout.pose() {
            assert_eq!(cov[(i, j)], 0.0);
        }
    }
    assert!(cov.clone().cholesky().is_some(), "not positive definite");
    // The pose part is the restart's.
    for i in layout.pose() {
        assert_eq!(mean[i], reset.mean[i]);
    }
    // Without the setting the restart belief is returned as it is.
    let (p, _) = pipeline(PipelineConfig::default());
    assert_eq!(p.keep_shape(reset.clone()), reset);
}

#[test]
fn recovery_and_observe_settings_are_validated() {
    let bad = [
        PipelineConfig {
            recovery: RecoveryConfig { keep_shape: Some(0.5), ..RecoveryConfig::default() },
            ..PipelineConfig::default()
        },
        PipelineConfig {
            observe: ObserveConfig { gate_probability: Some(1.0), ..ObserveConfig::default() },
            ..PipelineConfig::default()
        },
        PipelineConfig {
            observe: ObserveConfig { anchor_std_px: Some(-1.0), ..ObserveConfig::default() },
            ..PipelineConfig::default()
        },
        PipelineConfig {
            observe: ObserveConfig {
                rough: RoughConfig { reduce_tracked: Some(f64::NAN), ..RoughConfig::default() },
                ..ObserveConfig::default()
            },
            ..PipelineConfig::default()
        },
        PipelineConfig {
            observe: ObserveConfig {
                rough: RoughConfig { prediction_iou: Some(1.5), ..RoughConfig::default() },
                ..ObserveConfig::default()
            },
            ..PipelineConfig::default()
        },
        PipelineConfig {
            observe: ObserveConfig {
                rough: RoughConfig { gated_refine_start: Some(0.0), ..RoughConfig::default() },
                ..ObserveConfig::default()
            },
            ..PipelineConfig::default()
        },
        PipelineConfig {
            observe: ObserveConfig {
                guided: Some(GuidedConfig { stations: 2, ..GuidedConfig::default() }),
                ..ObserveConfig::default()
            },
            ..PipelineConfig::default()
        },
    ];
    let model = HandModel::two_finger();
    let cons = ConstraintSet::paper_table1(&model.layout()).expect("table 1");
    for config in bad {
        let e = Pipeline::new(model.clone(), cons.clone(), config).expect_err("refused");
        assert!(matches!(e, VisionError::InvalidConfig { .. }), "{e}");
    }
}
