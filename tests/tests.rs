//! Integration tests: one binary (see Cargo.toml), one module per concern.

mod util;

mod cli;
mod faults;
mod physics;
mod props;
mod reference;
mod report;
mod sweep;
