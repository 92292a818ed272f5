//! Integration tests of handfit (one test crate, one module per area).

mod ambiguity;
mod bad_input;
mod binding_defaults;
mod common;
mod consistency;
mod gap;
mod long_run;
mod paper;
mod rollback;
mod soak;
mod vision_e2e;
mod vision_setup;
