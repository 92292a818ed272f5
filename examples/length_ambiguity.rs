//! Can a silhouette sequence tell a finger's length? For every sequence with `truth.jsonl`,
//! a hand whose fingers are longer (or shorter) than the truth's by a factor is posed, frame
//! by frame, to project as the truth does: its pose (image position, rotation at the true
//! scale, every joint angle within the model's pose constraints) is fitted by
//! Levenberg–Marquardt to the truth's projected wrist, joints and palm-box corners. Where the
//! longer hand matches every frame to a pixel, the two hands draw the same silhouettes (a
//! capsule's orthographic projection is the 2-D capsule of its projected segment; the
//! foreign renderer's tapered fingers are swept spheres too), and no measurement of the
//! silhouettes alone tells the lengths apart: a finger flexed toward the camera foreshortens,
//! so a longer finger flexed further looks the same. A shorter hand cannot reach the truth's
//! fingertips once a finger has been seen extended: the control, and the sense in which the
//! silhouettes bound the lengths from below only.
//!
//! Scale: the image fixes only `s · r`, so the longer hand is also a hand of absolute lengths
//! `k · λ r` at scale `s / k`; the shape constraints (absolute bounds) admit it for the `k`
//! printed as the scale range (empty: no scale makes it satisfy them).
//!
//!   cargo run --release --example length_ambiguity -- fixtures/foreign/two_0* \
//!       --factors 0.9,1.1,1.2,1.3
//!   cargo run --release --example length_ambiguity -- fixtures/foreign/five_0* --links all
//!   cargo run --release --example length_ambiguity -- fixtures/foreign/two_0* --factors 0.95,1.05,1.1 --outline-cost 1.8

use clap::{Parser, ValueEnum};
use handfit::core::constraints::default_constraints;
use handfit::core::geometry::HandGeometry;
use handfit::core::model::HandModel;
use handfit::vision::outline::outline_fit_on_mask;
use handfit::vision::{load_silhouette, MaskConfig};
use nalgebra::{DMatrix, DVector, Quaternion, UnitQuaternion, Vector3};
use std::path::PathBuf;

#[derive(Clone, Copy, ValueEnum)]
enum Links {
    /// The proximal links (knuckle to the first joint) of every finger.
    Proximal,
    /// Every link of every finger.
    All,
}

#[derive(Parser)]
struct Args {
    /// Sequence folders, each with truth.jsonl (the model is read from its state names).
    seqs: Vec<PathBuf>,
    /// Length factors λ of the other hand's links.
    #[arg(long, value_delimiter = ',', default_value = "0.9,1.1,1.2,1.3,1.5")]
    factors: Vec<f64>,
    /// Which links are lengthened.
    #[arg(long, value_enum, default_value = "proximal")]
    links: Links,
    /// Levenberg–Marquardt iterations per start and frame.
    #[arg(long, default_value_t = 60)]
    iterations: usize,
    /// Weight of a pose constraint's violation, px per unit (rad) of the form.
    #[arg(long, default_value_t = 200.0)]
    penalty: f64,
    /// Print every frame's worst distance.
    #[arg(long)]
    frames: bool,
    /// Also score both hands on the sequence's own silhouettes: the outline fit (the mean
    /// truncated squared distance both ways, each state's link radii measured from the
    /// silhouette after a calibration at this width scale, as `outline_at_truth` does) at the
    /// truth and at the posed hand of each factor. Where the posed hand fits better than the
    /// truth on most frames, the measurement itself prefers those lengths.
    #[arg(long, value_name = "WIDTH_SCALE")]
    outline_cost: Option<f64>,
    /// The outline fit's gate (px; with `--outline-cost`).
    #[arg(long, default_value_t = 10.0)]
    gate: f64,
}

type Json = serde_json::Value;

/// A linear form's terms and bounds (±∞ where absent).
type Form = (Vec<(usize, f64)>, f64, f64);

/// The fitted parameters: image position, a rotation increment and the joint angles.
struct Params {
    tx: usize,
    ty: usize,
    angles: Vec<usize>,
}

impl Params {
    fn dim(&self) -> usize {
        5 + self.angles.len()
    }

    /// The state with `p` applied to `base`: position and angles set, the rotation
    /// `base_q ⊗ exp(ω)` (its norm, the scale, kept).
    fn state(&self, model: &HandModel, base: &[f64], p: &DVector<f64>) -> Vec<f64> {
        let l = model.layout();
        let mut x = base.to_vec();
        x[self.tx] = p[0];
        x[self.ty] = p[1];
        let q = Quaternion::new(base[l.q(0)], base[l.q(1)], base[l.q(2)], base[l.q(3)]);
        let turn = UnitQuaternion::from_scaled_axis(Vector3::new(p[2], p[3], p[4]));
        let q = q * turn.into_inner();
        for (k, v) in [q.w, q.i, q.j, q.k].into_iter().enumerate() {
            x[l.q(k)] = v;
        }
        for (j, &i) in self.angles.iter().enumerate() {
            x[i] = p[5 + j];
        }
        x
    }

    fn start(&self, x: &[f64]) -> DVector<f64> {
        let mut p = DVector::zeros(self.dim());
        p[0] = x[self.tx];
        p[1] = x[self.ty];
        for (j, &i) in self.angles.iter().enumerate() {
            p[5 + j] = x[i];
        }
        p
    }
}

/// The projected points a silhouette is made of: wrist, joints, palm-box corners.
fn points(g: &HandGeometry) -> Vec<f64> {
    let mut v = vec![g.wrist.x, g.wrist.y];
    for js in &g.joints {
        for j in js {
            v.extend([j.x, j.y]);
        }
    }
    for c in &g.palm_corners {
        v.extend([c.x, c.y]);
    }
    v
}

/// Residuals of state `x` against the truth's points: point differences (px), then each
/// pose constraint's violation times `penalty`.
fn residuals(model: &HandModel, pose_forms: &[Form], penalty: f64, x: &[f64], target: &[f64]) -> Vec<f64> {
    let Ok(g) = HandGeometry::from_state(model, x) else { return vec![1e6; target.len() + pose_forms.len()] };
    let mut r: Vec<f64> = points(&g).iter().zip(target).map(|(a, b)| a - b).collect();
    for (terms, lower, upper) in pose_forms {
        let v: f64 = terms.iter().map(|(i, c)| c * x[*i]).sum();
        r.push(penalty * ((v - upper).max(0.0) + (lower - v).max(0.0)));
    }
    r
}

/// The largest point distance (px) of residual vector `r` (its first `n` entries, pairs).
fn worst_point(r: &[f64], n: usize) -> f64 {
    r[..n].chunks(2).map(|c| c[0].hypot(c[1])).fold(0.0, f64::max)
}

/// What every frame's fit shares: the model, the fitted parameters, the pose forms and
/// their penalty, the iterations.
struct Fitter<'a> {
    model: &'a HandModel,
    params: &'a Params,
    pose_forms: &'a [Form],
    penalty: f64,
    iterations: usize,
}

impl Fitter<'_> {
    /// Levenberg–Marquardt from `p0` for the state `base` posed by the parameters; the final
    /// parameters and residuals against `target`.
    fn fit(&self, base: &[f64], target: &[f64], p0: DVector<f64>) -> (DVector<f64>, Vec<f64>) {
        let (model, params) = (self.model, self.params);
        let eval =
            |p: &DVector<f64>| residuals(model, self.pose_forms, self.penalty, &params.state(model, base, p), target);
        let cost = |r: &[f64]| r.iter().map(|v| v * v).sum::<f64>();
        let mut p = p0;
        let mut r = eval(&p);
        let mut lambda = 1e-3;
        for _ in 0..self.iterations {
            let m = r.len();
            let mut jac = DMatrix::zeros(m, params.dim());
            for k in 0..params.dim() {
                let h = 1e-6 * p[k].abs().max(1.0);
                let (mut a, mut b) = (p.clone(), p.clone());
                a[k] += h;
                b[k] -= h;
                let (ra, rb) = (eval(&a), eval(&b));
                for i in 0..m {
                    jac[(i, k)] = (ra[i] - rb[i]) / (2.0 * h);
                }
            }
            let rv = DVector::from_column_slice(&r);
            let jt = jac.transpose();
            let jtj = &jt * &jac;
            let g = &jt * rv;
            let mut improved = false;
            for _ in 0..10 {
                let mut a = jtj.clone();
                for k in 0..a.nrows() {
                    a[(k, k)] += lambda * (1.0 + jtj[(k, k)]);
                }
                let Some(step) = a.cholesky().map(|c| c.solve(&(-&g))) else {
                    lambda *= 10.0;
                    continue;
                };
                let q = &p + step;
                let rq = eval(&q);
                if cost(&rq) < cost(&r) {
                    p = q;
                    r = rq;
                    lambda = (lambda * 0.3).max(1e-9);
                    improved = true;
                    break;
                }
                lambda *= 10.0;
            }
            if !improved {
                break;
            }
        }
        (p, r)
    }
}

fn main() {
    let args = Args::parse();
    println!("sequence  factor  worst px (all frames)  median px  p90 px  largest violation  scale range");
    for seq in &args.seqs {
        let text = std::fs::read_to_string(seq.join("truth.jsonl")).expect("truth.jsonl");
        let rows: Vec<Json> = text.lines().map(|l| serde_json::from_str(l).expect("truth line")).collect();
        let five = rows[0]["truth"].get("theta_4_0").is_some();
        let model = if five { HandModel::five_finger() } else { HandModel::two_finger() };
        let layout = model.layout();
        let names = layout.names();
        let constraints = default_constraints(&model).expect("constraints");
        let shape = layout.shape();
        // The pose forms (every coefficient on a pose entry), and the shape forms.
        let (mut pose_forms, mut shape_forms): (Vec<Form>, Vec<Form>) = (Vec::new(), Vec::new());
        for c in constraints.iter() {
            let form = (c.terms().collect::<Vec<_>>(), c.lower, c.upper);
            if c.indices.iter().all(|i| layout.pose().contains(i)) {
                pose_forms.push(form);
            } else if c.indices.iter().all(|i| shape.contains(i)) {
                shape_forms.push(form);
            }
        }
        let truths: Vec<Vec<f64>> =
            rows.iter().map(|r| names.iter().map(|n| r["truth"][n].as_f64().expect("truth entry")).collect()).collect();
        let fingers = model.finger_count();
        let angles: Vec<usize> = (0..fingers).flat_map(|f| (0..4).map(move |j| layout.theta(f, j))).collect();
        let params = Params { tx: layout.tx(), ty: layout.ty(), angles };
        let fitter = Fitter {
            model: &model,
            params: &params,
            pose_forms: &pose_forms,
            penalty: args.penalty,
            iterations: args.iterations,
        };
        let label = seq.file_name().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default();
        // With --outline-cost: each frame's outline fit at the truth, once for all factors.
        let mut truth_costs: Vec<Option<f64>> = vec![None; truths.len()];
        for &factor in &args.factors {
            let lengthen = |x: &mut Vec<f64>| {
                for f in 0..fingers {
                    for k in 1..=3 {
                        if k == 1 || matches!(args.links, Links::All) {
                            x[layout.r(f, k)] *= factor;
                        }
                    }
                }
            };
            // The scale range k admitting the lengthened shape: l ≤ k φ·shape ≤ u.
            let mut alt_shape = truths[0].clone();
            lengthen(&mut alt_shape);
            let (mut lo, mut hi) = (0.0f64, f64::INFINITY);
            for (terms, l, u) in &shape_forms {
                let v: f64 = terms.iter().map(|(i, c)| c * alt_shape[*i]).sum();
                if v > 0.0 {
                    lo = lo.max(l / v);
                    hi = hi.min(u / v);
                } else if v < 0.0 {
                    lo = lo.max(u / v);
                    hi = hi.min(l / v);
                } else if *l > 0.0 || *u < 0.0 {
                    hi = -1.0;
                }
            }
            let s_true = layout.quaternion().map(|i| truths[0][i] * truths[0][i]).sum::<f64>();
            let scale_range = if lo <= hi {
                format!("s {:.2}–{:.2} (truth {:.2})", s_true / hi, s_true / lo.max(1e-12), s_true)
            } else {
                "none".to_string()
            };
            let mut worst = Vec::new();
            // With --outline-cost: (the truth's outline fit, the posed hand's) per frame.
            let mut costs: Vec<(f64, f64)> = Vec::new();
            let mut violation: f64 = 0.0;
            let mut previous: Option<DVector<f64>> = None;
            for (t, truth) in truths.iter().enumerate() {
                let target = points(&HandGeometry::from_state(&model, truth).expect("truth geometry"));
                let mut base = truth.clone();
                lengthen(&mut base);
                let n = target.len();
                // Starts: the true pose, and the previous frame's angles and rotation offset.
                let mut starts = vec![params.start(truth)];
                if let Some(p) = &previous {
                    let mut s = params.start(truth);
                    s.rows_mut(2, p.len() - 2).copy_from(&p.rows(2, p.len() - 2));
                    starts.push(s);
                }
                let best = starts
                    .into_iter()
                    .map(|p0| fitter.fit(&base, &target, p0))
                    .min_by(|a, b| worst_point(&a.1, n).total_cmp(&worst_point(&b.1, n)))
                    .expect("a start");
                let w = worst_point(&best.1, n);
                let v = best.1[n..].iter().fold(0.0f64, |m, r| m.max(r.abs() / args.penalty));
                violation = violation.max(v);
                if args.frames {
                    println!("  {label} λ {factor:.2} frame {t:2}: {w:6.2} px, violation {v:.4}");
                }
                worst.push(w);
                if let Some(width_scale) = args.outline_cost {
                    let file = rows[t]["file"].as_str().unwrap_or_default();
                    let file = file.rsplit('/').next().unwrap_or(file);
                    let mask = load_silhouette(seq.join(file), &MaskConfig::default()).expect("the frame's silhouette");
                    let fit = |x: &[f64]| {
                        outline_fit_on_mask(&model, &mask, x, width_scale, args.gate)
                            .expect("outline fit")
                            .unwrap_or(f64::INFINITY)
                    };
                    let posed = params.state(&model, &base, &best.0);
                    // The truth's fit is the same for every factor: computed at the first.
                    let ct = *truth_costs[t].get_or_insert_with(|| fit(truth));
                    let cp = fit(&posed);
                    if args.frames {
                        println!("  {label} λ {factor:.2} frame {t:2}: outline fit truth {ct:.2} posed {cp:.2} px²");
                    }
                    costs.push((ct, cp));
                }
                previous = Some(best.0);
            }
            let mut sorted = worst.clone();
            sorted.sort_by(f64::total_cmp);
            let at = |q: f64| sorted[((sorted.len() - 1) as f64 * q).round() as usize];
            println!(
                "{label:9} {factor:6.2}  {:21.2}  {:9.2}  {:6.2}  {:17.4}  {scale_range}",
                sorted[sorted.len() - 1],
                at(0.5),
                at(0.9),
                violation
            );
            if !costs.is_empty() {
                let n = costs.len() as f64;
                let (st, sp) = costs.iter().fold((0.0, 0.0), |(a, b), (t, p)| (a + t, b + p));
                let better = costs.iter().filter(|(t, p)| p < t).count();
                println!(
                    "{label:9} {factor:6.2}  outline fit: truth {:.2} px², posed {:.2} px² (mean), posed better in {better} of {} frames",
                    st / n,
                    sp / n,
                    costs.len()
                );
            }
        }
    }
}
