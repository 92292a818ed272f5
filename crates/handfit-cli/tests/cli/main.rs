//! Tests of the `handfit` binary (one test crate, one module per area): the commands end
//! to end, `bench` and its scores, colour frames from a camera, and the foreign fixtures'
//! regression guards.

mod batch;
mod bench;
mod camera;
mod foreign;
mod logging;
mod run;
mod stream;
