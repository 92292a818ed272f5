//! `--limits`: the filter's bands by where the truth lies against the joint limits.
//!
//! A flexion angle is bounded to [0, 90°], and the reported marginal of an entry cut by its own
//! bound is a truncated normal (exactly so for that one cut; the other cuts move it little).
//! Its ±2σ band, `mean ± 2 std` of the truncated moments, is not its central 95 % interval, nor
//! its 95 % highest-density interval (HDI); this tally scores all three, per angle and per
//! truth bucket (below [`LOW`], between, above [`HIGH`]), and beside them the prediction's ±2σ
//! band, so a shortfall at a limit can be told apart as the band's convention, the prediction's
//! or the update's. A second table splits the frames at each limit by whether the truth moves
//! toward it or away, with the prediction's velocity error and the segment length's error.

use handfit::core::constraints::ConstraintSet;
use handfit::core::layout::StateLayout;
use handfit::core::tracker::Estimate;
use handfit::core::truncnorm::truncnorm_moments;
use nalgebra::DVector;
use statrs::distribution::{ContinuousCDF, Normal};

/// A truth below this (rad, 5°) counts as at the lower limit.
const LOW: f64 = 0.087_266_462_599_716_48;
/// A truth above this (rad, 85°) counts as at the upper limit.
const HIGH: f64 = 1.483_529_864_195_180_2;
/// The standardised bounds searched for the untruncated parameters (beyond ±8 the truncation is
/// either negligible or the moments are the bound's exponential tail's).
const ALPHA_RANGE: f64 = 8.0;

/// The truncated normal, one-sided at the bound nearer its mean, whose mean and std are the
/// reported ones: in coordinates mirrored so the bound is a lower one, `z = side (x − m)/s`
/// and the feasible side is `z ≥ alpha`.
struct TruncatedMarginal {
    /// Untruncated mean and std.
    m: f64,
    s: f64,
    /// The bound in standard units, `side (bound − m)/s`.
    alpha: f64,
    /// +1 at a lower bound, −1 at an upper one.
    side: f64,
}

impl TruncatedMarginal {
    /// Inverts the truncated moments: `(mean − bound)/std = (ν(α) − α)/√v(α)` decreases from
    /// ∞ to 1 as α grows, so α follows by bisection, then `s = std/√v(α)`.
    fn from_moments(mean: f64, std: f64, lo: f64, hi: f64) -> Option<Self> {
        let (side, bound) = if mean - lo <= hi - mean { (1.0, lo) } else { (-1.0, hi) };
        if !bound.is_finite() || !(std > 0.0) {
            return None;
        }
        let ratio = side * (mean - bound) / std;
        let g = |a: f64| truncnorm_moments(a, f64::INFINITY).map(|t| (t.mean - a) / t.variance.sqrt());
        if ratio >= g(-ALPHA_RANGE)? {
            // The truncation is negligible: the moments are the untruncated ones.
            return Some(TruncatedMarginal { m: mean, s: std, alpha: -ratio, side });
        }
        let alpha = if ratio <= g(ALPHA_RANGE)? {
            ALPHA_RANGE
        } else {
            let (mut a, mut b) = (-ALPHA_RANGE, ALPHA_RANGE);
            for _ in 0..60 {
                let c = 0.5 * (a + b);
                if g(c)? > ratio {
                    a = c;
                } else {
                    b = c;
                }
            }
            0.5 * (a + b)
        };
        let s = std / truncnorm_moments(alpha, f64::INFINITY)?.variance.sqrt();
        Some(TruncatedMarginal { m: bound - side * alpha * s, s, alpha, side })
    }

    fn z(&self, x: f64) -> f64 {
        self.side * (x - self.m) / self.s
    }

    /// The central 95 % interval, in `z`.
    fn central(&self) -> (f64, f64) {
        let n = Normal::standard();
        let tail = n.sf(self.alpha);
        (-n.inverse_cdf(0.975 * tail), -n.inverse_cdf(0.025 * tail))
    }

    /// The 95 % highest-density interval, in `z`: symmetric about the untruncated mean unless
    /// that reaches the bound, else from the bound up.
    fn hdi(&self) -> (f64, f64) {
        let n = Normal::standard();
        let tail = n.sf(self.alpha);
        let c = n.inverse_cdf(0.5 + 0.475 * tail);
        if -c >= self.alpha {
            (-c, c)
        } else {
            (self.alpha, -n.inverse_cdf(0.05 * tail))
        }
    }
}

/// Sums of one angle's frames in one truth bucket.
#[derive(Default, Clone, Copy)]
struct Bucket {
    frames: f64,
    two_sigma: f64,
    central: f64,
    hdi: f64,
    prior_two_sigma: f64,
    /// Σ (mean − truth)/std, reported and predicted.
    z: f64,
    prior_z: f64,
    /// Σ −α: the untruncated mean's distance inside the nearer bound, in its std.
    inside: f64,
    /// Σ reported std / predicted std.
    narrowing: f64,
}

/// Sums of one angle's frames at one limit, with the truth moving toward it or away: what the
/// prediction's velocity and the segment's length say there.
#[derive(Default, Clone, Copy)]
struct Motion {
    frames: f64,
    /// Σ the truth's velocity (rad/frame).
    truth_vel: f64,
    /// Σ the predicted velocity's error (rad/frame) and Σ its (e/σ).
    vel_e: f64,
    vel_z: f64,
    /// Σ the predicted angle's (e/σ) (the reported prediction).
    angle_z: f64,
    /// Σ the predicted next angle's (e/σ), `θ + θ̇` against the truth's next angle.
    next_z: f64,
    /// Σ the segment's length's (e/σ) (the prediction's).
    length_z: f64,
}

/// The `--limits` tally over the counted frames.
pub struct LimitBands {
    angles: Vec<usize>,
    buckets: Vec<[Bucket; 3]>,
    /// Per angle: [lower limit toward, lower away, upper toward, upper away].
    motion: Vec<[Motion; 4]>,
}

impl LimitBands {
    pub fn new(angles: Vec<usize>) -> Self {
        let buckets = vec![[Bucket::default(); 3]; angles.len()];
        let motion = vec![[Motion::default(); 4]; angles.len()];
        LimitBands { angles, buckets, motion }
    }

    /// Adds one frame: `prior` the prediction's estimate (before the update), `post` the step's.
    pub fn add(&mut self, cons: &ConstraintSet, prior: &Estimate, post: &Estimate, truth: &DVector<f64>) {
        let l = prior.layout;
        for (&i, motion) in self.angles.iter().zip(&mut self.motion) {
            let t = truth[i];
            let (v, tv) = (l.vel(i), truth[l.vel(i)]);
            let slot = match (t < LOW, t > HIGH) {
                (true, _) => usize::from(tv > 0.0),
                (_, true) => 2 + usize::from(tv < 0.0),
                _ => continue,
            };
            let m = &mut motion[slot];
            let z = |k: usize| (prior.mean[k] - truth[k]) / prior.cov[(k, k)].sqrt();
            m.frames += 1.0;
            m.truth_vel += tv;
            m.vel_e += prior.mean[v] - tv;
            m.vel_z += z(v);
            m.angle_z += z(i);
            let next_var = prior.cov[(i, i)] + 2.0 * prior.cov[(i, v)] + prior.cov[(v, v)];
            m.next_z += (prior.mean[i] + prior.mean[v] - t - tv) / next_var.sqrt();
            let (f, j) = ((i - l.theta(0, 0)) / 4, (i - l.theta(0, 0)) % 4);
            if j > 0 {
                m.length_z += z(l.r(f, j));
            }
        }
        for (&i, buckets) in self.angles.iter().zip(&mut self.buckets) {
            let t = truth[i];
            let (mean, std) = (post.mean[i], post.cov[(i, i)].sqrt());
            let (pm, ps) = (prior.mean[i], prior.cov[(i, i)].sqrt());
            let (lo, hi) = cons.entry_bounds(i);
            let Some(tm) = TruncatedMarginal::from_moments(mean, std, lo, hi) else { continue };
            let z = tm.z(t);
            let within = |(a, b): (f64, f64)| f64::from(u8::from(a <= z && z <= b));
            let b = &mut buckets[if t < LOW {
                0
            } else if t > HIGH {
                2
            } else {
                1
            }];
            b.frames += 1.0;
            b.two_sigma += f64::from(u8::from((t - mean).abs() <= 2.0 * std));
            b.central += within(tm.central());
            b.hdi += within(tm.hdi());
            b.prior_two_sigma += f64::from(u8::from((t - pm).abs() <= 2.0 * ps));
            b.z += (mean - t) / std;
            b.prior_z += (pm - t) / ps;
            b.inside -= tm.alpha;
            b.narrowing += std / ps;
        }
    }

    pub fn print(&self, l: &StateLayout) {
        println!("  by the truth against the limits (the filter):");
        println!(
            "  entry     truth   frames  coverage: ±2σ  central 95%  HDI 95%  prediction ±2σ   mean (e/σ): reported  \
             prediction   inside the bound (σ)   std / prediction's"
        );
        for (&i, buckets) in self.angles.iter().zip(&self.buckets) {
            for (b, name) in buckets.iter().zip(["< 5°", "5–85°", "> 85°"]) {
                let n = b.frames.max(1.0);
                println!(
                    "  {:<9} {:>6} {:>7}  {:>13.3} {:>12.3} {:>8.3} {:>15.3} {:>22.2} {:>11.2} {:>22.2} {:>20.2}",
                    l.name(i).unwrap_or_default(),
                    name,
                    b.frames,
                    b.two_sigma / n,
                    b.central / n,
                    b.hdi / n,
                    b.prior_two_sigma / n,
                    b.z / n,
                    b.prior_z / n,
                    b.inside / n,
                    b.narrowing / n
                );
            }
        }
        println!("  the prediction by the truth's motion at the limits (mean (e/σ); velocities in °/frame):");
        println!(
            "  entry     limit  truth     frames  truth θ̇   θ̇ error  θ̇ (e/σ)  θ (e/σ)  θ + θ̇ (e/σ)  segment length (e/σ)"
        );
        for (&i, motion) in self.angles.iter().zip(&self.motion) {
            for (m, name) in motion.iter().zip(["< 5°  toward", "< 5°  away", "> 85° toward", "> 85° away"]) {
                let n = m.frames.max(1.0);
                println!(
                    "  {:<9} {:<14} {:>7} {:>9.2} {:>9.2} {:>9.2} {:>8.2} {:>12.2} {:>20.2}",
                    l.name(i).unwrap_or_default(),
                    name,
                    m.frames,
                    (m.truth_vel / n).to_degrees(),
                    (m.vel_e / n).to_degrees(),
                    m.vel_z / n,
                    m.angle_z / n,
                    m.next_z / n,
                    m.length_z / n
                );
            }
        }
    }
}
