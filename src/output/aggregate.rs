//! The aggregated tables, computed from `runs.parquet`: speed limits by gear
//! and torque (or the sweep's `group_by`), and the oscillation figures along
//! each swept axis.
//!
//! Medians need every value of a group at once, and a polars `group_by` over
//! a million rows holds several copies of every column it touches (the
//! gathers of each group, the concatenated parts): some 300 MB for
//! `sweeps/million.toml`. So the tables are built a column at a time: one
//! pass over the parts reads the grouping columns into small integer ids,
//! then each figure is read on its own, sorted into its groups and
//! summarised. The peak is a few bytes per run per column held, whatever
//! the number of figures. A small table (a few MiB on disk) is read whole,
//! once: reading a column means parsing a part's footer, and for a
//! thousand runs the dozen footers cost more than the data.

use std::fs::File;
use std::path::{Path, PathBuf};

use polars::prelude::*;
use rayon::prelude::*;

use super::OutputError;
use super::runs::{RUNS_DIR, list_parts};
use crate::simulation::RunStatus;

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

impl OscillationAxis {
    fn name(&self) -> &str {
        match self {
            OscillationAxis::Grid(name) | OscillationAxis::Design { name, .. } => name,
        }
    }
}

/// Parts whose files add up to at most this are read whole, once.
const READ_WHOLE_BYTES: u64 = 4 << 20;

/// The parts of a runs table, in part order, and their contents when the
/// table is small enough to hold.
struct Parts {
    paths: Vec<PathBuf>,
    frames: Option<Vec<DataFrame>>,
}

impl Parts {
    fn open(paths: Vec<PathBuf>) -> Result<Self, OutputError> {
        let mut bytes = 0;
        for path in &paths {
            bytes += std::fs::metadata(path)
                .map_err(|e| OutputError::io(path, e))?
                .len();
        }
        let frames = if bytes <= READ_WHOLE_BYTES {
            Some(
                paths
                    .par_iter()
                    .map(|path| super::parquet::read(path))
                    .collect::<Result<Vec<_>, _>>()?,
            )
        } else {
            None
        };
        Ok(Parts { paths, frames })
    }

    fn iter(&self) -> std::slice::Iter<'_, PathBuf> {
        self.paths.iter()
    }
}

/// The runs table of a folder, as the aggregates read it: its parts, in
/// part order, and which runs failed (read once, used by every table).
pub struct RunsTable {
    out_dir: PathBuf,
    parts: Parts,
    failed: Vec<bool>,
}

impl RunsTable {
    /// Open `out_dir/runs.parquet`.
    pub fn open(out_dir: &Path) -> Result<Self, OutputError> {
        let parts: Vec<PathBuf> = list_parts(&out_dir.join(RUNS_DIR))?
            .into_iter()
            .map(|(_, p)| p)
            .collect();
        let parts = Parts::open(parts)?;
        let failed = read_failed(&parts)?;
        Ok(RunsTable {
            out_dir: out_dir.to_path_buf(),
            parts,
            failed,
        })
    }

    /// The runs table of `out_dir` from the frames of its parts, in any
    /// order, without reading the files: for the process that has just
    /// written them all, which can build the aggregates while the parts are
    /// still being encoded and synced.
    pub fn from_frames(
        out_dir: &Path,
        mut frames: Vec<(u64, DataFrame)>,
    ) -> Result<Self, OutputError> {
        frames.sort_by_key(|(index, _)| *index);
        let paths = frames
            .iter()
            .map(|(index, _)| super::runs::run_part_path(out_dir, *index))
            .collect();
        let parts = Parts {
            paths,
            frames: Some(frames.into_iter().map(|(_, df)| df).collect()),
        };
        let failed = read_failed(&parts)?;
        Ok(RunsTable {
            out_dir: out_dir.to_path_buf(),
            parts,
            failed,
        })
    }

    /// Rows in `runs.parquet` and how many of them failed.
    pub fn status_counts(&self) -> (u64, u64) {
        let bad = self.failed.iter().filter(|&&f| f).count() as u64;
        (self.failed.len() as u64, bad)
    }
}

/// One column of every part, concatenated in part order. The parts are
/// read in parallel; the order is theirs, so the result is deterministic.
fn read_column(parts: &Parts, name: &str) -> Result<Vec<Column>, OutputError> {
    if let Some(frames) = &parts.frames {
        return parts
            .iter()
            .zip(frames)
            .map(|(path, df)| {
                df.column(name)
                    .cloned()
                    .map_err(|e| OutputError::table(path, e))
            })
            .collect();
    }
    parts
        .paths
        .par_iter()
        .map(|path| {
            let file = File::open(path).map_err(|e| OutputError::io(path, e))?;
            let df = ParquetReader::new(file)
                .with_columns(Some(vec![name.to_string()]))
                .finish()
                .map_err(|e| OutputError::table(path, e))?;
            df.column(name)
                .cloned()
                .map_err(|e| OutputError::table(path, e))
        })
        .collect()
}

/// A figure column as f64, NaN for nulls (and for failed runs' NaN).
fn read_figure(parts: &Parts, name: &str) -> Result<Vec<f64>, OutputError> {
    let mut out = Vec::new();
    for (path, c) in parts.iter().zip(read_column(parts, name)?) {
        let ca = c.f64().map_err(|e| OutputError::table(path, e))?;
        out.extend(ca.iter().map(|v| v.unwrap_or(f64::NAN)));
    }
    Ok(out)
}

/// Whether each run failed (status not ok).
fn read_failed(parts: &Parts) -> Result<Vec<bool>, OutputError> {
    let mut out = Vec::new();
    for (path, c) in parts.iter().zip(read_column(parts, "status")?) {
        let ca = c.str().map_err(|e| OutputError::table(path, e))?;
        out.extend(ca.iter().map(|s| s != Some(RunStatus::OK_TEXT)));
    }
    Ok(out)
}

/// A grouping value, hashable (floats by their bits).
#[derive(Clone, Debug, PartialEq, Eq, Hash)]
enum Key {
    Int(i64),
    UInt(u64),
    Float(u64),
    Str(String),
}

impl Key {
    fn cmp_value(&self, other: &Key) -> std::cmp::Ordering {
        match (self, other) {
            (Key::Int(a), Key::Int(b)) => a.cmp(b),
            (Key::UInt(a), Key::UInt(b)) => a.cmp(b),
            (Key::Float(a), Key::Float(b)) => f64::from_bits(*a).total_cmp(&f64::from_bits(*b)),
            (Key::Str(a), Key::Str(b)) => a.cmp(b),
            _ => std::cmp::Ordering::Equal,
        }
    }
}

/// A grouping column: each run's id into its distinct values.
struct KeyColumn {
    name: String,
    dtype: DataType,
    values: Vec<Key>,
    ids: Vec<u32>,
}

impl KeyColumn {
    fn new(name: &str, dtype: DataType) -> Self {
        KeyColumn {
            name: name.to_string(),
            dtype,
            values: Vec::new(),
            ids: Vec::new(),
        }
    }

    fn push_all(&mut self, keys: impl Iterator<Item = Key>) {
        // polars' hash map: its hasher is several times SipHash's speed, and
        // only lookups are made, so the result does not depend on its seed.
        let mut index: PlHashMap<Key, u32> = self
            .values
            .iter()
            .enumerate()
            .map(|(i, k)| (k.clone(), i as u32))
            .collect();
        for key in keys {
            let id = *index.entry(key.clone()).or_insert_with(|| {
                self.values.push(key);
                (self.values.len() - 1) as u32
            });
            self.ids.push(id);
        }
    }

    /// The values as a table column, in the given order of ids.
    fn to_column(&self, order: &[u32]) -> Column {
        let name: PlSmallStr = self.name.as_str().into();
        let pick = order.iter().map(|&i| &self.values[i as usize]);
        match self.dtype {
            DataType::Int64 => Column::new(
                name,
                pick.map(|k| if let Key::Int(v) = k { *v } else { 0 })
                    .collect::<Vec<i64>>(),
            ),
            DataType::UInt64 => Column::new(
                name,
                pick.map(|k| if let Key::UInt(v) = k { *v } else { 0 })
                    .collect::<Vec<u64>>(),
            ),
            DataType::String => Column::new(
                name,
                pick.map(|k| match k {
                    Key::Str(s) => s.clone(),
                    _ => String::new(),
                })
                .collect::<Vec<String>>(),
            ),
            _ => Column::new(
                name,
                pick.map(|k| match k {
                    Key::Float(b) => f64::from_bits(*b),
                    _ => f64::NAN,
                })
                .collect::<Vec<f64>>(),
            ),
        }
    }
}

/// Read a grouping column as ids. `bin` maps a float value to the value it
/// is grouped under (a design parameter's bin centre).
fn read_key(
    parts: &Parts,
    name: &str,
    bin: Option<&dyn Fn(f64) -> f64>,
) -> Result<KeyColumn, OutputError> {
    let columns = read_column(parts, name)?;
    let dtype = match (bin, columns.first()) {
        (Some(_), _) | (None, None) => DataType::Float64,
        (None, Some(c)) => c.dtype().clone(),
    };
    let mut key = KeyColumn::new(name, dtype.clone());
    for (path, c) in parts.iter().zip(&columns) {
        let bad = |e: PolarsError| OutputError::table(path, e);
        match (&dtype, bin) {
            (_, Some(bin)) => {
                let ca = c.cast(&DataType::Float64).map_err(bad)?;
                let ca = ca.f64().map_err(bad)?;
                key.push_all(
                    ca.iter()
                        .map(|v| Key::Float(bin(v.unwrap_or(f64::NAN)).to_bits())),
                );
            }
            (DataType::Int64, None) => {
                let ca = c.i64().map_err(bad)?;
                key.push_all(ca.iter().map(|v| Key::Int(v.unwrap_or(0))));
            }
            (DataType::UInt64, None) => {
                let ca = c.u64().map_err(bad)?;
                key.push_all(ca.iter().map(|v| Key::UInt(v.unwrap_or(0))));
            }
            (DataType::String, None) => {
                let ca = c.str().map_err(bad)?;
                key.push_all(ca.iter().map(|v| Key::Str(v.unwrap_or("").to_string())));
            }
            (DataType::Float64, None) => {
                let ca = c.f64().map_err(bad)?;
                key.push_all(
                    ca.iter()
                        .map(|v| Key::Float(v.unwrap_or(f64::NAN).to_bits())),
                );
            }
            (other, None) => {
                return Err(OutputError::Invalid {
                    path: path.clone(),
                    message: format!("cannot group by {name}: a column of type {other}"),
                });
            }
        }
    }
    Ok(key)
}

/// Runs sorted into groups: `rows[offsets[g]..offsets[g + 1]]` are the rows
/// of group g, groups in ascending order of their keys.
struct Groups {
    /// Per group, the id of each key column's value: group g's are
    /// `keys[g * width..(g + 1) * width]`.
    keys: Vec<u32>,
    width: usize,
    offsets: Vec<usize>,
    rows: Vec<u32>,
}

impl Groups {
    fn new(columns: &[&KeyColumn], runs: usize) -> Groups {
        // Each column's distinct values ranked in ascending order. Values
        // are distinct (floats by their bits) and `cmp_value` is a total
        // order on them, so ranks have no ties.
        let ranks: Vec<Vec<u32>> = columns
            .iter()
            .map(|c| {
                let mut order: Vec<u32> = (0..c.values.len() as u32).collect();
                order.sort_unstable_by(|&a, &b| {
                    c.values[a as usize].cmp_value(&c.values[b as usize])
                });
                let mut rank = vec![0u32; order.len()];
                for (r, &id) in order.iter().enumerate() {
                    rank[id as usize] = r as u32;
                }
                rank
            })
            .collect();
        // A run's key as one number: its ranks in mixed radix, which sorts
        // as the values do, column by column (the product of the columns'
        // distinct counts is at most runs^columns, and far below 2^128 for
        // any real sweep). Sorted with the row, equal keys keep row order.
        let code_of = |row: usize| -> u128 {
            columns.iter().zip(&ranks).fold(0u128, |code, (c, rank)| {
                code * c.values.len().max(1) as u128 + rank[c.ids[row] as usize] as u128
            })
        };
        let span = columns.iter().fold(1u128, |span, c| {
            span.saturating_mul(c.values.len().max(1) as u128)
        });
        let rows: Vec<u32> = if span <= runs as u128 {
            // As many codes as runs at most, as for a grid's own axes: a
            // counting sort by code, stable in row order, in the memory of
            // a code and a count per run.
            let codes: Vec<u32> = (0..runs).map(|row| code_of(row) as u32).collect();
            let mut next = vec![0u32; span as usize + 1];
            for &code in &codes {
                next[code as usize + 1] += 1;
            }
            for k in 0..span as usize {
                next[k + 1] += next[k];
            }
            let mut rows = vec![0u32; runs];
            for (row, &code) in codes.iter().enumerate() {
                rows[next[code as usize] as usize] = row as u32;
                next[code as usize] += 1;
            }
            rows
        } else {
            let mut coded: Vec<(u128, u32)> =
                (0..runs).map(|row| (code_of(row), row as u32)).collect();
            coded.sort_unstable();
            coded.into_iter().map(|(_, row)| row).collect()
        };
        // A group starts where a row's ids differ from the last group's key.
        let width = columns.len();
        let mut keys: Vec<u32> = Vec::new();
        let mut offsets = vec![0];
        for (k, &row) in rows.iter().enumerate() {
            let row = row as usize;
            let last = &keys[keys.len().saturating_sub(width)..];
            if k == 0 || columns.iter().zip(last).any(|(c, &id)| c.ids[row] != id) {
                if k > 0 {
                    offsets.push(k);
                }
                keys.extend(columns.iter().map(|c| c.ids[row]));
            }
        }
        if runs > 0 {
            offsets.push(runs);
        }
        Groups {
            keys,
            width,
            offsets,
            rows,
        }
    }

    /// Group g's id of each key column's value.
    fn key(&self, g: usize) -> &[u32] {
        &self.keys[g * self.width..(g + 1) * self.width]
    }

    fn len(&self) -> usize {
        self.offsets.len() - 1
    }

    fn rows(&self, g: usize) -> &[u32] {
        &self.rows[self.offsets[g]..self.offsets[g + 1]]
    }

    /// `runs` and `failed` of each group.
    fn counts(&self, failed: &[bool]) -> (Vec<u32>, Vec<u32>) {
        (0..self.len())
            .map(|g| {
                let rows = self.rows(g);
                let bad = rows.iter().filter(|&&r| failed[r as usize]).count();
                (rows.len() as u32, bad as u32)
            })
            .unzip()
    }
}

/// Min, median and max of the non-NaN values (None when there are none).
/// The median of an even count is the mean of the middle two.
fn summarise(values: &mut [f64]) -> [Option<f64>; 3] {
    if values.is_empty() {
        return [None; 3];
    }
    let n = values.len();
    let (min, max) = values
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), &v| {
            (lo.min(v), hi.max(v))
        });
    // Selection, not a sort: linear in the group's size.
    let (below, &mut upper, _) = values.select_nth_unstable_by(n / 2, f64::total_cmp);
    let median = if n % 2 == 1 {
        upper
    } else {
        let lower = below.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        (lower + upper) / 2.0
    };
    [Some(min), Some(median), Some(max)]
}

/// The min, median and max columns of `figure` per group.
fn figure_columns(figure: &str, values: &[f64], groups: &Groups) -> [Column; 3] {
    // Plain values, as long as every group has some: the column is then
    // built on this buffer, where options would take twice the pages and
    // a copy.
    let mut stats: [Vec<f64>; 3] = std::array::from_fn(|_| Vec::with_capacity(groups.len()));
    // The groups without a value, whose statistics are null; most often none.
    let mut empty_groups: Vec<usize> = Vec::new();
    let mut scratch = Vec::new();
    for g in 0..groups.len() {
        // A group of one run, as every group is along an axis of distinct
        // values (W1's thousand torques): its value is all three, the
        // same bits `summarise` gives, without its folds and selection.
        if let &[row] = groups.rows(g) {
            let mut v = values[row as usize];
            if v.is_nan() {
                empty_groups.push(g);
                v = f64::NAN;
            }
            for s in &mut stats {
                s.push(v);
            }
            continue;
        }
        scratch.clear();
        scratch.extend(
            groups
                .rows(g)
                .iter()
                .map(|&r| values[r as usize])
                .filter(|v| !v.is_nan()),
        );
        let summary = summarise(&mut scratch);
        if summary[0].is_none() {
            empty_groups.push(g);
        }
        for (k, s) in summary.into_iter().enumerate() {
            stats[k].push(s.unwrap_or(f64::NAN));
        }
    }
    let suffixes = ["min", "median", "max"];
    std::array::from_fn(|k| {
        let name: PlSmallStr = format!("{figure}_{}", suffixes[k]).into();
        let values = std::mem::take(&mut stats[k]);
        if empty_groups.is_empty() {
            super::owned_column(name, values)
        } else {
            let mut with_nulls: Vec<Option<f64>> = values.into_iter().map(Some).collect();
            for &g in &empty_groups {
                with_nulls[g] = None;
            }
            Column::new(name, with_nulls)
        }
    })
}

fn table_error(path: PathBuf) -> impl Fn(PolarsError) -> OutputError {
    move |e| OutputError::table(&path, e)
}

/// Speed limit, final speed and t90 (min, median, max, and run counts) by
/// `group_by`, sorted by it.
pub fn speed_limits(table: &RunsTable, group_by: &[String]) -> Result<DataFrame, OutputError> {
    let err = table_error(table.out_dir.join("speed_limits.parquet"));
    let (parts, failed) = (&table.parts, &table.failed);
    let keys = group_by
        .iter()
        .map(|name| read_key(parts, name, None))
        .collect::<Result<Vec<_>, _>>()?;
    let groups = Groups::new(&keys.iter().collect::<Vec<_>>(), failed.len());
    let mut columns: Vec<Column> = keys
        .iter()
        .enumerate()
        .map(|(k, key)| {
            let ids: Vec<u32> = (0..groups.len()).map(|g| groups.key(g)[k]).collect();
            key.to_column(&ids)
        })
        .collect();
    let (runs, bad) = groups.counts(failed);
    columns.push(Column::new("runs".into(), runs));
    columns.push(Column::new("failed".into(), bad));
    for figure in SPEED_FIGURES {
        let values = read_figure(parts, figure)?;
        columns.extend(figure_columns(figure, &values, &groups));
    }
    DataFrame::new(groups.len(), columns).map_err(err)
}

/// The centre of the bin a design value falls in: bins of equal width in
/// the design's scale, the last one closed.
fn bin_centre(x: f64, min: f64, max: f64, log: bool) -> f64 {
    let bins = DESIGN_BINS as f64;
    if log {
        // Equal ratios: bin k spans min·q^k..min·q^(k+1), q = (max/min)^(1/bins).
        let ratio = (max / min).powf(1.0 / bins);
        let mut centre = min * ratio.sqrt();
        for k in 1..DESIGN_BINS {
            let edge = min * ratio.powi(k as i32);
            if x >= edge {
                centre = edge * ratio.sqrt();
            }
        }
        centre
    } else {
        let width = (max - min) / bins;
        let mut centre = min + 0.5 * width;
        for k in 1..DESIGN_BINS {
            let edge = min + width * k as f64;
            if x >= edge {
                centre = edge + 0.5 * width;
            }
        }
        centre
    }
}

/// Peak and swing figures (min, median, max) along each axis, one row per
/// value of each axis: columns `axis`, `value`, `runs`, `failed` and the
/// statistics.
pub fn oscillation(table: &RunsTable, axes: &[OscillationAxis]) -> Result<DataFrame, OutputError> {
    let err = table_error(table.out_dir.join("oscillation.parquet"));
    let (parts, failed) = (&table.parts, &table.failed);
    let mut axis_groups = Vec::new();
    for axis in axes {
        let key = match axis {
            OscillationAxis::Grid(name) => read_key(parts, name, Some(&|x| x))?,
            OscillationAxis::Design {
                name,
                min,
                max,
                log,
            } => read_key(parts, name, Some(&|x| bin_centre(x, *min, *max, *log)))?,
        };
        let groups = Groups::new(&[&key], failed.len());
        let values: Vec<f64> = (0..groups.len())
            .map(|g| match &key.values[groups.key(g)[0] as usize] {
                Key::Float(b) => f64::from_bits(*b),
                _ => f64::NAN,
            })
            .collect();
        axis_groups.push((axis.name().to_string(), values, groups));
    }
    let mut names = Vec::new();
    let mut values = Vec::new();
    let mut runs = Vec::new();
    let mut bad = Vec::new();
    for (name, axis_values, groups) in &axis_groups {
        let (r, b) = groups.counts(failed);
        names.extend(std::iter::repeat_n(name.as_str(), groups.len()));
        values.extend_from_slice(axis_values);
        runs.extend(r);
        bad.extend(b);
    }
    let rows = names.len();
    let mut columns = vec![
        Column::new("axis".into(), names),
        Column::new("value".into(), values),
        Column::new("runs".into(), runs),
        Column::new("failed".into(), bad),
    ];
    for figure in OSCILLATION_FIGURES {
        // Each figure is read once and summarised along every axis.
        let figure_values = read_figure(parts, figure)?;
        let mut joined: Option<[Column; 3]> = None;
        for (_, _, groups) in &axis_groups {
            let these = figure_columns(figure, &figure_values, groups);
            match &mut joined {
                None => joined = Some(these),
                Some(all) => {
                    for (a, t) in all.iter_mut().zip(&these) {
                        a.append(t).map_err(&err)?;
                    }
                }
            }
        }
        let empty = Groups::new(&[], 0);
        columns.extend(joined.unwrap_or_else(|| figure_columns(figure, &[], &empty)));
    }
    let mut df = DataFrame::new(rows, columns).map_err(&err)?;
    df.rechunk_mut();
    Ok(df)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn summarise_is_min_median_max() {
        assert_eq!(summarise(&mut []), [None, None, None]);
        assert_eq!(
            summarise(&mut [3.0, 1.0, 2.0]),
            [Some(1.0), Some(2.0), Some(3.0)]
        );
        assert_eq!(
            summarise(&mut [4.0, 1.0, 2.0, 3.0]),
            [Some(1.0), Some(2.5), Some(4.0)]
        );
    }

    #[test]
    fn groups_of_one_summarise_as_larger_groups_do() {
        // Groups of one (with a NaN, a signed zero) beside larger groups:
        // every statistic the bits of `summarise`, NaN groups null.
        let keys = [1, 2, 2, 3, 4, 5, 5, 5, 6];
        let values = [
            3.5,
            1.0,
            f64::NAN,
            -0.0,
            f64::NAN,
            2.0,
            f64::NAN,
            4.0,
            -1e300,
        ];
        let mut key = KeyColumn::new("k", DataType::Int64);
        key.push_all(keys.into_iter().map(Key::Int));
        let g = Groups::new(&[&key], keys.len());
        let columns = figure_columns("x", &values, &g);
        for grp in 0..g.len() {
            let mut v: Vec<f64> = g.rows(grp).iter().map(|&r| values[r as usize]).collect();
            v.retain(|x| !x.is_nan());
            let want = summarise(&mut v);
            for (k, column) in columns.iter().enumerate() {
                let got = column.f64().unwrap().get(grp);
                assert_eq!(
                    got.map(f64::to_bits),
                    want[k].map(f64::to_bits),
                    "group {grp}"
                );
            }
        }
        assert_eq!(columns[0].null_count(), 1);
        // And by hand: the group {2, NaN, 4} and the group of −0.0.
        let row = |grp: usize| -> Vec<Option<u64>> {
            let stat = |c: &Column| c.f64().unwrap().get(grp).map(f64::to_bits);
            columns.iter().map(stat).collect()
        };
        assert_eq!(row(4), [2.0, 3.0, 4.0].map(|x: f64| Some(x.to_bits())));
        assert_eq!(row(2), [Some((-0.0f64).to_bits()); 3]);
        assert_eq!(row(3), [None; 3]);
    }

    #[test]
    fn groups_are_sorted_by_key_values_and_keep_row_order() {
        let mut gear = KeyColumn::new("gear", DataType::Int64);
        gear.push_all([2, 1, 2, 1, 3].into_iter().map(Key::Int));
        let mut torque = KeyColumn::new("t", DataType::Float64);
        torque.push_all(
            [40.0, 40.0, 20.0, 40.0, 20.0]
                .into_iter()
                .map(|x: f64| Key::Float(x.to_bits())),
        );
        let g = Groups::new(&[&gear, &torque], 5);
        let shown: Vec<(i64, f64, Vec<u32>)> = (0..g.len())
            .map(|k| {
                let Key::Int(a) = gear.values[g.key(k)[0] as usize] else {
                    unreachable!()
                };
                let Key::Float(b) = torque.values[g.key(k)[1] as usize] else {
                    unreachable!()
                };
                (a, f64::from_bits(b), g.rows(k).to_vec())
            })
            .collect();
        assert_eq!(
            shown,
            vec![
                (1, 40.0, vec![1, 3]),
                (2, 20.0, vec![2]),
                (2, 40.0, vec![0]),
                (3, 20.0, vec![4]),
            ]
        );
    }

    #[test]
    fn groups_match_the_rows_sorted_by_key_values_then_row() {
        // Keys with signed zeros, a NaN, repeats and strings, in several
        // columns: the groups must be the runs of equal keys in the rows
        // sorted by value, column by column, then by row.
        let floats = [0.0, -0.0, 1.5, f64::NAN, -2.0, 1.5, 0.0, 7.0];
        let words = ["b", "a", "b", "c", "a"];
        let mut state = 12345u64;
        let mut next = |n: usize| {
            state = state
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (state >> 33) as usize % n
        };
        let runs = 200;
        let (mut f, mut w, mut i) = (
            KeyColumn::new("f", DataType::Float64),
            KeyColumn::new("w", DataType::String),
            KeyColumn::new("i", DataType::Int64),
        );
        let picks: Vec<(usize, usize, i64)> = (0..runs)
            .map(|_| (next(floats.len()), next(words.len()), next(3) as i64 - 1))
            .collect();
        f.push_all(picks.iter().map(|p| Key::Float(floats[p.0].to_bits())));
        w.push_all(picks.iter().map(|p| Key::Str(words[p.1].to_string())));
        i.push_all(picks.iter().map(|p| Key::Int(p.2)));
        let columns = [&f, &w, &i];
        let g = Groups::new(&columns, runs);
        assert_groups_sort_rows(&g, &columns, runs);
        // By value first: signed zeros apart, -0 first, NaN last.
        let mut leading: Vec<u64> = (0..g.len())
            .map(|k| match f.values[g.key(k)[0] as usize] {
                Key::Float(b) => b,
                _ => unreachable!(),
            })
            .collect();
        leading.dedup();
        let want: Vec<u64> = [-2.0, -0.0, 0.0, 1.5, 7.0, f64::NAN]
            .iter()
            .map(|x: &f64| x.to_bits())
            .collect();
        assert_eq!(leading, want);
        let empty = Groups::new(&columns, 0);
        assert_eq!(empty.len(), 0);
        let one = Groups::new(&[], 3);
        assert_eq!((one.len(), one.rows(0)), (1, &[0u32, 1, 2][..]));
    }

    /// `g` is the runs of equal keys in the rows sorted by value, column
    /// by column, then by row.
    fn assert_groups_sort_rows(g: &Groups, columns: &[&KeyColumn], runs: usize) {
        let key_of = |row: usize| -> Vec<u32> { columns.iter().map(|c| c.ids[row]).collect() };
        let mut rows: Vec<usize> = (0..runs).collect();
        rows.sort_by(|&a, &b| {
            columns
                .iter()
                .map(|c| c.values[c.ids[a] as usize].cmp_value(&c.values[c.ids[b] as usize]))
                .find(|o| o.is_ne())
                .unwrap_or(std::cmp::Ordering::Equal)
                .then(a.cmp(&b))
        });
        let mut expected: Vec<(Vec<u32>, Vec<u32>)> = Vec::new();
        for row in rows {
            match expected.last_mut() {
                Some((key, members)) if *key == key_of(row) => members.push(row as u32),
                _ => expected.push((key_of(row), vec![row as u32])),
            }
        }
        let got: Vec<(Vec<u32>, Vec<u32>)> = (0..g.len())
            .map(|k| (g.key(k).to_vec(), g.rows(k).to_vec()))
            .collect();
        assert_eq!(got, expected);
    }

    #[test]
    fn groups_of_more_keys_than_runs_sort_the_same_way() {
        // Three columns of 2,000 distinct values: 8·10⁹ combinations, more
        // than runs, so the codes are sorted, not counted.
        let runs = 2000;
        let mut cols: Vec<KeyColumn> = (0..3)
            .map(|k| KeyColumn::new(&format!("c{k}"), DataType::Int64))
            .collect();
        for (k, c) in cols.iter_mut().enumerate() {
            c.push_all((0..runs as i64).map(|r| Key::Int((r * (7 + 2 * k as i64)) % 2003 - 1000)));
        }
        let columns: Vec<&KeyColumn> = cols.iter().collect();
        assert!(
            columns
                .iter()
                .map(|c| c.values.len() as u128)
                .product::<u128>()
                > runs as u128
        );
        let g = Groups::new(&columns, runs);
        assert_groups_sort_rows(&g, &columns, runs);
    }

    #[test]
    fn design_bins_cover_the_range() {
        assert_eq!(bin_centre(0.0, 0.0, 10.0, false), 0.5);
        assert_eq!(bin_centre(9.99, 0.0, 10.0, false), 9.5);
        assert_eq!(bin_centre(10.0, 0.0, 10.0, false), 9.5);
        let c = bin_centre(1.0, 1.0, 100.0, true);
        assert!((c - 10f64.powf(0.1)).abs() < 1e-12);
    }
}
