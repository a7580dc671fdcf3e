//! The failure kinds of the command line and their exit statuses.

use std::fmt;

use super::interrupted;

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

/// Write `text` to standard output and flush it. A reader that has gone (`squat run … |
/// head -1`) or a full disk is a [`Failure::failed`] naming standard output (exit 1, the
/// reserved outputs dropped with their temporaries), never the panic of `print!`.
pub fn print_out(text: &str) -> Result<(), Failure> {
    use std::io::Write;
    let mut out = std::io::stdout().lock();
    out.write_all(text.as_bytes())
        .and_then(|()| out.flush())
        .map_err(|e| Failure::failed(format!("standard output: {e}")))
}
