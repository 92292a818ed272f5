use super::*;
use crate::observation::wrap_angle;
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};

/// A random state with joint angles inside generous limits and a random rotation/scale.
pub(crate) fn random_state(model: &HandModel, rng: &mut StdRng) -> Vec<f64> {
    let l = model.layout();
    let mut x = vec![0.0; l.dim()];
    x[l.tx()] = rng.random_range(50.0..250.0);
    x[l.ty()] = rng.random_range(50.0..200.0);
    for k in 0..4 {
        x[l.q(k)] = rng.random_range(-1.0..1.0);
    }
    x[l.q(0)] += 1.2;
    for f in 0..model.finger_count() {
        x[l.theta(f, 0)] = rng.random_range(-0.4..0.4);
        for j in 1..4 {
            x[l.theta(f, j)] = rng.random_range(-0.2..1.6);
        }
        x[l.r(f, 1)] = rng.random_range(50.0..70.0);
        x[l.r(f, 2)] = rng.random_range(30.0..50.0);
        x[l.r(f, 3)] = rng.random_range(25.0..45.0);
    }
    for i in l.velocity() {
        x[i] = rng.random_range(-0.1..0.1);
    }
    x[l.palm_w()] = rng.random_range(50.0..110.0);
    x[l.palm_h()] = rng.random_range(60.0..120.0);
    x[l.palm_d()] = rng.random_range(10.0..40.0);
    x
}

fn full_observation(model: &HandModel, x: &[f64]) -> Observation {
    project(model, x).unwrap()
}

fn check_jacobian(model: &HandModel, seed: u64, cases: usize) {
    let mut rng = StdRng::seed_from_u64(seed);
    let mut worst = 0.0f64;
    for _ in 0..cases {
        let x = random_state(model, &mut rng);
        let obs = full_observation(model, &x);
        let mut ent = Vec::new();
        linearize_into(model, &x, &obs, &mut ent).unwrap();
        let jac = jacobian(model, &x, &obs).unwrap();
        assert_eq!(jac.nrows(), obs.scalar_count());
        for k in 0..x.len() {
            let step = 1e-6 * x[k].abs().max(1.0);
            let mut xp = x.clone();
            let mut xm = x.clone();
            xp[k] += step;
            xm[k] -= step;
            let hp = predict_entries(model, &xp, &obs).unwrap();
            let hm = predict_entries(model, &xm, &obs).unwrap();
            for i in 0..jac.nrows() {
                let mut d = hp[i] - hm[i];
                if ent[i].id.is_angle() {
                    d = wrap_angle(d);
                }
                let fd = d / (2.0 * step);
                let an = jac[(i, k)];
                let scale = jac.row(i).amax().max(1e-3);
                let rel = (fd - an).abs() / scale;
                worst = worst.max(rel);
                assert!(
                    rel < 1e-6,
                    "entry {} state {} analytic {an} fd {fd} rel {rel}",
                    ent[i].id.label(),
                    model.layout().name(k).unwrap()
                );
            }
        }
    }
    assert!(worst < 1e-6);
}

#[test]
fn jacobian_matches_finite_differences_two_finger() {
    check_jacobian(&HandModel::two_finger(), 1, 40);
}

#[test]
fn jacobian_matches_finite_differences_five_finger() {
    check_jacobian(&HandModel::five_finger(), 2, 15);
}

#[test]
fn projection_and_linearisation_agree() {
    let model = HandModel::five_finger();
    let mut rng = StdRng::seed_from_u64(3);
    let x = random_state(&model, &mut rng);
    let obs = full_observation(&model, &x);
    let h = predict_entries(&model, &x, &obs).unwrap();
    let y = observed_entries(&model, &x, &obs).unwrap();
    for i in 0..h.len() {
        assert!((h[i] - y[i]).abs() < 1e-9, "entry {i}");
    }
}

#[test]
fn axis_convention_matches_design() {
    // At identity rotation a straight finger points along +u: α = 0, and
    // ρ = (z_v p_u − z_u p_v)/|z| = −p_v.
    let model = HandModel::two_finger();
    let l = model.layout();
    let mut x = vec![0.0; l.dim()];
    x[l.q(0)] = 1.0;
    x[l.tx()] = 10.0;
    x[l.ty()] = 20.0;
    for f in 0..2 {
        for k in 1..=3 {
            x[l.r(f, k)] = 30.0;
        }
    }
    x[l.palm_w()] = 40.0;
    x[l.palm_h()] = 50.0;
    x[l.palm_d()] = 10.0;
    let obs = project(&model, &x).unwrap();
    let a = obs.axes[0][2].unwrap();
    assert!(a.alpha.abs() < 1e-12);
    let pv = obs.joints[0][2].unwrap().v;
    assert!((a.rho + pv).abs() < 1e-12);
    // Palm edge 0 lies at z = −w/2, i.e. v = 20 − 20 (hand z maps to −v at identity? no: z maps to depth).
    let e0 = obs.palm_lines[0].unwrap();
    assert!(e0.alpha.abs() < 1e-12);
    // Pointing the finger down the image (flexion 90°) gives α = +π/2.
    x[l.theta(0, 1)] = std::f64::consts::FRAC_PI_2;
    let obs = project(&model, &x).unwrap();
    assert!((obs.axes[0][1].unwrap().alpha - std::f64::consts::FRAC_PI_2).abs() < 1e-12);
}

#[test]
fn partial_observation_has_matching_rows() {
    let model = HandModel::two_finger();
    let mut rng = StdRng::seed_from_u64(4);
    let x = random_state(&model, &mut rng);
    let mut obs = full_observation(&model, &x);
    obs.joints[1] = [None; 4];
    obs.axes[0][2] = None;
    obs.palm_lines[0] = None;
    let jac = jacobian(&model, &x, &obs).unwrap();
    assert_eq!(jac.nrows(), obs.scalar_count());
    // r_1_1 moves p_1_1 and later points; the axis direction α never depends on a length,
    // so only the offsets ρ of finger 1's segments 2 and 3 see it (joints are removed).
    let mut ent = Vec::new();
    linearize_into(&model, &x, &obs, &mut ent).unwrap();
    let r11 = model.layout().r(1, 1);
    for (i, e) in ent.iter().enumerate() {
        let touches = jac[(i, r11)].abs() > 1e-9 * jac.row(i).amax();
        let finger1_axis = matches!(e.id, EntryId::Axis { f: 1, j, c: 1 } if j >= 2);
        assert_eq!(touches, finger1_axis, "{}", e.id.label());
    }
}

#[test]
fn h_is_invariant_along_the_scale_direction() {
    // h(t, c q, θ, r/c², palm/c²) = h(x) exactly (DESIGN.md §7).
    let model = HandModel::two_finger();
    let l = model.layout();
    let mut rng = StdRng::seed_from_u64(5);
    let x = random_state(&model, &mut rng);
    let obs = full_observation(&model, &x);
    let mut y = x.clone();
    let c: f64 = 1.3;
    for i in l.quaternion() {
        y[i] *= c;
    }
    for i in l.shape() {
        y[i] /= c * c;
    }
    let hx = predict_entries(&model, &x, &obs).unwrap();
    let hy = predict_entries(&model, &y, &obs).unwrap();
    assert!((hx - hy).amax() < 1e-9);
}

/// Every point of [`linearise_hand`] and the scale: analytic Jacobian against central
/// differences over every state entry, and the points against [`HandGeometry`].
#[test]
fn linearised_hand_matches_geometry_and_finite_differences() {
    for model in [HandModel::two_finger(), HandModel::five_finger()] {
        let mut rng = StdRng::seed_from_u64(41);
        for _ in 0..5 {
            let x = random_state(&model, &mut rng);
            let lin = linearise_hand(&model, &x).unwrap();
            let g = crate::geometry::HandGeometry::from_state(&model, &x).unwrap();
            assert!((lin.scale - g.scale).abs() < 1e-12);
            assert!((lin.wrist.p - g.wrist).norm() < 1e-12);
            for (f, fl) in lin.fingers.iter().enumerate() {
                for j in 0..4 {
                    assert!((fl.joints[j].p - g.joints[f][j]).norm() < 1e-9);
                }
            }
            for i in 0..8 {
                assert!((lin.palm_corners[i].p - g.palm_corners[i]).norm() < 1e-9);
            }
            // Points as (value at x', Jacobian rows, column map).
            let points = |y: &[f64]| -> Vec<(Vector2<f64>, LocalJac, [usize; MAX_ROW_NNZ])> {
                let l = linearise_hand(&model, y).unwrap();
                let mut v = vec![(l.wrist.p, l.wrist.jac, l.palm_map)];
                v.extend(l.palm_corners.iter().map(|c| (c.p, c.jac, l.palm_map)));
                for fl in &l.fingers {
                    v.extend(fl.joints.iter().map(|p| (p.p, p.jac, fl.map)));
                }
                v
            };
            let at = points(&x);
            for k in 0..x.len() {
                let step = 1e-6 * x[k].abs().max(1.0);
                let (mut xp, mut xm) = (x.clone(), x.clone());
                xp[k] += step;
                xm[k] -= step;
                let (pp, pm) = (points(&xp), points(&xm));
                for (n, (_, jac, map)) in at.iter().enumerate() {
                    for c in 0..2 {
                        let row = SparseRow::from_local(&jac.row(c).into_owned(), map);
                        let analytic: f64 = row.entries().filter(|&(i, _)| i == k).map(|(_, v)| v).sum();
                        let fd = (pp[n].0[c] - pm[n].0[c]) / (2.0 * step);
                        assert!(
                            (analytic - fd).abs() < 1e-5 * (1.0 + fd.abs()),
                            "point {n} c {c} state {k}: {analytic} vs {fd}"
                        );
                    }
                }
                let ls = |y: &[f64]| linearise_hand(&model, y).unwrap().scale;
                let fd = (ls(&xp) - ls(&xm)) / (2.0 * step);
                let row = SparseRow::from_local(&lin.scale_grad, &lin.palm_map);
                let analytic: f64 = row.entries().filter(|&(i, _)| i == k).map(|(_, v)| v).sum();
                assert!((analytic - fd).abs() < 1e-6 * (1.0 + fd.abs()), "scale, state {k}");
            }
        }
    }
}
