//! Finding the frames of a sequence: a folder's PNGs in natural order, or the files given.

use std::cmp::Ordering;
use std::io::Read;
use std::path::{Path, PathBuf};

use anyhow::{anyhow, Result};

/// The eight bytes every PNG starts with.
const PNG_SIGNATURE: [u8; 8] = [0x89, b'P', b'N', b'G', b'\r', b'\n', 0x1a, b'\n'];

/// Compares two strings in natural order: runs of digits compare by value
/// (`frame_2` < `frame_10`), everything else character by character; ties (`07` vs `7`)
/// fall back to plain string order so the order is total.
pub fn natural_cmp(a: &str, b: &str) -> Ordering {
    let (mut x, mut y) = (a, b);
    loop {
        match (x.chars().next(), y.chars().next()) {
            (None, None) => return a.cmp(b),
            (None, Some(_)) => return Ordering::Less,
            (Some(_), None) => return Ordering::Greater,
            (Some(c), Some(d)) if c.is_ascii_digit() && d.is_ascii_digit() => {
                let nx = x.find(|c: char| !c.is_ascii_digit()).unwrap_or(x.len());
                let ny = y.find(|c: char| !c.is_ascii_digit()).unwrap_or(y.len());
                let (dx, dy) = (x[..nx].trim_start_matches('0'), y[..ny].trim_start_matches('0'));
                let ord = dx.len().cmp(&dy.len()).then_with(|| dx.cmp(dy));
                if ord != Ordering::Equal {
                    return ord;
                }
                x = &x[nx..];
                y = &y[ny..];
            }
            (Some(c), Some(d)) => {
                if c != d {
                    return c.cmp(&d);
                }
                x = &x[c.len_utf8()..];
                y = &y[d.len_utf8()..];
            }
        }
    }
}

fn has_png_extension(p: &Path) -> bool {
    p.extension().is_some_and(|e| e.eq_ignore_ascii_case("png"))
}

/// The frames named by the command line: one folder (its `*.png` files, natural order;
/// other files such as `truth.jsonl` are ignored) or a list of PNG files (kept in the
/// order given).
///
/// # Errors
/// A missing path, a folder without PNGs, a folder among several inputs, a file without
/// the `.png` extension.
pub fn collect_frames(inputs: &[PathBuf]) -> Result<Vec<PathBuf>> {
    if inputs.len() == 1 && inputs[0].is_dir() {
        let dir = &inputs[0];
        let entries = std::fs::read_dir(dir).map_err(|e| anyhow!("{}: cannot read folder: {e}", dir.display()))?;
        let mut frames = Vec::new();
        for entry in entries {
            let entry = entry.map_err(|e| anyhow!("{}: cannot read folder: {e}", dir.display()))?;
            let path = entry.path();
            if has_png_extension(&path) && path.is_file() {
                frames.push(path);
            }
        }
        if frames.is_empty() {
            return Err(anyhow!("{}: folder has no PNG frames (*.png)", dir.display()));
        }
        frames.sort_by(|a, b| natural_cmp(&a.to_string_lossy(), &b.to_string_lossy()));
        return Ok(frames);
    }
    for p in inputs {
        if !p.exists() {
            return Err(anyhow!("{}: no such file or folder", p.display()));
        }
        if p.is_dir() {
            return Err(anyhow!("{}: is a folder; give one folder alone, or PNG files", p.display()));
        }
        if !has_png_extension(p) {
            return Err(anyhow!("{}: not a PNG frame (the file name must end in .png)", p.display()));
        }
    }
    Ok(inputs.to_vec())
}

/// Width and height from a PNG's header (signature and IHDR), without decoding it.
///
/// # Errors
/// The file cannot be read, is shorter than a header, or is not a PNG.
pub fn png_size(path: &Path) -> Result<(u32, u32)> {
    let mut head = [0u8; 24];
    let mut file = std::fs::File::open(path).map_err(|e| anyhow!("{}: cannot open: {e}", path.display()))?;
    let mut got = 0;
    while got < head.len() {
        match file.read(&mut head[got..]) {
            Ok(0) => break,
            Ok(n) => got += n,
            Err(e) => return Err(anyhow!("{}: cannot read: {e}", path.display())),
        }
    }
    if got == 0 {
        return Err(anyhow!("{}: empty file (0 bytes), not a PNG", path.display()));
    }
    if got < 8 || head[..8] != PNG_SIGNATURE {
        return Err(anyhow!("{}: not a PNG file (no PNG signature; {} bytes read)", path.display(), got));
    }
    if got < 24 || &head[12..16] != b"IHDR" {
        return Err(anyhow!("{}: truncated or malformed PNG header", path.display()));
    }
    let w = u32::from_be_bytes([head[16], head[17], head[18], head[19]]);
    let h = u32::from_be_bytes([head[20], head[21], head[22], head[23]]);
    Ok((w, h))
}

/// Checks that every frame is a PNG of the same size as the first; returns that size.
pub fn check_frames(frames: &[PathBuf]) -> Result<(u32, u32)> {
    let mut first: Option<(u32, u32, &Path)> = None;
    for p in frames {
        let (w, h) = png_size(p)?;
        match first {
            None => first = Some((w, h, p)),
            Some((w0, h0, p0)) if (w, h) != (w0, h0) => {
                return Err(anyhow!(
                    "{}: frame is {w}x{h} but {} is {w0}x{h0}; all frames must have one size",
                    p.display(),
                    p0.display()
                ));
            }
            Some(_) => {}
        }
    }
    first.map(|(w, h, _)| (w, h)).ok_or_else(|| anyhow!("no frames"))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn natural_order() {
        let mut v = vec!["frame_10.png", "frame_2.png", "frame_1.png", "frame_02.png", "a.png", "frame_100.png"];
        v.sort_by(|a, b| natural_cmp(a, b));
        assert_eq!(v, ["a.png", "frame_1.png", "frame_02.png", "frame_2.png", "frame_10.png", "frame_100.png"]);
        assert_eq!(natural_cmp("x9y", "x10y"), Ordering::Less);
        assert_eq!(natural_cmp("x", "x"), Ordering::Equal);
        assert_eq!(natural_cmp("frame_0001.png", "frame_0010.png"), Ordering::Less);
    }
}
