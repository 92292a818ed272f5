//! A sequence enlarged by an integer factor: every frame's pixels replicated `factor` times
//! in both directions (nearest neighbour, so a binary silhouette stays binary and each
//! boundary keeps its shape), and its `truth.jsonl` mapped to the larger image. With the
//! image origin at the top-left pixel's corner (DESIGN §2) the map is `u' = c·u`: the
//! translation and its velocity, the scale `s = |q|²` (so `q` and `q̇` by `√c`), the
//! scale-free lengths and the projected points are multiplied by `c`; the absolute lengths
//! and every angle stay. The same hand seen from nearer, at `c` times the pixels: a
//! measure of whether the image path's pixel constants hold at another image scale.
//!
//!
//! With `--flip P`, the boundary is roughened after the enlargement: `--passes` times, every
//! pixel with a 4-neighbour of the other colour is flipped with probability P (seeded), a
//! stronger boundary noise than the source's; the truth is left as it is.
//!
//!   cargo run --release --example rescale_sequence -- fixtures/foreign/two_00 /tmp/x2/two_00 --factor 2
//!   cargo run --release --example rescale_sequence -- fixtures/foreign/two_00 /tmp/n/two_00 --factor 1 --flip 0.3 --passes 2

use clap::Parser;
use std::path::PathBuf;

#[derive(Parser)]
struct Args {
    /// Sequence folder: PNG frames and truth.jsonl.
    src: PathBuf,
    /// Output folder (made; must not exist).
    dst: PathBuf,
    /// Integer enlargement.
    #[arg(long, default_value_t = 2)]
    factor: u32,
    /// Probability of flipping a boundary pixel, per pass (0: none).
    #[arg(long, default_value_t = 0.0)]
    flip: f64,
    /// Passes of boundary flips.
    #[arg(long, default_value_t = 1)]
    passes: u32,
    /// Seed of the flips.
    #[arg(long, default_value_t = 0)]
    seed: u64,
}

/// `passes` rounds of flipping each boundary pixel (one with a 4-neighbour of the other
/// colour, at the round's start) with probability `p`.
fn roughen(img: &mut image::GrayImage, p: f64, passes: u32, rng: &mut impl rand::Rng) {
    let (w, h) = img.dimensions();
    for _ in 0..passes {
        let before = img.clone();
        let on = |x: i64, y: i64| {
            x >= 0 && y >= 0 && x < i64::from(w) && y < i64::from(h) && before.get_pixel(x as u32, y as u32)[0] > 127
        };
        for y in 0..h {
            for x in 0..w {
                let (xi, yi) = (i64::from(x), i64::from(y));
                let here = on(xi, yi);
                let edge = [(1, 0), (-1, 0), (0, 1), (0, -1)].iter().any(|(dx, dy)| on(xi + dx, yi + dy) != here);
                if edge && rng.random::<f64>() < p {
                    img.put_pixel(x, y, image::Luma([if here { 0 } else { 255 }]));
                }
            }
        }
    }
}

type Json = serde_json::Value;

fn scaled(v: &Json, c: f64) -> Json {
    match v {
        Json::Number(n) => serde_json::json!(n.as_f64().expect("a number") * c),
        Json::Array(a) => Json::Array(a.iter().map(|x| scaled(x, c)).collect()),
        Json::Object(o) => Json::Object(o.iter().map(|(k, x)| (k.clone(), scaled(x, c))).collect()),
        other => other.clone(),
    }
}

fn main() {
    let args = Args::parse();
    assert!(args.factor >= 1, "--factor must be at least 1");
    std::fs::create_dir(&args.dst).expect("the output folder is made (it must not exist)");
    let c = f64::from(args.factor);
    let mut frames: Vec<PathBuf> = std::fs::read_dir(&args.src)
        .expect("the sequence folder")
        .map(|e| e.expect("an entry").path())
        .filter(|p| p.extension().is_some_and(|e| e == "png"))
        .collect();
    frames.sort();
    let mut rng = <rand::rngs::StdRng as rand::SeedableRng>::seed_from_u64(args.seed);
    for path in &frames {
        let img = image::open(path).expect("a PNG frame").to_luma8();
        let mut out = image::imageops::resize(
            &img,
            img.width() * args.factor,
            img.height() * args.factor,
            image::imageops::FilterType::Nearest,
        );
        if args.flip > 0.0 {
            roughen(&mut out, args.flip, args.passes, &mut rng);
        }
        out.save(args.dst.join(path.file_name().expect("a file name"))).expect("the frame is written");
    }
    let text = std::fs::read_to_string(args.src.join("truth.jsonl")).expect("truth.jsonl");
    let mut lines = Vec::new();
    for line in text.lines() {
        let mut row: Json = serde_json::from_str(line).expect("a truth line");
        let truth = row["truth"].as_object_mut().expect("a truth state");
        for (name, v) in truth.iter_mut() {
            let factor = match name.as_str() {
                "tx" | "ty" | "tx_dot" | "ty_dot" => c,
                n if n.starts_with('q') => c.sqrt(),
                _ => 1.0,
            };
            *v = scaled(v, factor);
        }
        for key in ["scale", "scale_free", "projected"] {
            if let Some(v) = row.get(key) {
                row[key] = scaled(v, c);
            }
        }
        lines.push(serde_json::to_string(&row).expect("a truth line"));
    }
    std::fs::write(args.dst.join("truth.jsonl"), lines.join("\n") + "\n").expect("truth.jsonl is written");
    println!("{} frames, ×{} -> {}", frames.len(), args.factor, args.dst.display());
}
