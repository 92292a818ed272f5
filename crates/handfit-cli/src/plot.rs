//! `handfit plot`: estimates with their ±2σ band over frames, one panel per parameter
//! (the paper's Fig. 15–18).

use std::path::{Path, PathBuf};

use anyhow::{anyhow, Context, Result};
use clap::Args;
use plotters::prelude::*;

use super::interrupt;
use super::output::{read_json_lines, refuse_inputs, write_output, Destination};
use super::record::{TrackRecord, TruthRecord};

/// Fonts tried, in order, for the plot's labels; without any the plot has no text.
const FONT_CANDIDATES: &[&str] = &[
    "/usr/share/fonts/truetype/dejavu/DejaVuSans.ttf",
    "/usr/share/fonts/TTF/DejaVuSans.ttf",
    "/usr/share/fonts/dejavu/DejaVuSans.ttf",
    "/usr/share/fonts/truetype/liberation/LiberationSans-Regular.ttf",
    "/System/Library/Fonts/Supplemental/Arial.ttf",
    "C:\\Windows\\Fonts\\arial.ttf",
];

/// Panel size (px).
const PANEL_WIDTH: u32 = 720;
const PANEL_HEIGHT: u32 = 260;

/// Plot estimates over frames with their ±2σ band, one panel per `--param`.
///
/// A parameter is a state name (`r_0_3`, `tx`, `theta_0_1`, …), `scale` (s = |q|²), or
/// `sf:NAME` for the scale-free length s·NAME of a shape entry (px as seen). With
/// `--truth`, the true value is drawn too (dashed).
///
/// Example:
///   handfit plot track.jsonl --param r_0_3 --param sf:r_0_3 --truth fixtures/two_finger/truth.jsonl --out r03.png
#[derive(Debug, Args)]
#[command(verbatim_doc_comment)]
pub struct PlotArgs {
    /// The track (JSON Lines from `handfit track`).
    pub track: PathBuf,
    /// A parameter to plot (repeat for more panels).
    #[arg(long = "param", required = true, value_name = "NAME")]
    pub params: Vec<String>,
    /// The truth (JSON Lines from `handfit synth`), drawn as a dashed line.
    #[arg(long)]
    pub truth: Option<PathBuf>,
    /// Output PNG: written under a temporary name and renamed when complete (through a
    /// symbolic link to its target; a character device or FIFO is written straight into).
    /// It may not be the track or the truth.
    #[arg(long, default_value = "plot.png")]
    pub out: PathBuf,
}

/// One panel's data.
struct Series {
    name: String,
    frames: Vec<f64>,
    mean: Vec<f64>,
    std: Vec<f64>,
    truth: Vec<(f64, f64)>,
}

fn estimate_of(rec: &TrackRecord, param: &str) -> Option<(f64, f64)> {
    if param == "scale" {
        return Some((rec.scale[0], rec.scale[1]));
    }
    if let Some(name) = param.strip_prefix("sf:") {
        return rec.scale_free.get(name).map(|[v, s]| (*v, *s));
    }
    Some((*rec.mean.get(param)?, *rec.std.get(param)?))
}

fn truth_of(rec: &TruthRecord, param: &str) -> Option<f64> {
    if param == "scale" {
        return Some(rec.scale);
    }
    if let Some(name) = param.strip_prefix("sf:") {
        return rec.scale_free.get(name).copied();
    }
    rec.truth.get(param).copied()
}

fn series(track: &[TrackRecord], truth: Option<&[TruthRecord]>, param: &str) -> Result<Series> {
    let mut s = Series { name: param.into(), frames: vec![], mean: vec![], std: vec![], truth: vec![] };
    for rec in track {
        let (m, sd) = estimate_of(rec, param).ok_or_else(|| {
            let names: Vec<&str> = rec.mean.0.iter().map(|(n, _)| n.as_str()).take(8).collect();
            anyhow!(
                "--param {param}: not in the track (state names like {}…, `scale`, or `sf:r_0_3`)",
                names.join(", ")
            )
        })?;
        s.frames.push(rec.frame as f64);
        s.mean.push(m);
        s.std.push(sd);
    }
    if let Some(truth) = truth {
        for t in truth {
            let v = truth_of(t, param).ok_or_else(|| anyhow!("--param {param}: not in the truth file"))?;
            s.truth.push((t.frame as f64, v));
        }
    }
    Ok(s)
}

fn load_font() -> bool {
    for path in FONT_CANDIDATES {
        if let Ok(bytes) = std::fs::read(path) {
            let bytes: &'static [u8] = Box::leak(bytes.into_boxed_slice());
            if plotters::style::register_font("sans-serif", FontStyle::Normal, bytes).is_ok() {
                return true;
            }
        }
    }
    eprintln!("warning: no font found (tried {FONT_CANDIDATES:?}); the plot has no labels");
    false
}

fn draw_panel<DB: DrawingBackend>(area: &DrawingArea<DB, plotters::coord::Shift>, s: &Series, text: bool) -> Result<()>
where
    DB::ErrorType: 'static,
{
    let err = |e: DrawingAreaErrorKind<DB::ErrorType>| anyhow!("drawing panel {}: {e:?}", s.name);
    let x_max = s.frames.iter().copied().fold(1.0, f64::max);
    let lo = s.mean.iter().zip(&s.std).map(|(m, d)| m - 2.0 * d);
    let hi = s.mean.iter().zip(&s.std).map(|(m, d)| m + 2.0 * d);
    let tv = s.truth.iter().map(|t| t.1);
    let mut y_min = lo.chain(tv.clone()).filter(|v| v.is_finite()).fold(f64::INFINITY, f64::min);
    let mut y_max = hi.chain(tv).filter(|v| v.is_finite()).fold(f64::NEG_INFINITY, f64::max);
    if !(y_min.is_finite() && y_max.is_finite()) {
        (y_min, y_max) = (0.0, 1.0);
    }
    let pad = ((y_max - y_min) * 0.05).max(1e-6);
    let mut builder = ChartBuilder::on(area);
    builder.margin(8);
    if text {
        builder.caption(&s.name, ("sans-serif", 18)).x_label_area_size(28).y_label_area_size(56);
    }
    let mut chart = builder.build_cartesian_2d(0.0..x_max, (y_min - pad)..(y_max + pad)).map_err(err)?;
    let mut mesh = chart.configure_mesh();
    if text {
        mesh.x_desc("frame").light_line_style(WHITE.mix(0.0));
    } else {
        mesh.disable_x_axis().disable_y_axis();
    }
    mesh.draw().map_err(err)?;
    let band: Vec<(f64, f64)> = s
        .frames
        .iter()
        .zip(s.mean.iter().zip(&s.std))
        .map(|(f, (m, d))| (*f, m + 2.0 * d))
        .chain(s.frames.iter().zip(s.mean.iter().zip(&s.std)).rev().map(|(f, (m, d))| (*f, m - 2.0 * d)))
        .collect();
    chart.draw_series(std::iter::once(Polygon::new(band, BLUE.mix(0.2)))).map_err(err)?;
    let est = chart
        .draw_series(LineSeries::new(s.frames.iter().copied().zip(s.mean.iter().copied()), BLUE.stroke_width(2)))
        .map_err(err)?;
    if text {
        est.label("estimate ±2σ").legend(|(x, y)| PathElement::new(vec![(x, y), (x + 16, y)], BLUE));
    }
    if !s.truth.is_empty() {
        let t = chart
            .draw_series(DashedLineSeries::new(s.truth.iter().copied(), 6, 4, RED.stroke_width(2)))
            .map_err(err)?;
        if text {
            t.label("truth").legend(|(x, y)| PathElement::new(vec![(x, y), (x + 16, y)], RED));
        }
    }
    if text {
        chart
            .configure_series_labels()
            .background_style(WHITE.mix(0.8))
            .border_style(BLACK)
            .position(SeriesLabelPosition::UpperRight)
            .draw()
            .map_err(err)?;
    }
    Ok(())
}

/// Draws the panels into an RGB buffer and writes it as a PNG.
fn render(panels: &[Series], out: &Path) -> Result<()> {
    let text = load_font();
    let (w, h) = (PANEL_WIDTH, PANEL_HEIGHT * panels.len() as u32);
    let mut buf = vec![255u8; (w * h * 3) as usize];
    {
        let root = BitMapBackend::with_buffer(&mut buf, (w, h)).into_drawing_area();
        root.fill(&WHITE).map_err(|e| anyhow!("drawing: {e:?}"))?;
        let areas = root.split_evenly((panels.len(), 1));
        for (area, s) in areas.iter().zip(panels) {
            draw_panel(area, s, text)?;
        }
        root.present().map_err(|e| anyhow!("drawing: {e:?}"))?;
    }
    let img = image::RgbImage::from_raw(w, h, buf).ok_or_else(|| anyhow!("plot buffer has the wrong size"))?;
    let mut png = Vec::new();
    img.write_to(&mut std::io::Cursor::new(&mut png), image::ImageFormat::Png)
        .with_context(|| format!("{}: encoding PNG", out.display()))?;
    write_output(out, &png)
}

/// Runs `handfit plot`.
pub fn run(args: &PlotArgs) -> Result<()> {
    interrupt::install()?;
    Destination::of(&args.out)?;
    refuse_inputs("--out", &args.out, std::iter::once(args.track.as_path()).chain(args.truth.as_deref()))?;
    let track: Vec<TrackRecord> = read_json_lines(&args.track)?;
    let truth: Option<Vec<TruthRecord>> = args.truth.as_deref().map(read_json_lines).transpose()?;
    let panels = args.params.iter().map(|p| series(&track, truth.as_deref(), p)).collect::<Result<Vec<_>>>()?;
    render(&panels, &args.out)?;
    eprintln!("plot: {} panel(s) written to {}", panels.len(), args.out.display());
    Ok(())
}
