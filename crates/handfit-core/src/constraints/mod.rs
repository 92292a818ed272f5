//! Linear constraints `l_k ≤ φ_kᵀ x ≤ u_k` over named state entries (DESIGN.md §5).
//!
//! Forms are stored sparsely in one flat buffer (most rows have one or two terms), so
//! evaluating `φᵀx` and `φᵀQφ` costs O(terms) and truncation skips far constraints
//! before any O(n) work.

mod presets;
mod toml_format;

use nalgebra::DMatrix;

use crate::error::{CoreError, Result};
use crate::layout::StateLayout;

/// One constraint as given by a user: a label, sparse terms and optional bounds.
#[derive(Debug, Clone, PartialEq)]
pub struct Constraint {
    /// Human-readable label used in messages and diagnostics.
    pub label: String,
    /// `(state index, coefficient)` pairs of the form φ.
    pub terms: Vec<(usize, f64)>,
    /// Lower bound `l` (None = −∞).
    pub lower: Option<f64>,
    /// Upper bound `u` (None = +∞).
    pub upper: Option<f64>,
}

#[derive(Debug, Clone, Copy, PartialEq)]
struct Row {
    start: usize,
    len: usize,
    lower: f64,
    upper: f64,
}

/// A borrowed view of one stored constraint.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ConstraintRef<'a> {
    /// Label.
    pub label: &'a str,
    /// State indices of the terms.
    pub indices: &'a [usize],
    /// Coefficients of the terms.
    pub coefficients: &'a [f64],
    /// Lower bound (−∞ when absent).
    pub lower: f64,
    /// Upper bound (+∞ when absent).
    pub upper: f64,
}

impl ConstraintRef<'_> {
    /// `φᵀx`.
    #[inline]
    pub fn value(&self, x: &[f64]) -> f64 {
        self.indices.iter().zip(self.coefficients).map(|(&i, &c)| c * x[i]).sum()
    }
    /// The (index, coefficient) pairs.
    pub fn terms(&self) -> impl Iterator<Item = (usize, f64)> + '_ {
        self.indices.iter().copied().zip(self.coefficients.iter().copied())
    }
}

/// An ordered set of linear constraints over a state of fixed dimension.
#[derive(Debug, Clone, PartialEq)]
pub struct ConstraintSet {
    dim: usize,
    rows: Vec<Row>,
    indices: Vec<usize>,
    coefficients: Vec<f64>,
    labels: Vec<String>,
}

impl ConstraintSet {
    /// An empty set for states of dimension `dim`.
    pub fn new(dim: usize) -> Self {
        ConstraintSet { dim, rows: Vec::new(), indices: Vec::new(), coefficients: Vec::new(), labels: Vec::new() }
    }

    /// An empty set for a layout.
    pub fn for_layout(layout: &StateLayout) -> Self {
        Self::new(layout.dim())
    }

    /// State dimension the set applies to.
    pub fn dim(&self) -> usize {
        self.dim
    }
    /// Number of constraints.
    pub fn len(&self) -> usize {
        self.rows.len()
    }
    /// Whether the set is empty.
    pub fn is_empty(&self) -> bool {
        self.rows.is_empty()
    }

    /// The k-th constraint (panics if out of range, like slice indexing).
    #[inline]
    pub fn get(&self, k: usize) -> ConstraintRef<'_> {
        let r = self.rows[k];
        ConstraintRef {
            label: &self.labels[k],
            indices: &self.indices[r.start..r.start + r.len],
            coefficients: &self.coefficients[r.start..r.start + r.len],
            lower: r.lower,
            upper: r.upper,
        }
    }

    /// All constraints in order.
    pub fn iter(&self) -> impl Iterator<Item = ConstraintRef<'_>> + '_ {
        (0..self.len()).map(|k| self.get(k))
    }

    /// Adds a constraint after validating it: indices in range, finite non-zero
    /// coefficients (duplicates summed), at least one bound, no NaN, lower < upper.
    ///
    /// # Errors
    /// [`CoreError::InvalidConstraint`] naming the constraint for a malformed one, and for
    /// an equality (`lower == upper`, also `|a − b| ≤ 0`): a Gaussian belief cannot hold it
    /// (its variance along the form would be zero, and the tracker's first covariance check
    /// would fail far from the cause); [`CoreError::EmptyBounds`] for lower > upper.
    pub fn push(&mut self, c: Constraint) -> Result<()> {
        let invalid = |reason: String| CoreError::InvalidConstraint { label: c.label.clone(), reason };
        let mut terms: Vec<(usize, f64)> = Vec::with_capacity(c.terms.len());
        for &(i, a) in &c.terms {
            if i >= self.dim {
                return Err(invalid(format!("state index {i} out of range (dimension {})", self.dim)));
            }
            if !a.is_finite() {
                return Err(invalid(format!("coefficient of index {i} is {a}")));
            }
            match terms.iter_mut().find(|t| t.0 == i) {
                Some(t) => t.1 += a,
                None => terms.push((i, a)),
            }
        }
        terms.retain(|t| t.1 != 0.0);
        if terms.is_empty() {
            return Err(invalid("the form has no non-zero coefficient".into()));
        }
        let lower = c.lower.unwrap_or(f64::NEG_INFINITY);
        let upper = c.upper.unwrap_or(f64::INFINITY);
        if lower.is_nan() || upper.is_nan() {
            return Err(invalid(format!("bound is NaN (lower {lower}, upper {upper})")));
        }
        if lower == f64::INFINITY || upper == f64::NEG_INFINITY {
            return Err(invalid(format!("bounds [{lower}, {upper}] admit nothing")));
        }
        if lower.is_infinite() && upper.is_infinite() {
            return Err(invalid("a constraint needs at least one finite bound".into()));
        }
        if lower > upper {
            return Err(CoreError::EmptyBounds { label: c.label, lower, upper });
        }
        if lower == upper {
            return Err(invalid(format!(
                "lower and upper bounds are both {}: an equality, which a Gaussian belief cannot hold (its variance \
                 along the form would be zero); give a range",
                crate::error::format_number(lower)
            )));
        }
        terms.sort_by_key(|t| t.0);
        let start = self.indices.len();
        self.indices.extend(terms.iter().map(|t| t.0));
        self.coefficients.extend(terms.iter().map(|t| t.1));
        self.rows.push(Row { start, len: terms.len(), lower, upper });
        self.labels.push(c.label);
        Ok(())
    }

    /// Adds `lower ≤ x[name] ≤ upper`.
    pub fn bound(&mut self, layout: &StateLayout, name: &str, lower: Option<f64>, upper: Option<f64>) -> Result<()> {
        let i = layout.require(name)?;
        self.push(Constraint { label: name.to_string(), terms: vec![(i, 1.0)], lower, upper })
    }

    /// Adds `lower ≤ x[a] − x[b] ≤ upper`.
    pub fn difference(
        &mut self,
        layout: &StateLayout,
        a: &str,
        b: &str,
        lower: Option<f64>,
        upper: Option<f64>,
    ) -> Result<()> {
        let (ia, ib) = (layout.require(a)?, layout.require(b)?);
        self.push(Constraint { label: format!("{a} - {b}"), terms: vec![(ia, 1.0), (ib, -1.0)], lower, upper })
    }

    /// Adds `|x[a] − x[b]| ≤ max` (as `−max ≤ x[a] − x[b] ≤ max`).
    pub fn abs_difference(&mut self, layout: &StateLayout, a: &str, b: &str, max: f64) -> Result<()> {
        if !(max >= 0.0) {
            return Err(CoreError::InvalidConstraint {
                label: format!("|{a} - {b}|"),
                reason: format!("maximum {max} must be ≥ 0"),
            });
        }
        let (ia, ib) = (layout.require(a)?, layout.require(b)?);
        self.push(Constraint {
            label: format!("|{a} - {b}|"),
            terms: vec![(ia, 1.0), (ib, -1.0)],
            lower: Some(-max),
            upper: Some(max),
        })
    }

    /// Adds a general form `lower ≤ Σ c·x[name] ≤ upper`.
    pub fn linear(
        &mut self,
        layout: &StateLayout,
        label: &str,
        terms: &[(&str, f64)],
        lower: Option<f64>,
        upper: Option<f64>,
    ) -> Result<()> {
        let terms = terms.iter().map(|(n, c)| Ok((layout.require(n)?, *c))).collect::<Result<Vec<_>>>()?;
        self.push(Constraint { label: label.to_string(), terms, lower, upper })
    }

    /// Builds a set from dense rows `phi` (K × dim) with bounds (±∞ = absent), dropping zero
    /// coefficients. Labels are `"row k"`.
    pub fn from_dense(phi: &DMatrix<f64>, lower: &[f64], upper: &[f64]) -> Result<Self> {
        let k = phi.nrows();
        if lower.len() != k {
            return Err(CoreError::dim("constraint lower bounds", k, lower.len()));
        }
        if upper.len() != k {
            return Err(CoreError::dim("constraint upper bounds", k, upper.len()));
        }
        let mut set = Self::new(phi.ncols());
        for r in 0..k {
            let terms = (0..phi.ncols())
                .filter(|&i| phi[(r, i)] != 0.0 || phi[(r, i)].is_nan())
                .map(|i| (i, phi[(r, i)]))
                .collect();
            let b = |v: f64| if v.is_infinite() { None } else { Some(v) };
            let (lo, hi) = (lower[r], upper[r]);
            if lo == f64::INFINITY || hi == f64::NEG_INFINITY {
                return Err(CoreError::InvalidConstraint {
                    label: format!("row {r}"),
                    reason: format!("bounds [{lo}, {hi}] admit nothing"),
                });
            }
            set.push(Constraint { label: format!("row {r}"), terms, lower: b(lo), upper: b(hi) })?;
        }
        Ok(set)
    }

    /// Appends every constraint of `other` (same dimension).
    pub fn extend(&mut self, other: &ConstraintSet) -> Result<()> {
        if other.dim != self.dim {
            return Err(CoreError::dim("constraint set", self.dim, other.dim));
        }
        for c in other.iter() {
            self.push(Constraint {
                label: c.label.to_string(),
                terms: c.terms().collect(),
                lower: c.lower.is_finite().then_some(c.lower),
                upper: c.upper.is_finite().then_some(c.upper),
            })?;
        }
        Ok(())
    }

    /// Dense form: `(phi (K × dim), lower, upper)` with ±∞ for absent bounds.
    pub fn to_dense(&self) -> (DMatrix<f64>, Vec<f64>, Vec<f64>) {
        let mut phi = DMatrix::zeros(self.len(), self.dim);
        for (k, c) in self.iter().enumerate() {
            for (i, a) in c.terms() {
                phi[(k, i)] = a;
            }
        }
        (phi, self.iter().map(|c| c.lower).collect(), self.iter().map(|c| c.upper).collect())
    }

    /// The bounds `(lo, hi)` that the single-term constraints put on state entry `i` (±∞
    /// where none does).
    pub fn entry_bounds(&self, i: usize) -> (f64, f64) {
        let (mut lo, mut hi) = (f64::NEG_INFINITY, f64::INFINITY);
        for c in self.iter().filter(|c| c.indices == [i]) {
            let a = c.coefficients[0];
            let (l, u) = if a > 0.0 { (c.lower / a, c.upper / a) } else { (c.upper / a, c.lower / a) };
            lo = lo.max(l);
            hi = hi.min(u);
        }
        (lo, hi)
    }

    /// The largest violation `max(l − φᵀx, φᵀx − u, 0)` over the set at state `x`, in the
    /// constraint's units.
    ///
    /// # Errors
    /// [`CoreError::DimensionMismatch`] if `x` is not of the set's dimension;
    /// [`CoreError::NonFinite`] for a NaN or infinite entry of `x` (a NaN form compares false
    /// with both bounds, so it would otherwise read as no violation at all).
    pub fn max_violation(&self, x: &[f64]) -> Result<f64> {
        if x.len() != self.dim {
            return Err(CoreError::dim("state for max_violation", self.dim, x.len()));
        }
        crate::error::check_finite("state for max_violation", x)?;
        Ok(self
            .iter()
            .map(|c| {
                let v = c.value(x);
                (c.lower - v).max(v - c.upper).max(0.0)
            })
            .fold(0.0, f64::max))
    }

    /// A quick, sufficient infeasibility check: intersects the single-entry bounds into a
    /// box and checks, by interval arithmetic over that box, that every multi-term form can
    /// still reach its bounds. It proves infeasibility when it errs; passing it does not
    /// prove feasibility of the whole polytope (that needs a linear program).
    pub fn check_feasible(&self) -> Result<()> {
        let mut lo = vec![f64::NEG_INFINITY; self.dim];
        let mut hi = vec![f64::INFINITY; self.dim];
        let mut who: Vec<Option<usize>> = vec![None; self.dim];
        for (k, c) in self.iter().enumerate() {
            if c.indices.len() == 1 {
                let (i, a) = (c.indices[0], c.coefficients[0]);
                let (l, u) = if a > 0.0 { (c.lower / a, c.upper / a) } else { (c.upper / a, c.lower / a) };
                lo[i] = lo[i].max(l);
                hi[i] = hi[i].min(u);
                if lo[i] > hi[i] {
                    let prev = who[i].map(|p| self.labels[p].clone()).unwrap_or_default();
                    return Err(CoreError::Infeasible {
                        reason: format!(
                            "bounds on state {i} from {prev:?} and {:?} leave the empty interval [{}, {}]",
                            c.label, lo[i], hi[i]
                        ),
                    });
                }
                who[i] = Some(k);
            }
        }
        for c in self.iter().filter(|c| c.indices.len() > 1) {
            let (mut vmin, mut vmax) = (0.0, 0.0);
            for (i, a) in c.terms() {
                let (p, q) = (a * lo[i], a * hi[i]);
                vmin += p.min(q);
                vmax += p.max(q);
            }
            if vmin > c.upper || vmax < c.lower {
                return Err(CoreError::Infeasible {
                    reason: format!(
                        "{:?} needs a value in [{}, {}] but the bounds on its entries allow only [{vmin}, {vmax}]",
                        c.label, c.lower, c.upper
                    ),
                });
            }
        }
        Ok(())
    }
}

pub use presets::default_constraints;

#[cfg(test)]
mod tests;
