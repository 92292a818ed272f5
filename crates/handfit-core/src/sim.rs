//! Seeded synthetic sequences: smooth true motions that reach the constraint limits,
//! a slowly turning palm, and noisy observation records (the paper's §6–7 experiment).
//!
//! The simulator streams frames ([`Simulator::next_frame`], or as an iterator): nothing
//! is held but the motion parameters, so a sequence of any length uses flat memory.

use nalgebra::{DVector, UnitQuaternion, Vector3};
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use rand_distr::{Distribution, Normal};
use serde::{Deserialize, Serialize};

use crate::constraints::ConstraintSet;
use crate::error::{CoreError, Result};
use crate::layout::StateLayout;
use crate::measurement::project;
use crate::model::HandModel;
use crate::observation::{LineObs, ObsNoise, Observation, PointObs};

/// The rough prior lives in [`crate::prior`]; this path stays for the simulated experiments
/// that build one from a simulated frame.
pub use crate::prior::RoughPrior;

/// Which observation entries the simulator reports.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct ObservedEntries {
    /// The wrist point.
    pub wrist: bool,
    /// Joint points by j (0 = knuckle .. 3 = fingertip).
    pub joints: [bool; 4],
    /// Segment axes by j (0 = wrist→knuckle line, 1..3 finger segments).
    pub axes: [bool; 4],
    /// The two palm edges.
    pub palm_lines: bool,
}

impl ObservedEntries {
    /// The paper's set (§6): wrist, fingertips, the finger segments' axes, palm edges.
    pub const fn paper() -> Self {
        ObservedEntries {
            wrist: true,
            joints: [false, false, false, true],
            axes: [false, true, true, true],
            palm_lines: true,
        }
    }
    /// Everything.
    pub const fn all() -> Self {
        ObservedEntries { wrist: true, joints: [true; 4], axes: [true; 4], palm_lines: true }
    }
}

/// Parameters of the true motion. Angles in radians, periods in frames.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct MotionConfig {
    /// Image position the wrist moves around (px).
    pub centre: [f64; 2],
    /// Amplitude of the wrist's motion (px).
    pub translation_amplitude: f64,
    /// Base orientation of the hand as a unit quaternion (q0 scalar).
    pub base_rotation: [f64; 4],
    /// Amplitudes of the palm's slow turning about hand x, y, z (rad).
    pub rotation_amplitude: [f64; 3],
    /// Range of the turning periods (frames).
    pub rotation_period: [f64; 2],
    /// Range of the joint-angle periods (frames).
    pub angle_period: [f64; 2],
    /// Mean weak-perspective scale s.
    pub scale: f64,
    /// Relative amplitude of the scale's variation (0 = constant scale).
    pub scale_amplitude: f64,
}

impl Default for MotionConfig {
    fn default() -> Self {
        let a = 40f64.to_radians() / 2.0;
        MotionConfig {
            centre: [110.0, 120.0],
            translation_amplitude: 15.0,
            base_rotation: [a.cos(), a.sin(), 0.0, 0.0],
            rotation_amplitude: [35f64.to_radians(), 20f64.to_radians(), 15f64.to_radians()],
            rotation_period: [80.0, 140.0],
            angle_period: [30.0, 60.0],
            scale: 1.0,
            scale_amplitude: 0.0,
        }
    }
}

/// Simulator settings.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct SimConfig {
    /// Random seed (motion phases and noise).
    pub seed: u64,
    /// The true motion.
    pub motion: MotionConfig,
    /// Which entries are observed.
    pub observed: ObservedEntries,
    /// True observation noise (std per kind).
    pub noise: ObsNoise,
    /// Axes of segments shorter than this in the image (px) are not observed.
    pub min_segment_px: f64,
}

impl Default for SimConfig {
    fn default() -> Self {
        SimConfig {
            seed: 0,
            motion: MotionConfig::default(),
            observed: ObservedEntries::paper(),
            noise: ObsNoise::default(),
            min_segment_px: 5.0,
        }
    }
}

/// One simulated frame.
#[derive(Debug, Clone, PartialEq)]
pub struct SimFrame {
    /// Frame index.
    pub frame: usize,
    /// True state (velocities are the forward differences of the pose).
    pub truth: DVector<f64>,
    /// The noisy observation record.
    pub observation: Observation,
}

#[derive(Debug, Clone, Copy)]
struct Wave {
    period: f64,
    phase: f64,
}

impl Wave {
    fn at(&self, t: f64) -> f64 {
        (std::f64::consts::TAU * t / self.period + self.phase).sin()
    }
}

/// Streams a seeded synthetic sequence for a model and a true shape.
#[derive(Debug, Clone)]
pub struct Simulator {
    model: HandModel,
    layout: StateLayout,
    constraints: ConstraintSet,
    shape: Vec<f64>,
    config: SimConfig,
    angle_waves: Vec<Wave>,
    angle_ranges: Vec<(f64, f64)>,
    rot_waves: [Wave; 3],
    trans_waves: [Wave; 2],
    scale_wave: Wave,
    rng: StdRng,
    frame: usize,
}

/// The true shapes of the paper's two hands (§6): `r_0_3` = 35 px (`B`) or 40 px (`C`),
/// as `r_0_1..r_1_3, palm_w, palm_h, palm_d`; both satisfy Table 1. `r03` picks the nearer
/// hand (`C` from 37.5 px).
///
/// # Errors
/// [`CoreError::InvalidParameter`] for an `r03` that is not finite (a NaN compares false
/// with the threshold and would silently pick hand `B`).
pub fn paper_hand_shape(r03: f64) -> Result<Vec<f64>> {
    if !r03.is_finite() {
        return Err(CoreError::InvalidParameter {
            name: "r03".into(),
            reason: "must be finite (35 or 40 px picks the paper's hand B or C)".into(),
            value: r03,
        });
    }
    Ok(if r03 >= 37.5 {
        vec![66.0, 45.0, 40.0, 68.0, 47.0, 43.0, 80.0, 95.0, 22.0]
    } else {
        vec![62.0, 40.0, 35.0, 64.0, 42.0, 37.0, 70.0, 85.0, 20.0]
    })
}

impl Simulator {
    /// A simulator for `model` whose true shape is `shape` (`r_f_k`…, `palm_w, palm_h, palm_d`).
    /// Joint angles sweep the ranges the constraints allow (flexion [0, 90°] and abduction
    /// ±15° where unconstrained) and are projected onto the pose constraints each frame.
    pub fn new(model: &HandModel, constraints: &ConstraintSet, shape: &[f64], config: SimConfig) -> Result<Self> {
        let layout = model.layout();
        if shape.len() != layout.shape_dim() {
            return Err(CoreError::dim("true shape", layout.shape_dim(), shape.len()));
        }
        if constraints.dim() != layout.dim() {
            return Err(CoreError::dim("constraint set", layout.dim(), constraints.dim()));
        }
        config.noise.validate()?;
        if !(config.min_segment_px >= 0.0) {
            return Err(CoreError::InvalidParameter {
                name: "min_segment_px".into(),
                reason: "must be ≥ 0".into(),
                value: config.min_segment_px,
            });
        }
        if !(config.motion.scale > 0.0 && config.motion.scale.is_finite()) {
            return Err(CoreError::InvalidParameter {
                name: "motion.scale".into(),
                reason: "must be positive and finite".into(),
                value: config.motion.scale,
            });
        }
        let mut rng = StdRng::seed_from_u64(config.seed);
        let m = config.motion;
        let wave = |p: [f64; 2], rng: &mut StdRng| Wave {
            period: rng.random_range(p[0]..=p[1].max(p[0])),
            phase: rng.random_range(0.0..std::f64::consts::TAU),
        };
        let mut angle_waves = Vec::new();
        let mut angle_ranges = Vec::new();
        for f in 0..model.finger_count() {
            for j in 0..4 {
                let i = layout.theta(f, j);
                let (lo, hi) = constraints.entry_bounds(i);
                let (dlo, dhi) =
                    if j == 0 { (-15f64.to_radians(), 15f64.to_radians()) } else { (0.0, 90f64.to_radians()) };
                let lo = if lo.is_finite() { lo } else { dlo };
                let hi = if hi.is_finite() { hi } else { dhi };
                angle_ranges.push((lo, hi));
                angle_waves.push(wave(m.angle_period, &mut rng));
            }
        }
        // Couple the waves of angles bound by |a − b| ≤ D: same period, a phase offset δ
        // small enough that the difference stays inside the bound (2A·sin(δ/2) ≤ 0.9 D), so
        // the motion stays smooth instead of being clipped by the projection below.
        for c in constraints.iter() {
            if c.indices.len() != 2
                || c.coefficients[0] != -c.coefficients[1]
                || !c.lower.is_finite()
                || c.lower != -c.upper
            {
                continue;
            }
            let (ia, ib) = (c.indices[0], c.indices[1]);
            if !(layout.is_angular(ia) && layout.is_angular(ib) && ia < layout.pose_dim() && ib < layout.pose_dim()) {
                continue;
            }
            let slot = |i: usize| i - layout.theta(0, 0);
            let (sa, sb) = (slot(ia), slot(ib));
            let (ra, rb) = (angle_ranges[sa], angle_ranges[sb]);
            let amp = 0.5 * (ra.1 - ra.0).max(rb.1 - rb.0);
            let bound = c.upper / c.coefficients[0].abs();
            let delta = 2.0 * (0.9 * bound / (2.0 * amp)).min(1.0).asin();
            let sign = if rng.random_bool(0.5) { 1.0 } else { -1.0 };
            let first: Wave = angle_waves[sa];
            angle_waves[sb] = Wave { period: first.period, phase: first.phase + sign * delta };
        }
        let rot_waves =
            [wave(m.rotation_period, &mut rng), wave(m.rotation_period, &mut rng), wave(m.rotation_period, &mut rng)];
        let trans_waves = [wave(m.rotation_period, &mut rng), wave(m.rotation_period, &mut rng)];
        let scale_wave = wave(m.rotation_period, &mut rng);
        Ok(Simulator {
            model: model.clone(),
            layout,
            constraints: constraints.clone(),
            shape: shape.to_vec(),
            config,
            angle_waves,
            angle_ranges,
            rot_waves,
            trans_waves,
            scale_wave,
            rng,
            frame: 0,
        })
    }

    fn pose_at(&self, t: f64, x: &mut [f64]) {
        let l = &self.layout;
        let m = &self.config.motion;
        x[l.tx()] = m.centre[0] + m.translation_amplitude * self.trans_waves[0].at(t);
        x[l.ty()] = m.centre[1] + m.translation_amplitude * self.trans_waves[1].at(t);
        let b = m.base_rotation;
        let base = UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(b[0], b[1], b[2], b[3]));
        let turn = UnitQuaternion::from_scaled_axis(Vector3::new(
            m.rotation_amplitude[0] * self.rot_waves[0].at(t),
            m.rotation_amplitude[1] * self.rot_waves[1].at(t),
            m.rotation_amplitude[2] * self.rot_waves[2].at(t),
        ));
        let q = base * turn;
        let s = m.scale * (1.0 + m.scale_amplitude * self.scale_wave.at(t));
        let k = s.sqrt();
        let qc = q.quaternion();
        x[l.q(0)] = k * qc.w;
        x[l.q(1)] = k * qc.i;
        x[l.q(2)] = k * qc.j;
        x[l.q(3)] = k * qc.k;
        for (n, (w, (lo, hi))) in self.angle_waves.iter().zip(&self.angle_ranges).enumerate() {
            let i = l.theta(n / 4, n % 4);
            x[i] = lo + (hi - lo) * 0.5 * (1.0 + w.at(t));
        }
        self.project_pose(x);
    }

    /// Alternating projections of the pose angles onto the violated constraints.
    fn project_pose(&self, x: &mut [f64]) {
        for _ in 0..50 {
            let mut moved = false;
            for c in self.constraints.iter() {
                if !c.indices.iter().all(|&i| self.layout.is_angular(i) && i < self.layout.pose_dim()) {
                    continue;
                }
                let v = c.value(x);
                let target = v.clamp(c.lower, c.upper);
                if (target - v).abs() > 1e-12 {
                    let n2: f64 = c.coefficients.iter().map(|a| a * a).sum();
                    for (i, a) in c.terms() {
                        x[i] += a * (target - v) / n2 * 1.000001;
                    }
                    moved = true;
                }
            }
            if !moved {
                break;
            }
        }
    }

    /// The true state at frame `frame` (pose, forward-difference velocity, shape).
    pub fn truth_at(&self, frame: usize) -> DVector<f64> {
        let l = &self.layout;
        let d = l.dim();
        let m = l.pose_dim();
        let mut x = vec![0.0; d];
        let mut next = vec![0.0; d];
        self.pose_at(frame as f64, &mut x);
        self.pose_at(frame as f64 + 1.0, &mut next);
        for i in 0..m {
            x[l.vel(i)] = next[i] - x[i];
        }
        x[l.shape()].copy_from_slice(&self.shape);
        DVector::from_vec(x)
    }

    /// The next frame: truth and noisy observation.
    pub fn next_frame(&mut self) -> SimFrame {
        let truth = self.truth_at(self.frame);
        let observation = self.observe(&truth);
        let f = SimFrame { frame: self.frame, truth, observation };
        self.frame += 1;
        f
    }

    /// A noisy observation of state `x` with the configured entries and noise.
    pub fn observe(&mut self, x: &DVector<f64>) -> Observation {
        let full = match project(&self.model, x.as_slice()) {
            Ok(o) => o,
            Err(_) => return Observation::empty(),
        };
        let geo = crate::geometry::HandGeometry::from_state(&self.model, x.as_slice()).ok();
        let cfg = self.config;
        let n = cfg.noise;
        let mut gauss = |s: f64| Normal::new(0.0, s).map(|d| d.sample(&mut self.rng)).unwrap_or(0.0);
        let mut point = |p: &PointObs| PointObs::new(p.u + gauss(n.position), p.v + gauss(n.position));
        let mut obs = Observation::empty();
        if cfg.observed.wrist {
            obs.wrist = full.wrist.map(|p| point(&p));
        }
        if cfg.observed.joints.iter().any(|b| *b) {
            obs.joints = full
                .joints
                .iter()
                .map(|js| {
                    let mut out = [None; 4];
                    for j in 0..4 {
                        if cfg.observed.joints[j] {
                            out[j] = js[j].map(|p| point(&p));
                        }
                    }
                    out
                })
                .collect();
        }
        let mut line = |l: &LineObs| {
            LineObs::new(crate::observation::wrap_angle(l.alpha + gauss(n.angle)), l.rho + gauss(n.offset))
        };
        if cfg.observed.axes.iter().any(|b| *b) {
            obs.axes = full
                .axes
                .iter()
                .enumerate()
                .map(|(f, ls)| {
                    let mut out = [None; 4];
                    for j in 0..4 {
                        let long_enough = geo.as_ref().is_some_and(|g| {
                            let a = if j == 0 { g.wrist } else { g.joints[f][j - 1] };
                            (g.joints[f][j] - a).norm() >= cfg.min_segment_px
                        });
                        if cfg.observed.axes[j] && long_enough {
                            out[j] = ls[j].map(|l| line(&l));
                        }
                    }
                    out
                })
                .collect();
        }
        if cfg.observed.palm_lines {
            obs.palm_lines = [full.palm_lines[0].map(|l| line(&l)), full.palm_lines[1].map(|l| line(&l))];
        }
        obs
    }
}

impl Iterator for Simulator {
    type Item = SimFrame;
    fn next(&mut self) -> Option<SimFrame> {
        Some(self.next_frame())
    }
}
