//! Output files that appear only when complete, and JSON Lines reading.
//!
//! Every file the CLI writes goes to a temporary name in its destination folder and is
//! renamed over the final name at the end ([`AtomicFile::commit`]); a run that fails
//! part-way leaves nothing that pretends to be complete (the temporary is removed when
//! the [`AtomicFile`] is dropped uncommitted).

use std::fs::File;
use std::io::{BufRead, BufReader, BufWriter, Write};
use std::path::{Path, PathBuf};

use anyhow::{anyhow, Context, Result};
use serde::de::DeserializeOwned;
use serde::Serialize;
use tempfile::NamedTempFile;

/// Unix permissions of a finished output file (rw-r--r--, as `File::create` under the usual umask).
#[cfg(unix)]
const FINISHED_FILE_MODE: u32 = 0o644;

/// Where output goes: a file (atomic) or standard output.
pub enum Sink {
    /// A file written under a temporary name and renamed by [`Sink::commit`].
    File(AtomicFile),
    /// Standard output (`-`), buffered.
    Stdout(BufWriter<std::io::Stdout>),
}

impl Sink {
    /// `-` is standard output; anything else a file created atomically.
    pub fn open(path: &Path) -> Result<Self> {
        if path.as_os_str() == "-" {
            Ok(Sink::Stdout(BufWriter::new(std::io::stdout())))
        } else {
            Ok(Sink::File(AtomicFile::create(path)?))
        }
    }
    /// Writes one JSON value and a newline.
    pub fn write_json_line<T: Serialize>(&mut self, value: &T) -> Result<()> {
        let w: &mut dyn Write = match self {
            Sink::File(f) => &mut f.writer,
            Sink::Stdout(s) => s,
        };
        serde_json::to_writer(&mut *w, value)?;
        w.write_all(b"\n")?;
        Ok(())
    }
    /// Finishes the output: flushes, and renames a file to its final name.
    pub fn commit(self) -> Result<()> {
        match self {
            Sink::File(f) => f.commit(),
            Sink::Stdout(mut s) => s.flush().context("standard output"),
        }
    }
    /// Where the output went, for messages.
    pub fn describe(&self) -> String {
        match self {
            Sink::File(f) => f.path.display().to_string(),
            Sink::Stdout(_) => "standard output".into(),
        }
    }
}

/// A file written under a temporary name in its destination folder.
pub struct AtomicFile {
    path: PathBuf,
    writer: BufWriter<NamedTempFile>,
}

impl AtomicFile {
    /// Creates the temporary beside `path` (the folder must exist and be writable).
    pub fn create(path: &Path) -> Result<Self> {
        let dir = match path.parent() {
            Some(d) if !d.as_os_str().is_empty() => d.to_path_buf(),
            _ => PathBuf::from("."),
        };
        if !dir.is_dir() {
            return Err(anyhow!("{}: output folder {} does not exist", path.display(), dir.display()));
        }
        let name = path.file_name().ok_or_else(|| anyhow!("{}: not a file name", path.display()))?;
        let tmp = tempfile::Builder::new()
            .prefix(&format!(".{}.", name.to_string_lossy()))
            .suffix(".partial")
            .tempfile_in(&dir)
            .map_err(|e| anyhow!("{}: cannot write in {}: {e}", path.display(), dir.display()))?;
        Ok(AtomicFile { path: path.to_path_buf(), writer: BufWriter::new(tmp) })
    }
    /// The writer.
    pub fn writer(&mut self) -> &mut BufWriter<NamedTempFile> {
        &mut self.writer
    }
    /// Flushes and renames the temporary to the final name.
    pub fn commit(self) -> Result<()> {
        let path = self.path;
        let tmp = self.writer.into_inner().map_err(|e| anyhow!("{}: {}", path.display(), e.error()))?;
        tmp.as_file().sync_all().with_context(|| path.display().to_string())?;
        // Temporaries are created owner-only; the finished file gets ordinary permissions.
        #[cfg(unix)]
        {
            use std::os::unix::fs::PermissionsExt;
            tmp.as_file()
                .set_permissions(std::fs::Permissions::from_mode(FINISHED_FILE_MODE))
                .with_context(|| path.display().to_string())?;
        }
        tmp.persist(&path).map_err(|e| anyhow!("{}: cannot rename into place: {}", path.display(), e.error))?;
        Ok(())
    }
}

/// Writes `bytes` to `path` atomically.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<()> {
    let mut f = AtomicFile::create(path)?;
    f.writer().write_all(bytes).with_context(|| path.display().to_string())?;
    f.commit()
}

/// Creates `dir` (and its parents) or explains why it cannot be written.
pub fn ensure_dir(dir: &Path) -> Result<()> {
    std::fs::create_dir_all(dir).map_err(|e| anyhow!("{}: cannot create folder: {e}", dir.display()))?;
    let probe = tempfile::Builder::new()
        .prefix(".handfit-probe")
        .tempfile_in(dir)
        .map_err(|e| anyhow!("{}: folder is not writable: {e}", dir.display()))?;
    drop(probe);
    Ok(())
}

/// Reads a JSON Lines file: one `T` per non-blank line; errors name the file and line.
pub fn read_json_lines<T: DeserializeOwned>(path: &Path) -> Result<Vec<T>> {
    let file = File::open(path).map_err(|e| anyhow!("{}: cannot open: {e}", path.display()))?;
    let mut out = Vec::new();
    for (n, line) in BufReader::new(file).lines().enumerate() {
        let line = line.map_err(|e| anyhow!("{}: line {}: cannot read: {e}", path.display(), n + 1))?;
        if line.trim().is_empty() {
            continue;
        }
        let value = serde_json::from_str(&line).map_err(|e| anyhow!("{}: line {}: {e}", path.display(), n + 1))?;
        out.push(value);
    }
    if out.is_empty() {
        return Err(anyhow!("{}: no records", path.display()));
    }
    Ok(out)
}
