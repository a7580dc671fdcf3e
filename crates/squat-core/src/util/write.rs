//! One-file writes: buffered, synced, stopped by an interrupt; atomic over [`Staging`].

use std::io::{BufWriter, Write};
use std::path::Path;

use super::{Staging, interrupted};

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
