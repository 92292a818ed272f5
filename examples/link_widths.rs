//! How wide are the silhouette's links against what the model draws? For every frame of
//! sequences with `truth.jsonl`, at the true state: each link's radius measured from the
//! silhouette across the true links ([`measured_link_radii`], the outline's
//! `measured_radii` walk, stations 0.2–0.8 along the link), against the model's radius
//! `½ s ρ_k` (the renderer's at width scale 1); and the rough stage's width ratio at the
//! truth, each finger's matched protrusion's width over `s · mean ρ` (the protrusion whose
//! tip lies nearest the true tip, within `--tip-gate` px).
//!
//! Per sequence and pooled over all: per link index, the medians of the measured radius,
//! the model radius and their ratio; the least-squares line `r = a · ½ s ρ + b` over every
//! measured link of the set (the additive term `b`, px, and its standard error); the median
//! width ratio and the share of fingers whose ratio lies beyond 2 (the rough stage's clamp).
//!
//!   cargo run --release --example link_widths -- fixtures/foreign/two_*
//!   cargo run --release --example link_widths -- --calibrated 2 /tmp/probe/d2/two_*

use clap::Parser;
use handfit::core::geometry::HandGeometry;
use handfit::core::model::HandModel;
use handfit::vision::outline::{measured_link_radii, OutlineConfig, SilhouetteField};
use handfit::vision::{features_from_mask, load_silhouette, FeatureConfig, MaskConfig};
use std::path::PathBuf;

#[derive(Parser)]
struct Args {
    /// Sequence folders: frames and truth.jsonl (`five*` folders take the five-finger model).
    seqs: Vec<PathBuf>,
    /// The width scale the radii are calibrated at before they are measured: the walk looks
    /// for the boundary within a factor of 2 of `½ s ρ · calibrated` either way.
    #[arg(long, default_value_t = 2.0)]
    calibrated: f64,
    /// A protrusion is a finger's when its tip lies within this of the true tip (px).
    #[arg(long, default_value_t = 20.0)]
    tip_gate: f64,
    /// Per sequence, not only the pooled summary.
    #[arg(long)]
    each: bool,
}

type Json = serde_json::Value;

/// One measured link: its index (1–3), the model radius `½ s ρ_k` and the measured mean
/// radius (px).
struct LinkSample {
    k: usize,
    model: f64,
    measured: f64,
}

/// What a set of frames gave.
#[derive(Default)]
struct Tally {
    links: Vec<LinkSample>,
    ratios: Vec<f64>,
    fingers_seen: usize,
}

/// The median of `v` (reordered), NaN when empty.
fn median(v: &mut [f64]) -> f64 {
    handfit::core::stats::median_in_place(v).unwrap_or(f64::NAN)
}

/// The least-squares line `y = a x + b` with the standard error of `b` and the residuals'
/// std; `None` for fewer than three points or no spread in `x`.
fn line(points: &[(f64, f64)]) -> Option<(f64, f64, f64, f64)> {
    let n = points.len() as f64;
    if points.len() < 3 {
        return None;
    }
    let xm = points.iter().map(|p| p.0).sum::<f64>() / n;
    let ym = points.iter().map(|p| p.1).sum::<f64>() / n;
    let sxx = points.iter().map(|p| (p.0 - xm).powi(2)).sum::<f64>();
    if !(sxx > 1e-12) {
        return None;
    }
    let a = points.iter().map(|p| (p.0 - xm) * (p.1 - ym)).sum::<f64>() / sxx;
    let b = ym - a * xm;
    let rss = points.iter().map(|p| (p.1 - a * p.0 - b).powi(2)).sum::<f64>();
    let sigma = (rss / (n - 2.0)).sqrt();
    let se_b = sigma * (1.0 / n + xm * xm / sxx).sqrt();
    Some((a, b, se_b, sigma))
}

fn report(name: &str, t: &Tally) {
    let mut cells = Vec::new();
    for k in 1..=3 {
        let of = |f: fn(&LinkSample) -> f64| -> Vec<f64> { t.links.iter().filter(|l| l.k == k).map(f).collect() };
        let (mut m, mut r, mut q) = (of(|l| l.measured), of(|l| l.model), of(|l| l.measured / l.model));
        cells.push(format!(
            "link {k}: r {:.2} / ½sρ {:.2} = {:.2} (n {})",
            median(&mut m),
            median(&mut r),
            median(&mut q),
            m.len()
        ));
    }
    let points: Vec<(f64, f64)> = t.links.iter().map(|l| (l.model, l.measured)).collect();
    let fit = line(&points).map_or("no line".to_string(), |(a, b, se, sd)| {
        format!("r = {a:.2} · ½sρ + {b:+.2} px (± {se:.2}; residual std {sd:.2} px)")
    });
    let beyond = t.ratios.iter().filter(|&&r| r > 2.0).count();
    let mut ratios = t.ratios.clone();
    println!(
        "{name}: {}; {fit}; width ratio median {:.2}, beyond 2 on {beyond} of {} matched fingers ({} shown)",
        cells.join("; "),
        median(&mut ratios),
        t.ratios.len(),
        t.fingers_seen
    );
}

fn state_of(model: &HandModel, named: &Json) -> Option<Vec<f64>> {
    model.layout().names().iter().map(|n| named.get(n)?.as_f64()).collect()
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args = Args::parse();
    let outline = OutlineConfig::default();
    let features_config = FeatureConfig::default();
    let mut all = Tally::default();
    for seq in &args.seqs {
        let name = seq.file_name().and_then(|n| n.to_str()).unwrap_or_default().to_string();
        let model = if name.starts_with("five") { HandModel::five_finger() } else { HandModel::two_finger() };
        let mut tally = Tally::default();
        for line in std::fs::read_to_string(seq.join("truth.jsonl"))?.lines() {
            let r: Json = serde_json::from_str(line)?;
            let file = r["file"].as_str().unwrap_or_default().rsplit('/').next().unwrap_or_default().to_string();
            let Some(x) = state_of(&model, &r["truth"]) else { continue };
            let mask = load_silhouette(seq.join(&file), &MaskConfig::default())?;
            let field = SilhouetteField::from_mask(&mask, outline.spacing_px, outline.field_reach_px());
            let g = HandGeometry::from_state(&model, &x)?;
            let s = g.scale;
            let calibrated: Vec<[f64; 3]> =
                model.fingers.iter().map(|f| f.widths.map(|w| 0.5 * s * w * args.calibrated)).collect();
            let measured = measured_link_radii(&model, &x, &field, &calibrated)?;
            for (f, links) in measured.iter().enumerate() {
                for (k, m) in links.iter().enumerate() {
                    if let Some(m) = m {
                        let model_r = 0.5 * s * model.fingers[f].widths[k];
                        tally.links.push(LinkSample { k: k + 1, model: model_r, measured: 0.5 * (m[0] + m[1]) });
                    }
                }
            }
            let Ok(features) = features_from_mask(&mask, &features_config) else { continue };
            for (f, spec) in model.fingers.iter().enumerate() {
                tally.fingers_seen += 1;
                let tip = g.joints[f][3];
                let nearest = features
                    .protrusions
                    .iter()
                    .map(|p| ((p.tip.coords - tip).norm(), p.width))
                    .min_by(|a, b| a.0.total_cmp(&b.0));
                if let Some((_, w)) = nearest.filter(|n| n.0 <= args.tip_gate) {
                    tally.ratios.push(w / (s * spec.widths.iter().sum::<f64>() / 3.0));
                }
            }
        }
        if args.each {
            report(&name, &tally);
        }
        all.links.extend(tally.links);
        all.ratios.extend(tally.ratios);
        all.fingers_seen += tally.fingers_seen;
    }
    report("all", &all);
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::line;

    #[test]
    fn the_line_recovers_a_known_slope_and_offset() {
        let points: Vec<(f64, f64)> = (0..12).map(|k| 3.0 + 0.1 * f64::from(k)).map(|x| (x, 1.9 * x - 2.5)).collect();
        let (a, b, se, sd) = line(&points).expect("a line");
        assert!((a - 1.9).abs() < 1e-9 && (b + 2.5).abs() < 1e-9 && se < 1e-9 && sd < 1e-9, "{a} {b} {se} {sd}");
        // An added 2 px on every point moves the offset alone.
        let thicker: Vec<(f64, f64)> = points.iter().map(|p| (p.0, p.1 + 2.0)).collect();
        let (a2, b2, ..) = line(&thicker).expect("a line");
        assert!((a2 - a).abs() < 1e-9 && (b2 - b - 2.0).abs() < 1e-9);
        assert!(line(&[(1.0, 2.0), (1.0, 3.0), (1.0, 4.0)]).is_none(), "no spread in x");
        assert!(line(&points[..2]).is_none(), "two points");
    }
}
