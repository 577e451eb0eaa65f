//! The runs table: one row per run, written as Parquet parts under
//! `runs.parquet/` (a folder that polars, pyarrow and DuckDB read as one
//! table), and the long-format traces under `traces.parquet/`.
//!
//! Part `k` holds runs `k·chunk .. (k+1)·chunk` of the plan, so its name
//! and contents depend only on the plan and the chunk size, never on
//! threads, shards or resumes.

use std::fs;
use std::path::{Path, PathBuf};

use polars::prelude::*;

use super::OutputError;
use super::owned_column as owned;
use super::parquet::{read, write_atomic};
use crate::metrics::FIGURE_COLUMNS;
use crate::params::{PARAM_SPECS, SCALAR_PARAMS};
use crate::simulation::{RunOutcome, RunStatus, TraceSample};
use crate::sweep::plan::PlannedRun;

/// Folder of the runs table inside an output folder.
pub const RUNS_DIR: &str = "runs.parquet";
/// Folder of the traces table inside an output folder.
pub const TRACES_DIR: &str = "traces.parquet";
/// Parquet metadata key of the plan hash.
pub const META_PLAN_HASH: &str = "drivesweep.plan_hash";
/// Parquet metadata key of a part's first run id.
pub const META_FIRST_RUN: &str = "drivesweep.first_run_id";
/// Parquet metadata key of a part's run count.
pub const META_RUNS: &str = "drivesweep.runs";

/// The name of part `index` in a table folder.
pub fn part_name(index: u64) -> String {
    format!("part-{index:06}.parquet")
}

/// The path of part `index` of the runs table.
pub fn run_part_path(out_dir: &Path, index: u64) -> PathBuf {
    out_dir.join(RUNS_DIR).join(part_name(index))
}

/// The path of the trace part that starts at `first_run_id`.
pub fn trace_part_path(out_dir: &Path, first_run_id: u64) -> PathBuf {
    out_dir
        .join(TRACES_DIR)
        .join(format!("part-{first_run_id:012}.parquet"))
}

/// The runs table's columns, in order: `run_id`, `case`, the design
/// columns (when the plan has a design), every scalar parameter, the
/// engaged `gear_ratio`, `duration_s`, every figure, `status`, `steps`.
pub fn runs_columns(with_design: bool) -> Vec<String> {
    let mut cols = vec!["run_id".to_string(), "case".to_string()];
    if with_design {
        for c in DESIGN_COLUMNS {
            cols.push(c.to_string());
        }
    }
    for s in PARAM_SPECS.iter().filter(|s| s.name != "gear_ratios") {
        cols.push(s.name.to_string());
    }
    cols.push("gear_ratio".to_string());
    cols.push("duration_s".to_string());
    cols.extend(FIGURE_COLUMNS.iter().map(|s| s.to_string()));
    cols.push("status".to_string());
    cols.push("steps".to_string());
    cols
}

/// Design columns: the point's index in the design, its base sample (or
/// trajectory), its block ("A", "B", "AB", "lhs", "morris"), the parameter
/// the block is about (AB_i's column, the factor a Morris step moved; empty
/// otherwise), the Morris step (−1 otherwise) and the move in unit
/// coordinates (0 otherwise).
pub const DESIGN_COLUMNS: [&str; 6] = [
    "design_index",
    "design_sample",
    "design_block",
    "design_param",
    "design_step",
    "design_delta",
];

/// The columns of some runs that the plan alone decides, in
/// [`runs_columns`] order: `run_id`, `case`, the design columns (when
/// `with_design`; `design_params` names the design's parameters, for
/// `design_param`), every scalar parameter, `gear_ratio`, `duration_s`.
/// [`outcome_columns`] follow them. The runs are taken one at a time,
/// straight into the columns: a thousand runs held at once are some
/// 350 KB of pages to fault in, for values read once.
pub fn planned_columns<'a>(
    runs: impl Iterator<Item = PlannedRun<'a>>,
    with_design: bool,
    design_params: &'a [String],
) -> Vec<Column> {
    let n = runs.size_hint().0;
    let mut run_id: Vec<u64> = sized(n, true);
    let mut case: Vec<&str> = sized(n, true);
    let (mut design_index, mut design_sample): (Vec<u64>, Vec<u64>) =
        (sized(n, with_design), sized(n, with_design));
    let (mut design_block, mut design_param): (Vec<&str>, Vec<&str>) =
        (sized(n, with_design), sized(n, with_design));
    let mut design_step: Vec<i64> = sized(n, with_design);
    let mut design_delta: Vec<f64> = sized(n, with_design);
    // One column per scalar parameter, in PARAM_SPECS order; `gear` has
    // its own, and the gear ratios are the single `gear_ratio`.
    let is_scalar = |name: &str| name != "gear" && name != "gear_ratios";
    let mut scalars: Vec<Vec<f64>> = PARAM_SPECS
        .iter()
        .map(|s| sized(n, is_scalar(s.name)))
        .collect();
    let mut gear: Vec<i64> = sized(n, true);
    let mut gear_ratio: Vec<f64> = sized(n, true);
    let mut duration: Vec<f64> = sized(n, true);
    for r in runs {
        run_id.push(r.run_id);
        case.push(r.case);
        if with_design {
            let d = r.design;
            design_index.push(d.map_or(0, |p| p.index));
            design_sample.push(d.map_or(0, |p| p.sample));
            design_block.push(d.map_or("", |p| p.block.label()));
            design_param.push(
                d.and_then(|p| p.block.param())
                    .and_then(|i| design_params.get(i))
                    .map_or("", String::as_str),
            );
            design_step.push(d.and_then(|p| p.block.step()).map_or(-1, |s| s as i64));
            design_delta.push(match d.map(|p| p.block) {
                Some(crate::sweep::design::DesignBlock::Morris { delta, .. }) => delta,
                _ => 0.0,
            });
        }
        let values: [f64; SCALAR_PARAMS] = r.spec.params.scalar_values();
        for ((s, column), value) in PARAM_SPECS.iter().zip(&mut scalars).zip(values) {
            if is_scalar(s.name) {
                column.push(value);
            }
        }
        gear.push(i64::from(r.spec.params.gear));
        gear_ratio.push(r.spec.params.gear_ratio());
        duration.push(r.spec.duration_s);
    }
    let mut cols: Vec<Column> = Vec::with_capacity(64);
    cols.push(owned("run_id".into(), run_id));
    cols.push(Column::new("case".into(), case));
    if with_design {
        cols.push(owned("design_index".into(), design_index));
        cols.push(owned("design_sample".into(), design_sample));
        cols.push(Column::new("design_block".into(), design_block));
        cols.push(Column::new("design_param".into(), design_param));
        cols.push(owned("design_step".into(), design_step));
        cols.push(owned("design_delta".into(), design_delta));
    }
    let mut gear = Some(gear);
    for (s, column) in PARAM_SPECS.iter().zip(scalars) {
        if s.name == "gear" {
            cols.push(owned("gear".into(), gear.take().unwrap_or_default()));
        } else if is_scalar(s.name) {
            cols.push(owned(s.name.into(), column));
        }
    }
    cols.push(owned("gear_ratio".into(), gear_ratio));
    cols.push(owned("duration_s".into(), duration));
    cols
}

/// Room for `n` values, or none for a column that is not written.
fn sized<T>(n: usize, written: bool) -> Vec<T> {
    Vec::with_capacity(if written { n } else { 0 })
}

/// The columns of some runs' outcomes, given in blocks, in
/// [`runs_columns`] order: every figure, `status`, `steps`.
pub fn outcome_columns(blocks: &[Vec<RunOutcome>]) -> Vec<Column> {
    let outcomes = || blocks.iter().flatten();
    let n = blocks.iter().map(Vec::len).sum();
    let mut cols: Vec<Column> = Vec::with_capacity(FIGURE_COLUMNS.len() + 2);
    // Transposed in one pass, into the columns' own buffers.
    let mut figures: [Vec<f64>; FIGURE_COLUMNS.len()] =
        std::array::from_fn(|_| Vec::with_capacity(n));
    for o in outcomes() {
        for (column, value) in figures.iter_mut().zip(o.figures.values()) {
            column.push(value);
        }
    }
    for (name, values) in FIGURE_COLUMNS.iter().zip(figures) {
        cols.push(owned((*name).into(), values));
    }
    let statuses: Vec<_> = outcomes().map(|o| o.status.text()).collect();
    cols.push(Column::new(
        "status".into(),
        statuses.iter().map(AsRef::as_ref).collect::<Vec<&str>>(),
    ));
    cols.push(owned(
        "steps".into(),
        outcomes().map(|o| o.steps).collect::<Vec<u64>>(),
    ));
    cols
}

/// Metadata written into each runs part.
pub fn part_metadata(plan_hash: &str, first_run_id: u64, runs: u64) -> Vec<(String, String)> {
    vec![
        (META_PLAN_HASH.to_string(), plan_hash.to_string()),
        (META_FIRST_RUN.to_string(), first_run_id.to_string()),
        (META_RUNS.to_string(), runs.to_string()),
        (
            "drivesweep.version".to_string(),
            env!("CARGO_PKG_VERSION").to_string(),
        ),
    ]
}

/// The table of part `index` of the runs table: its runs' `planned`
/// columns ([`planned_columns`]), then those of their outcomes, given in
/// `blocks`.
pub fn run_part_frame(
    out_dir: &Path,
    index: u64,
    planned: Vec<Column>,
    blocks: &[Vec<RunOutcome>],
) -> Result<DataFrame, OutputError> {
    let mut cols = planned;
    cols.extend(outcome_columns(blocks));
    DataFrame::new(blocks.iter().map(Vec::len).sum(), cols)
        .map_err(|e| OutputError::table(run_part_path(out_dir, index), e))
}

/// Write part `index` of the runs table: `df`, from [`run_part_frame`].
pub fn write_run_part(
    out_dir: &Path,
    index: u64,
    plan_hash: &str,
    df: &mut DataFrame,
) -> Result<(), OutputError> {
    let path = run_part_path(out_dir, index);
    let first = match df.height() {
        0 => 0,
        _ => df
            .column("run_id")
            .and_then(|c| c.u64().map(|ids| ids.get(0).unwrap_or(0)))
            .map_err(|e| OutputError::table(&path, e))?,
    };
    let runs = df.height() as u64;
    write_atomic(&path, df, &part_metadata(plan_hash, first, runs))
}

/// A long-format trace table: `run_id`, `t` and the columns of a single
/// run's trace.
pub fn traces_frame(traces: &[(u64, Vec<TraceSample>)]) -> Result<DataFrame, PolarsError> {
    let rows: usize = traces.iter().map(|(_, s)| s.len()).sum();
    let mut run_id = Vec::with_capacity(rows);
    for (id, samples) in traces {
        run_id.extend(std::iter::repeat_n(*id, samples.len()));
    }
    let all: Vec<TraceSample> = traces.iter().flat_map(|(_, s)| s.iter().copied()).collect();
    let one = super::parquet::trace_frame(&all)?;
    let mut cols = vec![Column::new("run_id".into(), run_id)];
    cols.extend(one.columns().iter().cloned());
    DataFrame::new(rows, cols)
}

/// Write the trace part of the runs starting at `first_run_id`.
pub fn write_trace_part(
    out_dir: &Path,
    first_run_id: u64,
    plan_hash: &str,
    traces: &[(u64, Vec<TraceSample>)],
) -> Result<(), OutputError> {
    let path = trace_part_path(out_dir, first_run_id);
    let mut df = traces_frame(traces).map_err(|e| OutputError::table(&path, e))?;
    let meta = vec![(META_PLAN_HASH.to_string(), plan_hash.to_string())];
    write_atomic(&path, &mut df, &meta)
}

/// What a runs part on disk holds, when it is whole.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct PartInfo {
    /// Plan hash from the part's metadata.
    pub plan_hash: String,
    /// First run id.
    pub first_run_id: u64,
    /// Number of rows.
    pub runs: u64,
    /// Rows whose status is not ok.
    pub failed: u64,
}

/// Check a runs part: readable, with metadata, and its `run_id` column
/// exactly `first..first+runs`. A truncated or corrupt file is an error.
pub fn inspect_run_part(path: &Path) -> Result<PartInfo, OutputError> {
    let invalid = |m: String| OutputError::Invalid {
        path: path.to_path_buf(),
        message: m,
    };
    let file = fs::File::open(path).map_err(|e| OutputError::io(path, e))?;
    let mut reader = ParquetReader::new(file);
    let meta = reader
        .get_metadata()
        .map_err(|e| OutputError::table(path, e))?
        .clone();
    let kv = meta.key_value_metadata().clone().unwrap_or_default();
    let value = |key: &str| {
        kv.iter()
            .find(|k| k.key == key)
            .and_then(|k| k.value.clone())
    };
    let plan_hash = value(META_PLAN_HASH)
        .ok_or_else(|| invalid("not a drivesweep runs part (no plan hash)".into()))?;
    let first_run_id: u64 = value(META_FIRST_RUN)
        .and_then(|v| v.parse().ok())
        .ok_or_else(|| invalid("no first run id in its metadata".into()))?;
    let runs: u64 = value(META_RUNS)
        .and_then(|v| v.parse().ok())
        .ok_or_else(|| invalid("no run count in its metadata".into()))?;
    // Reading the ids checks every page of that column decodes.
    let df = read(path)?;
    let ids = df
        .column("run_id")
        .and_then(|c| c.u64().cloned())
        .map_err(|e| invalid(format!("no run_id column: {e}")))?;
    if ids.len() as u64 != runs || ids.null_count() > 0 {
        return Err(invalid(format!(
            "holds {} rows, its metadata says {runs}",
            ids.len()
        )));
    }
    for (k, id) in ids.into_no_null_iter().enumerate() {
        if id != first_run_id + k as u64 {
            return Err(invalid(format!(
                "run ids are not {first_run_id}.. in order"
            )));
        }
    }
    let failed = df
        .column("status")
        .and_then(|c| c.str().cloned())
        .map_err(|e| invalid(format!("no status column: {e}")))?
        .iter()
        .filter(|s| *s != Some(RunStatus::OK_TEXT))
        .count() as u64;
    Ok(PartInfo {
        plan_hash,
        first_run_id,
        runs,
        failed,
    })
}

/// Every part file in a table folder, by index (file names `part-N.parquet`).
pub fn list_parts(dir: &Path) -> Result<Vec<(u64, PathBuf)>, OutputError> {
    let mut parts = Vec::new();
    let entries = match fs::read_dir(dir) {
        Ok(e) => e,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(parts),
        Err(e) => return Err(OutputError::io(dir, e)),
    };
    for entry in entries {
        let entry = entry.map_err(|e| OutputError::io(dir, e))?;
        let name = entry.file_name().to_string_lossy().into_owned();
        if let Some(index) = part_number(&name) {
            parts.push((index, entry.path()));
        }
    }
    parts.sort();
    Ok(parts)
}

/// The N of a part file's name `part-N.parquet`.
pub fn part_number(name: &str) -> Option<u64> {
    name.strip_prefix("part-")
        .and_then(|s| s.strip_suffix(".parquet"))
        .and_then(|s| s.parse::<u64>().ok())
}

/// Remove leftovers of interrupted writes (hidden temporary files) whose
/// target file `mine` claims. Shards of a job array share the folder, and
/// another shard's temporary file is a write in flight: removing it would
/// make that shard's rename fail.
pub fn remove_temporaries(dir: &Path, mine: impl Fn(&str) -> bool) -> Result<(), OutputError> {
    let Ok(entries) = fs::read_dir(dir) else {
        return Ok(());
    };
    for entry in entries.flatten() {
        let name = entry.file_name().to_string_lossy().into_owned();
        let target = name
            .strip_prefix('.')
            .and_then(|n| n.rsplit_once(".tmp-"))
            .map(|(target, _)| target);
        if let Some(target) = target
            && mine(target)
        {
            match fs::remove_file(entry.path()) {
                Ok(()) => {}
                // Gone already: its writer renamed or removed it.
                Err(e) if e.kind() == std::io::ErrorKind::NotFound => {}
                Err(e) => return Err(OutputError::io(entry.path(), e)),
            }
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn only_the_temporaries_of_ones_own_parts_are_removed() {
        let dir = tempfile::tempdir().unwrap();
        for name in [
            ".part-0003.parquet.tmp-11",
            ".part-0009.parquet.tmp-12",
            "part-0004.parquet",
            ".shard-0001-of-0002.json.tmp-13",
        ] {
            fs::write(dir.path().join(name), b"x").unwrap();
        }
        remove_temporaries(dir.path(), |name| {
            part_number(name).is_some_and(|p| (0..5).contains(&p))
        })
        .unwrap();
        let mut left: Vec<String> = fs::read_dir(dir.path())
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        left.sort();
        assert_eq!(
            left,
            [
                ".part-0009.parquet.tmp-12",
                ".shard-0001-of-0002.json.tmp-13",
                "part-0004.parquet"
            ]
        );
    }
}
