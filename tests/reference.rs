//! The engine against the golden cases and traces of ../shared/reference.

use drivesweep::simulation::{RunSpec, empty_outcome, simulate, simulate_many, simulate_traced};
use drivesweep::solver::SolverOptions;

use crate::util::{load_cases, misses, read_trace_csv, reference_dir, shared_reference_dir};

fn check_cases_file(file: &str) {
    let cases = load_cases(file);
    let options = SolverOptions::default();
    let specs: Vec<RunSpec> = cases.cases.iter().map(|c| c.spec).collect();
    let mut outcomes = vec![empty_outcome(); specs.len()];
    simulate_many(&specs, &options, &mut outcomes);
    for (case, outcome) in cases.cases.iter().zip(&outcomes) {
        assert!(outcome.status.is_ok(), "{}: {}", case.name, outcome.status);
    }
    let index = |name: &str| cases.cases.iter().position(|c| c.name == name).unwrap();
    let bad = misses(&cases, |case, column| {
        outcomes[index(&case.name)].figures.get(column)
    });
    assert!(
        bad.is_empty(),
        "{file}: {} figures miss:\n{}",
        bad.len(),
        bad.join("\n")
    );
}

#[test]
fn golden_cases_varying_one_or_two_parameters() {
    check_cases_file("cases.json");
}

#[test]
fn golden_cases_varying_many_parameters() {
    check_cases_file("random_cases.json");
}

#[test]
fn lanes_give_the_same_bits_as_single_runs() {
    let cases = load_cases("random_cases.json");
    let options = SolverOptions::default();
    let specs: Vec<RunSpec> = cases.cases.iter().map(|c| c.spec).collect();
    let mut batch = vec![empty_outcome(); specs.len()];
    simulate_many(&specs, &options, &mut batch);
    for (spec, b) in specs.iter().zip(&batch) {
        let one = simulate(spec, &options);
        assert_eq!(one.steps, b.steps);
        for (x, y) in one.figures.values().iter().zip(b.figures.values()) {
            assert_eq!(x.to_bits(), y.to_bits());
        }
    }
}

/// A traced run takes every step through the full per-lane path; an
/// untraced one lets its quiet steps take the screened fast path. Both must
/// give the same figures, or a traced row would differ from its batch.
#[test]
fn traced_runs_give_the_same_bits_as_untraced_ones() {
    let cases = load_cases("random_cases.json");
    let options = SolverOptions::default();
    for case in &cases.cases {
        let plain = simulate(&case.spec, &options);
        let (traced, _) = simulate_traced(&case.spec, &options, 0.05);
        assert_eq!(plain.steps, traced.steps);
        for (x, y) in plain.figures.values().iter().zip(traced.figures.values()) {
            assert_eq!(x.to_bits(), y.to_bits(), "{x} against {y}");
        }
    }
}

#[test]
fn vendored_cases_are_the_shared_ones() {
    // The copies in tests/data must not drift from ../shared/reference.
    let Some(shared) = shared_reference_dir() else {
        eprintln!("../shared/reference not present: vendored copies not compared");
        return;
    };
    for file in ["cases.json", "random_cases.json"] {
        let a = std::fs::read(reference_dir().join(file)).unwrap();
        let b = std::fs::read(shared.join(file)).unwrap();
        assert!(
            a == b,
            "tests/data/reference/{file} differs from ../shared/reference/{file}"
        );
    }
}

/// Compare a run's trace with a reference trace sampled every 10 ms.
fn check_trace(csv: &str, spec: &RunSpec) {
    let (header, rows) = read_trace_csv(&reference_dir().join(csv));
    let (outcome, samples) = simulate_traced(spec, &SolverOptions::default(), 0.01);
    assert!(outcome.status.is_ok());
    assert_eq!(samples.len(), rows.len(), "{csv}: sample count");
    let ours = |s: &drivesweep::simulation::TraceSample, col: &str| -> f64 {
        let names = [
            "theta_m", "omega_m", "theta_s", "omega_s", "theta_t", "omega_t", "x", "v",
        ];
        match col {
            "t" => s.t_s,
            "clutch_defl" => s.clutch_defl,
            "axle_defl" => s.axle_defl,
            "engine_osc" => s.engine_osc,
            "accel" => s.accel,
            other => s.state[names.iter().position(|n| *n == other).expect("column")],
        }
    };
    for (k, col) in header.iter().enumerate() {
        // Tolerance relative to the column's range, so that signals through
        // zero are compared fairly.
        let scale = rows
            .iter()
            .map(|r| r[k].abs())
            .fold(0.0, f64::max)
            .max(1e-12);
        let worst = rows
            .iter()
            .zip(&samples)
            .map(|(r, s)| (ours(s, col) - r[k]).abs() / scale)
            .fold(0.0, f64::max);
        assert!(
            worst < 1e-5,
            "{csv}: {col}: worst deviation {worst:.2e} of its range"
        );
    }
}

#[test]
fn trace_of_the_paper_default_matches_the_reference() {
    check_trace("paper_default_10ms.csv", &RunSpec::paper_default());
}

#[test]
fn trace_of_a_narrow_stiff_band_matches_the_reference() {
    let mut spec = RunSpec::paper_default();
    spec.params.clutch_band_rad_s = 0.05;
    check_trace("narrow_band_0p05_10ms.csv", &spec);
}

/// Every public golden case, as a `[[case]]` of `sweeps/reference.toml`,
/// through `drivesweep run`: the figures in `runs.parquet` match.
#[test]
fn reference_sweep_through_the_cli_matches_every_golden_case() {
    use drivesweep::output::runs::list_parts;
    use std::collections::HashMap;

    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("reference");
    let sweep = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("sweeps/reference.toml");
    let o = crate::util::drivesweep(&[
        "run",
        sweep.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--quiet",
    ]);
    assert!(o.status.success(), "{}", crate::util::stderr(&o));
    // case name -> column -> value
    let mut rows: HashMap<String, HashMap<String, f64>> = HashMap::new();
    for (_, part) in list_parts(&out.join("runs.parquet")).unwrap() {
        let df = drivesweep::output::parquet::read(&part).unwrap();
        let cases = df.column("case").unwrap().str().unwrap().clone();
        for column in df.columns() {
            let Ok(values) = column.f64() else { continue };
            for (case, v) in cases.iter().zip(values.iter()) {
                rows.entry(case.unwrap().to_string())
                    .or_default()
                    .insert(column.name().to_string(), v.unwrap_or(f64::NAN));
            }
        }
    }
    for file in ["cases.json", "random_cases.json"] {
        let cases = load_cases(file);
        for case in &cases.cases {
            assert!(
                rows.contains_key(&case.name),
                "sweeps/reference.toml has no case {} of {file}",
                case.name
            );
        }
        let bad = misses(&cases, |case, column| {
            rows.get(&case.name).and_then(|r| r.get(column)).copied()
        });
        assert!(
            bad.is_empty(),
            "{file} through drivesweep run: {} figures miss:\n{}",
            bad.len(),
            bad.join("\n")
        );
    }
}

/// The FRF peak is the root of the gain's slope, not the best of compared
/// gains, so it meets the reference far inside the 1e-6 of METRICS.md:
/// 1.6e-13 at worst when this was written, where golden section alone left
/// 1.1e-7 (`band_0p02_stiff`).
#[test]
fn frf_peaks_meet_the_reference_to_rounding() {
    use drivesweep::model::Driveline;
    use drivesweep::model::linear::LinearModel;
    let mut checked = 0;
    for file in ["cases.json", "random_cases.json"] {
        for case in load_cases(file).cases {
            let (hz, gain) = LinearModel::new(&Driveline::new(&case.spec.params)).axle_gain_peak();
            for (figure, got, tol) in [("frf_peak_hz", hz, 1e-11), ("frf_peak_gain", gain, 1e-11)] {
                if case.unchecked.iter().any(|u| u == figure) {
                    continue;
                }
                let Some(want) = case.expected.get(figure).and_then(|v| v.as_f64()) else {
                    continue;
                };
                assert!(
                    ((got - want) / want).abs() <= tol,
                    "{file} {}: {figure} {got} against {want}",
                    case.name
                );
                checked += 1;
            }
        }
    }
    // Both figures of every case (39 when this was written).
    assert!(checked >= 78, "{checked} figures checked");
}
