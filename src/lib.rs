//! handfit facade
pub use handfit_core as core;
