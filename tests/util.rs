//! Shared helpers: the binary, the vendored reference data, tolerances.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use drivesweep::params::{ParamValue, Params};
use drivesweep::simulation::RunSpec;
use serde_json::Value;

/// The drivesweep binary under test.
pub fn drivesweep(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_drivesweep"))
        .args(args)
        .output()
        .expect("run drivesweep")
}

pub fn stdout(o: &Output) -> String {
    String::from_utf8_lossy(&o.stdout).into_owned()
}

pub fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// The public golden cases, vendored from ../shared/reference (a test
/// checks the copies against the originals when those are present).
pub fn reference_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/reference")
}

/// The shared folder beside the repository, when this checkout has one.
pub fn shared_reference_dir() -> Option<PathBuf> {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../shared/reference");
    dir.is_dir().then_some(dir)
}

/// One golden case.
pub struct Case {
    pub name: String,
    pub spec: RunSpec,
    pub expected: serde_json::Map<String, Value>,
    pub unchecked: Vec<String>,
}

/// A cases file: its cases and its per-figure tolerances (rel, abs).
pub struct CasesFile {
    pub cases: Vec<Case>,
    pub tolerances: serde_json::Map<String, Value>,
}

pub fn load_cases(file: &str) -> CasesFile {
    let path = reference_dir().join(file);
    let v: Value = serde_json::from_str(&std::fs::read_to_string(&path).expect("cases file"))
        .expect("cases JSON");
    let cases = v["cases"]
        .as_array()
        .expect("cases")
        .iter()
        .map(|c| {
            let mut p = Params::default();
            for (k, val) in c["params"].as_object().expect("params") {
                let value = match val.as_array() {
                    Some(xs) => ParamValue::List(xs.iter().map(|x| x.as_f64().unwrap()).collect()),
                    None => ParamValue::Number(val.as_f64().unwrap()),
                };
                p.set(k, &value)
                    .unwrap_or_else(|e| panic!("{}: {e}", c["name"]));
            }
            p.validate().expect("valid case");
            Case {
                name: c["name"].as_str().unwrap().to_string(),
                spec: RunSpec {
                    params: p,
                    duration_s: c["duration_s"].as_f64().unwrap(),
                },
                expected: c["expected"].as_object().unwrap().clone(),
                unchecked: c["unchecked"]
                    .as_array()
                    .map(|u| u.iter().map(|x| x.as_str().unwrap().to_string()).collect())
                    .unwrap_or_default(),
            }
        })
        .collect();
    CasesFile {
        cases,
        tolerances: v["tolerances"].as_object().unwrap().clone(),
    }
}

/// METRICS.md's rule: |got − expected| ≤ max(rel·|expected|, abs); an
/// expected NaN (null) passes only as NaN. `None` when it passes, else why.
pub fn check_figure(got: f64, expected: &Value, tolerance: &Value) -> Option<String> {
    let rel = tolerance["rel"].as_f64().unwrap_or(0.0);
    let abs = tolerance["abs"].as_f64().unwrap_or(0.0);
    match expected.as_f64() {
        None => (!got.is_nan()).then(|| format!("expected NaN, got {got}")),
        Some(e) => {
            let limit = (rel * e.abs()).max(abs);
            let err = (got - e).abs();
            (err.is_nan() || err > limit)
                .then(|| format!("expected {e}, got {got}, |err| {err:.3e} > {limit:.3e}"))
        }
    }
}

/// Check every figure of every case of `cases` against `figure(case, column)`,
/// returning one line per miss.
pub fn misses(cases: &CasesFile, figure: impl Fn(&Case, &str) -> Option<f64>) -> Vec<String> {
    let mut out = Vec::new();
    for case in &cases.cases {
        for (column, expected) in &case.expected {
            if case.unchecked.iter().any(|u| u == column) {
                continue;
            }
            let tol = &cases.tolerances[column];
            match figure(case, column) {
                None => out.push(format!("{}: {column}: missing", case.name)),
                Some(got) => {
                    if let Some(why) = check_figure(got, expected, tol) {
                        out.push(format!("{}: {column}: {why}", case.name));
                    }
                }
            }
        }
    }
    out
}

/// Read a reference trace CSV: header and rows.
pub fn read_trace_csv(path: &Path) -> (Vec<String>, Vec<Vec<f64>>) {
    let text = std::fs::read_to_string(path).expect("trace csv");
    let mut lines = text.lines();
    let header = lines
        .next()
        .unwrap()
        .split(',')
        .map(str::to_string)
        .collect();
    let rows = lines
        .map(|l| l.split(',').map(|x| x.parse().unwrap()).collect())
        .collect();
    (header, rows)
}
