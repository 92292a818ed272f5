//! The hand-written image passes against the imageproc calls that could replace them, on
//! the benchmark's silhouettes (`fixtures/bench/mask_{320x240,640x480}.png`, clean and with
//! the tests' degradation): whether each gives the same result, and the time of each (the
//! mean of `--repeat` calls, the conversions a swap would need included).
//! The figures are quoted in docs/findings/library-or-reason.md and beside the code.
//!
//!   cargo run --release -p handfit-vision --example library_calls -- --repeat 200

use clap::Parser;
use handfit_vision::features::{inside_distance_from_mask, outer_contour_from_mask};
use handfit_vision::geometry::Pixel;
use handfit_vision::mask::{fill_holes, largest_component, Connectivity};
use handfit_vision::sketch::{degrade, Degradation};
use handfit_vision::Mask;
use image::{GrayImage, Luma};
use imageproc::contours::{find_contours, BorderType};
use imageproc::distance_transform::euclidean_squared_distance_transform;
use imageproc::region_labelling::connected_components;
use std::time::Instant;

#[derive(Parser)]
struct Args {
    /// Calls of each pass (the mean is printed).
    #[arg(long, default_value_t = 200)]
    repeat: usize,
}

/// Mean time of `f` over `n` calls, µs.
fn time<T>(n: usize, mut f: impl FnMut() -> T) -> f64 {
    let t = Instant::now();
    for _ in 0..n {
        std::hint::black_box(f());
    }
    t.elapsed().as_secs_f64() * 1e6 / n as f64
}

/// imageproc's transform as the inside distance: distance to the nearest non-zero pixel of
/// the inverted mask with a one-pixel background border (pixels outside the image count as
/// background), read back at the mask's pixels.
fn imageproc_inside_distance(mask: &Mask) -> Vec<f64> {
    let (w, h) = (mask.width(), mask.height());
    let inverted = GrayImage::from_fn(w + 2, h + 2, |i, j| {
        let inside = i >= 1 && j >= 1 && i <= w && j <= h && mask.get(i as i32 - 1, j as i32 - 1);
        Luma([if inside { 0 } else { 255 }])
    });
    let d = euclidean_squared_distance_transform(&inverted);
    (0..h).flat_map(|j| (0..w).map(move |i| (i, j))).map(|(i, j)| d.get_pixel(i + 1, j + 1)[0]).collect()
}

/// imageproc's largest 8-connected component (ties: the first label, i.e. row-major order).
fn imageproc_largest(mask: &Mask) -> Mask {
    let labels =
        connected_components(&mask.to_gray_image(), imageproc::region_labelling::Connectivity::Eight, Luma([0]));
    let mut sizes: Vec<usize> = Vec::new();
    for p in labels.pixels() {
        let l = p[0] as usize;
        if l > 0 {
            if sizes.len() < l {
                sizes.resize(l, 0);
            }
            sizes[l - 1] += 1;
        }
    }
    let best = sizes.iter().enumerate().max_by(|a, b| a.1.cmp(b.1).then(b.0.cmp(&a.0))).map_or(0, |(k, _)| k + 1);
    Mask::from_fn(mask.width(), mask.height(), |i, j| labels.get_pixel(i, j)[0] as usize == best && best > 0)
}

/// imageproc's hole filling: background 4-connected components that touch no frame pixel.
fn imageproc_fill_holes(mask: &Mask) -> Mask {
    let (w, h) = (mask.width(), mask.height());
    let inverted = GrayImage::from_fn(w, h, |i, j| Luma([if mask.get(i as i32, j as i32) { 0 } else { 255 }]));
    let labels = connected_components(&inverted, imageproc::region_labelling::Connectivity::Four, Luma([0]));
    let mut open = vec![false; 1];
    for (i, j, p) in labels.enumerate_pixels() {
        let l = p[0] as usize;
        if open.len() <= l {
            open.resize(l + 1, false);
        }
        if i == 0 || j == 0 || i + 1 == w || j + 1 == h {
            open[l] = true;
        }
    }
    Mask::from_fn(w, h, |i, j| {
        let l = labels.get_pixel(i, j)[0] as usize;
        mask.get(i as i32, j as i32) || (l > 0 && !open[l])
    })
}

/// imageproc's outer border holding `first` (a pixel of [`outer_contour_from_mask`]'s
/// contour), as pixels. The mask is framed by a background pixel first: imageproc starts no
/// outer border in column 0.
fn imageproc_outer_contour(mask: &Mask, first: Pixel) -> Option<Vec<Pixel>> {
    let framed = GrayImage::from_fn(mask.width() + 2, mask.height() + 2, |i, j| {
        Luma([if mask.get(i as i32 - 1, j as i32 - 1) { 255 } else { 0 }])
    });
    let start = imageproc::point::Point::new(first.i + 1, first.j + 1);
    find_contours::<i32>(&framed)
        .into_iter()
        .find(|c| c.border_type == BorderType::Outer && c.points.contains(&start))
        .map(|c| c.points.iter().map(|p| Pixel::new(p.x - 1, p.y - 1)).collect())
}

/// Whether `a` is `b` up to the starting pixel and the direction.
fn same_cycle(a: &[Pixel], b: &[Pixel]) -> bool {
    if a.len() != b.len() {
        return false;
    }
    let n = a.len();
    let rev: Vec<Pixel> = b.iter().rev().copied().collect();
    (0..n).any(|s| (0..n).all(|k| a[k] == b[(k + s) % n]) || (0..n).all(|k| a[k] == rev[(k + s) % n]))
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args = Args::parse();
    let n = args.repeat.max(1);
    let dir = std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../fixtures/bench");
    println!(
        "{:<24} {:>32} {:>32} {:>32} {:>32}",
        "mask", "inside distance (ours / imageproc)", "outer contour", "largest component", "fill holes"
    );
    for size in ["320x240", "640x480"] {
        let clean = Mask::from_gray_image(&image::open(dir.join(format!("mask_{size}.png")))?.to_luma8());
        let damaged = degrade(&clean, &Degradation { seed: 21, ..Degradation::default() });
        for (label, mask) in [(format!("{size} clean"), &clean), (format!("{size} degraded"), &damaged)] {
            let ours = inside_distance_from_mask(mask);
            let theirs = imageproc_inside_distance(mask);
            let (w, h) = (mask.width() as i32, mask.height() as i32);
            let same_distance = (0..h).all(|j| (0..w).all(|i| ours.squared(i, j) == theirs[(j * w + i) as usize]));
            let td = (time(n, || inside_distance_from_mask(mask)), time(n, || imageproc_inside_distance(mask)));
            // The contour of the largest component from its palm centre, as the features do.
            let main = largest_component(mask, Connectivity::Eight);
            let seed = inside_distance_from_mask(&main).argmax().map(|(p, _)| p).ok_or("an empty mask")?;
            let ours_c = outer_contour_from_mask(&main, seed).ok_or("no contour")?;
            let first = ours_c.pixels()[0];
            let same_contour = imageproc_outer_contour(&main, first).is_some_and(|c| same_cycle(ours_c.pixels(), &c));
            let tc =
                (time(n, || outer_contour_from_mask(&main, seed)), time(n, || imageproc_outer_contour(&main, first)));
            let same_largest = largest_component(mask, Connectivity::Eight) == imageproc_largest(mask);
            let tl = (time(n, || largest_component(mask, Connectivity::Eight)), time(n, || imageproc_largest(mask)));
            let same_fill = fill_holes(mask, Connectivity::Eight) == imageproc_fill_holes(mask);
            let tf = (time(n, || fill_holes(mask, Connectivity::Eight)), time(n, || imageproc_fill_holes(mask)));
            let cell = |t: (f64, f64), same: bool| {
                format!("{:.0} / {:.0} µs ({:.1}×, {})", t.0, t.1, t.1 / t.0, if same { "same" } else { "DIFFERENT" })
            };
            println!(
                "{label:<24} {:>32} {:>32} {:>32} {:>32}",
                cell(td, same_distance),
                cell(tc, same_contour),
                cell(tl, same_largest),
                cell(tf, same_fill)
            );
        }
    }
    Ok(())
}
