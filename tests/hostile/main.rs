//! Hostile inputs, one module per command (issue 26): outputs that would destroy an
//! input or another output, special files, `-`, symbolic links, long names, unbounded
//! reads, refusals before any work, signals. One test binary, one shared set-up.

#[path = "../support/mod.rs"]
mod common;
mod support;

mod analyse;
mod gui;
mod plot;
mod render;
mod run;
mod sweep;
mod tune;
