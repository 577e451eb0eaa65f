//! Reading the tables back as plain Rust vectors, for the figures and the
//! sensitivity report: the rest of the crate never sees a polars type.
//!
//! Every numeric column comes back as `f64` (run ids, gears and step
//! counts are far below 2^53, so the conversion is exact), every string
//! column as `String`; nulls read as NaN or the empty string.

use std::fs::File;
use std::path::{Path, PathBuf};

use polars::prelude::*;

use super::OutputError;
use super::manifest::{MANIFEST, Manifest, read_json};
use super::runs::{RUNS_DIR, TRACES_DIR, list_parts};

/// A table read into memory, column by column.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Table {
    /// Number of rows.
    pub rows: usize,
    numbers: Vec<(String, Vec<f64>)>,
    texts: Vec<(String, Vec<String>)>,
}

impl Table {
    /// A numeric column, if the table has it.
    pub fn number(&self, name: &str) -> Option<&[f64]> {
        self.numbers
            .iter()
            .find(|(n, _)| n == name)
            .map(|(_, v)| v.as_slice())
    }

    /// A string column, if the table has it.
    pub fn text(&self, name: &str) -> Option<&[String]> {
        self.texts
            .iter()
            .find(|(n, _)| n == name)
            .map(|(_, v)| v.as_slice())
    }

    /// Whether the table has a column of that name (of either kind).
    pub fn has(&self, name: &str) -> bool {
        self.number(name).is_some() || self.text(name).is_some()
    }

    /// The names of the numeric columns, in file order.
    pub fn number_names(&self) -> impl Iterator<Item = &str> {
        self.numbers.iter().map(|(n, _)| n.as_str())
    }

    /// The `run_id` column as integers (empty when there is none).
    pub fn run_ids(&self) -> Vec<u64> {
        self.number("run_id")
            .map(|v| v.iter().map(|&x| x as u64).collect())
            .unwrap_or_default()
    }

    /// The rows `keep` (indices into this table), in that order.
    pub fn select_rows(&self, keep: &[usize]) -> Table {
        Table {
            rows: keep.len(),
            numbers: self
                .numbers
                .iter()
                .map(|(n, v)| (n.clone(), keep.iter().map(|&i| v[i]).collect()))
                .collect(),
            texts: self
                .texts
                .iter()
                .map(|(n, v)| (n.clone(), keep.iter().map(|&i| v[i].clone()).collect()))
                .collect(),
        }
    }

    /// Append the rows of `other`, which must have the same columns.
    fn append(&mut self, other: Table, path: &Path) -> Result<(), OutputError> {
        if self.numbers.is_empty() && self.texts.is_empty() {
            *self = other;
            return Ok(());
        }
        let same = self.numbers.len() == other.numbers.len()
            && self.texts.len() == other.texts.len()
            && self
                .numbers
                .iter()
                .zip(&other.numbers)
                .all(|(a, b)| a.0 == b.0)
            && self.texts.iter().zip(&other.texts).all(|(a, b)| a.0 == b.0);
        if !same {
            return Err(OutputError::Invalid {
                path: path.to_path_buf(),
                message: "its columns differ from the other parts of the table".to_string(),
            });
        }
        for (a, b) in self.numbers.iter_mut().zip(other.numbers) {
            a.1.extend(b.1);
        }
        for (a, b) in self.texts.iter_mut().zip(other.texts) {
            a.1.extend(b.1);
        }
        self.rows += other.rows;
        Ok(())
    }
}

fn to_table(df: &DataFrame, path: &Path) -> Result<Table, OutputError> {
    let mut table = Table {
        rows: df.height(),
        ..Table::default()
    };
    for column in df.columns() {
        let name = column.name().to_string();
        match column.dtype() {
            DataType::String => {
                let values = column
                    .str()
                    .map_err(|e| OutputError::table(path, e))?
                    .iter()
                    .map(|s| s.unwrap_or("").to_string())
                    .collect();
                table.texts.push((name, values));
            }
            dt if dt.is_primitive_numeric() || dt.is_bool() => {
                let cast = column
                    .cast(&DataType::Float64)
                    .map_err(|e| OutputError::table(path, e))?;
                let values = cast
                    .f64()
                    .map_err(|e| OutputError::table(path, e))?
                    .iter()
                    .map(|x| x.unwrap_or(f64::NAN))
                    .collect();
                table.numbers.push((name, values));
            }
            // drivesweep writes no other types; skip what a foreign tool added.
            _ => {}
        }
    }
    Ok(table)
}

/// Read one Parquet file; `columns` limits the read to those columns
/// (each must exist).
pub fn read_table(path: &Path, columns: Option<&[&str]>) -> Result<Table, OutputError> {
    let file = File::open(path).map_err(|e| OutputError::io(path, e))?;
    let reader = ParquetReader::new(file)
        .with_columns(columns.map(|c| c.iter().map(|s| s.to_string()).collect()));
    let df = reader.finish().map_err(|e| OutputError::table(path, e))?;
    to_table(&df, path)
}

/// The column names of a Parquet file, read from its schema only.
pub fn column_names(path: &Path) -> Result<Vec<String>, OutputError> {
    let file = File::open(path).map_err(|e| OutputError::io(path, e))?;
    let mut reader = ParquetReader::new(file);
    let schema = reader.schema().map_err(|e| OutputError::table(path, e))?;
    Ok(schema.iter_names().map(|n| n.to_string()).collect())
}

/// The final manifest of an output folder.
pub fn read_manifest(out_dir: &Path) -> Result<Manifest, OutputError> {
    let path = out_dir.join(MANIFEST);
    if !path.is_file() {
        return Err(OutputError::Invalid {
            path,
            message: "no manifest: not a finished drivesweep results folder (run \
                      `drivesweep run` to the end, or `drivesweep merge` its shards)"
                .to_string(),
        });
    }
    read_json(&path)
}

fn read_parts(dir: &Path, columns: Option<&[&str]>) -> Result<Table, OutputError> {
    let mut table = Table::default();
    for (_, path) in list_parts(dir)? {
        let part = read_table(&path, columns)?;
        table.append(part, &path)?;
    }
    Ok(table)
}

/// The whole runs table of an output folder (every part, in run order);
/// `columns` limits the read.
pub fn read_runs(out_dir: &Path, columns: Option<&[&str]>) -> Result<Table, OutputError> {
    let dir = out_dir.join(RUNS_DIR);
    if !dir.is_dir() {
        return Err(OutputError::Invalid {
            path: dir,
            message: "no runs table in this folder".to_string(),
        });
    }
    read_parts(&dir, columns)
}

/// The run ids that have a trace in an output folder, ascending.
pub fn traced_run_ids(out_dir: &Path) -> Result<Vec<u64>, OutputError> {
    let table = read_parts(&out_dir.join(TRACES_DIR), Some(&["run_id"]))?;
    let mut ids = table.run_ids();
    ids.dedup();
    ids.sort_unstable();
    ids.dedup();
    Ok(ids)
}

/// The traces of the runs `run_ids` (those that have one), each as a table
/// of its own without the `run_id` column, in the order of `run_ids`.
pub fn read_traces(out_dir: &Path, run_ids: &[u64]) -> Result<Vec<(u64, Table)>, OutputError> {
    let dir = out_dir.join(TRACES_DIR);
    let mut found: Vec<(u64, Table)> = Vec::new();
    for (_, path) in list_parts(&dir)? {
        // The id column alone first: most parts hold none of the wanted runs.
        let ids = read_table(&path, Some(&["run_id"]))?.run_ids();
        if !ids.iter().any(|id| run_ids.contains(id)) {
            continue;
        }
        let part = read_table(&path, None)?;
        for &want in run_ids {
            let rows: Vec<usize> = (0..ids.len()).filter(|&i| ids[i] == want).collect();
            if !rows.is_empty() {
                found.push((want, part.select_rows(&rows)));
            }
        }
    }
    found.sort_by_key(|(id, _)| run_ids.iter().position(|x| x == id));
    Ok(found)
}

/// What a Parquet file that drivesweep wrote holds, told by its columns.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum FileKind {
    /// One run's time series (`drivesweep simulate --trace`).
    Trace,
    /// Frequency responses (`drivesweep frf`).
    Frf,
    /// Something else.
    Other,
}

/// Tell a trace file from an FRF file by its columns.
pub fn file_kind(path: &Path) -> Result<FileKind, OutputError> {
    let names = column_names(path)?;
    let has = |n: &str| names.iter().any(|c| c == n);
    Ok(if has("frequency_hz") && has("axle_defl_gain_rad_per_nm") {
        FileKind::Frf
    } else if has("t") && has("v") && has("clutch_defl") {
        FileKind::Trace
    } else {
        FileKind::Other
    })
}

/// The path of the runs table of an output folder.
pub fn runs_dir(out_dir: &Path) -> PathBuf {
    out_dir.join(RUNS_DIR)
}
