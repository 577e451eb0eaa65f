//! Text tables and JSON for the terminal.

use serde_json::{Map, Value};

use crate::metrics::{FIGURE_COLUMNS, FIGURE_UNITS};
use crate::model::linear::ModeInfo;
use crate::params::{Domain, PARAM_SPECS, default_text};
use crate::simulation::RunOutcome;
use crate::sweep::file::SweepSpec;
use crate::sweep::plan::Plan;

/// One run's figures as a JSON object: every METRICS.md column, NaN as null.
pub fn outcome_json(run_id: u64, outcome: &RunOutcome) -> Value {
    let mut m = Map::new();
    m.insert("run_id".into(), Value::from(run_id));
    m.insert("status".into(), Value::from(outcome.status.to_string()));
    m.insert("steps".into(), Value::from(outcome.steps));
    for (name, value) in FIGURE_COLUMNS.iter().zip(outcome.figures.values()) {
        // serde_json turns non-finite floats into null.
        m.insert((*name).into(), Value::from(value));
    }
    Value::Object(m)
}

/// One run's figures as an aligned table: figure, value, unit.
pub fn outcome_table(outcome: &RunOutcome) -> String {
    let mut rows = vec![
        [
            "status".to_string(),
            outcome.status.to_string(),
            String::new(),
        ],
        [
            "steps".to_string(),
            outcome.steps.to_string(),
            String::new(),
        ],
    ];
    for ((name, value), unit) in FIGURE_COLUMNS
        .iter()
        .zip(outcome.figures.values())
        .zip(FIGURE_UNITS)
    {
        rows.push([name.to_string(), format_value(value), unit.to_string()]);
    }
    align(&["figure", "value", "unit"], &rows)
}

/// A number for a table: NaN as `NaN`, otherwise 10 significant digits.
pub fn format_value(x: f64) -> String {
    if x.is_nan() {
        "NaN".to_string()
    } else if x == 0.0 || (1e-3..1e6).contains(&x.abs()) {
        let digits = 9 - x.abs().log10().floor().max(0.0) as usize;
        let s = format!("{x:.digits$}");
        trim_zeros(&s)
    } else {
        format!("{x:.9e}")
    }
}

fn trim_zeros(s: &str) -> String {
    if s.contains('.') {
        s.trim_end_matches('0').trim_end_matches('.').to_string()
    } else {
        s.to_string()
    }
}

/// The modes of the linearised model as a table, the main mode marked.
pub fn modes_table(modes: &[ModeInfo], main: Option<&ModeInfo>) -> String {
    let rows: Vec<[String; 6]> = modes
        .iter()
        .map(|m| {
            let is_main = main.is_some_and(|x| x.eigenvalue == m.eigenvalue);
            [
                format_value(m.eigenvalue.re),
                format_value(m.eigenvalue.im.abs()),
                format_value(m.damped_hz),
                format_value(m.natural_hz),
                format_value(m.zeta),
                if is_main {
                    "main (shuffle) mode".to_string()
                } else {
                    String::new()
                },
            ]
        })
        .collect();
    align(
        &[
            "re(λ) 1/s",
            "±im(λ) 1/s",
            "damped Hz",
            "natural Hz",
            "zeta",
            "",
        ],
        &rows,
    )
}

/// Cost of one simulated second of one run on one thread, s, used only for
/// `drivesweep plan`'s estimate: `sweeps/million.toml` (3·10⁷ simulated s)
/// took 91 s on 2 threads of a 2.0 GHz Xeon, and W1 of `benches/peers.sh`
/// 0.14 s for 3·10⁴ s (with the fixed cost of a process).
pub const COST_PER_SIMULATED_S: f64 = 6.0e-6;

/// What `drivesweep plan` prints: the sweep, every dimension of its plan,
/// the number of runs and an estimate of the time.
pub fn plan_summary(spec: &SweepSpec, plan: &Plan, threads: usize) -> String {
    let mut out = format!("sweep: {} ({})\n", spec.name, spec.path.display());
    if !spec.description.is_empty() {
        out.push_str(&format!("  {}\n", spec.description));
    }
    out.push('\n');
    let rows: Vec<[String; 6]> = plan
        .describe()
        .into_iter()
        .map(|a| {
            [
                format!("{:?}", a.kind).to_lowercase(),
                a.name,
                a.count.to_string(),
                a.first,
                a.last,
                a.note,
            ]
        })
        .collect();
    out.push_str(&align(
        &["dimension", "name", "values", "first", "last", "note"],
        &rows,
    ));
    // The durations of every run (sampled for huge plans) set the estimate.
    let n = plan.len();
    let stride = (n / 1_000_000).max(1);
    let (mut sum, mut count) = (0.0, 0u64);
    let mut id = 0;
    while id < n {
        sum += plan.run(id).spec.duration_s;
        count += 1;
        id += stride;
    }
    let simulated_s = if count > 0 {
        sum / count as f64 * n as f64
    } else {
        0.0
    };
    let seconds = simulated_s * COST_PER_SIMULATED_S / threads.max(1) as f64;
    out.push_str(&format!(
        "\nruns: {n}  (plan hash {})\nsimulated time: {} s in all\nestimate: {} on {threads} thread(s)\n",
        &plan.hash()[..16],
        format_value(simulated_s),
        human_seconds(seconds)
    ));
    out
}

fn human_seconds(s: f64) -> String {
    if s < 1.0 {
        "under a second".to_string()
    } else if s < 120.0 {
        format!("about {s:.0} s")
    } else if s < 7200.0 {
        format!("about {:.0} min", s / 60.0)
    } else {
        format!("about {:.1} h", s / 3600.0)
    }
}

/// The parameter table of `drivesweep params`.
pub fn params_table() -> String {
    let mut rows: Vec<[String; 5]> = PARAM_SPECS
        .iter()
        .map(|s| {
            [
                s.name.to_string(),
                if s.unit.is_empty() {
                    "-".to_string()
                } else {
                    s.unit.to_string()
                },
                default_text(s.name),
                s.domain.range_text(),
                s.meaning.to_string(),
            ]
        })
        .collect();
    rows.push([
        "duration_s".to_string(),
        "s".to_string(),
        crate::params::DEFAULT_DURATION_S.to_string(),
        Domain::Between(0.0, crate::params::MAX_DURATION_S)
            .range_text()
            .replace('[', "("),
        "Simulated time T of a run (a setting, not a model parameter)".to_string(),
    ]);
    align(&["name", "unit", "default", "range", "meaning"], &rows)
}

/// Left-aligned columns separated by two spaces, with a header rule.
pub fn align<const N: usize>(header: &[&str; N], rows: &[[String; N]]) -> String {
    let mut width = [0usize; N];
    for (i, h) in header.iter().enumerate() {
        width[i] = h.chars().count();
    }
    for row in rows {
        for (i, cell) in row.iter().enumerate() {
            width[i] = width[i].max(cell.chars().count());
        }
    }
    let line = |cells: Vec<&str>| {
        let mut s = String::new();
        for (i, c) in cells.iter().enumerate() {
            if i + 1 == N {
                s.push_str(c);
            } else {
                s.push_str(c);
                s.push_str(&" ".repeat(width[i] - c.chars().count() + 2));
            }
        }
        s.trim_end().to_string()
    };
    let mut out = line(header.to_vec());
    out.push('\n');
    let rule: Vec<String> = width.iter().map(|w| "-".repeat(*w)).collect();
    out.push_str(&line(rule.iter().map(String::as_str).collect()));
    out.push('\n');
    for row in rows {
        out.push_str(&line(row.iter().map(String::as_str).collect()));
        out.push('\n');
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn values_format_compactly() {
        assert_eq!(format_value(f64::NAN), "NaN");
        assert_eq!(format_value(0.0), "0");
        assert_eq!(format_value(2.971296495696956), "2.971296496");
        assert_eq!(format_value(1.5e-7), "1.500000000e-7");
    }
}
