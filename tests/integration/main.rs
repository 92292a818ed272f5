//! Integration tests of handfit (one test crate, one module per area).

mod common;
mod consistency;
mod paper;
