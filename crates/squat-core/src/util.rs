//! Small helpers shared by the hosts: outputs staged so that nothing is replaced unless a
//! whole command succeeds ([`Staging`], [`write_atomic`]), interrupts (Ctrl-C, SIGTERM,
//! SIGHUP) that leave no temporary behind, and the failure kinds of the command line with
//! their exit statuses ([`Failure`]).
//!
//! A command that writes files reserves every output first ([`Staging::file`],
//! [`Staging::dir`]: a temporary sibling is created at once, so an unwritable destination
//! fails before any work), writes to the temporaries, and calls [`Staging::commit`] at the
//! very end, which renames them all into place. Dropping an uncommitted [`Staging`] (an
//! error, an interrupt) removes its temporaries; an interrupt that the command does not
//! notice within [`INTERRUPT_GRACE`] removes them from the signal thread and exits 130.

use std::fmt;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Mutex, Once};
use std::time::Duration;

/// Exit status for bad input (a scenario, a flag): nothing was done, nothing written.
pub const EXIT_BAD_INPUT: u8 = 2;
/// Exit status for a failure after work started (an unwritable output, an encoder).
pub const EXIT_FAILED: u8 = 1;
/// Exit status after Ctrl-C, SIGTERM or SIGHUP (128 + SIGINT).
pub const EXIT_INTERRUPTED: u8 = 130;

/// The exit statuses, for `--help`.
pub const EXIT_STATUS_HELP: &str = "Exit status: 0 success; 2 bad input (scenario, flags: nothing done, nothing written); \
1 failure after work started (an unwritable output, an encoder failure); \
130 interrupted (Ctrl-C, SIGTERM, SIGHUP). No output is replaced unless the whole command succeeds.";

/// What kind of failure ended a command.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum FailureKind {
    /// The input was refused before any work: exit 2.
    BadInput,
    /// Something failed after work started: exit 1.
    Failed,
    /// Ctrl-C, SIGTERM or SIGHUP: exit 130.
    Interrupted,
}

impl FailureKind {
    /// The process exit status.
    pub fn exit_code(self) -> u8 {
        match self {
            FailureKind::BadInput => EXIT_BAD_INPUT,
            FailureKind::Failed => EXIT_FAILED,
            FailureKind::Interrupted => EXIT_INTERRUPTED,
        }
    }
}

/// A command's failure: its kind (hence its exit status) and the message.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Failure {
    /// Kind.
    pub kind: FailureKind,
    /// What went wrong.
    pub message: String,
}

impl fmt::Display for Failure {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.message)
    }
}

impl std::error::Error for Failure {}

impl Failure {
    /// Bad input (exit 2).
    pub fn bad_input(message: impl fmt::Display) -> Self {
        Self {
            kind: FailureKind::BadInput,
            message: message.to_string(),
        }
    }

    /// Failure after work started (exit 1).
    pub fn failed(message: impl fmt::Display) -> Self {
        Self {
            kind: FailureKind::Failed,
            message: message.to_string(),
        }
    }

    /// Interrupted (exit 130).
    pub fn interrupted() -> Self {
        Self {
            kind: FailureKind::Interrupted,
            message: "interrupted; no output written".into(),
        }
    }

    /// The kind of an `anyhow` error: the first [`Failure`] in its chain, else `default`.
    /// An interrupt always wins (whatever failed after it was caused by it).
    pub fn kind_of(e: &anyhow::Error, default: FailureKind) -> FailureKind {
        if interrupted() {
            return FailureKind::Interrupted;
        }
        e.chain()
            .find_map(|c| c.downcast_ref::<Failure>())
            .map_or(default, |f| f.kind)
    }
}

/// A plain message is bad input (exit 2): what the command line reported before failures
/// had kinds, so a host that still returns `Result<_, String>` keeps its exit status.
impl From<String> for Failure {
    fn from(message: String) -> Self {
        Self::bad_input(message)
    }
}

/// Fail with [`Failure::interrupted`] once a signal has arrived.
pub fn check_interrupted() -> Result<(), Failure> {
    if interrupted() {
        Err(Failure::interrupted())
    } else {
        Ok(())
    }
}

static INTERRUPTED: AtomicBool = AtomicBool::new(false);
static HANDLER: Once = Once::new();
/// Temporaries alive now, removed by the signal thread if the command does not stop itself.
static LIVE_TEMPS: Mutex<Vec<(PathBuf, bool)>> = Mutex::new(Vec::new());
static TEMP_COUNTER: AtomicU64 = AtomicU64::new(0);

/// How long after a signal the command may take to stop by itself (its loops poll
/// [`interrupted`]) before the signal thread removes the temporaries and exits 130.
pub const INTERRUPT_GRACE: Duration = Duration::from_secs(3);

/// Install the handler of SIGINT (Ctrl-C), SIGTERM and SIGHUP, once per process. A signal
/// sets [`interrupted`]; the command's loops see it, stop and drop their [`Staging`], and
/// `main` exits 130. If the command has not exited [`INTERRUPT_GRACE`] later, or at a
/// second signal, the signal thread removes every live temporary and exits 130 itself.
pub fn install_interrupt_handler() {
    HANDLER.call_once(|| {
        // A handler already set by a host (eframe does not) is not worth failing over.
        let _ = ctrlc::set_handler(|| {
            if INTERRUPTED.swap(true, Ordering::SeqCst) {
                remove_live_temps();
                std::process::exit(i32::from(EXIT_INTERRUPTED));
            }
            std::thread::spawn(|| {
                std::thread::sleep(INTERRUPT_GRACE);
                remove_live_temps();
                std::process::exit(i32::from(EXIT_INTERRUPTED));
            });
        });
    });
}

/// Whether Ctrl-C, SIGTERM or SIGHUP arrived since [`install_interrupt_handler`].
pub fn interrupted() -> bool {
    INTERRUPTED.load(Ordering::SeqCst)
}

fn remove_live_temps() {
    let temps = LIVE_TEMPS.lock().map(|t| t.clone()).unwrap_or_default();
    for (path, is_dir) in temps {
        remove_temp(&path, is_dir);
    }
}

fn remove_temp(path: &Path, is_dir: bool) {
    let _ = if is_dir {
        std::fs::remove_dir_all(path)
    } else {
        std::fs::remove_file(path)
    };
}

fn register(path: &Path, is_dir: bool) {
    if let Ok(mut t) = LIVE_TEMPS.lock() {
        t.push((path.to_path_buf(), is_dir));
    }
}

fn unregister(path: &Path) {
    if let Ok(mut t) = LIVE_TEMPS.lock() {
        t.retain(|(p, _)| p != path);
    }
}

/// A unique temporary sibling of `path`: `DIR/.NAME.PID-N.tmp`.
pub fn temp_path(path: &Path) -> PathBuf {
    let name = path
        .file_name()
        .map_or_else(|| "out".into(), |n| n.to_string_lossy().into_owned());
    let n = TEMP_COUNTER.fetch_add(1, Ordering::Relaxed);
    path.with_file_name(format!(".{name}.{}-{n}.tmp", std::process::id()))
}

/// The folder `path` lies in (`.` for a bare name).
fn parent_of(path: &Path) -> PathBuf {
    match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
        _ => PathBuf::from("."),
    }
}

#[derive(Debug)]
struct Staged {
    tmp: PathBuf,
    dest: PathBuf,
    is_dir: bool,
}

/// Outputs of one command, written to temporary siblings and moved into place together by
/// [`Staging::commit`]; dropped uncommitted, the temporaries are removed and no destination
/// is touched. See the [module documentation](self).
#[derive(Debug, Default)]
pub struct Staging {
    items: Vec<Staged>,
}

/// An error about output `path`.
fn io_context(path: &Path, what: &str, e: std::io::Error) -> std::io::Error {
    std::io::Error::new(e.kind(), format!("{}: {what}: {e}", path.display()))
}

impl Staging {
    /// Nothing staged yet.
    pub fn new() -> Self {
        Self::default()
    }

    fn check_new_dest(&self, dest: &Path) -> std::io::Result<()> {
        if dest.file_name().is_none() {
            return Err(std::io::Error::new(
                std::io::ErrorKind::InvalidInput,
                format!("{}: not a file name", dest.display()),
            ));
        }
        let same = |a: &Path| {
            a == dest
                || (a.canonicalize().ok().is_some()
                    && a.canonicalize().ok() == dest.canonicalize().ok())
        };
        if self.items.iter().any(|s| same(&s.dest)) {
            return Err(std::io::Error::new(
                std::io::ErrorKind::InvalidInput,
                format!("{}: given as two outputs of one command", dest.display()),
            ));
        }
        Ok(())
    }

    /// Reserve file output `dest`: creates its temporary sibling (empty) now and returns
    /// its path, to be written in full before [`Staging::commit`]. Fails at once when the
    /// folder does not exist or is not writable, or `dest` is a directory.
    pub fn file(&mut self, dest: &Path) -> std::io::Result<PathBuf> {
        self.check_new_dest(dest)?;
        if dest.is_dir() {
            return Err(std::io::Error::new(
                std::io::ErrorKind::IsADirectory,
                format!("{}: is a directory", dest.display()),
            ));
        }
        let tmp = temp_path(dest);
        std::fs::File::create(&tmp).map_err(|e| io_context(&parent_of(dest), "cannot write", e))?;
        register(&tmp, false);
        self.items.push(Staged {
            tmp: tmp.clone(),
            dest: dest.to_path_buf(),
            is_dir: false,
        });
        Ok(tmp)
    }

    /// Reserve directory output `dest` (it must not exist, or be an empty directory):
    /// creates its temporary sibling directory now and returns its path.
    pub fn dir(&mut self, dest: &Path) -> std::io::Result<PathBuf> {
        self.check_new_dest(dest)?;
        if dest.exists() {
            if !dest.is_dir() {
                return Err(std::io::Error::new(
                    std::io::ErrorKind::AlreadyExists,
                    format!("{}: exists and is not a directory", dest.display()),
                ));
            }
            let mut entries =
                std::fs::read_dir(dest).map_err(|e| io_context(dest, "cannot read", e))?;
            if entries.next().is_some() {
                return Err(std::io::Error::new(
                    std::io::ErrorKind::DirectoryNotEmpty,
                    format!(
                        "{}: output directory exists and is not empty",
                        dest.display()
                    ),
                ));
            }
        }
        let tmp = temp_path(dest);
        std::fs::create_dir(&tmp).map_err(|e| io_context(&parent_of(dest), "cannot write", e))?;
        register(&tmp, true);
        self.items.push(Staged {
            tmp: tmp.clone(),
            dest: dest.to_path_buf(),
            is_dir: true,
        });
        Ok(tmp)
    }

    /// Move every staged output into place. Checks for an interrupt first (an interrupted
    /// command commits nothing). The renames run last, one after the other; each is atomic.
    pub fn commit(self) -> std::io::Result<()> {
        if interrupted() {
            return Err(std::io::Error::new(
                std::io::ErrorKind::Interrupted,
                "interrupted; no output written",
            ));
        }
        self.commit_even_if_interrupted()
    }

    /// [`Staging::commit`] without the interrupt check, for the outputs a command writes on
    /// purpose after an interrupt (a sweep's finished flights).
    pub fn commit_even_if_interrupted(mut self) -> std::io::Result<()> {
        while !self.items.is_empty() {
            let s = &self.items[0];
            if s.is_dir && s.dest.is_dir() {
                // Checked empty when reserved; `remove_dir` refuses if something appeared.
                std::fs::remove_dir(&s.dest)
                    .map_err(|e| io_context(&s.dest, "cannot replace", e))?;
            }
            std::fs::rename(&s.tmp, &s.dest)
                .map_err(|e| io_context(&s.dest, "cannot move the output into place", e))?;
            unregister(&s.tmp);
            self.items.remove(0);
        }
        Ok(())
    }
}

impl Drop for Staging {
    fn drop(&mut self) {
        for s in &self.items {
            remove_temp(&s.tmp, s.is_dir);
            unregister(&s.tmp);
        }
    }
}

/// Create `path` and fill it with `write` through a buffer, then flush and sync it.
pub fn write_file(
    path: &Path,
    write: impl FnOnce(&mut dyn Write) -> std::io::Result<()>,
) -> std::io::Result<()> {
    let file = std::fs::File::create(path)?;
    let mut w = BufWriter::new(file);
    write(&mut w)?;
    w.flush()?;
    w.into_inner().map_err(|e| e.into_error())?.sync_all()
}

/// Write a file atomically: `write` fills a temporary sibling, which is renamed onto `path`
/// only when everything succeeded. On error the temporary is removed and `path` untouched.
pub fn write_atomic(
    path: &Path,
    write: impl FnOnce(&mut dyn Write) -> std::io::Result<()>,
) -> std::io::Result<()> {
    let mut staging = Staging::new();
    let tmp = staging.file(path)?;
    write_file(&tmp, write)?;
    staging.commit()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn scratch(name: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("squat-util-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).unwrap();
        d
    }

    #[test]
    fn nothing_is_replaced_unless_every_output_commits() {
        let d = scratch("staging");
        let keep = d.join("keep.csv");
        std::fs::write(&keep, b"old").unwrap();
        {
            let mut st = Staging::new();
            let t = st.file(&keep).unwrap();
            std::fs::write(&t, b"new").unwrap();
            // The second output cannot be reserved: the command fails, the first is kept.
            assert!(st.file(&d.join("no/such/dir/x.json")).is_err());
        }
        assert_eq!(std::fs::read(&keep).unwrap(), b"old");
        assert_eq!(
            std::fs::read_dir(&d).unwrap().count(),
            1,
            "a temporary was left"
        );
        let mut st = Staging::new();
        let a = st.file(&keep).unwrap();
        let frames = st.dir(&d.join("frames")).unwrap();
        std::fs::write(&a, b"new").unwrap();
        std::fs::write(frames.join("f0.png"), b"x").unwrap();
        assert!(st.file(&keep).is_err(), "the same destination twice");
        assert!(!d.join("frames").exists());
        st.commit().unwrap();
        assert_eq!(std::fs::read(&keep).unwrap(), b"new");
        assert!(d.join("frames/f0.png").is_file());
        assert!(
            LIVE_TEMPS
                .lock()
                .unwrap()
                .iter()
                .all(|(p, _)| !p.starts_with(&d))
        );
        std::fs::remove_dir_all(&d).unwrap();
    }

    #[test]
    fn refuses_directories_and_nonempty_frame_folders() {
        let d = scratch("dirs");
        assert!(Staging::new().file(&d).is_err());
        std::fs::write(d.join("x"), b"").unwrap();
        assert!(Staging::new().dir(&d).is_err());
        assert!(Staging::new().dir(&d.join("x")).is_err());
        write_atomic(&d.join("y"), |w| w.write_all(b"yes")).unwrap();
        assert_eq!(std::fs::read(d.join("y")).unwrap(), b"yes");
        let e = write_atomic(&d.join("y"), |_| Err(std::io::Error::other("boom")));
        assert!(e.is_err());
        assert_eq!(std::fs::read(d.join("y")).unwrap(), b"yes");
        assert_eq!(std::fs::read_dir(&d).unwrap().count(), 2);
        std::fs::remove_dir_all(&d).unwrap();
    }

    #[test]
    fn failure_kinds_map_to_exit_codes() {
        assert_eq!(FailureKind::BadInput.exit_code(), 2);
        assert_eq!(FailureKind::Failed.exit_code(), 1);
        assert_eq!(FailureKind::Interrupted.exit_code(), 130);
        let e = anyhow::Error::new(Failure::bad_input("x")).context("loading");
        assert_eq!(
            Failure::kind_of(&e, FailureKind::Failed),
            FailureKind::BadInput
        );
        let e = anyhow::anyhow!("plain");
        assert_eq!(
            Failure::kind_of(&e, FailureKind::Failed),
            FailureKind::Failed
        );
    }
}
