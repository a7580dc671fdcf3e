//! SIGINT (Ctrl-C), SIGTERM and SIGHUP: the flag the commands' loops poll, and the live
//! temporaries the signal thread removes if a command does not stop within the grace.

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Mutex, Once};
use std::time::Duration;

use super::EXIT_INTERRUPTED;

static INTERRUPTED: AtomicBool = AtomicBool::new(false);
static HANDLER: Once = Once::new();
/// Temporaries alive now, removed by the signal thread if the command does not stop itself.
pub(super) static LIVE_TEMPS: Mutex<Vec<(PathBuf, bool)>> = Mutex::new(Vec::new());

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

pub(super) fn remove_temp(path: &Path, is_dir: bool) {
    let _ = if is_dir {
        std::fs::remove_dir_all(path)
    } else {
        std::fs::remove_file(path)
    };
}

pub(super) fn register(path: &Path, is_dir: bool) {
    if let Ok(mut t) = LIVE_TEMPS.lock() {
        t.push((path.to_path_buf(), is_dir));
    }
}

pub(super) fn unregister(path: &Path) {
    if let Ok(mut t) = LIVE_TEMPS.lock() {
        t.retain(|(p, _)| p != path);
    }
}
