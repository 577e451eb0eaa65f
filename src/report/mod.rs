//! Figures and sensitivity reports from the tables a sweep wrote.
//!
//! * [`plot`] draws the paper's figures (speed performance, time response,
//!   frequency response) and an oscillation map, as PNG or SVG.
//! * [`sensitivity`] measures how each figure of METRICS.md responds to
//!   each swept parameter, with the method the sweep's plan allows.
//! * [`compare`] compares two sweeps of one plan run by run.
//! * [`markdown`] writes it all as one Markdown file (and JSON).
//!
//! Only [`crate::output::read`] touches polars: this module works on the
//! plain vectors it returns.

pub mod compare;
pub mod markdown;
pub mod plot;
pub mod sensitivity;

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use serde::Serialize;

use crate::metrics::FIGURE_COLUMNS;
use crate::output::OutputError;
use crate::output::manifest::{Manifest, write_json, write_text_atomic};
use crate::output::read::{Table, read_manifest, read_runs};
use crate::sweep::file::SweepSpec;
use crate::sweep::plan::Plan;

/// Why a report or figure could not be made: always bad input (exit 2).
#[derive(Debug, thiserror::Error)]
pub enum ReportError {
    /// A table or manifest could not be read.
    #[error(transparent)]
    Output(#[from] OutputError),
    /// The input is not what the command needs.
    #[error("{0}")]
    Invalid(String),
}

impl ReportError {
    pub(crate) fn invalid(message: impl Into<String>) -> Self {
        ReportError::Invalid(message.into())
    }
}

/// A finished results folder: its manifest, the plan its sweep file
/// makes, and the runs table.
#[derive(Debug)]
pub struct Results {
    /// The folder.
    pub dir: PathBuf,
    /// Its `manifest.json`.
    pub manifest: Manifest,
    /// The sweep file, re-read from the text the manifest keeps.
    pub spec: SweepSpec,
    /// Its plan.
    pub plan: Plan,
    /// The runs table, in run order.
    pub runs: Table,
    row_of: HashMap<u64, usize>,
}

impl Results {
    /// Load a results folder written by `drivesweep run` or `merge`.
    pub fn load(dir: &Path) -> Result<Results, ReportError> {
        if !dir.is_dir() {
            return Err(ReportError::invalid(format!(
                "{}: not a folder (expected the output folder of `drivesweep run`)",
                dir.display()
            )));
        }
        let manifest = read_manifest(dir)?;
        let source_path = PathBuf::from(&manifest.sweep.path);
        let spec = SweepSpec::parse(&source_path, &manifest.sweep.text).map_err(|e| {
            ReportError::invalid(format!(
                "{}: the sweep file kept in its manifest no longer reads: {e}",
                dir.display()
            ))
        })?;
        let plan = Plan::new(&spec).map_err(|e| {
            ReportError::invalid(format!(
                "{}: the sweep file kept in its manifest no longer plans: {e}",
                dir.display()
            ))
        })?;
        // A different drivesweep may plan other runs from the same text;
        // then the parameters this module decodes would not be the rows'.
        if plan.hash() != manifest.plan_hash {
            return Err(ReportError::invalid(format!(
                "{}: its manifest's plan hash {} is not the hash {} of the plan its sweep file \
                 makes now (written by drivesweep {}?); rerun the sweep",
                dir.display(),
                short_hash(&manifest.plan_hash),
                short_hash(plan.hash()),
                manifest.drivesweep_version
            )));
        }
        let runs = read_runs(dir, None)?;
        for name in FIGURE_COLUMNS.iter().chain(&["run_id", "case", "status"]) {
            if !runs.has(name) {
                return Err(ReportError::invalid(format!(
                    "{}: the runs table has no column {name}",
                    dir.display()
                )));
            }
        }
        let row_of = runs
            .run_ids()
            .into_iter()
            .enumerate()
            .map(|(row, id)| (id, row))
            .collect();
        Ok(Results {
            dir: dir.to_path_buf(),
            manifest,
            spec,
            plan,
            runs,
            row_of,
        })
    }

    /// The row of run `run_id` in [`Results::runs`], if the table has it.
    pub fn row(&self, run_id: u64) -> Option<usize> {
        self.row_of.get(&run_id).copied()
    }

    /// A numeric column of the runs table (figures, parameters).
    pub fn column(&self, name: &str) -> Result<&[f64], ReportError> {
        self.runs.number(name).ok_or_else(|| {
            ReportError::invalid(format!(
                "{}: the runs table has no numeric column {name}",
                self.dir.display()
            ))
        })
    }

    /// The run chosen by `--run` or `--case` (the case's first run), or
    /// None when neither is given.
    pub fn choose_run(
        &self,
        run_id: Option<u64>,
        case: Option<&str>,
    ) -> Result<Option<u64>, ReportError> {
        if let Some(id) = run_id {
            if self.row(id).is_none() {
                return Err(ReportError::invalid(format!(
                    "{}: no run {id} (the plan has runs 0..{})",
                    self.dir.display(),
                    self.plan.len()
                )));
            }
            return Ok(Some(id));
        }
        let Some(name) = case else { return Ok(None) };
        let names: Vec<&str> = self.plan.case_names().collect();
        let Some(k) = names.iter().position(|c| *c == name) else {
            return Err(ReportError::invalid(format!(
                "{}: no case {name:?}; the cases are {}",
                self.dir.display(),
                names
                    .iter()
                    .map(|n| format!("{n:?}"))
                    .collect::<Vec<_>>()
                    .join(", ")
            )));
        };
        let first = self.plan.case_runs(k).start;
        Ok(Some(first))
    }
}

/// The first 12 hex digits of a hash, enough to tell plans apart in text.
pub fn short_hash(hash: &str) -> &str {
    &hash[..hash.len().min(12)]
}

/// Output format of a report on stdout.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ReportFormat {
    /// The Markdown report.
    Markdown,
    /// The same numbers as JSON.
    Json,
}

/// What `drivesweep report` was asked for.
#[derive(Clone, Debug)]
pub struct ReportOptions {
    /// The results folder to report on.
    pub results: PathBuf,
    /// The folder of last night's (or any earlier) sweep of the same plan.
    pub baseline: Option<PathBuf>,
    /// Where to write `report.md`, `report.json` and `figures/`.
    pub out_dir: PathBuf,
    /// Largest relative change of a figure that is not a change, as a
    /// fraction (0.01 for `--max-change 1`).
    pub max_change: f64,
    /// Image format of the figures embedded in the report.
    pub figure_format: plot::ImageFormat,
}

/// The whole report as JSON.
#[derive(Clone, Debug, Serialize)]
pub struct Report {
    /// drivesweep's version.
    pub drivesweep_version: String,
    /// The sweep's name.
    pub sweep: String,
    /// The sweep's description.
    pub description: String,
    /// The results folder.
    pub results: String,
    /// The plan hash.
    pub plan_hash: String,
    /// Runs in the tables.
    pub runs: usize,
    /// Runs whose status is not `ok`.
    pub runs_failed: usize,
    /// How each figure responds to each swept parameter.
    pub sensitivity: sensitivity::Sensitivity,
    /// The comparison with the baseline, when one was given.
    pub comparison: Option<compare::Comparison>,
    /// The figures written beside the report (paths relative to it).
    pub figures: Vec<markdown::FigureLink>,
    /// Figures that could not be drawn from these tables, and why.
    pub figures_skipped: Vec<(String, String)>,
}

/// What `drivesweep report` produced.
#[derive(Clone, Debug)]
pub struct ReportOutcome {
    /// The report.
    pub report: Report,
    /// The Markdown text (also in `report.md`).
    pub markdown: String,
    /// The JSON text (also in `report.json`).
    pub json: String,
    /// `report.md`.
    pub markdown_path: PathBuf,
    /// `report.json`.
    pub json_path: PathBuf,
}

impl ReportOutcome {
    /// Whether the baseline comparison found changes beyond the threshold.
    pub fn changed(&self) -> bool {
        self.report
            .comparison
            .as_ref()
            .is_some_and(compare::Comparison::changed)
    }
}

/// Build the report: sensitivity, the comparison with the baseline, the
/// figures; write `report.md`, `report.json` and `figures/` to the output
/// folder.
pub fn report(options: &ReportOptions) -> Result<ReportOutcome, ReportError> {
    if !(options.max_change.is_finite() && options.max_change >= 0.0) {
        return Err(ReportError::invalid(format!(
            "--max-change: expected a percentage >= 0, got {}",
            options.max_change * 100.0
        )));
    }
    let results = Results::load(&options.results)?;
    // Check the baseline before the long part, so a wrong plan fails fast.
    let comparison = match &options.baseline {
        Some(dir) => {
            let baseline = Results::load(dir)?;
            Some(compare::compare(&results, &baseline, options.max_change)?)
        }
        None => None,
    };
    let sensitivity = sensitivity::analyse(&results)?;
    std::fs::create_dir_all(&options.out_dir).map_err(|e| OutputError::io(&options.out_dir, e))?;
    let figure_dir = options.out_dir.join("figures");
    let (figures, figures_skipped) =
        markdown::draw_figures(&results, &figure_dir, options.figure_format)?;
    let statuses = results.runs.text("status").unwrap_or_default();
    let report = Report {
        drivesweep_version: env!("CARGO_PKG_VERSION").to_string(),
        sweep: results.spec.name.clone(),
        description: results.spec.description.clone(),
        results: results.dir.display().to_string(),
        plan_hash: results.manifest.plan_hash.clone(),
        runs: results.runs.rows,
        runs_failed: statuses.iter().filter(|s| *s != "ok").count(),
        sensitivity,
        comparison,
        figures,
        figures_skipped,
    };
    let markdown = markdown::render(&report, options.max_change);
    let json = serde_json::to_string_pretty(&report)
        .map_err(|e| ReportError::invalid(format!("cannot write the report as JSON: {e}")))?;
    let markdown_path = options.out_dir.join("report.md");
    let json_path = options.out_dir.join("report.json");
    write_text_atomic(&markdown_path, &markdown)?;
    write_json(&json_path, &report)?;
    Ok(ReportOutcome {
        report,
        markdown,
        json,
        markdown_path,
        json_path,
    })
}
