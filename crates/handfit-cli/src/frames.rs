//! Finding the frames of a sequence: a folder's PNGs in natural order, or the files given.

use std::cmp::Ordering;
use std::path::{Path, PathBuf};

use anyhow::{anyhow, Result};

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

/// The file name of a sequence's background frame (the scene without the hand): in a folder
/// of frames it is not a frame.
pub const BACKGROUND_FILE: &str = "background.png";

fn has_png_extension(p: &Path) -> bool {
    p.extension().is_some_and(|e| e.eq_ignore_ascii_case("png"))
}

/// The frames named by the command line: one folder (its `*.png` files but
/// [`BACKGROUND_FILE`], natural order; other files such as `truth.jsonl` are ignored) or a
/// list of PNG files (kept in the order given).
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
            // A `*.png` that is a broken link or a link loop is an error, not skipped.
            let background = path.file_name().is_some_and(|n| n == BACKGROUND_FILE);
            if has_png_extension(&path) && !background && follow(&path)?.is_file() {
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
        if follow(p)?.is_dir() {
            return Err(anyhow!("{}: is a folder; give one folder alone, or PNG files", p.display()));
        }
        if !has_png_extension(p) {
            return Err(anyhow!("{}: not a PNG frame (the file name must end in .png)", p.display()));
        }
    }
    Ok(inputs.to_vec())
}

/// The metadata of `p`, following symbolic links.
///
/// # Errors
/// A missing path; a symbolic link whose target does not exist, or that loops back on
/// itself (each said as such, with the link's target, not as a missing file).
fn follow(p: &Path) -> Result<std::fs::Metadata> {
    let e = match std::fs::metadata(p) {
        Ok(m) => return Ok(m),
        Err(e) => e,
    };
    let is_link = std::fs::symlink_metadata(p).is_ok_and(|m| m.file_type().is_symlink());
    if !is_link {
        return Err(if e.kind() == std::io::ErrorKind::NotFound {
            anyhow!("{}: no such file or folder", p.display())
        } else {
            anyhow!("{}: cannot read: {e}", p.display())
        });
    }
    let target = std::fs::read_link(p).map(|t| t.display().to_string()).unwrap_or_else(|_| "?".into());
    if link_loops(p) {
        Err(anyhow!("{}: symbolic link loop (it points to {target}, which leads back to itself)", p.display()))
    } else if e.kind() == std::io::ErrorKind::NotFound {
        Err(anyhow!("{}: broken symbolic link (its target {target} does not exist)", p.display()))
    } else {
        Err(anyhow!("{}: cannot follow symbolic link to {target}: {e}", p.display()))
    }
}

/// Whether following the symbolic links from `p` comes back to a link already seen.
fn link_loops(p: &Path) -> bool {
    let mut seen = std::collections::HashSet::new();
    let mut current = p.to_path_buf();
    // More hops than any system follows (Linux stops at 40).
    for _ in 0..64 {
        let Ok(target) = std::fs::read_link(&current) else {
            return false;
        };
        let next = match current.parent() {
            Some(dir) if target.is_relative() => dir.join(&target),
            _ => target,
        };
        if !seen.insert(current) {
            return true;
        }
        current = next;
    }
    true
}

/// Checks, from their headers, that every frame is a PNG of the size of the first (the
/// library's check, so its diagnosis of a file that is not a PNG — "looks like JPEG" — and
/// its size message are the ones shown); returns that size.
pub fn check_frames(frames: &[PathBuf]) -> Result<(u32, u32)> {
    handfit::vision::check_frame_sizes(frames)?.ok_or_else(|| anyhow!("no frames"))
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
