//! The aggregated tables, computed with polars from `runs.parquet`:
//! speed limits by gear and torque (or the sweep's `group_by`), and the
//! oscillation figures along each swept axis. Each reads only the columns it
//! needs, so memory stays bounded by a few columns of the runs table.

use std::path::Path;

use polars::prelude::*;

use super::OutputError;
use super::runs::RUNS_DIR;

/// Figures summarised in `speed_limits.parquet`.
pub const SPEED_FIGURES: [&str; 3] = ["speed_limit_mps", "final_speed_mps", "t90_s"];
/// Figures summarised in `oscillation.parquet`.
pub const OSCILLATION_FIGURES: [&str; 8] = [
    "clutch_defl_peak",
    "clutch_defl_swing",
    "axle_defl_peak",
    "axle_defl_swing",
    "engine_osc_peak",
    "engine_osc_swing",
    "accel_peak",
    "accel_swing",
];
/// Bins for a design parameter, whose values are all distinct.
pub const DESIGN_BINS: usize = 10;

/// A dimension of `oscillation.parquet`.
#[derive(Clone, Debug, PartialEq)]
pub enum OscillationAxis {
    /// A grid axis: grouped by its exact values.
    Grid(String),
    /// A design parameter: grouped into [`DESIGN_BINS`] equal bins over
    /// `[min, max]` (in log space when `log`), reported at bin centres.
    Design {
        /// The parameter.
        name: String,
        /// Range minimum.
        min: f64,
        /// Range maximum.
        max: f64,
        /// Log scale.
        log: bool,
    },
}

fn scan_runs(out_dir: &Path) -> Result<LazyFrame, OutputError> {
    let dir = out_dir.join(RUNS_DIR);
    let pattern = dir.join("part-*.parquet");
    LazyFrame::scan_parquet(
        PlRefPath::new(pattern.to_string_lossy().as_ref()),
        ScanArgsParquet::default(),
    )
    .map_err(|e| OutputError::table(&dir, e))
}

/// NaN (failed runs, t90 never reached) as null, which polars' min, median
/// and max skip.
fn nan_as_null(name: &str) -> Expr {
    when(col(name).is_nan())
        .then(lit(NULL))
        .otherwise(col(name))
        .alias(name)
}

fn stats(figures: &[&str]) -> Vec<Expr> {
    let mut exprs = vec![
        len().alias("runs"),
        col("status").neq(lit("ok")).sum().alias("failed"),
    ];
    for f in figures {
        exprs.push(col(*f).min().alias(format!("{f}_min")));
        exprs.push(col(*f).median().alias(format!("{f}_median")));
        exprs.push(col(*f).max().alias(format!("{f}_max")));
    }
    exprs
}

/// Speed limit, final speed and t90 (min, median, max, and run counts) by
/// `group_by`, sorted by it.
pub fn speed_limits(out_dir: &Path, group_by: &[String]) -> Result<DataFrame, OutputError> {
    let mut select: Vec<Expr> = group_by.iter().map(|g| col(g.as_str())).collect();
    select.push(col("status"));
    select.extend(SPEED_FIGURES.iter().map(|f| nan_as_null(f)));
    let keys: Vec<Expr> = group_by.iter().map(|g| col(g.as_str())).collect();
    let sort_by: Vec<PlSmallStr> = group_by
        .iter()
        .map(|g| PlSmallStr::from(g.as_str()))
        .collect();
    scan_runs(out_dir)?
        .select(select)
        .group_by(keys)
        .agg(stats(&SPEED_FIGURES))
        .sort(sort_by, SortMultipleOptions::default())
        .collect()
        .map_err(|e| OutputError::table(out_dir.join("speed_limits.parquet"), e))
}

/// Peak and swing figures (min, median, max) along each axis, one row per
/// value of each axis: columns `axis`, `value`, `runs`, `failed` and the
/// statistics.
pub fn oscillation(out_dir: &Path, axes: &[OscillationAxis]) -> Result<DataFrame, OutputError> {
    let err = |e: PolarsError| OutputError::table(out_dir.join("oscillation.parquet"), e);
    let mut frames = Vec::new();
    for axis in axes {
        let (name, value) = match axis {
            OscillationAxis::Grid(name) => {
                (name.clone(), col(name.as_str()).cast(DataType::Float64))
            }
            OscillationAxis::Design {
                name,
                min,
                max,
                log,
            } => (name.clone(), bin_centre(name, *min, *max, *log)),
        };
        let mut select = vec![value.alias("value"), col("status")];
        select.extend(OSCILLATION_FIGURES.iter().map(|f| nan_as_null(f)));
        let lf = scan_runs(out_dir)?
            .select(select)
            .group_by([col("value")])
            .agg(stats(&OSCILLATION_FIGURES))
            .sort(["value"], SortMultipleOptions::default())
            .with_column(lit(name.as_str()).alias("axis"));
        frames.push(lf);
    }
    if frames.is_empty() {
        return empty_oscillation().map_err(err);
    }
    let all = concat(frames, UnionArgs::default()).map_err(err)?;
    let mut order = vec![col("axis"), col("value"), col("runs"), col("failed")];
    for f in OSCILLATION_FIGURES {
        for s in ["min", "median", "max"] {
            order.push(col(format!("{f}_{s}")));
        }
    }
    all.select(order).collect().map_err(err)
}

/// The centre of the bin a design value falls in: bins of equal width in
/// the design's scale.
fn bin_centre(name: &str, min: f64, max: f64, log: bool) -> Expr {
    let bins = DESIGN_BINS as f64;
    if log {
        // Equal ratios: bin k spans min·q^k..min·q^(k+1), q = (max/min)^(1/bins).
        let ratio = (max / min).powf(1.0 / bins);
        let mut e = lit(min * ratio.sqrt());
        for k in 1..DESIGN_BINS {
            let edge = min * ratio.powi(k as i32);
            e = when(col(name).gt_eq(lit(edge)))
                .then(lit(edge * ratio.sqrt()))
                .otherwise(e);
        }
        e
    } else {
        let width = (max - min) / bins;
        let mut e = lit(min + 0.5 * width);
        for k in 1..DESIGN_BINS {
            let edge = min + width * k as f64;
            e = when(col(name).gt_eq(lit(edge)))
                .then(lit(edge + 0.5 * width))
                .otherwise(e);
        }
        e
    }
}

fn empty_oscillation() -> Result<DataFrame, PolarsError> {
    let mut cols = vec![
        Column::new("axis".into(), Vec::<String>::new()),
        Column::new("value".into(), Vec::<f64>::new()),
        Column::new("runs".into(), Vec::<u32>::new()),
        Column::new("failed".into(), Vec::<u32>::new()),
    ];
    for f in OSCILLATION_FIGURES {
        for s in ["min", "median", "max"] {
            cols.push(Column::new(format!("{f}_{s}").into(), Vec::<f64>::new()));
        }
    }
    DataFrame::new(0, cols)
}

/// Rows in `runs.parquet` and how many of them failed.
pub fn status_counts(out_dir: &Path) -> Result<(u64, u64), OutputError> {
    let err = |e: PolarsError| OutputError::table(out_dir.join(RUNS_DIR), e);
    let df = scan_runs(out_dir)?
        .select([
            len().cast(DataType::UInt64).alias("runs"),
            col("status")
                .neq(lit("ok"))
                .sum()
                .cast(DataType::UInt64)
                .alias("failed"),
        ])
        .collect()
        .map_err(err)?;
    let get = |name: &str| -> Result<u64, OutputError> {
        Ok(df
            .column(name)
            .and_then(|c| c.u64().cloned())
            .map_err(err)?
            .get(0)
            .unwrap_or(0))
    };
    Ok((get("runs")?, get("failed")?))
}
