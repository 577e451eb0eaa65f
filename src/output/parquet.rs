//! Parquet files: written to a temporary file beside the target and
//! renamed into place, so a reader (or a resumed sweep) never sees half a
//! file; key/value metadata records what wrote them.

use std::fs::{self, File};
use std::io::BufWriter;
use std::path::{Path, PathBuf};

use polars::prelude::*;

use super::OutputError;
use crate::model::linear::LinearModel;
use crate::simulation::TraceSample;

/// Write `df` to `path` atomically (temporary file, fsync, rename), with
/// `metadata` as Parquet key/value metadata.
pub fn write_atomic(
    path: &Path,
    df: &mut DataFrame,
    metadata: &[(String, String)],
) -> Result<(), OutputError> {
    let tmp = temporary_path(path);
    let result = (|| {
        let file = File::create(&tmp).map_err(|e| OutputError::io(&tmp, e))?;
        // polars writes a page at a time in small pieces: buffer them, or
        // a part costs thousands of system calls.
        let mut writer = BufWriter::with_capacity(1 << 20, file);
        let kv = KeyValueMetadata::from_static(metadata.to_vec());
        ParquetWriter::new(&mut writer)
            // The default level, not 1: level 1 stores incompressible
            // float pages as raw literals, where a torn write goes
            // unnoticed; level 3's entropy-coded pages fail to decode.
            .with_compression(ParquetCompression::Zstd(None))
            // One row group per part, as the default gives tables of this
            // size anyway; saying so skips polars' small-chunk merging, whose
            // first use zeroes an 8 MiB buffer (a third of a small run).
            .with_row_group_size(Some(df.height().max(1)))
            .with_key_value_metadata(Some(kv))
            .finish(df)
            .map_err(|e| OutputError::table(path, e))?;
        let file = writer
            .into_inner()
            .map_err(|e| OutputError::io(&tmp, e.into_error()))?;
        file.sync_all().map_err(|e| OutputError::io(&tmp, e))?;
        fs::rename(&tmp, path).map_err(|e| OutputError::io(path, e))
    })();
    if result.is_err() {
        let _ = fs::remove_file(&tmp);
    }
    result
}

/// A hidden sibling of `path` that no reader globs for.
pub fn temporary_path(path: &Path) -> PathBuf {
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    path.with_file_name(format!(".{name}.tmp-{}", std::process::id()))
}

/// Read a Parquet file.
pub fn read(path: &Path) -> Result<DataFrame, OutputError> {
    let file = File::open(path).map_err(|e| OutputError::io(path, e))?;
    ParquetReader::new(file)
        .finish()
        .map_err(|e| OutputError::table(path, e))
}

fn column(name: &str, values: Vec<f64>) -> Column {
    Column::new(name.into(), values)
}

/// A run's time series as a table: `t`, MODEL.md's eight states and the
/// signals of METRICS.md (the column names of the reference traces).
pub fn trace_frame(samples: &[TraceSample]) -> Result<DataFrame, PolarsError> {
    let get = |f: &dyn Fn(&TraceSample) -> f64| samples.iter().map(f).collect::<Vec<f64>>();
    let state_names = [
        "theta_m", "omega_m", "theta_s", "omega_s", "theta_t", "omega_t", "x", "v",
    ];
    let mut cols = vec![column("t", get(&|s| s.t_s))];
    for (k, name) in state_names.iter().enumerate() {
        cols.push(column(name, get(&|s| s.state[k])));
    }
    cols.push(column("clutch_defl", get(&|s| s.clutch_defl)));
    cols.push(column("axle_defl", get(&|s| s.axle_defl)));
    cols.push(column("engine_osc", get(&|s| s.engine_osc)));
    cols.push(column("accel", get(&|s| s.accel)));
    DataFrame::new(samples.len(), cols)
}

/// Frequencies log-spaced from `lo_hz` to `hi_hz`, both included.
pub fn log_frequencies(lo_hz: f64, hi_hz: f64, count: usize) -> Vec<f64> {
    let (a, b) = (lo_hz.ln(), hi_hz.ln());
    (0..count)
        .map(|i| {
            if i + 1 == count {
                hi_hz
            } else {
                (a + (b - a) * i as f64 / (count - 1).max(1) as f64).exp()
            }
        })
        .collect()
}

/// The frequency responses per N·m of engine torque: gain and phase (deg)
/// of clutch deflection, axle deflection and vehicle speed.
pub fn frf_frame(model: &LinearModel, freqs_hz: &[f64]) -> Result<DataFrame, PolarsError> {
    let responses: Vec<_> = freqs_hz.iter().map(|&f| model.response(f)).collect();
    let gain = |f: &dyn Fn(&crate::model::linear::Response) -> nalgebra::Complex<f64>| {
        responses.iter().map(|r| f(r).norm()).collect::<Vec<f64>>()
    };
    let phase = |f: &dyn Fn(&crate::model::linear::Response) -> nalgebra::Complex<f64>| {
        responses
            .iter()
            .map(|r| f(r).arg().to_degrees())
            .collect::<Vec<f64>>()
    };
    let cols = vec![
        column("frequency_hz", freqs_hz.to_vec()),
        column("clutch_defl_gain_rad_per_nm", gain(&|r| r.clutch_defl)),
        column("clutch_defl_phase_deg", phase(&|r| r.clutch_defl)),
        column("axle_defl_gain_rad_per_nm", gain(&|r| r.axle_defl)),
        column("axle_defl_phase_deg", phase(&|r| r.axle_defl)),
        column("vehicle_speed_gain_mps_per_nm", gain(&|r| r.vehicle_speed)),
        column("vehicle_speed_phase_deg", phase(&|r| r.vehicle_speed)),
    ];
    DataFrame::new(freqs_hz.len(), cols)
}

/// Build and write a table in one go, naming the file in any error.
pub fn write_frame(
    path: &Path,
    frame: Result<DataFrame, PolarsError>,
    metadata: &[(String, String)],
) -> Result<(), OutputError> {
    let mut df = frame.map_err(|e| OutputError::table(path, e))?;
    write_atomic(path, &mut df, metadata)
}
