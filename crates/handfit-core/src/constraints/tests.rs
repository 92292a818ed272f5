use super::*;
use crate::model::HandModel;

fn l2() -> StateLayout {
    StateLayout::new(2)
}

#[test]
fn table1_has_the_papers_rows() {
    let l = l2();
    let s = ConstraintSet::paper_table1(&l).unwrap();
    // 2 + 2 + 6 + 1 pose rows; 2×5 + 3 shape rows; 3 palm rows.
    assert_eq!(s.len(), 11 + 13 + 3);
    let find = |label: &str| s.iter().find(|c| c.label == label).unwrap_or_else(|| panic!("{label}"));
    let t = find("theta_0_0");
    assert!((t.lower + 20f64.to_radians()).abs() < 1e-15 && t.upper == 0.0);
    let t = find("theta_1_0");
    assert!(t.lower == 0.0 && (t.upper - 20f64.to_radians()).abs() < 1e-15);
    let d = find("|theta_0_1 - theta_1_1|");
    assert!((d.upper - 35f64.to_radians()).abs() < 1e-15 && d.lower == -d.upper);
    let r = find("r_1_1 - r_1_2");
    assert_eq!((r.lower, r.upper), (0.0, 30.0));
    assert_eq!(r.indices, &[l.r(1, 1), l.r(1, 2)]);
    assert_eq!(r.coefficients, &[1.0, -1.0]);
    assert_eq!(find("|r_0_3 - r_1_3|").upper, 5.0);
    assert_eq!((find("r_0_3").lower, find("r_0_3").upper), (25.0, 50.0));
    assert_eq!((find("palm_h").lower, find("palm_h").upper), (50.0, 130.0));
    s.check_feasible().unwrap();
    assert!(ConstraintSet::paper_table1(&StateLayout::new(5)).is_err());
    HandModel::five_finger().default_constraints().unwrap().check_feasible().unwrap();
}

#[test]
fn values_and_violation() {
    let l = l2();
    let s = ConstraintSet::paper_table1(&l).unwrap();
    let (_, mut x) = crate::testing::straight_two_finger();
    assert_eq!(s.max_violation(&x).unwrap(), 0.0);
    x[l.r(0, 3)] = 52.0; // violates r ≤ 50 by 2 and |r_0_2 − r_0_3| ≤ 10 by 2, |r_0_3 − r_1_3| ≤ 5 by 12
    assert!((s.max_violation(&x).unwrap() - 12.0).abs() < 1e-12);
}

#[test]
fn max_violation_refuses_a_state_it_cannot_judge() {
    // A NaN form compares false with both bounds: unchecked, a NaN anywhere the set looks
    // (or a state of the wrong size) read as "no violation".
    let l = l2();
    let s = ConstraintSet::paper_table1(&l).unwrap();
    let x = vec![30.0; l.dim()];
    s.max_violation(&x).unwrap();
    for (i, v) in [(l.r(0, 3), f64::NAN), (l.palm_w(), f64::INFINITY), (0, f64::NEG_INFINITY)] {
        let mut bad = x.clone();
        bad[i] = v;
        match s.max_violation(&bad) {
            Err(CoreError::NonFinite { index, .. }) => assert_eq!(index, i),
            other => panic!("entry {i} = {v}: {other:?}"),
        }
    }
    assert!(matches!(s.max_violation(&x[1..]), Err(CoreError::DimensionMismatch { .. })));
}

#[test]
fn validation_errors() {
    let l = l2();
    let mut s = ConstraintSet::for_layout(&l);
    assert!(matches!(s.bound(&l, "r_9_1", Some(0.0), None), Err(CoreError::UnknownName { .. })));
    assert!(matches!(s.bound(&l, "r_0_1", Some(5.0), Some(1.0)), Err(CoreError::EmptyBounds { .. })));
    assert!(matches!(s.bound(&l, "r_0_1", Some(f64::NAN), None), Err(CoreError::InvalidConstraint { .. })));
    assert!(matches!(s.bound(&l, "r_0_1", None, None), Err(CoreError::InvalidConstraint { .. })));
    assert!(matches!(s.abs_difference(&l, "r_0_1", "r_0_2", -1.0), Err(CoreError::InvalidConstraint { .. })));
    assert!(matches!(
        s.linear(&l, "zero", &[("r_0_1", 1.0), ("r_0_1", -1.0)], Some(0.0), None),
        Err(CoreError::InvalidConstraint { .. })
    ));
    assert!(s.is_empty());
    // Duplicates are summed.
    s.linear(&l, "twice", &[("r_0_1", 1.0), ("r_0_1", 1.0)], None, Some(10.0)).unwrap();
    assert_eq!(s.get(0).coefficients, &[2.0]);
}

#[test]
fn infeasibility_is_detected() {
    let l = l2();
    let mut s = ConstraintSet::for_layout(&l);
    s.bound(&l, "r_0_1", Some(55.0), Some(70.0)).unwrap();
    s.bound(&l, "r_0_1", Some(75.0), None).unwrap();
    assert!(matches!(s.check_feasible(), Err(CoreError::Infeasible { .. })));
    let mut s = ConstraintSet::for_layout(&l);
    s.bound(&l, "r_0_1", Some(55.0), Some(70.0)).unwrap();
    s.bound(&l, "r_0_2", Some(30.0), Some(50.0)).unwrap();
    s.difference(&l, "r_0_1", "r_0_2", Some(45.0), None).unwrap();
    let e = s.check_feasible().unwrap_err();
    assert!(e.to_string().contains("r_0_1 - r_0_2"), "{e}");
}

#[test]
fn dense_round_trip() {
    let l = l2();
    let s = ConstraintSet::paper_table1(&l).unwrap();
    let (phi, lo, hi) = s.to_dense();
    let back = ConstraintSet::from_dense(&phi, &lo, &hi).unwrap();
    assert_eq!(back.len(), s.len());
    for (a, b) in s.iter().zip(back.iter()) {
        assert_eq!((a.indices, a.coefficients, a.lower, a.upper), (b.indices, b.coefficients, b.lower, b.upper));
    }
    assert!(ConstraintSet::from_dense(&phi, &lo[1..], &hi).is_err());
}

#[test]
fn toml_by_name_with_degrees() {
    let l = l2();
    let text = r#"
[[constraint]]
entry = "theta_0_1"
lower_deg = 0.0
upper_deg = 90.0

[[constraint]]
difference = ["r_0_1", "r_0_2"]
lower = 0.0
upper = 30.0

[[constraint]]
abs_difference = ["theta_0_2", "theta_0_3"]
max_deg = 10.0

[[constraint]]
label = "total"
terms = { r_0_1 = 1.0, r_0_2 = 1.0 }
upper = 160.0
"#;
    let s = ConstraintSet::from_toml_str(text, &l).unwrap();
    assert_eq!(s.len(), 4);
    assert!((s.get(0).upper - std::f64::consts::FRAC_PI_2).abs() < 1e-15);
    assert!((s.get(2).lower + 10f64.to_radians()).abs() < 1e-15);
    assert_eq!(s.get(3).label, "total");
    // Round trip through the serialiser.
    let t1 = ConstraintSet::paper_table1(&l).unwrap();
    let back = ConstraintSet::from_toml_str(&t1.to_toml_string(&l), &l).unwrap();
    assert_eq!(back, t1);
}

#[test]
fn toml_errors_are_clear() {
    let l = l2();
    let err = |t: &str| ConstraintSet::from_toml_str(t, &l).unwrap_err();
    assert!(matches!(err("[[constraint]]\nentry = \"r_7_1\"\nlower = 1.0\n"), CoreError::UnknownName { .. }));
    let e = err("[[constraint]]\nentry = \"r_0_1\"\nlower_deg = 1.0\n");
    assert!(e.to_string().contains("_deg"), "{e}");
    assert!(matches!(
        err("[[constraint]]\nentry = \"r_0_1\"\nlower = 9.0\nupper = 1.0\n"),
        CoreError::EmptyBounds { .. }
    ));
    assert!(matches!(err("[[constraint]]\nentry = \"r_0_1\"\nbogus = 1\n"), CoreError::Parse { .. }));
    assert!(matches!(
        err("[[constraint]]\nentry = \"r_0_1\"\ndifference = [\"r_0_1\", \"r_0_2\"]\nlower = 1.0\n"),
        CoreError::InvalidConstraint { .. }
    ));
    assert!(matches!(
        err("[[constraint]]\nabs_difference = [\"r_0_1\", \"r_0_2\"]\n"),
        CoreError::InvalidConstraint { .. }
    ));
    assert!(matches!(
        err("[[constraint]]\nentry = \"r_0_1\"\nlower = 80.0\n[[constraint]]\nentry = \"r_0_1\"\nupper = 70.0\n"),
        CoreError::Infeasible { .. }
    ));
    let e = ConstraintSet::from_toml_file("/no/such/file.toml", &l).unwrap_err();
    assert!(matches!(e, CoreError::Io { .. }) && e.to_string().contains("/no/such/file.toml"));
}

#[test]
fn an_equality_is_refused_when_the_file_is_read() {
    let text = "[[constraint]]\nentry = \"r_0_1\"\nlower = 60.0\nupper = 60.0\n";
    let e = ConstraintSet::from_toml_str(text, &l2()).unwrap_err().to_string();
    assert!(e.contains("r_0_1") && e.contains("equality") && e.contains("60"), "{e}");
    let path = std::env::temp_dir().join(format!("handfit-equality-{}-limits.toml", std::process::id()));
    std::fs::write(&path, text).unwrap();
    let e = ConstraintSet::from_toml_file(&path, &l2()).unwrap_err().to_string();
    std::fs::remove_file(&path).ok();
    assert!(e.contains("limits.toml") && e.contains("equality"), "{e}");
}

#[test]
fn push_refuses_an_equality_naming_the_constraint() {
    let l = l2();
    let mut s = ConstraintSet::for_layout(&l);
    let equality = |e: CoreError, label: &str| match e {
        CoreError::InvalidConstraint { label: got, reason } => {
            assert_eq!(got, label);
            assert!(reason.contains("equality"), "{reason}");
        }
        other => panic!("{label}: {other}"),
    };
    equality(s.bound(&l, "r_0_1", Some(60.0), Some(60.0)).unwrap_err(), "r_0_1");
    equality(s.difference(&l, "r_0_1", "r_0_2", Some(-1e-300), Some(-1e-300)).unwrap_err(), "r_0_1 - r_0_2");
    equality(s.abs_difference(&l, "theta_0_2", "theta_0_3", 0.0).unwrap_err(), "|theta_0_2 - theta_0_3|");
    let e = s.linear(&l, "sum", &[("r_0_1", 1.0), ("r_0_2", 1.0)], Some(100.0), Some(100.0)).unwrap_err();
    equality(e, "sum");
    let e = s.push(Constraint { label: "raw".into(), terms: vec![(0, 2.0)], lower: Some(1.5), upper: Some(1.5) });
    equality(e.unwrap_err(), "raw");
    assert!(s.is_empty(), "a refused constraint is not added");
    // The narrowest proper range is still a range.
    s.bound(&l, "r_0_1", Some(60.0), Some(60.0 + 1e-9)).unwrap();
    assert_eq!(s.len(), 1);
}
