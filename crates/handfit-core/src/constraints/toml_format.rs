//! Constraints in TOML, by state name (DESIGN.md §5). Angles may be given in degrees,
//! only in keys ending in `_deg`.
//!
//! ```toml
//! [[constraint]]
//! entry = "theta_0_1"          # one state entry
//! lower_deg = 0.0
//! upper_deg = 90.0
//!
//! [[constraint]]
//! difference = ["r_0_1", "r_0_2"]   # r_0_1 − r_0_2
//! lower = 0.0
//! upper = 30.0
//!
//! [[constraint]]
//! abs_difference = ["theta_0_2", "theta_0_3"]   # |a − b| ≤ max
//! max_deg = 10.0
//!
//! [[constraint]]
//! label = "total length"
//! terms = { r_0_1 = 1.0, r_0_2 = 1.0, r_0_3 = 1.0 }
//! upper = 160.0
//! ```

use std::collections::BTreeMap;

use serde::Deserialize;

use super::{Constraint, ConstraintSet};
use crate::error::{CoreError, Result};
use crate::layout::StateLayout;

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct File {
    #[serde(default, rename = "constraint")]
    constraints: Vec<Entry>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct Entry {
    label: Option<String>,
    entry: Option<String>,
    difference: Option<[String; 2]>,
    abs_difference: Option<[String; 2]>,
    terms: Option<BTreeMap<String, f64>>,
    lower: Option<f64>,
    upper: Option<f64>,
    lower_deg: Option<f64>,
    upper_deg: Option<f64>,
    max: Option<f64>,
    max_deg: Option<f64>,
}

fn pick(label: &str, plain: Option<f64>, deg: Option<f64>, key: &str, angular: bool) -> Result<Option<f64>> {
    let invalid = |reason: String| CoreError::InvalidConstraint { label: label.to_string(), reason };
    match (plain, deg) {
        (Some(_), Some(_)) => Err(invalid(format!("give either `{key}` or `{key}_deg`, not both"))),
        (None, Some(_)) if !angular => {
            Err(invalid(format!("`{key}_deg` is only allowed when every entry is an angle")))
        }
        (None, Some(d)) => Ok(Some(d.to_radians())),
        (p, None) => Ok(p),
    }
}

impl ConstraintSet {
    /// Parses constraints from TOML text (format in the module docs of `toml_format`),
    /// resolving state names against `layout`, then checks them with
    /// [`check_feasible`](ConstraintSet::check_feasible). An equality (`lower == upper`) is
    /// refused here, when the file is read ([`push`](ConstraintSet::push) refuses it), rather
    /// than when a tracker first uses it.
    pub fn from_toml_str(text: &str, layout: &StateLayout) -> Result<Self> {
        let file: File = toml::from_str(text)
            .map_err(|e| CoreError::Parse { what: "constraint TOML".into(), message: e.to_string() })?;
        let mut set = ConstraintSet::for_layout(layout);
        for (k, e) in file.constraints.into_iter().enumerate() {
            let kinds = [e.entry.is_some(), e.difference.is_some(), e.abs_difference.is_some(), e.terms.is_some()];
            let default_label = format!("constraint {k}");
            let invalid = |label: &str, reason: &str| CoreError::InvalidConstraint {
                label: label.to_string(),
                reason: reason.to_string(),
            };
            if kinds.iter().filter(|b| **b).count() != 1 {
                return Err(invalid(
                    e.label.as_deref().unwrap_or(&default_label),
                    "give exactly one of `entry`, `difference`, `abs_difference`, `terms`",
                ));
            }
            let (terms, auto_label): (Vec<(String, f64)>, String) = if let Some(n) = &e.entry {
                (vec![(n.clone(), 1.0)], n.clone())
            } else if let Some([a, b]) = &e.difference {
                (vec![(a.clone(), 1.0), (b.clone(), -1.0)], format!("{a} - {b}"))
            } else if let Some([a, b]) = &e.abs_difference {
                (vec![(a.clone(), 1.0), (b.clone(), -1.0)], format!("|{a} - {b}|"))
            } else {
                let t: Vec<(String, f64)> = e.terms.clone().unwrap_or_default().into_iter().collect();
                (t, default_label.clone())
            };
            let label = e.label.clone().unwrap_or(auto_label);
            let idx = terms.iter().map(|(n, c)| Ok((layout.require(n)?, *c))).collect::<Result<Vec<_>>>()?;
            let angular = idx.iter().all(|(i, _)| layout.is_angular(*i));
            let (lower, upper) = if e.abs_difference.is_some() {
                if e.lower.is_some() || e.upper.is_some() || e.lower_deg.is_some() || e.upper_deg.is_some() {
                    return Err(invalid(&label, "`abs_difference` takes `max` or `max_deg`, not lower/upper"));
                }
                let m = pick(&label, e.max, e.max_deg, "max", angular)?
                    .ok_or_else(|| invalid(&label, "`abs_difference` needs `max` or `max_deg`"))?;
                if !(m >= 0.0) {
                    return Err(invalid(&label, "`max` must be ≥ 0"));
                }
                (Some(-m), Some(m))
            } else {
                if e.max.is_some() || e.max_deg.is_some() {
                    return Err(invalid(&label, "`max` only goes with `abs_difference`"));
                }
                (
                    pick(&label, e.lower, e.lower_deg, "lower", angular)?,
                    pick(&label, e.upper, e.upper_deg, "upper", angular)?,
                )
            };
            set.push(Constraint { label, terms: idx, lower, upper })?;
        }
        set.check_feasible()?;
        Ok(set)
    }

    /// Reads constraints from a TOML file (see [`from_toml_str`](Self::from_toml_str)).
    pub fn from_toml_file(path: impl AsRef<std::path::Path>, layout: &StateLayout) -> Result<Self> {
        let path = path.as_ref();
        let text = std::fs::read_to_string(path)
            .map_err(|e| CoreError::Io { path: path.display().to_string(), message: e.to_string() })?;
        Self::from_toml_str(&text, layout).map_err(|e| match e {
            CoreError::Parse { message, .. } => CoreError::Parse { what: path.display().to_string(), message },
            CoreError::InvalidConstraint { label, reason } => {
                CoreError::InvalidConstraint { label, reason: format!("{reason} (in {})", path.display()) }
            }
            other => other,
        })
    }

    /// Serialises the set as TOML with `terms` tables by state name (angles in radians).
    pub fn to_toml_string(&self, layout: &StateLayout) -> String {
        let mut out = String::new();
        for c in self.iter() {
            out.push_str("[[constraint]]\n");
            out.push_str(&format!("label = {:?}\n", c.label));
            let terms: Vec<String> =
                c.terms().map(|(i, a)| format!("{} = {a:?}", layout.name(i).unwrap_or_default())).collect();
            out.push_str(&format!("terms = {{ {} }}\n", terms.join(", ")));
            if c.lower.is_finite() {
                out.push_str(&format!("lower = {:?}\n", c.lower));
            }
            if c.upper.is_finite() {
                out.push_str(&format!("upper = {:?}\n", c.upper));
            }
            out.push('\n');
        }
        out
    }
}
