//! What [`Staging`](super::Staging) needs to know of a path: its temporary's name, the
//! file it names once links are followed, whether two paths name one file, and whether it
//! is written in place (a standard stream, a device, a FIFO) rather than renamed onto.

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};

static TEMP_COUNTER: AtomicU64 = AtomicU64::new(0);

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
pub(super) fn temp_elsewhere() -> PathBuf {
    let n = TEMP_COUNTER.fetch_add(1, Ordering::Relaxed);
    std::env::temp_dir().join(format!(".squat-out.{}-{n}.tmp", std::process::id()))
}

/// The folder `path` lies in (`.` for a bare name).
pub(super) fn parent_of(path: &Path) -> PathBuf {
    match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
        _ => PathBuf::from("."),
    }
}

/// Follow `path` while it is a symbolic link (at most 40 links, as the kernel does) and
/// return the path it finally names, which may not exist (a dangling link).
pub(super) fn resolve_links(path: &Path) -> std::io::Result<PathBuf> {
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
pub(super) enum Identity {
    #[cfg(unix)]
    Inode(u64, u64),
    Path(PathBuf),
}

pub(super) fn identity(path: &Path) -> Option<Identity> {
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
pub(super) fn path_identity(path: &Path) -> Option<Identity> {
    let target = resolve_links(path).ok()?;
    if let Ok(c) = target.canonicalize() {
        return Some(Identity::Path(c));
    }
    let parent = parent_of(&target).canonicalize().ok()?;
    Some(Identity::Path(parent.join(target.file_name()?)))
}

/// How a staged output reaches its destination.
#[derive(Clone, Debug, PartialEq, Eq)]
pub(super) enum Place {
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

/// An error about output `path`.
pub(super) fn io_context(path: &Path, what: &str, e: std::io::Error) -> std::io::Error {
    std::io::Error::new(e.kind(), format!("{}: {what}: {e}", path.display()))
}

pub(super) fn invalid(message: String) -> std::io::Error {
    std::io::Error::new(std::io::ErrorKind::InvalidInput, message)
}

/// Whether `path` names something that must be written in place rather than renamed onto:
/// an existing non-regular file, or anything under `/dev` or `/proc` (given or linked to:
/// `/dev/stdout` leads to whatever file standard output is, which a rename would replace).
pub(super) fn written_in_place(path: &Path, target: &Path) -> bool {
    // `metadata(path)`: the kernel follows the links, `/proc`'s own included.
    is_system(path) || is_system(target) || std::fs::metadata(path).is_ok_and(|m| !m.is_file())
}

/// Under `/dev` or `/proc`, where no output is ever created or renamed onto.
fn is_system(p: &Path) -> bool {
    p.starts_with("/dev") || p.starts_with("/proc")
}

/// The standard stream a path names by itself (`/dev/stdout`, `/dev/fd/2`,
/// `/proc/self/fd/1`): written through the process's own descriptor, where it stands.
pub(super) fn standard_stream(path: &Path) -> Option<Place> {
    let s = path.to_str()?;
    match s {
        "-" | "/dev/stdout" | "/dev/fd/1" | "/proc/self/fd/1" => Some(Place::Stdout),
        "/dev/stderr" | "/dev/fd/2" | "/proc/self/fd/2" => Some(Place::Stderr),
        _ => None,
    }
}
