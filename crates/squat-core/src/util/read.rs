//! Bounded reads of input files: read once, refused past a size limit whatever they are.

use std::path::Path;

use super::Failure;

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
