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
//!
//! Rooms: `failure` (kinds and exit statuses), `signals` (the interrupt handler and the
//! flag), `paths` (temporaries' names, path identity, what is written in place),
//! `staging` ([`Staging`]), `read` (bounded reads of inputs), `write` (one-file writes).

mod failure;
mod paths;
mod read;
mod signals;
mod staging;
mod write;

#[cfg(test)]
mod tests;

pub use failure::{
    EXIT_BAD_INPUT, EXIT_FAILED, EXIT_INTERRUPTED, EXIT_STATUS_HELP, Failure, FailureKind,
    check_interrupted, print_out,
};
pub use paths::{MAX_NAME_BYTES, temp_path};
pub use read::{check_regular_input, read_input, read_input_to_string};
pub use signals::{INTERRUPT_GRACE, install_interrupt_handler, interrupted};
pub use staging::Staging;
pub use write::{write_atomic, write_file, write_file_even_if_interrupted};
