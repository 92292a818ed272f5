//! Folders of outputs written into a temporary folder beside them and moved into place.

use std::path::{Path, PathBuf};

use anyhow::{anyhow, Context, Result};
use tempfile::TempDir;

use super::{parent_of, write_output};
use crate::interrupt::{self, Registered};

/// Unix permissions of a finished output folder (rwxr-xr-x, as `create_dir` under the usual umask).
#[cfg(unix)]
const FINISHED_DIR_MODE: u32 = 0o755;

/// A folder of outputs written into a temporary folder beside it (`.NAME.XXXXXX.partial`)
/// and moved into place by [`StagedDir::commit`]; dropped uncommitted (an error, a
/// signal), the temporary folder is removed, and so are the target's parent folders
/// that [`StagedDir::create`] made.
pub struct StagedDir {
    target: PathBuf,
    staging: Option<TempDir>,
    /// Folders created for the target's parent, deepest first.
    created: Vec<PathBuf>,
    _listed: Registered,
}

impl StagedDir {
    /// Prepares the staging folder for `target` (an existing folder, a link to one, or a
    /// new path whose missing parents are created).
    ///
    /// # Errors
    /// `target` exists and is not a folder; its parent cannot be created or written.
    pub fn create(target: &Path) -> Result<Self> {
        if target.exists() && !target.is_dir() {
            return Err(anyhow!("{}: exists and is not a folder", target.display()));
        }
        if !target.exists() && std::fs::symlink_metadata(target).is_ok() {
            return Err(anyhow!("{}: is a symbolic link to nothing; make its folder first", target.display()));
        }
        // An existing target (`.`, a link) is staged beside the folder it really is.
        let real = std::fs::canonicalize(target).unwrap_or_else(|_| target.to_path_buf());
        let parent = parent_of(&real);
        let mut created = Vec::new();
        let mut missing = parent.as_path();
        while !missing.exists() {
            created.push(missing.to_path_buf());
            match missing.parent() {
                Some(up) if !up.as_os_str().is_empty() => missing = up,
                _ => break,
            }
        }
        std::fs::create_dir_all(&parent)
            .map_err(|e| anyhow!("{}: cannot create folder {}: {e}", target.display(), parent.display()))?;
        let name = real.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_else(|| "out".into());
        let staging = tempfile::Builder::new()
            .prefix(&format!(".{name}."))
            .suffix(".partial")
            .tempdir_in(&parent)
            .map_err(|e| anyhow!("{}: folder {} is not writable: {e}", target.display(), parent.display()))?;
        let listed = Registered::new(staging.path());
        Ok(StagedDir { target: target.to_path_buf(), staging: Some(staging), created, _listed: listed })
    }
    /// The final folder.
    pub fn target(&self) -> &Path {
        &self.target
    }
    /// Where the file `name` is written until the commit.
    pub fn staged(&self, name: &Path) -> PathBuf {
        match &self.staging {
            Some(s) => s.path().join(name),
            None => self.target.join(name),
        }
    }
    /// Writes the file `name` into the staging folder.
    pub fn write(&self, name: &Path, bytes: &[u8]) -> Result<()> {
        let path = self.staged(name);
        std::fs::write(&path, bytes).map_err(|e| anyhow!("{}: cannot write: {e}", self.target.join(name).display()))
    }
    /// Moves the staged files into place, unless a signal arrived: a new target is the
    /// staging folder renamed; into an existing one each file goes as an [`OutputFile`](super::OutputFile)
    /// (atomically, through links, into FIFOs).
    ///
    /// # Errors
    /// [`interrupt::Interrupted`]; a file that cannot be moved (those already moved stay).
    pub fn commit(mut self) -> Result<()> {
        interrupt::check()?;
        let Some(staging) = self.staging.take() else { return Ok(()) };
        let staging = staging.keep();
        let result = self.move_into_place(&staging);
        if staging.exists() {
            let _ = std::fs::remove_dir_all(&staging);
        }
        if result.is_ok() {
            self.created.clear();
        }
        result
    }
    fn move_into_place(&self, staging: &Path) -> Result<()> {
        if std::fs::symlink_metadata(&self.target).is_err() {
            #[cfg(unix)]
            {
                use std::os::unix::fs::PermissionsExt;
                std::fs::set_permissions(staging, std::fs::Permissions::from_mode(FINISHED_DIR_MODE))
                    .with_context(|| self.target.display().to_string())?;
            }
            return std::fs::rename(staging, &self.target)
                .map_err(|e| anyhow!("{}: cannot rename into place: {e}", self.target.display()));
        }
        let mut names: Vec<PathBuf> = std::fs::read_dir(staging)
            .and_then(|entries| entries.map(|e| e.map(|e| PathBuf::from(e.file_name()))).collect())
            .map_err(|e| anyhow!("{}: cannot read {}: {e}", self.target.display(), staging.display()))?;
        names.sort();
        for name in names {
            let from = staging.join(&name);
            let bytes = std::fs::read(&from).map_err(|e| anyhow!("{}: cannot read: {e}", from.display()))?;
            write_output(&self.target.join(&name), &bytes)?;
        }
        Ok(())
    }
}

impl Drop for StagedDir {
    fn drop(&mut self) {
        drop(self.staging.take());
        for dir in &self.created {
            // Only empty folders go; one that something else filled meanwhile stays.
            let _ = std::fs::remove_dir(dir);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn staged_dir_dropped_uncommitted_leaves_nothing() {
        let dir = tempfile::tempdir().unwrap();
        let target = dir.path().join("deep").join("er").join("overlays");
        let staged = StagedDir::create(&target).unwrap();
        staged.write(Path::new("a.png"), b"png").unwrap();
        drop(staged);
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 0, "created parents removed too");
        let staged = StagedDir::create(&target).unwrap();
        staged.write(Path::new("a.png"), b"png").unwrap();
        staged.commit().unwrap();
        assert_eq!(std::fs::read(target.join("a.png")).unwrap(), b"png");
        // Into the existing folder: files replaced one by one, others kept.
        std::fs::write(target.join("keep.txt"), b"k").unwrap();
        let staged = StagedDir::create(&target).unwrap();
        staged.write(Path::new("a.png"), b"png2").unwrap();
        staged.commit().unwrap();
        assert_eq!(std::fs::read(target.join("a.png")).unwrap(), b"png2");
        assert!(target.join("keep.txt").is_file());
        assert_eq!(std::fs::read_dir(target.parent().unwrap()).unwrap().count(), 1, "no staging folder left");
    }
}
