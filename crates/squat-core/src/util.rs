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
pub const EXIT_STATUS_HELP: &str = "Exit status: 0 success; 2 bad input (scenario, flags, an output that cannot be written \
or that names an input or another output: nothing done, nothing written); \
1 failure after work started (an encoder failure, a full disk); \
130 interrupted (Ctrl-C, SIGTERM, SIGHUP). No output is replaced unless the whole command succeeds; \
`-` is standard output; devices and FIFOs are written in place; symbolic links are followed.";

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

/// The longest file name (in bytes) of the usual Linux file systems (`NAME_MAX`).
pub const MAX_NAME_BYTES: usize = 255;
/// How much of an output's name its temporary keeps, so that `.NAME.PID-N.tmp` stays
/// within [`MAX_NAME_BYTES`] whatever the output's name.
const TEMP_NAME_KEEP: usize = 200;

/// A unique temporary sibling of `path`: `DIR/.NAME.PID-N.tmp`, NAME cut to 200 bytes (at
/// a character boundary) so that the temporary's name fits in [`MAX_NAME_BYTES`].
pub fn temp_path(path: &Path) -> PathBuf {
    let mut name = path
        .file_name()
        .map_or_else(|| "out".into(), |n| n.to_string_lossy().into_owned());
    if name.len() > TEMP_NAME_KEEP {
        let mut cut = TEMP_NAME_KEEP;
        while !name.is_char_boundary(cut) {
            cut -= 1;
        }
        name.truncate(cut);
    }
    let n = TEMP_COUNTER.fetch_add(1, Ordering::Relaxed);
    path.with_file_name(format!(".{name}.{}-{n}.tmp", std::process::id()))
}

/// A temporary in the system's temporary folder, for an output that is written in place
/// (standard output, a device, a FIFO) rather than renamed.
fn temp_elsewhere() -> PathBuf {
    let n = TEMP_COUNTER.fetch_add(1, Ordering::Relaxed);
    std::env::temp_dir().join(format!(".squat-out.{}-{n}.tmp", std::process::id()))
}

/// The folder `path` lies in (`.` for a bare name).
fn parent_of(path: &Path) -> PathBuf {
    match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
        _ => PathBuf::from("."),
    }
}

/// Follow `path` while it is a symbolic link (at most 40 links, as the kernel does) and
/// return the path it finally names, which may not exist (a dangling link).
fn resolve_links(path: &Path) -> std::io::Result<PathBuf> {
    let mut p = path.to_path_buf();
    for _ in 0..40 {
        match std::fs::symlink_metadata(&p) {
            Ok(m) if m.file_type().is_symlink() => {
                let target = std::fs::read_link(&p)?;
                p = if target.is_absolute() {
                    target
                } else {
                    parent_of(&p).join(target)
                };
            }
            _ => return Ok(p),
        }
    }
    Err(std::io::Error::new(
        std::io::ErrorKind::InvalidInput,
        format!("{}: too many levels of symbolic links", path.display()),
    ))
}

/// What a path is, to tell whether two paths name one file: the device and inode of an
/// existing file, else the canonical folder joined with the name.
#[derive(Clone, Debug, PartialEq, Eq)]
enum Identity {
    #[cfg(unix)]
    Inode(u64, u64),
    Path(PathBuf),
}

fn identity(path: &Path) -> Option<Identity> {
    match standard_stream(path) {
        Some(Place::Stdout) => return Some(Identity::Path(PathBuf::from("-"))),
        Some(_) => return Some(Identity::Path(PathBuf::from("/dev/stderr"))),
        None => {}
    }
    #[cfg(unix)]
    if let Ok(m) = std::fs::metadata(path) {
        use std::os::unix::fs::MetadataExt;
        return Some(Identity::Inode(m.dev(), m.ino()));
    }
    path_identity(path)
}

/// `path` with its links followed and its folder made absolute: how an output that does
/// not exist yet is told apart (and matched against an input created since).
fn path_identity(path: &Path) -> Option<Identity> {
    let target = resolve_links(path).ok()?;
    if let Ok(c) = target.canonicalize() {
        return Some(Identity::Path(c));
    }
    let parent = parent_of(&target).canonicalize().ok()?;
    Some(Identity::Path(parent.join(target.file_name()?)))
}

/// How a staged output reaches its destination.
#[derive(Clone, Debug, PartialEq, Eq)]
enum Place {
    /// A temporary sibling renamed onto the destination (a regular file, a new name, a
    /// directory).
    Rename,
    /// An existing file that is not a regular one (a device, a FIFO, a terminal, a file
    /// named through `/proc` or `/dev/fd`): the temporary is copied into it, in place.
    Into(PathBuf),
    /// `-` or `/dev/stdout`: the temporary is copied to standard output.
    Stdout,
    /// `/dev/stderr`: the temporary is copied to standard error.
    Stderr,
}

#[derive(Debug)]
struct Staged {
    tmp: PathBuf,
    /// The output as given (for messages and for telling outputs apart).
    dest: PathBuf,
    /// What the renames replace: `dest` with its symbolic links followed.
    target: PathBuf,
    is_dir: bool,
    place: Place,
    identity: Option<Identity>,
}

/// Outputs of one command, written to temporary siblings and moved into place together by
/// [`Staging::commit`]; dropped uncommitted, the temporaries are removed and no destination
/// is touched. See the [module documentation](self).
///
/// Each reserved output is checked at once: its folder must exist and be writable, its
/// name fit in [`MAX_NAME_BYTES`], it must not be a directory (for a file), and it must not
/// name an input of the command ([`Staging::input`]) or another output. `-` is standard
/// output; an existing output that is not a regular file (a device, a FIFO,
/// `/dev/stdout`) is written in place at the commit, never replaced; a symbolic link is
/// followed, so the file it points to is replaced and the link kept.
#[derive(Debug, Default)]
pub struct Staging {
    items: Vec<Staged>,
    inputs: Vec<(PathBuf, Identity)>,
}

/// An error about output `path`.
fn io_context(path: &Path, what: &str, e: std::io::Error) -> std::io::Error {
    std::io::Error::new(e.kind(), format!("{}: {what}: {e}", path.display()))
}

fn invalid(message: String) -> std::io::Error {
    std::io::Error::new(std::io::ErrorKind::InvalidInput, message)
}

/// Whether `path` names something that must be written in place rather than renamed onto:
/// an existing non-regular file, or anything under `/dev` or `/proc` (given or linked to:
/// `/dev/stdout` leads to whatever file standard output is, which a rename would replace).
fn written_in_place(path: &Path, target: &Path) -> bool {
    // `metadata(path)`: the kernel follows the links, `/proc`'s own included.
    is_system(path) || is_system(target) || std::fs::metadata(path).is_ok_and(|m| !m.is_file())
}

/// Under `/dev` or `/proc`, where no output is ever created or renamed onto.
fn is_system(p: &Path) -> bool {
    p.starts_with("/dev") || p.starts_with("/proc")
}

/// The standard stream a path names by itself (`/dev/stdout`, `/dev/fd/2`,
/// `/proc/self/fd/1`): written through the process's own descriptor, where it stands.
fn standard_stream(path: &Path) -> Option<Place> {
    let s = path.to_str()?;
    match s {
        "-" | "/dev/stdout" | "/dev/fd/1" | "/proc/self/fd/1" => Some(Place::Stdout),
        "/dev/stderr" | "/dev/fd/2" | "/proc/self/fd/2" => Some(Place::Stderr),
        _ => None,
    }
}

impl Staging {
    /// Nothing staged yet.
    pub fn new() -> Self {
        Self::default()
    }

    /// Declare `path` an input of the command (a scenario, a storyboard, a CSV read): an
    /// output that names the same file, now or later, is refused. A path that does not
    /// name a file (a built-in scenario's name) is ignored; `-` (standard input) is never
    /// an output's file. Fails when an output already reserved is that file.
    pub fn input(&mut self, path: &Path) -> std::io::Result<()> {
        if path.as_os_str() == "-" || std::fs::metadata(path).is_err() {
            return Ok(());
        }
        let Some(id) = identity(path) else {
            return Ok(());
        };
        // An output reserved before it existed is known by its path only.
        let by_path = path_identity(path);
        if let Some(s) = self.items.iter().find(|s| {
            s.identity.as_ref() == Some(&id) || (s.identity.is_some() && s.identity == by_path)
        }) {
            return Err(invalid(format!(
                "{}: is both an input and an output of this command; write the output elsewhere",
                s.dest.display()
            )));
        }
        self.inputs.push((path.to_path_buf(), id));
        Ok(())
    }

    /// [`Staging::input`] for each of `paths`, as bad input (exit 2) on a clash.
    pub fn inputs<'a>(&mut self, paths: impl IntoIterator<Item = &'a Path>) -> Result<(), Failure> {
        for p in paths {
            self.input(p).map_err(Failure::bad_input)?;
        }
        Ok(())
    }

    /// [`Staging::file`] for the output of command-line flag `flag`, refused as bad input
    /// (exit 2, before any work) with the flag named.
    pub fn output(&mut self, flag: &str, dest: &Path) -> Result<PathBuf, Failure> {
        self.file(dest)
            .map_err(|e| Failure::bad_input(format!("{flag}: {e}")))
    }

    fn check_new_dest(&self, dest: &Path) -> std::io::Result<Option<Identity>> {
        let Some(name) = dest.file_name() else {
            if dest.as_os_str() == "-" {
                return Ok(identity(dest));
            }
            return Err(invalid(format!("{}: not a file name", dest.display())));
        };
        if name.len() > MAX_NAME_BYTES {
            return Err(invalid(format!(
                "{}: the file name is {} bytes long; at most {MAX_NAME_BYTES}",
                dest.display(),
                name.len()
            )));
        }
        let id = identity(dest);
        // Writing twice into a character device (`/dev/null`, a terminal) loses nothing.
        let char_device = {
            #[cfg(unix)]
            {
                use std::os::unix::fs::FileTypeExt;
                std::fs::metadata(dest).is_ok_and(|m| m.file_type().is_char_device())
            }
            #[cfg(not(unix))]
            {
                false
            }
        };
        if let Some(id) = &id {
            if let Some(s) = self
                .items
                .iter()
                .find(|s| s.identity.as_ref() == Some(id) || s.dest == dest)
                .filter(|_| !char_device)
            {
                return Err(invalid(format!(
                    "{}: given as two outputs of one command{}",
                    dest.display(),
                    if s.dest == dest {
                        String::new()
                    } else {
                        format!(" (also as {})", s.dest.display())
                    }
                )));
            }
            if let Some((input, _)) = self.inputs.iter().find(|(_, i)| i == id) {
                return Err(invalid(format!(
                    "{}: is also an input of this command ({}); write the output elsewhere",
                    dest.display(),
                    input.display()
                )));
            }
        }
        Ok(id)
    }

    /// Reserve file output `dest`: creates its temporary (empty) now and returns its path,
    /// to be written in full before [`Staging::commit`]. Fails at once when the folder does
    /// not exist or is not writable, the name is too long, `dest` is a directory, or it is
    /// an input or another output of the command (see [`Staging`]). `-` is standard output.
    pub fn file(&mut self, dest: &Path) -> std::io::Result<PathBuf> {
        let identity = self.check_new_dest(dest)?;
        let (target, place) = if let Some(stream) = standard_stream(dest) {
            (dest.to_path_buf(), stream)
        } else {
            let target = resolve_links(dest)?;
            if dest.is_dir() {
                return Err(std::io::Error::new(
                    std::io::ErrorKind::IsADirectory,
                    format!("{}: is a directory", dest.display()),
                ));
            }
            if written_in_place(dest, &target) {
                // Fail now, not after the work, when it cannot be opened for writing. (A
                // FIFO would block until a reader comes: it is opened at the commit only.)
                let is_fifo = {
                    #[cfg(unix)]
                    {
                        use std::os::unix::fs::FileTypeExt;
                        std::fs::metadata(dest).is_ok_and(|m| m.file_type().is_fifo())
                    }
                    #[cfg(not(unix))]
                    {
                        false
                    }
                };
                if std::fs::metadata(dest).is_err() {
                    return Err(invalid(format!(
                        "{}: no such file; outputs are not created under /dev or /proc",
                        dest.display()
                    )));
                }
                if !is_fifo {
                    std::fs::OpenOptions::new()
                        .write(true)
                        .open(dest)
                        .map_err(|e| io_context(dest, "cannot write", e))?;
                }
                (target, Place::Into(dest.to_path_buf()))
            } else {
                (target, Place::Rename)
            }
        };
        let tmp = match place {
            Place::Rename => temp_path(&target),
            _ => temp_elsewhere(),
        };
        std::fs::File::create(&tmp).map_err(|e| {
            let shown = if place == Place::Rename {
                parent_of(&target)
            } else {
                tmp.clone()
            };
            io_context(dest, &format!("cannot write in {}", shown.display()), e)
        })?;
        register(&tmp, false);
        self.items.push(Staged {
            tmp: tmp.clone(),
            dest: dest.to_path_buf(),
            target,
            is_dir: false,
            place,
            identity,
        });
        Ok(tmp)
    }

    /// Reserve directory output `dest` (it must not exist, or be an empty directory):
    /// creates its temporary sibling directory now and returns its path.
    pub fn dir(&mut self, dest: &Path) -> std::io::Result<PathBuf> {
        if dest.as_os_str() == "-" {
            return Err(invalid(
                "-: a folder of frames cannot go to standard output".to_string(),
            ));
        }
        let identity = self.check_new_dest(dest)?;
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
        let target = resolve_links(dest)?;
        let tmp = temp_path(&target);
        std::fs::create_dir(&tmp).map_err(|e| io_context(&parent_of(dest), "cannot write", e))?;
        register(&tmp, true);
        self.items.push(Staged {
            tmp: tmp.clone(),
            dest: dest.to_path_buf(),
            target,
            is_dir: true,
            place: Place::Rename,
            identity,
        });
        Ok(tmp)
    }

    /// Move every staged output into place. Checks for an interrupt first (an interrupted
    /// command commits nothing). The renames run last, one after the other; each is atomic.
    /// Outputs written in place (standard output, devices, FIFOs) are copied after them.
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
        // Renames first (each atomic), then the copies into files that cannot be renamed
        // onto.
        self.items.sort_by_key(|s| s.place != Place::Rename);
        while !self.items.is_empty() {
            let s = &self.items[0];
            match &s.place {
                Place::Rename => {
                    if s.is_dir && s.target.is_dir() {
                        // Checked empty when reserved; `remove_dir` refuses if something
                        // appeared.
                        std::fs::remove_dir(&s.target)
                            .map_err(|e| io_context(&s.dest, "cannot replace", e))?;
                    }
                    std::fs::rename(&s.tmp, &s.target)
                        .map_err(|e| io_context(&s.dest, "cannot move the output into place", e))?;
                }
                Place::Into(path) => {
                    copy_into(&s.tmp, || {
                        std::fs::OpenOptions::new().write(true).open(path)
                    })
                    .map_err(|e| io_context(&s.dest, "cannot write", e))?;
                    remove_temp(&s.tmp, false);
                }
                Place::Stdout => {
                    copy_into(&s.tmp, || Ok(std::io::stdout().lock()))
                        .map_err(|e| io_context(&s.dest, "cannot write to standard output", e))?;
                    remove_temp(&s.tmp, false);
                }
                Place::Stderr => {
                    copy_into(&s.tmp, || Ok(std::io::stderr().lock()))
                        .map_err(|e| io_context(&s.dest, "cannot write to standard error", e))?;
                    remove_temp(&s.tmp, false);
                }
            }
            unregister(&s.tmp);
            self.items.remove(0);
        }
        Ok(())
    }
}

/// Copy the temporary `tmp` into the writer `open` gives, and flush it.
fn copy_into<W: Write>(
    tmp: &Path,
    open: impl FnOnce() -> std::io::Result<W>,
) -> std::io::Result<()> {
    let mut from = std::fs::File::open(tmp)?;
    let mut to = open()?;
    std::io::copy(&mut from, &mut to)?;
    to.flush()
}

impl Drop for Staging {
    fn drop(&mut self) {
        for s in &self.items {
            remove_temp(&s.tmp, s.is_dir);
            unregister(&s.tmp);
        }
    }
}

/// Read input file `path` whole, once, refused past `max_bytes`: a regular file's size is
/// checked before anything is read; anything else (a FIFO, `<(…)`, `/dev/zero`) is read
/// up to `max_bytes` + 1 bytes and refused past `max_bytes`, so memory never exceeds the
/// limit. Errors name the path and the limit.
pub fn read_input(path: &Path, max_bytes: u64) -> Result<Vec<u8>, String> {
    use std::io::Read;
    let shown = path.display();
    let file = std::fs::File::open(path).map_err(|e| format!("{shown}: {e}"))?;
    let meta = file.metadata().map_err(|e| format!("{shown}: {e}"))?;
    if meta.is_dir() {
        return Err(format!("{shown}: is a directory"));
    }
    let too_big = |n: u64| format!("{shown}: {n} bytes; at most {max_bytes} are read");
    if meta.is_file() && meta.len() > max_bytes {
        return Err(too_big(meta.len()));
    }
    let mut bytes = Vec::new();
    file.take(max_bytes.saturating_add(1))
        .read_to_end(&mut bytes)
        .map_err(|e| format!("{shown}: {e}"))?;
    if bytes.len() as u64 > max_bytes {
        return Err(format!(
            "{shown}: more than {max_bytes} bytes; at most {max_bytes} are read"
        ));
    }
    Ok(bytes)
}

/// Refuse a scenario-like input that exists but is not a regular file or a directory (a
/// FIFO, a device, `<(…)`): such files are read by size-checked loaders more than once
/// or without a bound, so they are refused with a clear message instead. A path that
/// does not exist passes (a built-in scenario's name; the loader reports a missing file).
pub fn check_regular_input(what: &str, path: &Path) -> Result<(), Failure> {
    match std::fs::metadata(path) {
        Ok(m) if !m.is_file() && !m.is_dir() => Err(Failure::bad_input(format!(
            "{}: not a regular file (a FIFO, a device or a pipe such as <(…)); give the {what} as a file",
            path.display()
        ))),
        _ => Ok(()),
    }
}

/// [`read_input`] as UTF-8 text.
pub fn read_input_to_string(path: &Path, max_bytes: u64) -> Result<String, String> {
    String::from_utf8(read_input(path, max_bytes)?)
        .map_err(|_| format!("{}: not UTF-8 text", path.display()))
}

/// Create `path` and fill it with `write` through a buffer, then flush and sync it. The
/// writing stops with an error at an interrupt (within a buffer of 64 KiB), so a long
/// output does not delay exit status 130; see [`write_file_even_if_interrupted`].
pub fn write_file(
    path: &Path,
    write: impl FnOnce(&mut dyn Write) -> std::io::Result<()>,
) -> std::io::Result<()> {
    write_file_with(path, true, write)
}

/// [`write_file`] that goes on after an interrupt: for the outputs a command writes on
/// purpose once interrupted (a sweep's finished flights, a tuning's best values so far).
pub fn write_file_even_if_interrupted(
    path: &Path,
    write: impl FnOnce(&mut dyn Write) -> std::io::Result<()>,
) -> std::io::Result<()> {
    write_file_with(path, false, write)
}

fn write_file_with(
    path: &Path,
    stop_on_interrupt: bool,
    write: impl FnOnce(&mut dyn Write) -> std::io::Result<()>,
) -> std::io::Result<()> {
    let file = StopOnInterrupt {
        inner: std::fs::File::create(path)?,
        active: stop_on_interrupt,
    };
    let mut w = BufWriter::with_capacity(64 << 10, file);
    write(&mut w)?;
    w.flush()?;
    w.into_inner().map_err(|e| e.into_error())?.inner.sync_all()
}

/// A writer that fails once a signal arrived (when `active`).
struct StopOnInterrupt<W> {
    inner: W,
    active: bool,
}

impl<W: Write> Write for StopOnInterrupt<W> {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        if self.active && interrupted() {
            // Not `ErrorKind::Interrupted`: `write_all` would retry it for ever.
            return Err(std::io::Error::other("interrupted; no output written"));
        }
        self.inner.write(buf)
    }

    fn flush(&mut self) -> std::io::Result<()> {
        self.inner.flush()
    }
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
    fn outputs_equal_to_an_input_or_to_each_other_are_refused() {
        let d = scratch("same");
        let input = d.join("s.toml");
        std::fs::write(&input, b"in").unwrap();
        let mut st = Staging::new();
        st.input(&input).unwrap();
        st.input(Path::new("no-such-builtin-name")).unwrap();
        let e = st.file(&d.join("./s.toml")).unwrap_err().to_string();
        assert!(e.contains("also an input"), "{e}");
        let a = d.join("a.csv");
        st.file(&a).unwrap();
        let e = st.file(&d.join(".").join("a.csv")).unwrap_err().to_string();
        assert!(e.contains("two outputs"), "{e}");
        assert!(st.file(Path::new("-")).is_ok());
        assert!(st.file(Path::new("-")).is_err(), "standard output twice");
        // An input declared after the output it equals.
        std::fs::write(&a, b"old").unwrap();
        assert!(st.input(&a).is_err());
        drop(st);
        assert_eq!(std::fs::read(&input).unwrap(), b"in");
        assert_eq!(std::fs::read(&a).unwrap(), b"old");
        std::fs::remove_dir_all(&d).unwrap();
    }

    #[cfg(unix)]
    #[test]
    fn symlinks_are_followed_and_special_files_written_in_place() {
        let d = scratch("links");
        let target = d.join("real.csv");
        std::fs::write(&target, b"old").unwrap();
        let link = d.join("link.csv");
        std::os::unix::fs::symlink("real.csv", &link).unwrap();
        write_atomic(&link, |w| w.write_all(b"new")).unwrap();
        assert!(
            std::fs::symlink_metadata(&link)
                .unwrap()
                .file_type()
                .is_symlink(),
            "the link was replaced"
        );
        assert_eq!(std::fs::read(&target).unwrap(), b"new");
        // A dangling link creates the file it names.
        let dangling = d.join("dangling.csv");
        std::os::unix::fs::symlink("made.csv", &dangling).unwrap();
        write_atomic(&dangling, |w| w.write_all(b"made")).unwrap();
        assert_eq!(std::fs::read(d.join("made.csv")).unwrap(), b"made");
        // A device is written in place: /dev/null stays a device, twice over.
        let mut st = Staging::new();
        let t1 = st.file(Path::new("/dev/null")).unwrap();
        let t2 = st.file(Path::new("/dev/null")).unwrap();
        assert!(!t1.starts_with("/dev") && !t2.starts_with("/dev"));
        std::fs::write(&t1, b"x").unwrap();
        st.commit().unwrap();
        use std::os::unix::fs::FileTypeExt;
        assert!(
            std::fs::metadata("/dev/null")
                .unwrap()
                .file_type()
                .is_char_device()
        );
        assert!(!t1.exists() && !t2.exists(), "a temporary was left");
        std::fs::remove_dir_all(&d).unwrap();
    }

    #[test]
    fn long_names_get_temporaries_that_fit_and_too_long_ones_are_refused() {
        let d = scratch("long");
        let name = format!("{}.csv", "é".repeat(123)); // 250 bytes
        assert_eq!(name.len(), 250);
        write_atomic(&d.join(&name), |w| w.write_all(b"ok")).unwrap();
        assert_eq!(std::fs::read(d.join(&name)).unwrap(), b"ok");
        let tmp = temp_path(&d.join(&name));
        assert!(tmp.file_name().unwrap().len() <= MAX_NAME_BYTES);
        let e = Staging::new()
            .file(&d.join("x".repeat(256)))
            .unwrap_err()
            .to_string();
        assert!(e.contains("256 bytes"), "{e}");
        std::fs::remove_dir_all(&d).unwrap();
    }

    #[cfg(unix)]
    #[test]
    fn inputs_are_read_once_within_their_limit_whatever_they_are() {
        let d = scratch("read");
        let f = d.join("f.txt");
        std::fs::write(&f, b"12345").unwrap();
        assert_eq!(read_input(&f, 5).unwrap(), b"12345");
        assert!(read_input(&f, 4).unwrap_err().contains("5 bytes"));
        // An endless device is read up to the limit only, then refused.
        let e = read_input(Path::new("/dev/zero"), 1 << 20).unwrap_err();
        assert!(e.contains("more than 1048576 bytes"), "{e}");
        assert_eq!(read_input(Path::new("/dev/null"), 10).unwrap(), b"");
        assert!(read_input(&d, 10).unwrap_err().contains("directory"));
        assert!(read_input_to_string(&f, 10).unwrap() == "12345");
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
