//! Sequence folders below the roots `bench` and `batch` are given, and the pool of
//! `--jobs` threads that tracks them.

use std::collections::HashSet;
use std::path::{Path, PathBuf};

use anyhow::{anyhow, Result};
use rayon::prelude::*;

use super::frames::natural_cmp;

/// A sequence found below a root.
#[derive(Debug, Clone)]
pub struct SequenceDir {
    /// Its folder relative to its root (the root's own name if the root is the sequence).
    pub name: String,
    /// Folder.
    pub dir: PathBuf,
    /// The frame (index into the folder's frames) the run starts from.
    pub start: usize,
}

/// What makes a folder a sequence.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SequenceKind {
    /// PNG frames and a `truth.jsonl` beside them (`handfit bench`).
    WithTruth,
    /// PNG frames (`handfit batch`).
    Frames,
}

fn has_png(dir: &Path) -> bool {
    std::fs::read_dir(dir).is_ok_and(|entries| {
        entries.flatten().any(|e| e.path().extension().is_some_and(|x| x.eq_ignore_ascii_case("png")))
    })
}

/// Every sequence folder at or below `root`, in natural path order.
///
/// # Errors
/// A root that is not a folder or a folder that cannot be read.
fn find_below(root: &Path, kind: SequenceKind) -> Result<Vec<SequenceDir>> {
    if !root.is_dir() {
        return Err(anyhow!("{}: not a folder", root.display()));
    }
    let mut found = Vec::new();
    let mut stack = vec![root.to_path_buf()];
    while let Some(dir) = stack.pop() {
        let truth = kind == SequenceKind::Frames || dir.join("truth.jsonl").is_file();
        if truth && has_png(&dir) {
            found.push(dir.clone());
        }
        let entries = std::fs::read_dir(&dir).map_err(|e| anyhow!("{}: cannot read folder: {e}", dir.display()))?;
        for e in entries.flatten() {
            let p = e.path();
            if p.is_dir() {
                stack.push(p);
            }
        }
    }
    found.sort_by(|a, b| natural_cmp(&a.to_string_lossy(), &b.to_string_lossy()));
    let root_name = std::fs::canonicalize(root)
        .ok()
        .and_then(|r| r.file_name().map(|n| n.to_string_lossy().into_owned()))
        .unwrap_or_else(|| root.display().to_string());
    Ok(found
        .into_iter()
        .map(|dir| {
            let rel = dir.strip_prefix(root).map(|r| r.display().to_string()).unwrap_or_default();
            let name = if rel.is_empty() { root_name.clone() } else { rel };
            SequenceDir { name, dir, start: 0 }
        })
        .collect())
}

/// Every sequence folder at or below each of `roots`, root by root, each in natural path
/// order. Overlapping roots (a folder and one below it, or the same one twice) name some
/// sequences twice: each is kept once, under the first root that names it.
///
/// # Errors
/// A root that is not a folder or a folder that cannot be read.
pub fn find_sequences(roots: &[PathBuf], kind: SequenceKind) -> Result<Vec<SequenceDir>> {
    let mut seqs = Vec::new();
    let mut seen = HashSet::new();
    for root in roots {
        for seq in find_below(root, kind)? {
            if seen.insert(std::fs::canonicalize(&seq.dir).unwrap_or_else(|_| seq.dir.clone())) {
                seqs.push(seq);
            }
        }
    }
    Ok(seqs)
}

/// `f` of every item on a pool of `jobs` threads (rayon, a pool of its own); the results
/// in the order of `items`, whichever finished first.
///
/// # Errors
/// The pool cannot be started (the system refuses the threads).
pub fn run_parallel<T: Sync, R: Send>(items: &[T], jobs: usize, f: impl Fn(&T) -> R + Sync) -> Result<Vec<R>> {
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(jobs.clamp(1, items.len().max(1)))
        .build()
        .map_err(|e| anyhow!("cannot start {jobs} worker threads: {e}"))?;
    // One item per task: sequences differ in length, so no batching of neighbours.
    Ok(pool.install(|| items.par_iter().with_max_len(1).map(&f).collect()))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parallel_results_keep_the_items_order_on_any_pool() {
        let items: Vec<u64> = (0..37).collect();
        for jobs in [1, 2, 5, 100] {
            let threads = std::sync::Mutex::new(HashSet::new());
            let out = run_parallel(&items, jobs, |&i| {
                if let Ok(mut t) = threads.lock() {
                    t.insert(std::thread::current().id());
                }
                std::thread::sleep(std::time::Duration::from_millis(37 - i));
                i * i
            })
            .unwrap();
            assert_eq!(out, items.iter().map(|i| i * i).collect::<Vec<_>>());
            let used = threads.lock().unwrap().len();
            assert!(used <= jobs.min(items.len()), "{used} threads for --jobs {jobs}");
            if jobs > 1 {
                assert!(used > 1, "{used} thread for --jobs {jobs}");
            }
        }
    }
}
