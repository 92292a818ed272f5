//! The `handfit` command line: subcommands and their shared pieces.

pub mod bench;
pub mod eval;
pub mod flags;
pub mod frames;
pub mod interrupt;
pub mod output;
pub mod overlay;
pub mod plot;
pub mod record;
pub mod setup;
pub mod stage;
pub mod synth;
pub mod track;
pub mod tracking;
