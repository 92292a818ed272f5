//! Writing outputs without losing data, and JSON Lines reading.
//!
//! Where an output goes depends on what its path names ([`Destination::of`]):
//! - a regular file or a new path: a temporary beside it, renamed over it when complete
//!   ([`OutputFile::commit`]), so a run that fails or is interrupted part-way leaves nothing
//!   that pretends to be complete (the temporary is removed when the [`OutputFile`] is
//!   dropped uncommitted);
//! - a symbolic link: the same, at the file the link points to (the link stays);
//! - a character device or a FIFO: written straight into, as the bytes come (renaming
//!   over them would replace the device node or the pipe by a regular file);
//! - a folder, a block device or a socket: refused.
//!
//! Folders of outputs (overlays, synthetic sequences) are written into a temporary
//! folder beside the target and moved into place at the end ([`StagedDir`]).
//! [`refuse_inputs`] and [`refuse_input_folders`] keep an output off the run's inputs.

use std::fs::File;
use std::io::{BufRead, BufReader, BufWriter, Write};
use std::path::{Path, PathBuf};

use anyhow::{anyhow, Context, Result};
use serde::de::DeserializeOwned;
use serde::Serialize;
use tempfile::NamedTempFile;

use super::interrupt::{self, Registered};

mod staged;
pub use staged::StagedDir;

/// Unix permissions of a finished output file (rw-r--r--, as `File::create` under the usual umask).
#[cfg(unix)]
const FINISHED_FILE_MODE: u32 = 0o644;

/// How many symbolic links are followed before giving up (Linux's own limit).
const MAX_SYMLINK_HOPS: usize = 40;

/// Where the bytes for an output path go.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Destination {
    /// A regular file or a new path (symbolic links followed): written atomically here.
    File(PathBuf),
    /// A character device or a FIFO (symbolic links followed): written straight into.
    Stream(PathBuf),
}

impl Destination {
    /// Follows symbolic links from `path` and classifies what they end at.
    ///
    /// # Errors
    /// A folder, a block device or a socket; a missing or non-folder parent of a new
    /// path; a link cycle; a path that cannot be examined.
    pub fn of(path: &Path) -> Result<Self> {
        let mut p = path.to_path_buf();
        for _ in 0..MAX_SYMLINK_HOPS {
            let meta = match std::fs::symlink_metadata(&p) {
                Ok(m) => m,
                Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
                    check_parent(path, &p)?;
                    return Ok(Destination::File(p));
                }
                Err(e) => return Err(anyhow!("{}: cannot examine: {e}", path.display())),
            };
            let ft = meta.file_type();
            if ft.is_symlink() {
                let target =
                    std::fs::read_link(&p).map_err(|e| anyhow!("{}: cannot read link: {e}", path.display()))?;
                p = match p.parent() {
                    Some(dir) if target.is_relative() => dir.join(target),
                    _ => target,
                };
                continue;
            }
            if ft.is_dir() {
                return Err(anyhow!("{}: is a folder; give a file name for the output", path.display()));
            }
            if ft.is_file() {
                return Ok(Destination::File(p));
            }
            return stream_or_refuse(path, p, &ft);
        }
        Err(anyhow!("{}: too many levels of symbolic links", path.display()))
    }
}

/// A character device or FIFO is a stream; other special files are refused.
#[cfg(unix)]
fn stream_or_refuse(path: &Path, resolved: PathBuf, ft: &std::fs::FileType) -> Result<Destination> {
    use std::os::unix::fs::FileTypeExt;
    if ft.is_char_device() || ft.is_fifo() {
        return Ok(Destination::Stream(resolved));
    }
    let what = if ft.is_block_device() { "a block device" } else { "a socket" };
    Err(anyhow!("{}: is {what}; give a regular file, a character device or a FIFO", path.display()))
}

#[cfg(not(unix))]
fn stream_or_refuse(path: &Path, _resolved: PathBuf, _ft: &std::fs::FileType) -> Result<Destination> {
    Err(anyhow!("{}: not a regular file", path.display()))
}

/// The folder a file is created in: its parent, or `.`.
fn parent_of(path: &Path) -> PathBuf {
    match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d.to_path_buf(),
        _ => PathBuf::from("."),
    }
}

/// The folder of a new file `resolved` (reached from `given`) must exist.
fn check_parent(given: &Path, resolved: &Path) -> Result<()> {
    let dir = parent_of(resolved);
    if !dir.is_dir() {
        let what = if dir.exists() { "is not a folder" } else { "does not exist" };
        return Err(anyhow!("{}: output folder {} {what}", given.display(), dir.display()));
    }
    Ok(())
}

/// True when `a` and `b` name the same existing file or folder (links and `..` resolved;
/// on Unix by device and inode, so hard links count too).
pub fn same_file(a: &Path, b: &Path) -> bool {
    #[cfg(unix)]
    {
        use std::os::unix::fs::MetadataExt;
        match (std::fs::metadata(a), std::fs::metadata(b)) {
            (Ok(x), Ok(y)) => x.dev() == y.dev() && x.ino() == y.ino(),
            _ => false,
        }
    }
    #[cfg(not(unix))]
    {
        match (std::fs::canonicalize(a), std::fs::canonicalize(b)) {
            (Ok(x), Ok(y)) => x == y,
            _ => false,
        }
    }
}

/// Refuses an output that would overwrite one of the run's inputs.
///
/// `flag` names the option in the message (`--out`).
///
/// # Errors
/// `output` is (or links to) one of `inputs`.
pub fn refuse_inputs<'a>(flag: &str, output: &Path, inputs: impl IntoIterator<Item = &'a Path>) -> Result<()> {
    for input in inputs {
        if same_file(output, input) {
            let what = if input.is_dir() { "input folder" } else { "input" };
            return Err(anyhow!(
                "{flag} {}: is the {what} {}; refusing to overwrite it (nothing written)",
                output.display(),
                input.display()
            ));
        }
    }
    Ok(())
}

/// Refuses an output folder that is the folder of an input file (its outputs, named
/// as the inputs, would overwrite them).
///
/// # Errors
/// `dir` is (or links to) the folder of one of `inputs`.
pub fn refuse_input_folders<'a>(flag: &str, dir: &Path, inputs: impl IntoIterator<Item = &'a Path>) -> Result<()> {
    for input in inputs {
        let folder = parent_of(input);
        if same_file(dir, &folder) {
            return Err(anyhow!(
                "{flag} {}: is the folder of the input {}; refusing to overwrite the inputs (nothing written)",
                dir.display(),
                input.display()
            ));
        }
    }
    Ok(())
}

/// Where output goes: a file (see [`OutputFile`]) or standard output.
pub enum Sink {
    /// A file, device or FIFO.
    File(OutputFile),
    /// Standard output (`-`), buffered.
    Stdout(BufWriter<std::io::Stdout>),
}

impl Sink {
    /// `-` is standard output; anything else an [`OutputFile`].
    pub fn open(path: &Path) -> Result<Self> {
        if path.as_os_str() == "-" {
            Ok(Sink::Stdout(BufWriter::new(std::io::stdout())))
        } else {
            Ok(Sink::File(OutputFile::create(path)?))
        }
    }
    /// Writes one JSON value and a newline.
    pub fn write_json_line<T: Serialize>(&mut self, value: &T) -> Result<()> {
        match self {
            Sink::File(f) => f.write_json_line(value),
            Sink::Stdout(s) => write_json_line(s, value).context("standard output"),
        }
    }
    /// Hands the records written so far on: to standard output, a device or a FIFO (a
    /// regular file's temporary is flushed, and still renamed only by [`Sink::commit`]).
    pub fn flush(&mut self) -> Result<()> {
        match self {
            Sink::File(f) => {
                let path = f.path.display().to_string();
                f.writer().flush().context(path)
            }
            Sink::Stdout(s) => s.flush().context("standard output"),
        }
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

fn write_json_line<T: Serialize>(w: &mut impl Write, value: &T) -> Result<()> {
    serde_json::to_writer(&mut *w, value)?;
    w.write_all(b"\n")?;
    Ok(())
}

/// How an [`OutputFile`] writes.
enum Writer {
    /// Into a temporary beside `target`, renamed over it by `commit`.
    Atomic { target: PathBuf, writer: BufWriter<NamedTempFile>, _listed: Registered },
    /// Straight into a device or FIFO.
    Stream(BufWriter<File>),
}

/// An output file: atomic for regular files and new paths, streamed into devices and
/// FIFOs (see the module docs).
pub struct OutputFile {
    /// The path as given, for messages.
    path: PathBuf,
    writer: Writer,
}

impl OutputFile {
    /// Opens the output at `path` (a new file's folder must exist and be writable).
    ///
    /// A FIFO is opened here, so this waits until the FIFO has a reader.
    ///
    /// # Errors
    /// [`Destination::of`]'s, and any failure to create the temporary or open the stream.
    pub fn create(path: &Path) -> Result<Self> {
        let writer = match Destination::of(path)? {
            Destination::File(target) => {
                let dir = parent_of(&target);
                let name = target.file_name().ok_or_else(|| anyhow!("{}: not a file name", path.display()))?;
                let tmp = tempfile::Builder::new()
                    .prefix(&format!(".{}.", name.to_string_lossy()))
                    .suffix(".partial")
                    .tempfile_in(&dir)
                    .map_err(|e| anyhow!("{}: cannot write in {}: {e}", path.display(), dir.display()))?;
                let listed = Registered::new(tmp.path());
                Writer::Atomic { target, writer: BufWriter::new(tmp), _listed: listed }
            }
            Destination::Stream(target) => {
                let file = std::fs::OpenOptions::new()
                    .write(true)
                    .open(&target)
                    .map_err(|e| anyhow!("{}: cannot open for writing: {e}", path.display()))?;
                Writer::Stream(BufWriter::new(file))
            }
        };
        Ok(OutputFile { path: path.to_path_buf(), writer })
    }
    /// The writer.
    pub fn writer(&mut self) -> &mut dyn Write {
        match &mut self.writer {
            Writer::Atomic { writer, .. } => writer,
            Writer::Stream(w) => w,
        }
    }
    /// Writes one JSON value and a newline.
    pub fn write_json_line<T: Serialize>(&mut self, value: &T) -> Result<()> {
        let path = self.path.display().to_string();
        write_json_line(&mut self.writer(), value).context(path)
    }
    /// Finishes the output: flushes a stream; flushes, syncs and renames a temporary to
    /// its final name unless a signal arrived (then [`interrupt::Interrupted`] and the
    /// temporary is removed).
    pub fn commit(self) -> Result<()> {
        let path = self.path;
        match self.writer {
            Writer::Stream(mut w) => w.flush().with_context(|| path.display().to_string()),
            Writer::Atomic { target, writer, _listed } => {
                let tmp = writer.into_inner().map_err(|e| anyhow!("{}: {}", path.display(), e.error()))?;
                tmp.as_file().sync_all().with_context(|| path.display().to_string())?;
                // Temporaries are created owner-only; the finished file gets ordinary permissions.
                #[cfg(unix)]
                {
                    use std::os::unix::fs::PermissionsExt;
                    tmp.as_file()
                        .set_permissions(std::fs::Permissions::from_mode(FINISHED_FILE_MODE))
                        .with_context(|| path.display().to_string())?;
                }
                interrupt::check()?;
                tmp.persist(&target)
                    .map_err(|e| anyhow!("{}: cannot rename into place: {}", path.display(), e.error))?;
                Ok(())
            }
        }
    }
}

/// Writes `bytes` to `path` as an [`OutputFile`].
pub fn write_output(path: &Path, bytes: &[u8]) -> Result<()> {
    let mut f = OutputFile::create(path)?;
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

#[cfg(test)]
mod tests;
