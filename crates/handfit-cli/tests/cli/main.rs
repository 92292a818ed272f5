//! Tests of the `handfit` binary (one test crate, one module per area): the commands end
//! to end, `bench` and its scores, and the foreign fixtures' regression guards.

mod batch;
mod bench;
mod foreign;
mod logging;
mod run;
mod stream;
