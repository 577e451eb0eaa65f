//! drivesweep: batch design-space sweeps of a vehicle driveline pull-away.
//!
//! The physics is Güçlü and Yağız (2000), as written out in MODEL.md; the
//! figures each run reports are those of METRICS.md.
#![warn(missing_docs)]

pub mod cli;
pub mod error;
pub mod lanes;
pub mod metrics;
pub mod model;
pub mod output;
pub mod params;
pub mod progress;
pub mod report;
pub mod simulation;
pub mod solver;
pub mod sweep;
