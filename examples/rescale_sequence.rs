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
//!
//! With `--dilate N` or `--erode N`, every frame is dilated or eroded (after the
//! enlargement) by a disc of radius N px (imageproc's grey-level morphology with
//! `Mask::disk(N)`; on a binary frame, the binary operation; pixels outside the frame are
//! left out, so a limb that leaves the frame is not eaten from the border). The truth is left
//! as it is: the foreign fingers are spheres swept along the joint chain, whose projection
//! is a union of discs of radius `s·ρ` about the projected chain, and the union's dilation
//! by a disc of radius N is the union of discs of radius `s·ρ + N` about the same points. The
//! fingers, palm and forearm are N px thicker (or thinner) on each side about unchanged
//! joints; specks grow (or vanish).
//!
//! With `--rotate 90|180|270`, every frame is turned last, exactly (a pixel permutation;
//! 90 and 270 swap the frame's width and height), by that angle from +u toward +v
//! (clockwise as the image is shown, v down), and the truth is mapped: the image map is
//! `p' = R p + o` (`R` the rotation, `o` the offset that keeps the frame at the origin,
//! DESIGN §2), so `t' = R t + o`, `ṫ' = R ṫ`, the projected points by the same map, and
//! `q' = r ⊗ q`, `q̇' = r ⊗ q̇` with `r` the unit quaternion of the rotation about the
//! camera axis, so that `M(q') = |q|² R(r) R(q/|q|) = R(r) M(q)` and every projected point
//! of the hand moves by the image map. Angles, lengths and the scale stay. The forearm then
//! leaves by another border.
//!
//!   cargo run --release --example rescale_sequence -- fixtures/foreign/two_00 /tmp/d1/two_00 --factor 1 --dilate 1
//!   cargo run --release --example rescale_sequence -- fixtures/foreign/two_00 /tmp/r90/two_00 --factor 1 --rotate 90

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
    /// Dilate every frame by a disc of this radius (px).
    #[arg(long, conflicts_with = "erode")]
    dilate: Option<u8>,
    /// Erode every frame by a disc of this radius (px).
    #[arg(long)]
    erode: Option<u8>,
    /// Turn every frame by this angle (degrees from +u toward +v: 90, 180 or 270).
    #[arg(long, value_parser = ["90", "180", "270"])]
    rotate: Option<String>,
}

/// A quarter-turn rotation of the image plane, from +u toward +v, and the offset that keeps
/// the turned frame's top-left corner at the origin.
#[derive(Clone, Copy, Debug)]
struct Turn {
    /// `cos` and `sin` of the angle (exact: 0 or ±1).
    cos: f64,
    sin: f64,
    /// `o` of `p' = R p + o` (px).
    offset: [f64; 2],
    /// The unit quaternion `(w, 0, 0, z)` of the same rotation about the camera axis.
    quat: [f64; 4],
}

impl Turn {
    /// The turn by `quarters` × 90° of a `width` × `height` frame (px).
    fn new(quarters: u32, width: f64, height: f64) -> Self {
        let half = std::f64::consts::FRAC_1_SQRT_2;
        match quarters % 4 {
            0 => Turn { cos: 1.0, sin: 0.0, offset: [0.0, 0.0], quat: [1.0, 0.0, 0.0, 0.0] },
            1 => Turn { cos: 0.0, sin: 1.0, offset: [height, 0.0], quat: [half, 0.0, 0.0, half] },
            2 => Turn { cos: -1.0, sin: 0.0, offset: [width, height], quat: [0.0, 0.0, 0.0, 1.0] },
            _ => Turn { cos: 0.0, sin: -1.0, offset: [0.0, width], quat: [-half, 0.0, 0.0, half] },
        }
    }

    /// `R p` (a direction or velocity: no offset).
    fn direction(&self, p: [f64; 2]) -> [f64; 2] {
        [self.cos * p[0] - self.sin * p[1], self.sin * p[0] + self.cos * p[1]]
    }

    /// `R p + o` (an image point).
    fn point(&self, p: [f64; 2]) -> [f64; 2] {
        let d = self.direction(p);
        [d[0] + self.offset[0], d[1] + self.offset[1]]
    }

    /// `r ⊗ q` (Hamilton product, scalar first): `R(r ⊗ q) = R(r) R(q)` and `|r ⊗ q| = |q|`.
    fn quaternion(&self, q: [f64; 4]) -> [f64; 4] {
        let [w, i, j, k] = self.quat;
        let p = nalgebra::Quaternion::new(w, i, j, k) * nalgebra::Quaternion::new(q[0], q[1], q[2], q[3]);
        [p.w, p.i, p.j, p.k]
    }

    /// The turned image (the frame's size swaps for 90° and 270°).
    fn image(quarters: u32, img: &image::GrayImage) -> image::GrayImage {
        match quarters % 4 {
            0 => img.clone(),
            1 => image::imageops::rotate90(img),
            2 => image::imageops::rotate180(img),
            _ => image::imageops::rotate270(img),
        }
    }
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

/// The quarter turns of `--rotate` (0 without it).
fn quarters(rotate: Option<&str>) -> u32 {
    match rotate {
        Some("90") => 1,
        Some("180") => 2,
        Some("270") => 3,
        _ => 0,
    }
}

/// One truth line enlarged by `c` (see the module docs).
fn scale_row(row: &mut Json, c: f64) {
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
}

fn pair(v: &Json) -> [f64; 2] {
    [v[0].as_f64().expect("a number"), v[1].as_f64().expect("a number")]
}

/// One truth line turned by `turn` (see the module docs).
fn turn_row(row: &mut Json, turn: &Turn) {
    let truth = &mut row["truth"];
    let get = |t: &Json, name: &str| t[name].as_f64().unwrap_or_else(|| panic!("truth has no {name}"));
    for (names, is_point) in [(["tx", "ty"], true), (["tx_dot", "ty_dot"], false)] {
        let p = [get(truth, names[0]), get(truth, names[1])];
        let mapped = if is_point { turn.point(p) } else { turn.direction(p) };
        for (name, v) in names.iter().zip(mapped) {
            truth[*name] = serde_json::json!(v);
        }
    }
    for suffix in ["", "_dot"] {
        let names: Vec<String> = (0..4).map(|i| format!("q{i}{suffix}")).collect();
        let q = [get(truth, &names[0]), get(truth, &names[1]), get(truth, &names[2]), get(truth, &names[3])];
        for (name, v) in names.iter().zip(turn.quaternion(q)) {
            truth[name.as_str()] = serde_json::json!(v);
        }
    }
    if let Some(projected) = row.get_mut("projected") {
        let wrist = turn.point(pair(&projected["wrist"]));
        projected["wrist"] = serde_json::json!(wrist);
        let tips: Vec<[f64; 2]> =
            projected["tips"].as_array().expect("projected tips").iter().map(|p| turn.point(pair(p))).collect();
        projected["tips"] = serde_json::json!(tips);
    }
}

fn main() {
    let args = Args::parse();
    assert!(args.factor >= 1, "--factor must be at least 1");
    std::fs::create_dir(&args.dst).expect("the output folder is made (it must not exist)");
    let c = f64::from(args.factor);
    let quarter_turns = quarters(args.rotate.as_deref());
    let mut frames: Vec<PathBuf> = std::fs::read_dir(&args.src)
        .expect("the sequence folder")
        .map(|e| e.expect("an entry").path())
        .filter(|p| p.extension().is_some_and(|e| e == "png"))
        .collect();
    frames.sort();
    let mut rng = <rand::rngs::StdRng as rand::SeedableRng>::seed_from_u64(args.seed);
    let mut size = None;
    for path in &frames {
        let img = image::open(path).expect("a PNG frame").to_luma8();
        let mut out = image::imageops::resize(
            &img,
            img.width() * args.factor,
            img.height() * args.factor,
            image::imageops::FilterType::Nearest,
        );
        if let Some(n) = args.dilate {
            out = imageproc::morphology::grayscale_dilate(&out, &imageproc::morphology::Mask::disk(n));
        }
        if let Some(n) = args.erode {
            out = imageproc::morphology::grayscale_erode(&out, &imageproc::morphology::Mask::disk(n));
        }
        if args.flip > 0.0 {
            roughen(&mut out, args.flip, args.passes, &mut rng);
        }
        let dims = out.dimensions();
        assert!(*size.get_or_insert(dims) == dims, "every frame has the same size");
        let out = Turn::image(quarter_turns, &out);
        out.save(args.dst.join(path.file_name().expect("a file name"))).expect("the frame is written");
    }
    let (w, h) = size.expect("at least one PNG frame");
    let turn = Turn::new(quarter_turns, f64::from(w), f64::from(h));
    let text = std::fs::read_to_string(args.src.join("truth.jsonl")).expect("truth.jsonl");
    let mut lines = Vec::new();
    for line in text.lines() {
        let mut row: Json = serde_json::from_str(line).expect("a truth line");
        scale_row(&mut row, c);
        if quarter_turns != 0 {
            turn_row(&mut row, &turn);
        }
        lines.push(serde_json::to_string(&row).expect("a truth line"));
    }
    std::fs::write(args.dst.join("truth.jsonl"), lines.join("\n") + "\n").expect("truth.jsonl is written");
    println!("{} frames, ×{} -> {}", frames.len(), args.factor, args.dst.display());
}

#[cfg(test)]
mod tests {
    use super::*;
    use handfit::core::geometry::HandGeometry;
    use handfit::core::model::HandModel;

    /// Agreement of the mapped truth's geometry with the mapped geometry (px): the map is
    /// exact, so only the rounding of a few operations on numbers of a few hundred px is left.
    const TOLERANCE_PX: f64 = 1e-9;
    /// `truth.jsonl`'s projected points are written to 1e-4 px.
    const WRITTEN_PX: f64 = 1e-3;

    fn rows(sequence: &str) -> Vec<Json> {
        let path =
            PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("fixtures/foreign").join(sequence).join("truth.jsonl");
        let text = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
        text.lines().map(|l| serde_json::from_str(l).expect("a truth line")).collect()
    }

    fn state(model: &HandModel, row: &Json) -> Vec<f64> {
        model.state_names().iter().map(|n| row["truth"][n].as_f64().unwrap_or_else(|| panic!("no {n}"))).collect()
    }

    /// The state one frame on at its velocity (pose += velocity): checks the velocities' map.
    fn advanced(model: &HandModel, x: &[f64]) -> Vec<f64> {
        let names = model.state_names();
        let mut out = x.to_vec();
        for (i, n) in names.iter().enumerate() {
            if let Some(k) = names.iter().position(|m| *m == format!("{n}_dot")) {
                out[i] += x[k];
            }
        }
        out
    }

    fn near(a: [f64; 2], b: [f64; 2], tol: f64, what: &str) {
        let d = (a[0] - b[0]).hypot(a[1] - b[1]);
        assert!(d <= tol, "{what}: {a:?} vs {b:?} ({d:e} px)");
    }

    fn v2(p: &nalgebra::Vector2<f64>) -> [f64; 2] {
        [p.x, p.y]
    }

    #[test]
    fn turned_truth_projects_to_the_turned_projection() {
        let (w, h) = (320.0, 240.0);
        for (sequence, model) in [("two_00", HandModel::two_finger()), ("five_00", HandModel::five_finger())] {
            let all = rows(sequence);
            for frame in [0, all.len() / 2, all.len() - 1] {
                for quarters in 1..4 {
                    let turn = Turn::new(quarters, w, h);
                    let mut row = all[frame].clone();
                    turn_row(&mut row, &turn);
                    let (x, y) = (state(&model, &all[frame]), state(&model, &row));
                    for (a, b, when) in
                        [(x.clone(), y.clone(), "now"), (advanced(&model, &x), advanced(&model, &y), "next")]
                    {
                        let (g, t) = (
                            HandGeometry::from_state(&model, &a).unwrap(),
                            HandGeometry::from_state(&model, &b).unwrap(),
                        );
                        let what = |part: &str| format!("{sequence} frame {frame} turn {quarters}/4 {when}: {part}");
                        assert!((g.scale - t.scale).abs() <= 1e-12, "{}", what("scale"));
                        near(turn.point(v2(&g.wrist)), v2(&t.wrist), TOLERANCE_PX, &what("wrist"));
                        for (gs, ts) in g.joints.iter().zip(&t.joints) {
                            for (p, q) in gs.iter().zip(ts) {
                                near(turn.point(v2(p)), v2(q), TOLERANCE_PX, &what("joint"));
                            }
                        }
                        for (p, q) in g.palm_corners.iter().zip(&t.palm_corners) {
                            near(turn.point(v2(p)), v2(q), TOLERANCE_PX, &what("palm corner"));
                        }
                        for (gs, ts) in g.joints_camera.iter().zip(&t.joints_camera) {
                            for (p, q) in gs.iter().zip(ts) {
                                assert!((p.z - q.z).abs() <= TOLERANCE_PX, "{}", what("depth"));
                            }
                        }
                    }
                    let t = HandGeometry::from_state(&model, &y).unwrap();
                    near(pair(&row["projected"]["wrist"]), v2(&t.wrist), WRITTEN_PX, "written wrist");
                    for (f, tip) in row["projected"]["tips"].as_array().unwrap().iter().enumerate() {
                        near(pair(tip), v2(&t.joints[f][3]), WRITTEN_PX, "written tip");
                    }
                }
            }
        }
    }

    #[test]
    fn turned_image_moves_each_pixel_by_the_point_map() {
        let (w, h) = (5u32, 3u32);
        let img = image::GrayImage::from_fn(w, h, |x, y| image::Luma([(10 * y + x) as u8]));
        for quarters in 0..4 {
            let turn = Turn::new(quarters, f64::from(w), f64::from(h));
            let out = Turn::image(quarters, &img);
            let swapped = quarters % 2 == 1;
            assert_eq!(out.dimensions(), if swapped { (h, w) } else { (w, h) });
            for (x, y, p) in img.enumerate_pixels() {
                let c = turn.point([f64::from(x) + 0.5, f64::from(y) + 0.5]);
                assert_eq!(
                    out.get_pixel(c[0].floor() as u32, c[1].floor() as u32),
                    p,
                    "turn {quarters}/4, pixel ({x}, {y})"
                );
            }
        }
    }

    #[test]
    fn erosion_leaves_the_frame_border_alone() {
        let mut img = image::GrayImage::new(9, 7);
        for y in 3..7 {
            for x in 2..7 {
                img.put_pixel(x, y, image::Luma([255]));
            }
        }
        let out = imageproc::morphology::grayscale_erode(&img, &imageproc::morphology::Mask::disk(1));
        let on: Vec<(u32, u32)> =
            out.enumerate_pixels().filter(|(_, _, p)| p[0] > 127).map(|(x, y, _)| (x, y)).collect();
        let expected: Vec<(u32, u32)> = (4..7).flat_map(|y| (3..6).map(move |x| (x, y))).collect();
        assert_eq!(on, expected, "a block touching the bottom border keeps its bottom row");
    }
}
