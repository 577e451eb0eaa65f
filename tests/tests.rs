//! Integration tests: one binary (see Cargo.toml), one module per concern.

mod util;

mod cli;
mod physics;
mod reference;
