//! Bad input: each a typed error, nothing panics.

use handfit::core::constraints::ConstraintSet;
use handfit::core::error::CoreError;
use handfit::core::model::HandModel;
use handfit::core::observation::{Observation, PointObs};
use handfit::core::tracker::{Tracker, TrackerConfig};
use nalgebra::{DMatrix, DVector};

fn setup() -> (HandModel, ConstraintSet, DVector<f64>, DMatrix<f64>) {
    let model = HandModel::two_finger();
    let l = model.layout();
    let cons = ConstraintSet::paper_table1(&l).unwrap();
    let mut mean = DVector::zeros(l.dim());
    mean[l.q(0)] = 1.0;
    for i in l.shape() {
        mean[i] = 40.0;
    }
    (model, cons, mean, DMatrix::identity(37, 37))
}

#[test]
fn wrong_sized_observation() {
    let (model, cons, mean, cov) = setup();
    let mut t = Tracker::new(model, cons, mean, cov, TrackerConfig::default()).unwrap();
    let before = t.mean().clone();
    let obs = Observation { joints: vec![[None; 4]; 3], ..Observation::empty() };
    assert!(matches!(t.step(&obs), Err(CoreError::DimensionMismatch { .. })));
    assert_eq!(t.mean(), &before, "a rejected observation leaves the tracker unchanged");
    assert_eq!(t.frame(), 0);
}

#[test]
fn nan_where_a_value_must_be() {
    let (model, cons, mean, cov) = setup();
    let mut t = Tracker::new(model, cons, mean, cov, TrackerConfig::default()).unwrap();
    let obs = Observation { wrist: Some(PointObs::new(f64::NAN, 1.0)), ..Observation::empty() };
    let e = t.step(&obs).unwrap_err();
    assert!(matches!(e, CoreError::NonFinite { .. }) && e.to_string().contains("wrist"), "{e}");
}

#[test]
fn bad_initial_gaussian() {
    let (model, cons, mean, mut cov) = setup();
    cov[(3, 3)] = -1.0;
    let e = Tracker::new(model.clone(), cons.clone(), mean.clone(), cov, TrackerConfig::default()).unwrap_err();
    assert!(matches!(e, CoreError::NotPositiveDefinite { .. }) && e.to_string().contains("q1"), "{e}");
    let mut asym = DMatrix::identity(37, 37);
    asym[(0, 1)] = 0.5;
    assert!(matches!(
        Tracker::new(model.clone(), cons.clone(), mean.clone(), asym, TrackerConfig::default()),
        Err(CoreError::NotPositiveDefinite { .. })
    ));
    assert!(matches!(
        Tracker::new(
            model.clone(),
            cons.clone(),
            DVector::zeros(5),
            DMatrix::identity(37, 37),
            TrackerConfig::default()
        ),
        Err(CoreError::DimensionMismatch { .. })
    ));
    let mut nan = mean.clone();
    nan[7] = f64::NAN;
    assert!(matches!(
        Tracker::new(model, cons, nan, DMatrix::identity(37, 37), TrackerConfig::default()),
        Err(CoreError::NonFinite { index: 7, .. })
    ));
}

#[test]
fn infeasible_constraints_and_bad_settings() {
    let (model, _, mean, cov) = setup();
    let l = model.layout();
    let mut cons = ConstraintSet::for_layout(&l);
    cons.bound(&l, "r_0_1", Some(55.0), Some(70.0)).unwrap();
    cons.bound(&l, "r_0_1", None, Some(50.0)).unwrap();
    assert!(matches!(
        Tracker::new(model.clone(), cons, mean.clone(), cov.clone(), TrackerConfig::default()),
        Err(CoreError::Infeasible { .. })
    ));
    let bad = TrackerConfig { skip: -1.0, ..TrackerConfig::default() };
    assert!(matches!(
        Tracker::new(model.clone(), ConstraintSet::for_layout(&l), mean.clone(), cov.clone(), bad),
        Err(CoreError::InvalidParameter { .. })
    ));
    let bad = TrackerConfig { fixed_scale: Some(0.0), ..TrackerConfig::default() };
    assert!(matches!(
        Tracker::new(model.clone(), ConstraintSet::for_layout(&l), mean.clone(), cov.clone(), bad),
        Err(CoreError::InvalidParameter { .. })
    ));
    let five = ConstraintSet::for_layout(&HandModel::five_finger().layout());
    assert!(matches!(
        Tracker::new(model, five, mean, cov, TrackerConfig::default()),
        Err(CoreError::DimensionMismatch { .. })
    ));
}

#[test]
fn negative_or_nan_settings_are_refused_naming_the_field() {
    // Each used to be accepted and to turn into a NaN or singular covariance later.
    use handfit::core::sim::{paper_hand_shape, RoughPrior};
    use handfit::core::tracker::{ObsNoise, ProcessNoise};
    let field = |r: Result<(), CoreError>| match r {
        Err(CoreError::InvalidParameter { name, .. }) => name,
        other => panic!("expected InvalidParameter, got {other:?}"),
    };
    for v in [f64::NAN, f64::INFINITY] {
        assert_eq!(field(paper_hand_shape(v).map(|_| ())), "r03", "r03 = {v}");
    }
    for v in [f64::NAN, -1.0, f64::INFINITY] {
        assert_eq!(field(ObsNoise { angle: v, ..ObsNoise::default() }.validate()), "obs_noise.angle");
        let noise = ProcessNoise { quaternion: v, ..ProcessNoise::default() };
        assert_eq!(field(noise.validate()), "process_noise.quaternion");
        let prior = RoughPrior { angle_velocity_std: v, ..RoughPrior::default() };
        assert_eq!(field(prior.validate()), "rough_prior.angle_velocity_std");
        // The prior is refused before anything is built from it.
        let (model, cons, mean, _) = setup();
        let shape = mean.as_slice()[model.layout().shape()].to_vec();
        assert_eq!(
            field(prior.build(&model, &cons, mean.as_slice(), &shape).map(|_| ())),
            "rough_prior.angle_velocity_std"
        );
    }
    assert!(paper_hand_shape(35.0).is_ok() && paper_hand_shape(40.0).is_ok());
    RoughPrior::default().validate().unwrap();
}
