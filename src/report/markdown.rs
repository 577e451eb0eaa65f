//! The report as Markdown: fit for a CI job summary (GitHub renders the
//! tables; the images are relative links to the files beside the report,
//! which show where the report folder is browsed or uploaded).

use std::fmt::Write as _;
use std::path::Path;

use serde::Serialize;

use super::compare::Comparison;
use super::plot::{ImageFormat, PlotOptions, fmt_sig, plot_results};
use super::sensitivity::{Cell, Estimate, Group, Sensitivity};
use super::{Report, ReportError, Results, short_hash};

/// A figure written beside the report.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct FigureLink {
    /// The figure's name (`speed-performance`, ...).
    pub figure: String,
    /// Its file, relative to the report.
    pub path: String,
    /// What it shows.
    pub caption: String,
}

/// Draw every figure the results allow into `dir` (a `figures/` folder
/// beside the report); returns the links and the figures skipped, with why.
#[allow(clippy::type_complexity)]
pub fn draw_figures(
    results: &Results,
    dir: &Path,
    format: ImageFormat,
) -> Result<(Vec<FigureLink>, Vec<(String, String)>), ReportError> {
    let mut options = PlotOptions::new(dir.to_path_buf());
    options.format = format;
    let outcome = plot_results(results, &options)?;
    let folder = dir
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    let links = outcome
        .written
        .iter()
        .map(|(figure, path)| FigureLink {
            figure: figure.name().to_string(),
            path: format!(
                "{folder}/{}",
                path.file_name().unwrap_or_default().to_string_lossy()
            ),
            caption: figure.caption().to_string(),
        })
        .collect();
    let skipped = outcome
        .skipped
        .iter()
        .map(|(f, why)| (f.name().to_string(), why.clone()))
        .collect();
    Ok((links, skipped))
}

/// A number for a table: 3 significant digits, "—" when undefined.
fn num(v: Option<f64>) -> String {
    v.map_or_else(|| "—".to_string(), |v| fmt_sig(v, 3))
}

fn percent(v: Option<f64>) -> String {
    v.map_or_else(
        || "—".to_string(),
        |v| format!("{} %", fmt_sig(100.0 * v, 3)),
    )
}

fn estimate(e: &Estimate) -> String {
    match (e.value, e.low, e.high) {
        (None, _, _) => "—".to_string(),
        (Some(v), Some(lo), Some(hi)) => {
            format!("{} [{}, {}]", fmt_sig(v, 2), fmt_sig(lo, 2), fmt_sig(hi, 2))
        }
        (Some(v), _, _) => fmt_sig(v, 2),
    }
}

/// Render the whole report.
pub fn render(report: &Report, max_change: f64) -> String {
    let mut md = String::new();
    let _ = writeln!(md, "# Sensitivity report: {}\n", report.sweep);
    if !report.description.is_empty() {
        let _ = writeln!(md, "{}\n", report.description);
    }
    let _ = writeln!(
        md,
        "Results `{}`: {} runs ({} failed), plan `{}`, drivesweep {}.\n",
        report.results,
        report.runs,
        report.runs_failed,
        short_hash(&report.plan_hash),
        report.drivesweep_version
    );
    if let Some(c) = &report.comparison {
        comparison(&mut md, c, max_change);
    }
    sensitivity(&mut md, &report.sensitivity);
    if !report.figures.is_empty() || !report.figures_skipped.is_empty() {
        let _ = writeln!(md, "## Figures\n");
        for f in &report.figures {
            let _ = writeln!(md, "![{}]({})\n\n*{}*\n", f.figure, f.path, f.caption);
        }
        for (f, why) in &report.figures_skipped {
            let _ = writeln!(md, "- `{f}` not drawn: {why}");
        }
        if !report.figures_skipped.is_empty() {
            md.push('\n');
        }
    }
    md
}

fn comparison(md: &mut String, c: &Comparison, max_change: f64) {
    let _ = writeln!(md, "## Comparison with the baseline\n");
    let threshold = format!("{} %", fmt_sig(100.0 * max_change, 3));
    if c.changed() {
        let _ = writeln!(
            md,
            "**CHANGED: {} of 24 figures moved by more than {threshold}** ({} runs compared \
             with `{}`).\n",
            c.changed.len(),
            c.runs_compared,
            c.baseline
        );
    } else {
        let _ = writeln!(
            md,
            "**No change**: no figure moved by more than {threshold} in any of the {} runs \
             compared with `{}`.\n",
            c.runs_compared, c.baseline
        );
    }
    if c.same_plan_hash {
        let _ = writeln!(
            md,
            "Same plan (hash `{}`).\n",
            short_hash(&c.baseline_plan_hash)
        );
    } else {
        let _ = writeln!(
            md,
            "Same runs, but the baseline (plan `{}`) held other values fixed:\n",
            short_hash(&c.baseline_plan_hash)
        );
        let _ = writeln!(
            md,
            "| case | parameter | baseline | current |\n|---|---|---|---|"
        );
        for p in &c.parameter_changes {
            let _ = writeln!(
                md,
                "| {} | `{}` | {} | {} |",
                p.case, p.parameter, p.baseline, p.current
            );
        }
        md.push('\n');
    }
    let _ = writeln!(
        md,
        "A figure of a run counts as changed when |new − old| > max({threshold} of |old|, \
         floor), the floor being METRICS.md's absolute tolerance of the figure (2 ms for \
         times, 1e-6 in its unit for speeds, peaks, swings and energy); NaN against NaN is \
         no change, NaN against a number is one.\n"
    );
    if !c.changed.is_empty() {
        let _ = writeln!(
            md,
            "| figure | unit | runs changed | of which NaN ↔ number | largest relative change \
             |\n|---|---|---|---|---|"
        );
        for f in &c.changed {
            let _ = writeln!(
                md,
                "| `{}` | {} | {} | {} | {} |",
                f.figure,
                f.unit,
                f.runs_changed,
                f.runs_nan_changed,
                percent(f.largest_relative_change)
            );
        }
        md.push('\n');
        for f in &c.changed {
            let _ = writeln!(md, "### `{}`: worst runs\n", f.figure);
            let _ = writeln!(
                md,
                "| run | case | parameters | baseline | current | change |\n|---|---|---|---|---|---|"
            );
            for w in &f.worst {
                let _ = writeln!(
                    md,
                    "| {} | {} | {} | {} | {} | {} |",
                    w.run_id,
                    w.case,
                    if w.parameters.is_empty() {
                        "—"
                    } else {
                        &w.parameters
                    },
                    w.baseline.map_or("NaN".to_string(), |v| fmt_sig(v, 6)),
                    w.current.map_or("NaN".to_string(), |v| fmt_sig(v, 6)),
                    percent(w.relative_change)
                );
            }
            md.push('\n');
        }
    }
    if c.status_changes.0 > 0 {
        let _ = writeln!(md, "{} runs changed status:\n", c.status_changes.0);
        for s in &c.status_changes.1 {
            let _ = writeln!(md, "- run {}: {} → {}", s.run_id, s.baseline, s.current);
        }
        md.push('\n');
    }
    for (what, (n, ids)) in [
        ("only in these results", &c.runs_only_current),
        ("only in the baseline", &c.runs_only_baseline),
    ] {
        if *n > 0 {
            let list: Vec<String> = ids.iter().map(u64::to_string).collect();
            let _ = writeln!(md, "{n} runs {what}: {} …\n", list.join(", "));
        }
    }
    if !c.unchanged.is_empty() && c.changed() {
        let names: Vec<String> = c.unchanged.iter().map(|f| format!("`{f}`")).collect();
        let _ = writeln!(md, "Unchanged: {}.\n", names.join(", "));
    }
}

fn table_header(md: &mut String, first: &str, params: &[String], extra: &[&str]) {
    let _ = write!(md, "| {first} |");
    for p in params {
        let _ = write!(md, " `{p}` |");
    }
    for e in extra {
        let _ = write!(md, " {e} |");
    }
    md.push_str("\n|---|");
    for _ in 0..params.len() + extra.len() {
        md.push_str("---|");
    }
    md.push('\n');
}

fn table(
    md: &mut String,
    group: &Group,
    heading: &str,
    extra: &[&str],
    cell: impl Fn(&Cell) -> String,
    tail: impl Fn(&super::sensitivity::FigureRow) -> Vec<String>,
) {
    let _ = writeln!(md, "{heading}\n");
    table_header(md, "figure", &group.parameters, extra);
    for row in &group.rows {
        let _ = write!(md, "| `{}` |", row.figure);
        for c in &row.cells {
            let _ = write!(md, " {} |", cell(c));
        }
        for t in tail(row) {
            let _ = write!(md, " {t} |");
        }
        md.push('\n');
    }
    md.push('\n');
}

fn sensitivity(md: &mut String, s: &Sensitivity) {
    let _ = writeln!(md, "## Sensitivity\n");
    let _ = writeln!(md, "Method: {}\n", s.description);
    if s.groups.is_empty() {
        let _ = writeln!(md, "No parameter is swept: nothing to analyse.\n");
        return;
    }
    if s.groups_skipped > 0 {
        let _ = writeln!(
            md,
            "Only the first {} groups (case × grid point) are analysed; {} more are left out.\n",
            s.groups.len(),
            s.groups_skipped
        );
    }
    for g in &s.groups {
        let _ = writeln!(md, "### {} ({} runs)\n", g.label, g.runs);
        if g.parameters.is_empty() {
            let _ = writeln!(md, "No parameter varies in this group.\n");
            continue;
        }
        match s.method.as_str() {
            "one_at_a_time" => {
                let point: Vec<String> = g
                    .parameters
                    .iter()
                    .zip(&g.base_point)
                    .map(|(p, v)| format!("`{p}` = {}", fmt_sig(*v, 6)))
                    .collect();
                let _ = writeln!(md, "Base point: {}.\n", point.join(", "));
                table(
                    md,
                    g,
                    "Normalised elasticity E = (∂f/∂x)·x₀/f₀ at the base point (3 runs each; \
                     2 at an axis end, marked ›/‹ for forward/backward differences):",
                    &["f₀", "unit"],
                    |c| match c {
                        Cell::OneAtATime {
                            elasticity, scheme, ..
                        } => {
                            let mark = match *scheme {
                                "forward" => " ›",
                                "backward" => " ‹",
                                _ => "",
                            };
                            format!("{}{mark}", num(*elasticity))
                        }
                        _ => String::new(),
                    },
                    |r| vec![num(r.reference), r.unit.clone()],
                );
                table(
                    md,
                    g,
                    "Range of each figure along each axis through the base point (min – max):",
                    &["unit"],
                    |c| match c {
                        Cell::OneAtATime {
                            min,
                            max,
                            range_runs,
                            ..
                        } => match (min, max) {
                            (Some(a), Some(b)) => {
                                format!("{} – {} ({range_runs})", fmt_sig(*a, 3), fmt_sig(*b, 3))
                            }
                            _ => "—".to_string(),
                        },
                        _ => String::new(),
                    },
                    |r| vec![r.unit.clone()],
                );
            }
            "sobol" => {
                let n = g.rows.first().and_then(|r| match r.cells.first() {
                    Some(Cell::Sobol { samples, .. }) => Some(*samples),
                    _ => None,
                });
                let _ = writeln!(
                    md,
                    "Base samples with every figure finite: up to {} (each d + 2 = {} runs).\n",
                    n.unwrap_or(0),
                    g.parameters.len() + 2
                );
                for (heading, total) in [
                    (
                        "First-order Sobol' index S [95 % CI] (Saltelli 2010):",
                        false,
                    ),
                    ("Total Sobol' index ST [95 % CI] (Jansen 1999):", true),
                ] {
                    table(
                        md,
                        g,
                        heading,
                        &["samples"],
                        |c| match c {
                            Cell::Sobol {
                                first_order,
                                total: t,
                                ..
                            } => estimate(if total { t } else { first_order }),
                            _ => String::new(),
                        },
                        |r| {
                            vec![match r.cells.first() {
                                Some(Cell::Sobol { samples, .. }) => samples.to_string(),
                                _ => String::new(),
                            }]
                        },
                    );
                }
            }
            "morris" => {
                table(
                    md,
                    g,
                    "Morris μ* [95 % CI], figure unit per full parameter range:",
                    &["unit", "trajectories"],
                    |c| match c {
                        Cell::Morris { mu_star, .. } => estimate(mu_star),
                        _ => String::new(),
                    },
                    |r| {
                        vec![
                            r.unit.clone(),
                            match r.cells.first() {
                                Some(Cell::Morris { trajectories, .. }) => trajectories.to_string(),
                                _ => String::new(),
                            },
                        ]
                    },
                );
                table(
                    md,
                    g,
                    "Morris σ (spread of the elementary effects: interactions or non-linearity):",
                    &["unit"],
                    |c| match c {
                        Cell::Morris { sigma, .. } => num(*sigma),
                        _ => String::new(),
                    },
                    |r| vec![r.unit.clone()],
                );
            }
            "lhs" => {
                table(
                    md,
                    g,
                    "Standardised regression coefficients (SRC) with the fit's R²:",
                    &["R²", "points"],
                    |c| match c {
                        Cell::Lhs { src, .. } => num(*src),
                        _ => String::new(),
                    },
                    |r| {
                        vec![
                            num(r.r_squared),
                            match r.cells.first() {
                                Some(Cell::Lhs { samples, .. }) => samples.to_string(),
                                _ => String::new(),
                            },
                        ]
                    },
                );
                table(
                    md,
                    g,
                    "Spearman rank correlation coefficients:",
                    &[],
                    |c| match c {
                        Cell::Lhs { spearman, .. } => num(*spearman),
                        _ => String::new(),
                    },
                    |_| Vec::new(),
                );
            }
            _ => {}
        }
    }
}
