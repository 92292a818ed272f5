//! The silhouette outline as a measurement: distance residuals in both directions between the
//! model's projected outline and the silhouette's boundary, linearised at every linearisation
//! point of the tracker's (iterated) update ([`Residuals`](handfit_core::measurement::Residuals)).
//!
//! Generative hand trackers measure a silhouette this way (de La Gorce et al. 2011;
//! Tagliasacchi et al. 2015): instead of a few features matched to fingers by discrete
//! choices, every stretch of the outline pulls the model.
//!
//! - **Model to data.** Points sampled along the model's outline (the two sides of every
//!   link's capsule, the fingertip caps, the palm hull's edges) where it is the outline of the
//!   union (not inside another shape of the model): the residual is the silhouette's signed
//!   distance at the point, `h(x) = D(p(x))`, measured `0`. `D` is negative inside, positive
//!   outside, bilinear between pixel centres; its row is `∇D(p)ᵀ ∂p/∂x`.
//! - **Data to model.** Points sampled along the silhouette's boundary: each is matched to
//!   the nearest model outline point (recomputed at every linearisation point, as ICP does),
//!   and the residual is the boundary point's offset along that model point's outward
//!   normal `n`: `h(x) = n·p(x)`, measured `n·b`.
//!
//! Only the model's points are functions of the state; the link radii are measured px for the
//! frame ([`OutlineResiduals::new`]). Where the silhouette is cut by the image frame, or
//! where the forearm joins the palm (the palm box's wrist face), there is no boundary to
//! measure: those samples are left out. A residual beyond [`OutlineConfig::max_distance_px`]
//! has no reliable correspondence and is left out too.
//!
//! **Windows from the prediction** ([`OutlineConfig::predicted_windows`], opt-in): each
//! residual is kept within `k` of its predicted std, `sqrt(σ_r² + g P̄ gᵀ)` with `g` its row
//! and `P̄` the prediction's covariance ([`OutlineResiduals::with_prediction`]), between the
//! fixed gate and [`OutlineConfig::window_cap_px`]. On the foreign set the kept points'
//! predicted std is about 1.4 px, below the residual's own 2.4 px, so the windows seldom
//! pass the gate (`docs/findings/image-path.md`, "The outline's windows from the
//! prediction").
//!
//! **Unexplained silhouette** ([`OutlineConfig::unexplained_to_tips`], opt-in). A boundary
//! point beyond its window from every model point, outside the model and past a knuckle line
//! (along the wrist-to-knuckles axis) is silhouette no part of the model explains: a finger
//! the model holds folded inside the silhouette, or locked onto a neighbour's protrusion,
//! leaves one, and the two directions above are silent there (model to data sees only the
//! model's outline outside the silhouette; data to model drops it as beyond the gate). At
//! the true state of the foreign set such points are almost absent; at the tracks they are
//! 2 % (two fingers) and 5 % (five) of the boundary. Each is matched to the fingertip cap of
//! the finger whose knuckle is nearest: the residual `u·(tip + r u)` measured `u·b`, `u` the
//! direction from the tip to the point, with a robust std that grows with the residual
//! beyond `k σ_r` (a far match pulls no harder than a near one).
//!
//! **Noise.** Each residual's std is the boundary's position std
//! ([`OutlineConfig::boundary_std_px`]) inflated for the correlation of neighbouring samples:
//! the shape mismatch between the model's capsules and a real outline (tapering, rounded
//! palms) is the same for samples closer than [`OutlineConfig::correlation_px`], so `L / Δ`
//! samples spaced `Δ` apart carry about one sample's information: each variance is multiplied
//! by `max(1, L / Δ)`. The two directions measure the same boundary where model and data
//! agree, so each carries twice the variance (together they count once).
//!
//! The files: `config.rs` ([`OutlineConfig`], [`RecordUse`]), `field.rs`
//! ([`SilhouetteField`]), `residuals.rs` ([`OutlineResiduals`] and its outline points),
//! `radii.rs` ([`measure_radii`] and the links' tapered capsules), `unexplained.rs` (the
//! unexplained silhouette's fingertip matches) and `fit.rs` ([`outline_fit`], a state's
//! whole-outline score).

mod config;
mod field;
mod fit;
mod radii;
mod residuals;
mod unexplained;

pub use config::{OutlineConfig, RecordUse};
pub use field::SilhouetteField;
pub use fit::{outline_fit, outline_fit_on_mask, OUTLINE_FIT_REACH};
pub use radii::{measure_radii, measured_link_radii, LinkRadii, WIDTH_FACTOR, WIDTH_STATIONS, WIDTH_STEP_PX};
pub use residuals::{OutlineResiduals, NORMAL_AGREEMENT};

#[cfg(test)]
mod tests;
