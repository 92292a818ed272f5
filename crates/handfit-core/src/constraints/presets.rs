//! Constraint presets: the paper's Table 1 and the five-finger default.

use super::ConstraintSet;
use crate::error::{CoreError, Result};
use crate::layout::StateLayout;
use crate::model::HandModel;

/// Broad palm bounds (px) added to every preset: the paper gives none (DESIGN.md §5).
pub const PALM_BOUNDS: [(&str, f64, f64); 3] =
    [("palm_w", 40.0, 120.0), ("palm_h", 50.0, 130.0), ("palm_d", 10.0, 40.0)];

fn deg(v: f64) -> f64 {
    v.to_radians()
}

fn palm(set: &mut ConstraintSet, l: &StateLayout) -> Result<()> {
    for (name, lo, hi) in PALM_BOUNDS {
        set.bound(l, name, Some(lo), Some(hi))?;
    }
    Ok(())
}

impl ConstraintSet {
    /// The paper's Table 1 for the two-finger model (DESIGN.md §5), angles converted to
    /// radians, plus the broad palm bounds `PALM_BOUNDS`.
    ///
    /// # Errors
    /// [`CoreError::InvalidModel`] unless the layout has exactly two fingers.
    pub fn paper_table1(l: &StateLayout) -> Result<Self> {
        if l.fingers() != 2 {
            return Err(CoreError::InvalidModel(format!(
                "Table 1 is for the two-finger model, this one has {} fingers",
                l.fingers()
            )));
        }
        let mut s = ConstraintSet::for_layout(l);
        for f in 0..2 {
            s.abs_difference(l, &format!("theta_{f}_2"), &format!("theta_{f}_3"), deg(10.0))?;
        }
        s.bound(l, "theta_0_0", Some(deg(-20.0)), Some(0.0))?;
        s.bound(l, "theta_1_0", Some(0.0), Some(deg(20.0)))?;
        for f in 0..2 {
            for j in 1..=3 {
                s.bound(l, &format!("theta_{f}_{j}"), Some(0.0), Some(deg(90.0)))?;
            }
        }
        s.abs_difference(l, "theta_0_1", "theta_1_1", deg(35.0))?;
        for f in 0..2 {
            s.difference(l, &format!("r_{f}_1"), &format!("r_{f}_2"), Some(0.0), Some(30.0))?;
            s.abs_difference(l, &format!("r_{f}_2"), &format!("r_{f}_3"), 10.0)?;
            s.bound(l, &format!("r_{f}_1"), Some(55.0), Some(70.0))?;
            s.bound(l, &format!("r_{f}_2"), Some(30.0), Some(50.0))?;
            s.bound(l, &format!("r_{f}_3"), Some(25.0), Some(50.0))?;
        }
        for k in 1..=3 {
            s.abs_difference(l, &format!("r_0_{k}"), &format!("r_1_{k}"), 5.0)?;
        }
        palm(&mut s, l)?;
        Ok(s)
    }

    /// The five-finger default: for fingers 0–3 abduction in [−20°, 20°], flexion in
    /// [0, 90°], |θ_f2 − θ_f3| ≤ 10°, 40 ≤ r_f1 ≤ 70, 25 ≤ r_f2 ≤ 50, 20 ≤ r_f3 ≤ 45,
    /// 0 ≤ r_f1 − r_f2 ≤ 30, |r_f2 − r_f3| ≤ 10, neighbours |r_fk − r_(f+1)k| ≤ 12;
    /// the thumb (finger 4) abduction in [−30°, 30°], flexion in [0, 90°],
    /// 35 ≤ r_41 ≤ 65, 25 ≤ r_42 ≤ 50, 20 ≤ r_43 ≤ 45; plus `PALM_BOUNDS`.
    /// (Loose anthropometric ranges chosen for handfit, not from the paper.)
    pub fn five_finger_default(l: &StateLayout) -> Result<Self> {
        if l.fingers() != 5 {
            return Err(CoreError::InvalidModel(format!(
                "the five-finger default needs five fingers, this model has {}",
                l.fingers()
            )));
        }
        let mut s = ConstraintSet::for_layout(l);
        for f in 0..5 {
            let thumb = f == 4;
            let ab = if thumb { 30.0 } else { 20.0 };
            s.bound(l, &format!("theta_{f}_0"), Some(deg(-ab)), Some(deg(ab)))?;
            for j in 1..=3 {
                s.bound(l, &format!("theta_{f}_{j}"), Some(0.0), Some(deg(90.0)))?;
            }
            let (r1, r2, r3) = if thumb {
                ((35.0, 65.0), (25.0, 50.0), (20.0, 45.0))
            } else {
                ((40.0, 70.0), (25.0, 50.0), (20.0, 45.0))
            };
            s.bound(l, &format!("r_{f}_1"), Some(r1.0), Some(r1.1))?;
            s.bound(l, &format!("r_{f}_2"), Some(r2.0), Some(r2.1))?;
            s.bound(l, &format!("r_{f}_3"), Some(r3.0), Some(r3.1))?;
            if !thumb {
                s.abs_difference(l, &format!("theta_{f}_2"), &format!("theta_{f}_3"), deg(10.0))?;
                s.difference(l, &format!("r_{f}_1"), &format!("r_{f}_2"), Some(0.0), Some(30.0))?;
                s.abs_difference(l, &format!("r_{f}_2"), &format!("r_{f}_3"), 10.0)?;
            }
        }
        for f in 0..3 {
            for k in 1..=3 {
                s.abs_difference(l, &format!("r_{f}_{k}"), &format!("r_{}_{k}", f + 1), 12.0)?;
            }
        }
        palm(&mut s, l)?;
        Ok(s)
    }
}

/// The default constraint set of a model: Table 1 for two fingers, the five-finger
/// default for five, and only the palm bounds and flexion limits [0, 90°] otherwise.
pub fn default_constraints(model: &HandModel) -> Result<ConstraintSet> {
    let l = model.layout();
    match l.fingers() {
        2 => ConstraintSet::paper_table1(&l),
        5 => ConstraintSet::five_finger_default(&l),
        n => {
            let mut s = ConstraintSet::for_layout(&l);
            for f in 0..n {
                for j in 1..=3 {
                    s.bound(&l, &format!("theta_{f}_{j}"), Some(0.0), Some(deg(90.0)))?;
                }
            }
            palm(&mut s, &l)?;
            Ok(s)
        }
    }
}

impl HandModel {
    /// This model's default constraints (see [`default_constraints`]).
    pub fn default_constraints(&self) -> Result<ConstraintSet> {
        default_constraints(self)
    }
}
