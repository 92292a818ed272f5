//! Cost of the outline measurement's two parts on one rendered 320 × 240 two-finger frame
//! with a forearm: building the [`SilhouetteField`] and linearising the residuals at the
//! true state. Criterion benchmarks track the per-frame latency; this splits it.
//!
//!   cargo run --release --example outline_cost -- --repeat 200

use clap::Parser;
use handfit::core::measurement::{Residuals, ScalarEntry};
use handfit::core::model::HandModel;
use handfit::vision::outline::{OutlineConfig, OutlineResiduals, SilhouetteField};
use handfit::vision::render::{render_silhouette_with, RenderConfig};
use std::time::Instant;

#[derive(Parser)]
struct Args {
    /// Repetitions of each part (the mean is printed).
    #[arg(long, default_value_t = 200)]
    repeat: usize,
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args = Args::parse();
    let n = args.repeat.max(1);
    let model = HandModel::two_finger();
    let l = model.layout();
    let mut x = vec![0.0; l.dim()];
    x[l.q(0)] = 0.9;
    x[l.tx()] = 160.0;
    x[l.ty()] = 200.0;
    for f in 0..2 {
        x[l.r(f, 1)] = 50.0;
        x[l.r(f, 2)] = 35.0;
        x[l.r(f, 3)] = 30.0;
        x[l.theta(f, 1)] = 0.3;
    }
    x[l.palm_w()] = 80.0;
    x[l.palm_h()] = 90.0;
    x[l.palm_d()] = 20.0;
    let mask = render_silhouette_with(&model, &x, 320, 240, &RenderConfig::with_forearm())?;
    let config = OutlineConfig::default();
    let t = Instant::now();
    for _ in 0..n {
        std::hint::black_box(SilhouetteField::from_mask(&mask, config.spacing_px, config.max_distance_px));
    }
    let field_ms = t.elapsed().as_secs_f64() * 1e3 / n as f64;
    let field = std::sync::Arc::new(SilhouetteField::from_mask(&mask, config.spacing_px, config.max_distance_px));
    let res =
        OutlineResiduals::new(std::sync::Arc::clone(&field), OutlineResiduals::radii_of(&model, &x, 1.0)?, config);
    let mut out: Vec<ScalarEntry> = Vec::new();
    let t = Instant::now();
    for _ in 0..n {
        out.clear();
        res.linearise_append(&model, &x, &mut out)?;
    }
    let lin_ms = t.elapsed().as_secs_f64() * 1e3 / n as f64;
    println!(
        "field {field_ms:.3} ms, linearise {lin_ms:.3} ms ({} residuals, {} boundary points)",
        out.len(),
        field.boundary().len()
    );
    Ok(())
}
