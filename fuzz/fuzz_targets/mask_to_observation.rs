//! Arbitrary masks (bytes as bits: two size bytes, then one bit per pixel) → features →
//! rough pose → observation record, with a generic two-finger prediction at the found
//! wrist. Random PNG bytes rarely decode, so this reaches the feature, rough-stage and
//! assembly code far more often than `png_to_features`.
#![no_main]

use handfit_core::model::HandModel;
use handfit_vision::assemble::{observation_from_features, AssembleConfig};
use handfit_vision::rough::{rough_pose, RoughConfig, RoughWorkspace};
use handfit_vision::{features_from_mask, FeatureConfig, Mask};
use libfuzzer_sys::fuzz_target;
use nalgebra::{DMatrix, DVector};

fuzz_target!(|data: &[u8]| {
    let [w, h, bits @ ..] = data else { return };
    let (w, h) = (u32::from(*w % 96) + 1, u32::from(*h % 96) + 1);
    let mask = Mask::from_fn(w, h, |i, j| {
        let k = (j * w + i) as usize;
        bits.get(k / 8).is_some_and(|b| b >> (k % 8) & 1 == 1)
    });
    let Ok(features) = features_from_mask(&mask, &FeatureConfig::default()) else { return };
    let model = HandModel::two_finger();
    let l = model.layout();
    let mut mean = DVector::zeros(l.dim());
    let centre = features.wrist.map_or(features.palm.centre, |wr| wr.point);
    mean[l.tx()] = centre.x;
    mean[l.ty()] = centre.y;
    mean[l.q(0)] = (features.palm.radius / 40.0).max(1e-3).sqrt();
    for (k, v) in [62.0, 40.0, 35.0, 64.0, 42.0, 37.0, 70.0, 85.0, 20.0].into_iter().enumerate() {
        mean[l.shape().start + k] = v;
    }
    let cov = DMatrix::from_diagonal_element(l.dim(), l.dim(), 0.01);
    let config = RoughConfig { max_evaluations: 40, ..RoughConfig::default() };
    let Ok(rough) = rough_pose(&mask, &features, &model, &mean, &cov, &config, &mut RoughWorkspace::default()) else {
        return;
    };
    if let Ok(obs) = observation_from_features(&mask, &features, &model, &rough, &AssembleConfig::default()) {
        // Whatever the vision reports, the tracker must accept: finite values, positive stds.
        assert!(obs.validate(2).is_ok(), "invalid record {obs:?}");
    }
});
