//! SIGINT and SIGTERM: stop at the next frame boundary and leave no temporaries.
//!
//! [`install`] starts a thread that receives the signals. The first one is only recorded;
//! the command notices it at its next [`check`] (between frames, and before any output is
//! renamed into place), returns [`Interrupted`], and its temporaries are removed as the
//! error unwinds the run (their owners' `Drop`). A second signal while the command is
//! still busy (blocked opening a FIFO nobody reads, say) removes every registered
//! temporary from the signal thread and exits at once. Either way the exit status is
//! 128 + the signal's number (130 for SIGINT, 143 for SIGTERM), as a shell reports a
//! process the signal killed.
//!
//! A stream on standard input takes the first signal as the end of its input instead
//! ([`keep_outputs`]): the frames tracked so far are the user's data, so their outputs are
//! committed, and the exit status is the same.
//!
//! SIGHUP keeps its default action, so `nohup` still protects a run. A run started with
//! SIGINT ignored (a background job of a non-interactive shell) does react to it.

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, AtomicI32, Ordering};
use std::sync::{Mutex, MutexGuard};

/// The signal received (its number), 0 for none yet.
static RECEIVED: AtomicI32 = AtomicI32::new(0);

/// Set by [`keep_outputs`]: the signal received ends the input, it no longer fails [`check`].
static KEEP_OUTPUTS: AtomicBool = AtomicBool::new(false);

/// Temporaries (files or folders) to remove on a second signal, with a key each.
static TEMPORARIES: Mutex<Vec<(u64, PathBuf)>> = Mutex::new(Vec::new());

/// The next key of [`TEMPORARIES`].
static NEXT_KEY: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(0);

/// A run stopped by a signal; `main` turns it into exit status 128 + `signal`.
#[derive(Debug)]
pub struct Interrupted {
    /// The signal's number (2 = SIGINT, 15 = SIGTERM).
    pub signal: i32,
}

impl Interrupted {
    /// The exit status a shell gives a process killed by the signal: 128 + its number.
    pub fn exit_status(&self) -> u8 {
        u8::try_from(128 + self.signal).unwrap_or(u8::MAX)
    }

    /// The signal's name: `SIGINT`, `SIGTERM` or `signal N`.
    pub fn signal_name(&self) -> String {
        signal_name(self.signal)
    }
}

impl std::fmt::Display for Interrupted {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "interrupted by {}: stopped, partial outputs removed", signal_name(self.signal))
    }
}

impl std::error::Error for Interrupted {}

/// `SIGINT`, `SIGTERM` or `signal N`.
fn signal_name(signal: i32) -> String {
    match signal {
        2 => "SIGINT".into(),
        15 => "SIGTERM".into(),
        n => format!("signal {n}"),
    }
}

fn temporaries() -> MutexGuard<'static, Vec<(u64, PathBuf)>> {
    // A poisoned list is still a list of paths.
    TEMPORARIES.lock().unwrap_or_else(|p| p.into_inner())
}

/// Starts receiving SIGINT and SIGTERM (once per process; later calls do nothing).
///
/// Only commands that call [`check`] while they work install it: elsewhere the signals
/// keep their default action (end the process at once).
///
/// # Errors
/// The handlers cannot be registered.
#[cfg(unix)]
pub fn install() -> anyhow::Result<()> {
    use signal_hook::consts::{SIGINT, SIGTERM};
    static INSTALLED: std::sync::Once = std::sync::Once::new();
    let mut result = Ok(());
    INSTALLED.call_once(|| {
        let mut signals = match signal_hook::iterator::Signals::new([SIGINT, SIGTERM]) {
            Ok(s) => s,
            Err(e) => {
                result = Err(anyhow::anyhow!("cannot install the signal handlers: {e}"));
                return;
            }
        };
        std::thread::spawn(move || {
            for signal in signals.forever() {
                if RECEIVED.compare_exchange(0, signal, Ordering::SeqCst, Ordering::SeqCst).is_ok() {
                    continue;
                }
                // A second signal: the command did not reach a frame boundary in time.
                let first = RECEIVED.load(Ordering::SeqCst);
                remove_all_temporaries();
                let stop = Interrupted { signal: first };
                eprintln!("error: {stop} (second signal, {})", signal_name(signal));
                std::process::exit(i32::from(stop.exit_status()));
            }
        });
    });
    result
}

/// Signals are not handled on this platform: they keep their default action.
#[cfg(not(unix))]
pub fn install() -> anyhow::Result<()> {
    Ok(())
}

/// `Err(Interrupted)` once a signal has been received (and not taken by [`keep_outputs`]),
/// else `Ok(())`.
pub fn check() -> Result<(), Interrupted> {
    match RECEIVED.load(Ordering::SeqCst) {
        0 => Ok(()),
        _ if KEEP_OUTPUTS.load(Ordering::SeqCst) => Ok(()),
        signal => Err(Interrupted { signal }),
    }
}

/// Takes the signal received as the end of the input: later [`check`]s pass, so that the
/// outputs of the work done so far can be committed. A second signal still removes the
/// temporaries and exits at once.
pub fn keep_outputs() {
    KEEP_OUTPUTS.store(true, Ordering::SeqCst);
}

fn remove_all_temporaries() {
    for (_, path) in temporaries().drain(..) {
        // Not there any more (already renamed or removed) is fine.
        if path.is_dir() {
            let _ = std::fs::remove_dir_all(&path);
        } else {
            let _ = std::fs::remove_file(&path);
        }
    }
}

/// A temporary file or folder listed for removal on a second signal while it lives.
///
/// Dropping it only takes it off the list; its owner removes or renames the path itself.
#[derive(Debug)]
pub struct Registered {
    key: u64,
}

impl Registered {
    /// Lists `path`.
    pub fn new(path: &Path) -> Self {
        let key = NEXT_KEY.fetch_add(1, Ordering::Relaxed);
        temporaries().push((key, path.to_path_buf()));
        Registered { key }
    }
}

impl Drop for Registered {
    fn drop(&mut self) {
        temporaries().retain(|(k, _)| *k != self.key);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn exit_status_is_128_plus_the_signal() {
        assert_eq!(Interrupted { signal: 2 }.exit_status(), 130);
        assert_eq!(Interrupted { signal: 15 }.exit_status(), 143);
        assert!(Interrupted { signal: 15 }.to_string().contains("SIGTERM"));
    }

    #[test]
    fn registered_paths_leave_the_list_when_dropped() {
        let path = PathBuf::from("/nonexistent/registered-for-the-test");
        let reg = Registered::new(&path);
        assert!(temporaries().iter().any(|(_, p)| *p == path));
        drop(reg);
        assert!(!temporaries().iter().any(|(_, p)| *p == path));
    }
}
