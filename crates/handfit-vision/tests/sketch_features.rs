//! Features of hands drawn in a style unlike the renderer's (superelliptic palm, tapering
//! fingers, thumb, forearm), clean and degraded, against their truth.
//!
//! Run with `cargo test -p handfit-vision --test sketch_features -- --nocapture` to see the
//! error table.

mod common;

use common::{evaluate, max, median, FrameErrors, Scenario};

fn run(scenarios: &[Scenario]) -> Vec<(String, FrameErrors)> {
    scenarios
        .iter()
        .map(|s| {
            let f = s.features();
            let e = evaluate(&s.sketch, &s.sketch.truth(), &f);
            println!(
                "{:<22} fingers {}/{} order {:5} tip max {:.2} angle max {:.2}° offset max {:.2} wrist {:>5} palm ⊥{:.2} ∥{:.2} r{:.2} edges {} ang {:.2}° off {:.2}",
                s.name,
                e.found_fingers,
                e.expected_fingers,
                e.order_ok,
                max(&e.tip_px),
                max(&e.angle_deg),
                max(&e.axis_offset_px),
                e.wrist_px.map_or("-".to_string(), |w| format!("{w:.2}")),
                e.palm_across_px,
                e.palm_along_px,
                e.palm_radius_px,
                e.edge_angle_deg.len(),
                max(&e.edge_angle_deg),
                max(&e.edge_offset_px),
            );
            (s.name.clone(), e)
        })
        .collect()
}

fn clean_scenarios() -> Vec<Scenario> {
    vec![
        Scenario::open("up, fingers only", -90.0, 30.0, false, false, None),
        Scenario::open("up, thumb, forearm", -90.0, 30.0, true, true, None),
        Scenario::open("tilted -65, thumb, arm", -65.0, 30.0, true, true, None),
        Scenario::open("tilted -115, arm", -115.0, 28.0, false, true, None),
        Scenario::open("-80, thumb, no arm", -80.0, 26.0, true, false, None),
        Scenario::thin("thin 5px, arm", -95.0, 5.0, None),
    ]
}

fn degraded_scenarios() -> Vec<Scenario> {
    let mut out = Vec::new();
    let angles = [-60.0, -70.0, -80.0, -90.0, -100.0, -110.0, -120.0, -85.0];
    for (k, deg) in angles.iter().chain(angles.iter().map(|a| a + 3.0).collect::<Vec<_>>().iter()).copied().enumerate()
    {
        let seed = 100 + k as u64;
        let (thumb, arm) = (k % 4 != 3, k % 3 != 2);
        let radius = [30.0, 27.0, 33.0][k % 3];
        out.push(Scenario::open(
            &format!("noisy {deg} t{} a{}", thumb as u8, arm as u8),
            deg,
            radius,
            thumb,
            arm,
            Some(seed),
        ));
    }
    for (k, (deg, w)) in [(-90.0, 4.0), (-70.0, 5.0), (-110.0, 6.0), (-100.0, 4.0)].into_iter().enumerate() {
        out.push(Scenario::thin(&format!("noisy thin {w}px {deg}"), deg, w, Some(200 + k as u64)));
    }
    out
}

#[test]
fn clean_hands_meet_the_per_finger_tolerances() {
    // Stated tolerances, every finger of every frame: fingertip ≤ 1.5 px, axis angle ≤ 1.5°,
    // axis offset ≤ 1.0 px; wrist ≤ 3 px; palm centre across the hand ≤ 1.5 px, along it
    // ≤ 0.25 R (the inscribed circle slides along a palm with parallel sides); radius ≤ 1 px;
    // palm edges ≤ 2° and ≤ 1.5 px (both found, except that on the thumb's side).
    for (name, e) in run(&clean_scenarios()) {
        assert_eq!(e.found_fingers, e.expected_fingers, "{name}");
        assert!(e.order_ok, "{name}: protrusions out of order");
        assert!(max(&e.tip_px) <= 1.5, "{name}: tip {:?}", e.tip_px);
        assert!(max(&e.angle_deg) <= 1.5, "{name}: angle {:?}", e.angle_deg);
        assert!(max(&e.axis_offset_px) <= 1.0, "{name}: offset {:?}", e.axis_offset_px);
        if let Some(w) = e.wrist_px {
            assert!(w <= 3.0, "{name}: wrist {w}");
        }
        assert!(e.palm_across_px <= 1.5 && e.palm_along_px <= 0.25 * 30.0, "{name}: palm {e:?}");
        assert!(e.palm_radius_px <= 1.0, "{name}: radius {}", e.palm_radius_px);
        // The thumb's root covers most of its side of the palm: that edge may be left out.
        let thumb = name.contains("thumb");
        assert!(e.edge_angle_deg.len() == 2 || (thumb && e.edge_angle_deg.len() == 1), "{name}: palm edges");
        assert!(max(&e.edge_angle_deg) <= 2.0 && max(&e.edge_offset_px) <= 1.5, "{name}: edges {e:?}");
    }
}

#[test]
fn degraded_hands_meet_the_median_tolerances() {
    // Boundary noise (30 % of boundary pixels flipped; 20 % for the thin fingers), 25 salt
    // specks, 4 holes, gray noise ±25 on 45/205, Otsu threshold and clean-up.
    // Every frame: the right number of fingers in the right order, wrist ≤ 3 px.
    // Over all fingers: median tip ≤ 1.5 px and angle ≤ 1.5°, worst tip ≤ 2.5 px and
    // angle ≤ 2.5°; median axis offset ≤ 1 px.
    let results = run(&degraded_scenarios());
    let (mut tips, mut angles, mut offsets) = (Vec::new(), Vec::new(), Vec::new());
    for (name, e) in &results {
        assert_eq!(e.found_fingers, e.expected_fingers, "{name}");
        assert!(e.order_ok, "{name}: protrusions out of order");
        if let Some(w) = e.wrist_px {
            assert!(w <= 3.0, "{name}: wrist {w}");
        }
        assert!(e.palm_across_px <= 2.0 && e.palm_radius_px <= 1.5, "{name}: palm {e:?}");
        tips.extend(&e.tip_px);
        angles.extend(&e.angle_deg);
        offsets.extend(&e.axis_offset_px);
    }
    println!(
        "degraded, {} fingers: tip median {:.2} max {:.2} px; angle median {:.2} max {:.2}°; offset median {:.2} max {:.2} px",
        tips.len(),
        median(&tips),
        max(&tips),
        median(&angles),
        max(&angles),
        median(&offsets),
        max(&offsets)
    );
    assert!(median(&tips) <= 1.5 && max(&tips) <= 2.5, "tips {tips:?}");
    assert!(median(&angles) <= 1.5 && max(&angles) <= 2.5, "angles {angles:?}");
    assert!(median(&offsets) <= 1.0, "offsets {offsets:?}");
}
