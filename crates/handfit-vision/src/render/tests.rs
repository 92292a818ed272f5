use handfit_core::geometry::HandGeometry;
use handfit_core::model::HandModel;
use nalgebra::Point2;

use super::raster::{ceil, ceil_small, floor, floor_small, EXACT_INTEGER};
use super::*;
use crate::mask::{Mask, PixelRect};

#[test]
fn hull_holds_every_point_and_is_convex() {
    let mut state = 3u64;
    let mut next = move || {
        state = state.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        ((state >> 40) % 21) as f64 - 10.0
    };
    for trial in 0..500 {
        let n = 1 + trial % 8;
        let pts: Vec<Point2<f64>> = (0..n).map(|_| Point2::new(next(), next())).collect();
        let hull = ConvexPolygon::hull(&pts);
        let v = hull.vertices();
        assert!(v.iter().all(|p| pts.contains(p)), "trial {trial}: {v:?} from {pts:?}");
        if v.len() >= 3 {
            assert!(pts.iter().all(|&p| hull.contains(p)), "trial {trial}: {v:?} misses a point of {pts:?}");
            let k = v.len();
            // Strictly convex, counter-clockwise in (u, v): every turn is positive.
            assert!((0..k).all(|i| (v[(i + 1) % k] - v[i]).perp(&(v[(i + 2) % k] - v[(i + 1) % k])) > 0.0));
        }
    }
}

#[test]
fn fast_floor_and_ceil_are_std() {
    let mut xs = vec![0.0, -0.0, 0.5, -0.5, 1.0, -1.0, 2.5, -2.5, 1e300, -1e300, f64::MAX, f64::MIN];
    xs.extend([f64::INFINITY, f64::NEG_INFINITY, f64::EPSILON, -f64::EPSILON, 4.5e15, -4.5e15, 9.9e15]);
    xs.extend([EXACT_INTEGER, -EXACT_INTEGER, EXACT_INTEGER - 0.5, 1.0 - f64::EPSILON, -1.0 + f64::EPSILON / 2.0]);
    let mut state = 7u64;
    for _ in 0..10_000 {
        state = state.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        let u = (state >> 11) as f64 / (1u64 << 53) as f64;
        xs.push((u - 0.5) * 2f64.powi((state % 60) as i32));
    }
    for x in xs {
        assert_eq!(floor(x), x.floor(), "floor({x:e})");
        assert_eq!(ceil(x), x.ceil(), "ceil({x:e})");
    }
    assert!(floor(f64::NAN).is_nan() && ceil(f64::NAN).is_nan());
    for x in [0.0, -0.0, 0.5, -0.5, 1.0, -1.0, 2.5, -2.5, 1e9, -1e9, 1.0 - f64::EPSILON, -f64::EPSILON] {
        assert_eq!(f64::from(ceil_small(x)), x.ceil(), "ceil_small({x:e})");
        assert_eq!(f64::from(floor_small(x)), x.floor(), "floor_small({x:e})");
    }
}

#[test]
fn capsule_rows_match_point_tests() {
    let c = Capsule { a: Point2::new(20.3, 10.7), b: Point2::new(41.9, 33.2), radius: 4.6 };
    let shapes = HandShapes {
        palm: ConvexPolygon::from_convex(&[]),
        links: vec![[c, c, c]],
        forearm: None,
        geometry: HandGeometry::from_state(&HandModel::two_finger(), &two_finger_state()).expect("geometry"),
    };
    let mut mask = Mask::new(64, 48);
    shapes.draw(&mut mask);
    for j in 0..48 {
        for i in 0..64 {
            let p = Point2::new(f64::from(i) + 0.5, f64::from(j) + 0.5);
            if (c.segment_distance(p) - c.radius).abs() > 1e-9 {
                assert_eq!(mask.get(i, j), c.contains(p), "({i}, {j})");
            }
        }
    }
    assert!((mask.count() as f64 - c.area()).abs() < 0.03 * c.area());
}

#[test]
fn hull_and_polygon_rows() {
    let p = ConvexPolygon::hull(&[
        Point2::new(0.0, 0.0),
        Point2::new(10.0, 0.0),
        Point2::new(5.0, 2.0),
        Point2::new(10.0, 8.0),
        Point2::new(0.0, 8.0),
    ]);
    assert_eq!(p.vertices().len(), 4);
    assert!((p.area() - 80.0).abs() < 1e-12);
    assert!(p.contains(Point2::new(5.0, 5.0)) && !p.contains(Point2::new(11.0, 5.0)));
    let mut mask = Mask::new(20, 20);
    let shapes = HandShapes {
        palm: p,
        links: Vec::new(),
        forearm: None,
        geometry: HandGeometry::from_state(&HandModel::two_finger(), &two_finger_state()).expect("geometry"),
    };
    assert_eq!(shapes.draw(&mut mask), Some(PixelRect { i_min: 0, j_min: 0, i_max: 9, j_max: 7 }));
    assert_eq!(mask.count(), 80);
}

fn two_finger_state() -> Vec<f64> {
    let model = HandModel::two_finger();
    let l = model.layout();
    let mut x = vec![0.0; l.dim()];
    x[l.q(0)] = 1.0;
    x[l.tx()] = 40.0;
    x[l.ty()] = 60.0;
    for f in 0..2 {
        x[l.r(f, 1)] = 30.0;
        x[l.r(f, 2)] = 20.0;
        x[l.r(f, 3)] = 15.0;
    }
    x[l.palm_w()] = 40.0;
    x[l.palm_h()] = 50.0;
    x[l.palm_d()] = 10.0;
    x
}

#[test]
fn bad_input_is_an_error() {
    let model = HandModel::two_finger();
    assert!(matches!(render_silhouette(&model, &[0.0; 3], 10, 10), Err(VisionError::Core { .. })));
    let bad = RenderConfig { width_scale: 0.0, ..RenderConfig::default() };
    assert!(matches!(
        render_silhouette_with(&model, &two_finger_state(), 10, 10, &bad),
        Err(VisionError::InvalidConfig { .. })
    ));
}

/// Random capsules and polygons for the batched-row tests: ordinary, parallel to an axis, of
/// zero length, far out (the row-by-row path) and with flat edges.
fn random_capsule(rng: &mut crate::sketch::SplitMix64, trial: usize) -> Capsule {
    let mut p = || Point2::new(-50.0 + 400.0 * rng.next_f64(), -50.0 + 300.0 * rng.next_f64());
    let (a, mut b) = (p(), p());
    match trial % 6 {
        1 => b.x = a.x,
        2 => b.y = a.y,
        3 => b = a,
        4 => b = a + (b - a) * 1e-13,
        _ => {}
    }
    let radius = 0.3 + 20.0 * rng.next_f64();
    if trial % 17 == 5 {
        return Capsule { a: a * 1e120, b: b * 1e120, radius };
    }
    Capsule { a, b, radius }
}

fn random_polygon(rng: &mut crate::sketch::SplitMix64, trial: usize) -> ConvexPolygon {
    let n = 1 + trial % 8;
    let centre = Point2::new(400.0 * rng.next_f64(), 300.0 * rng.next_f64());
    let pts: Vec<Point2<f64>> = (0..n)
        .map(|_| {
            let d = nalgebra::Vector2::new(80.0 * (rng.next_f64() - 0.5), 80.0 * (rng.next_f64() - 0.5));
            // Every third polygon on whole pixels: flat edges and rows through vertices.
            if trial % 3 == 0 {
                Point2::from((centre.coords + d).map(f64::round))
            } else {
                centre + d
            }
        })
        .collect();
    ConvexPolygon::hull(&pts)
}

/// `fill`'s rows against the per-row definition: the same interval, bit for bit up to the
/// sign of a zero (which no pixel decision sees), or both empty.
fn check_rows(what: &str, fill: &[(f64, f64)], rows: impl Fn(f64) -> Option<(f64, f64)>, j0: u32) {
    for (k, &(lo, hi)) in fill.iter().enumerate() {
        let v = f64::from(j0 + k as u32) + 0.5;
        match rows(v) {
            Some((l, h)) => {
                assert!(lo == l && hi == h, "{what}, row {}: {lo:e}..{hi:e} against {l:e}..{h:e}", j0 + k as u32)
            }
            None => assert!(!(lo <= hi), "{what}, row {}: {lo:e}..{hi:e} where the row misses", j0 + k as u32),
        }
    }
}

#[test]
fn batched_rows_equal_the_row_definitions() {
    let mut rng = crate::sketch::SplitMix64::new(41);
    let (mut lo, mut hi) = ([0.0; super::raster::BATCH], [0.0; super::raster::BATCH]);
    for trial in 0..3000 {
        let j0 = (rng.next_f64() * 300.0) as u32;
        let n = 1 + trial % super::raster::BATCH;
        let c = random_capsule(&mut rng, trial);
        let rows = c.rows();
        rows.fill(j0, &mut lo[..n], &mut hi[..n]);
        let pairs: Vec<(f64, f64)> = lo[..n].iter().copied().zip(hi[..n].iter().copied()).collect();
        check_rows(&format!("trial {trial}, {c:?}"), &pairs, |v| rows.interval(v), j0);
        let p = random_polygon(&mut rng, trial);
        let rows = p.rows();
        rows.fill(j0, &mut lo[..n], &mut hi[..n]);
        let pairs: Vec<(f64, f64)> = lo[..n].iter().copied().zip(hi[..n].iter().copied()).collect();
        check_rows(&format!("trial {trial}, {p:?}"), &pairs, |v| rows.interval(v), j0);
    }
}

/// The spans of one shape row by row from its per-row definition, as the renderer made
/// them before rows were batched.
fn spans_by_rows(range: (f64, f64), w: u32, h: u32, rows: impl Fn(f64) -> Option<(f64, f64)>, out: &mut Vec<[u32; 3]>) {
    let j0 = (range.0 - 0.5).ceil().max(0.0);
    let j1 = (range.1 - 0.5).floor().min(f64::from(h) - 1.0);
    if !(j0 <= j1) {
        return;
    }
    for j in j0 as u32..=j1 as u32 {
        let Some((lo, hi)) = rows(f64::from(j) + 0.5) else { continue };
        let i0 = ((lo - 0.5).clamp(-1.0, f64::from(w))).ceil().max(0.0) as u32;
        let i1 = ((hi - 0.5).clamp(-1.0, f64::from(w))).floor().min(f64::from(w) - 1.0);
        if i1 >= 0.0 && i0 <= i1 as u32 {
            out.push([j, i0, i1 as u32]);
        }
    }
}

#[test]
fn spans_equal_the_row_by_row_spans() {
    let mut rng = crate::sketch::SplitMix64::new(43);
    let geometry = HandGeometry::from_state(&HandModel::two_finger(), &two_finger_state()).expect("geometry");
    for trial in 0..1500 {
        let (w, h) = (64 + (rng.next_f64() * 300.0) as u32, 48 + (rng.next_f64() * 250.0) as u32);
        let links: Vec<[Capsule; 3]> =
            (0..1 + trial % 5).map(|f| [0, 1, 2].map(|k| random_capsule(&mut rng, trial + 7 * f + k))).collect();
        let shapes = HandShapes {
            palm: random_polygon(&mut rng, trial),
            links,
            forearm: (trial % 4 == 0).then(|| random_polygon(&mut rng, trial + 1)),
            geometry: geometry.clone(),
        };
        let mut got = Vec::new();
        shapes.for_each_span(w, h, |j, i0, i1| got.push([j, i0, i1]));
        let mut want = Vec::new();
        let palm = shapes.palm.rows();
        spans_by_rows(shapes.palm.v_range(), w, h, |v| palm.interval(v), &mut want);
        if let Some(f) = &shapes.forearm {
            let rows = f.rows();
            spans_by_rows(f.v_range(), w, h, |v| rows.interval(v), &mut want);
        }
        for c in shapes.links.iter().flatten() {
            let rows = c.rows();
            spans_by_rows(c.v_range(), w, h, |v| rows.interval(v), &mut want);
        }
        assert_eq!(got, want, "trial {trial}");
    }
}
