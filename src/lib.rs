//! The `squat` application's library part: the interactive window ([`gui`]), a host over
//! `squat-core`'s simulation and `squat-render`'s scene renderer. The command line is
//! `src/main.rs`.

pub mod gui;
