//! Two sweeps of one plan, compared run by run.
//!
//! # Which sweeps compare
//!
//! Runs are matched by `run_id`, so both sweeps must plan the same runs in
//! the same order: the same grid axes (values and order), the same design
//! (method, samples, seed, levels, ranges) and the same cases, each with
//! the same runs. That is checked on the plans' canonical descriptions
//! (what the plan hash is a hash of); any difference there is refused as
//! "another plan". The values a case holds fixed (MODEL.md's defaults,
//! `[base]`, the case's own settings, its duration) may differ: they are
//! listed as parameter changes and the comparison goes on, so the effect
//! of, say, a stiffer clutch on every figure shows run by run. Two sweeps
//! of one sweep file (the nightly job) have equal plan hashes.
//!
//! # What counts as a change
//!
//! A figure of a run changed when `|new − old| > max(p·|old|, floor)`, p
//! the `--max-change` fraction and `floor` the figure's absolute tolerance
//! from METRICS.md ([`change_floor`]): a difference two correct
//! implementations may show is no change, so a figure near zero (a peak
//! time at 0 s, a swing of 1e-9 rad) is not flagged for noise. NaN against
//! NaN is equal (a t90 never reached stays never reached); NaN against a
//! number is a change. A run whose status changed, and a run in one table
//! only, are changes too.

use serde::Serialize;

use super::{ReportError, Results, short_hash};
use crate::metrics::{FIGURE_COLUMNS, FIGURE_UNITS};
use crate::params::PARAM_SPECS;
use crate::sweep::file::DURATION;
use crate::sweep::plan::PlannedRun;

/// Runs listed per changed figure.
pub const WORST_RUNS: usize = 5;
/// Run ids listed when runs are only in one table, or status changed.
pub const LISTED_RUNS: usize = 20;

/// The absolute floor below which a difference in `figure` is no change:
/// METRICS.md's absolute tolerance of the figure (2 ms for times, 1e-6 in
/// the figure's unit for speeds, peaks, swings and energy) and 1e-12 for
/// the closed-form figures, whose tolerance is relative only.
pub fn change_floor(figure: &str) -> f64 {
    if figure.ends_with("_s") {
        2e-3
    } else if figure.starts_with("speed_limit")
        || figure.starts_with("rev_limited")
        || figure.starts_with("mode1_")
        || figure.starts_with("frf_peak")
    {
        1e-12
    } else {
        1e-6
    }
}

/// A value held fixed in a case that differs between the two sweeps.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct ParameterChange {
    /// The case.
    pub case: String,
    /// The parameter (or `duration_s`).
    pub parameter: String,
    /// Its value in the baseline.
    pub baseline: String,
    /// Its value now.
    pub current: String,
}

/// One run's change of one figure.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct RunChange {
    /// The run.
    pub run_id: u64,
    /// Its case.
    pub case: String,
    /// The swept parameters' values, "name = value, ...".
    pub parameters: String,
    /// The baseline's value (None for NaN).
    pub baseline: Option<f64>,
    /// The current value (None for NaN).
    pub current: Option<f64>,
    /// |new − old| / |old| (None when either is NaN or old is 0).
    pub relative_change: Option<f64>,
}

/// A figure that changed in some runs.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct FigureChange {
    /// The figure.
    pub figure: String,
    /// Its unit.
    pub unit: String,
    /// Its absolute floor, in its unit.
    pub floor: f64,
    /// Runs in which it changed.
    pub runs_changed: usize,
    /// Runs in which it became or stopped being NaN.
    pub runs_nan_changed: usize,
    /// The largest relative change among finite values.
    pub largest_relative_change: Option<f64>,
    /// The worst runs, by change over the threshold.
    pub worst: Vec<RunChange>,
}

/// A run whose status changed.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct StatusChange {
    /// The run.
    pub run_id: u64,
    /// Status in the baseline.
    pub baseline: String,
    /// Status now.
    pub current: String,
}

/// The comparison of a sweep with its baseline.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Comparison {
    /// The baseline folder.
    pub baseline: String,
    /// Its plan hash.
    pub baseline_plan_hash: String,
    /// Whether the plan hashes are equal (else only fixed values differ).
    pub same_plan_hash: bool,
    /// The threshold, as a fraction.
    pub max_change: f64,
    /// Runs in both tables.
    pub runs_compared: usize,
    /// Fixed values that differ.
    pub parameter_changes: Vec<ParameterChange>,
    /// Runs only in the current table (count, and the first ids).
    pub runs_only_current: (usize, Vec<u64>),
    /// Runs only in the baseline.
    pub runs_only_baseline: (usize, Vec<u64>),
    /// Runs whose status changed (count, and the first ones).
    pub status_changes: (usize, Vec<StatusChange>),
    /// Figures that changed somewhere, in METRICS.md order.
    pub changed: Vec<FigureChange>,
    /// Figures unchanged in every run.
    pub unchanged: Vec<String>,
}

impl Comparison {
    /// Whether anything changed beyond the threshold.
    pub fn changed(&self) -> bool {
        !self.changed.is_empty()
            || self.status_changes.0 > 0
            || self.runs_only_current.0 > 0
            || self.runs_only_baseline.0 > 0
    }
}

/// The plan lines that fix which runs there are: everything of the
/// canonical description but the cases' fixed values.
fn structure(results: &Results) -> Vec<String> {
    let mut lines: Vec<String> = results
        .plan
        .canonical_description()
        .lines()
        .filter(|l| !l.starts_with("case "))
        .map(str::to_string)
        .collect();
    for (k, name) in results.plan.case_names().enumerate() {
        let r = results.plan.case_runs(k);
        let pinned: Vec<&str> = results.plan.pinned_axes(k).collect();
        lines.push(format!(
            "case {name:?}: runs {}..{}, pins [{}]",
            r.start,
            r.end,
            pinned.join(", ")
        ));
    }
    lines
}

fn refuse_other_plan(current: &Results, baseline: &Results) -> Result<(), ReportError> {
    let (a, b) = (structure(baseline), structure(current));
    if a == b {
        return Ok(());
    }
    let first = (0..a.len().max(b.len()))
        .find(|&i| a.get(i) != b.get(i))
        .unwrap_or(0);
    let show = |v: &[String]| v.get(first).cloned().unwrap_or_else(|| "(nothing)".into());
    Err(ReportError::invalid(format!(
        "cannot compare {} with baseline {}: the plans differ (plan {} of {} runs against \
         baseline plan {} of {} runs).\n  baseline: {}\n  current:  {}\nA run-by-run \
         comparison needs the same runs: the same grid axes, design and cases; only the values \
         the cases hold fixed may differ. Compare sweeps of the same sweep file.",
        current.dir.display(),
        baseline.dir.display(),
        short_hash(current.plan.hash()),
        current.plan.len(),
        short_hash(baseline.plan.hash()),
        baseline.plan.len(),
        show(&a),
        show(&b),
    )))
}

/// A parameter's value in a run, as text (`gear_ratios` as a list).
fn param_text(run: &PlannedRun, name: &str) -> String {
    match name {
        "gear" => run.spec.params.gear.to_string(),
        "gear_ratios" => format!("{:?}", run.spec.params.gear_ratios.as_slice()),
        DURATION => run.spec.duration_s.to_string(),
        _ => run
            .spec
            .params
            .get(name)
            .map_or_else(String::new, |v| v.to_string()),
    }
}

fn parameter_changes(current: &Results, baseline: &Results) -> Vec<ParameterChange> {
    let varying = current.plan.varying_parameters();
    let mut out = Vec::new();
    for (k, case) in current.plan.case_names().enumerate() {
        let (ra, rb) = (current.plan.case_runs(k), baseline.plan.case_runs(k));
        if ra.is_empty() || rb.is_empty() {
            continue;
        }
        let (a, b) = (current.plan.run(ra.start), baseline.plan.run(rb.start));
        let names = PARAM_SPECS.iter().map(|s| s.name).chain([DURATION]);
        for name in names.filter(|n| !varying.iter().any(|v| v == n)) {
            let (now, then) = (param_text(&a, name), param_text(&b, name));
            if now != then {
                out.push(ParameterChange {
                    case: case.to_string(),
                    parameter: name.to_string(),
                    baseline: then,
                    current: now,
                });
            }
        }
    }
    out
}

/// Compare `current` with `baseline`, run by run. Refuses (bad input)
/// when the plans differ in more than fixed values.
pub fn compare(
    current: &Results,
    baseline: &Results,
    max_change: f64,
) -> Result<Comparison, ReportError> {
    refuse_other_plan(current, baseline)?;
    let ids = current.runs.run_ids();
    let base_ids = baseline.runs.run_ids();
    let pairs: Vec<(u64, usize, usize)> = ids
        .iter()
        .enumerate()
        .filter_map(|(row, &id)| baseline.row(id).map(|b| (id, row, b)))
        .collect();
    let only = |ids: &[u64], other: &Results| {
        let v: Vec<u64> = ids
            .iter()
            .copied()
            .filter(|&id| other.row(id).is_none())
            .collect();
        (v.len(), v.into_iter().take(LISTED_RUNS).collect::<Vec<_>>())
    };
    let runs_only_current = only(&ids, baseline);
    let runs_only_baseline = only(&base_ids, current);
    let empty: &[String] = &[];
    let (status, base_status) = (
        current.runs.text("status").unwrap_or(empty),
        baseline.runs.text("status").unwrap_or(empty),
    );
    let status_list: Vec<StatusChange> = pairs
        .iter()
        .filter(|&&(_, a, b)| status[a] != base_status[b])
        .map(|&(id, a, b)| StatusChange {
            run_id: id,
            baseline: base_status[b].clone(),
            current: status[a].clone(),
        })
        .collect();
    let status_changes = (
        status_list.len(),
        status_list.into_iter().take(LISTED_RUNS).collect(),
    );
    let varying = current.plan.varying_parameters();
    let describe = |id: u64| -> (String, String) {
        let run = current.plan.run(id);
        let text = varying
            .iter()
            .map(|n| format!("{n} = {}", param_text(&run, n)))
            .collect::<Vec<_>>()
            .join(", ");
        (run.case.to_string(), text)
    };
    let mut changed = Vec::new();
    let mut unchanged = Vec::new();
    for (figure, unit) in FIGURE_COLUMNS.iter().zip(FIGURE_UNITS) {
        let (now, then) = (current.column(figure)?, baseline.column(figure)?);
        let floor = change_floor(figure);
        // (score, run, old, new): score = |Δ| over the threshold, ∞ for NaN.
        let mut moved: Vec<(f64, u64, f64, f64)> = Vec::new();
        for &(id, a, b) in &pairs {
            let (new, old) = (now[a], then[b]);
            if new.is_nan() && old.is_nan() {
                continue;
            }
            let limit = (max_change * old.abs()).max(floor);
            let delta = (new - old).abs();
            if new.is_nan() || old.is_nan() || delta.is_nan() {
                moved.push((f64::INFINITY, id, old, new));
            } else if delta > limit {
                moved.push((delta / limit, id, old, new));
            }
        }
        if moved.is_empty() {
            unchanged.push(figure.to_string());
            continue;
        }
        let relative = |old: f64, new: f64| {
            let r = (new - old).abs() / old.abs();
            r.is_finite().then_some(r)
        };
        let runs_nan_changed = moved.iter().filter(|m| m.0.is_infinite()).count();
        let largest_relative_change = moved
            .iter()
            .filter_map(|m| relative(m.2, m.3))
            .reduce(f64::max);
        moved.sort_by(|x, y| y.0.total_cmp(&x.0).then(x.1.cmp(&y.1)));
        let worst = moved
            .iter()
            .take(WORST_RUNS)
            .map(|&(_, id, old, new)| {
                let (case, parameters) = describe(id);
                RunChange {
                    run_id: id,
                    case,
                    parameters,
                    baseline: (!old.is_nan()).then_some(old),
                    current: (!new.is_nan()).then_some(new),
                    relative_change: relative(old, new),
                }
            })
            .collect();
        changed.push(FigureChange {
            figure: figure.to_string(),
            unit: unit.to_string(),
            floor,
            runs_changed: moved.len(),
            runs_nan_changed,
            largest_relative_change,
            worst,
        });
    }
    Ok(Comparison {
        baseline: baseline.dir.display().to_string(),
        baseline_plan_hash: baseline.manifest.plan_hash.clone(),
        same_plan_hash: baseline.manifest.plan_hash == current.manifest.plan_hash,
        max_change,
        runs_compared: pairs.len(),
        parameter_changes: parameter_changes(current, baseline),
        runs_only_current,
        runs_only_baseline,
        status_changes,
        changed,
        unchanged,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn floors_follow_metrics_tolerances() {
        assert_eq!(change_floor("t90_s"), 2e-3);
        assert_eq!(change_floor("clutch_defl_peak_time_s"), 2e-3);
        assert_eq!(change_floor("final_speed_mps"), 1e-6);
        assert_eq!(change_floor("speed_limit_kmh"), 1e-12);
        assert_eq!(change_floor("mode1_zeta"), 1e-12);
        assert_eq!(change_floor("axle_defl_swing"), 1e-6);
    }
}
