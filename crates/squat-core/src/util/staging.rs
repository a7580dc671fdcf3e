//! [`Staging`]: outputs reserved first, written to temporaries, committed together.

use std::io::Write;
use std::path::{Path, PathBuf};

use super::paths::{
    Identity, MAX_NAME_BYTES, Place, identity, invalid, io_context, parent_of, path_identity,
    resolve_links, standard_stream, temp_elsewhere, temp_path, written_in_place,
};
use super::signals::{register, remove_temp, unregister};
use super::{Failure, interrupted};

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
