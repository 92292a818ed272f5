//! handfit-core
#![forbid(unsafe_code)]
pub mod constraints;
pub mod error;
pub mod geometry;
pub mod layout;
pub mod measurement;
pub mod model;
pub mod observation;
pub mod sim;
pub mod tracker;
pub mod truncation;
pub mod truncnorm;
