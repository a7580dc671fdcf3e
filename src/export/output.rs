//! Atomic output: everything is written to a temporary path next to the destination and
//! renamed into place only when complete. Dropping an uncommitted [`PendingOutput`] (on
//! any error, or after Ctrl-C) deletes the temporary file or directory.

use std::path::{Path, PathBuf};
use std::sync::Once;
use std::sync::atomic::{AtomicBool, Ordering};

use anyhow::{Context, Result, bail};

static INTERRUPTED: AtomicBool = AtomicBool::new(false);
static HANDLER: Once = Once::new();

/// Install the Ctrl-C handler (once per process). After Ctrl-C, [`interrupted`] is true
/// and the frame loop stops at the next frame; its pending output is then deleted.
pub fn install_ctrlc_handler() {
    HANDLER.call_once(|| {
        // A second handler (set by a host) is not an error worth failing an export for.
        let _ = ctrlc::set_handler(|| INTERRUPTED.store(true, Ordering::SeqCst));
    });
}

/// Whether Ctrl-C was pressed since the handler was installed.
pub fn interrupted() -> bool {
    INTERRUPTED.load(Ordering::SeqCst)
}

/// Fail with "interrupted" if Ctrl-C was pressed.
pub fn check_interrupted() -> Result<()> {
    if interrupted() {
        bail!("interrupted (Ctrl-C); no output written");
    }
    Ok(())
}

/// A file or directory being written at a temporary path.
#[derive(Debug)]
pub struct PendingOutput {
    tmp: PathBuf,
    dest: PathBuf,
    is_dir: bool,
    committed: bool,
}

impl PendingOutput {
    /// Reserve a temporary file next to `dest`, creating it empty (this checks that the
    /// directory exists and is writable before any rendering happens).
    pub fn file(dest: &Path) -> Result<Self> {
        let tmp = tmp_path(dest)?;
        std::fs::File::create(&tmp)
            .with_context(|| format!("cannot write to {}", parent_of(dest).display()))?;
        Ok(Self {
            tmp,
            dest: dest.to_path_buf(),
            is_dir: false,
            committed: false,
        })
    }

    /// Reserve a temporary directory next to `dest` for numbered frames. `dest` must not
    /// exist or be an empty directory.
    pub fn dir(dest: &Path) -> Result<Self> {
        if dest.exists() {
            if !dest.is_dir() {
                bail!("{} exists and is not a directory", dest.display());
            }
            if std::fs::read_dir(dest)
                .with_context(|| format!("cannot read {}", dest.display()))?
                .next()
                .is_some()
            {
                bail!(
                    "output directory {} exists and is not empty",
                    dest.display()
                );
            }
        }
        let tmp = tmp_path(dest)?;
        std::fs::create_dir(&tmp)
            .with_context(|| format!("cannot write to {}", parent_of(dest).display()))?;
        Ok(Self {
            tmp,
            dest: dest.to_path_buf(),
            is_dir: true,
            committed: false,
        })
    }

    /// The temporary path to write to.
    pub fn path(&self) -> &Path {
        &self.tmp
    }

    /// Move the finished output into place.
    pub fn commit(mut self) -> Result<()> {
        if self.is_dir && self.dest.is_dir() {
            // Checked empty when reserved; `remove_dir` refuses if something appeared since.
            std::fs::remove_dir(&self.dest)
                .with_context(|| format!("cannot replace {}", self.dest.display()))?;
        }
        std::fs::rename(&self.tmp, &self.dest)
            .with_context(|| format!("cannot move the output into {}", self.dest.display()))?;
        self.committed = true;
        Ok(())
    }
}

impl Drop for PendingOutput {
    fn drop(&mut self) {
        if !self.committed {
            let _ = if self.is_dir {
                std::fs::remove_dir_all(&self.tmp)
            } else {
                std::fs::remove_file(&self.tmp)
            };
        }
    }
}

fn parent_of(dest: &Path) -> PathBuf {
    match dest.parent() {
        Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
        _ => PathBuf::from("."),
    }
}

/// `DIR/.NAME.tmp-PID` next to `dest`.
fn tmp_path(dest: &Path) -> Result<PathBuf> {
    let name = dest
        .file_name()
        .with_context(|| format!("{} has no file name", dest.display()))?
        .to_string_lossy()
        .into_owned();
    Ok(parent_of(dest).join(format!(".{name}.tmp-{}", std::process::id())))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn uncommitted_output_is_removed_and_committed_one_moves() {
        let dir = std::env::temp_dir().join(format!("squat-output-test-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let dest = dir.join("a.bin");
        {
            let p = PendingOutput::file(&dest).unwrap();
            std::fs::write(p.path(), b"half").unwrap();
        }
        assert_eq!(std::fs::read_dir(&dir).unwrap().count(), 0);
        let p = PendingOutput::file(&dest).unwrap();
        std::fs::write(p.path(), b"whole").unwrap();
        p.commit().unwrap();
        assert_eq!(std::fs::read(&dest).unwrap(), b"whole");
        assert!(PendingOutput::file(&dir.join("missing").join("x.png")).is_err());
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
