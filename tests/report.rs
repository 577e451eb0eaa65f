//! `drivesweep plot` and `drivesweep report`: figures, sensitivity numbers
//! against known answers, and the baseline comparison's exit statuses.

use std::path::{Path, PathBuf};

use drivesweep::params::Params;
use serde_json::Value;

use crate::util::{drivesweep, stderr, stdout};

fn fixture(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/fixtures/sweeps/report")
        .join(name)
}

/// Run a fixture sweep into `dir/<label>` and return that folder.
fn run_sweep(dir: &Path, file: &str, label: &str) -> PathBuf {
    let out = dir.join(label);
    let o = drivesweep(&[
        "run",
        fixture(file).to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--quiet",
    ]);
    assert_eq!(o.status.code(), Some(0), "{file}: {}", stderr(&o));
    out
}

fn report(results: &Path, extra: &[&str]) -> std::process::Output {
    let mut args = vec!["report", results.to_str().unwrap()];
    args.extend_from_slice(extra);
    drivesweep(&args)
}

/// `drivesweep report RESULTS --baseline BASELINE --out OUT` with more
/// arguments.
fn report_against(
    results: &Path,
    baseline: &Path,
    out: &Path,
    extra: &[&str],
) -> std::process::Output {
    let mut args = vec![
        "--baseline",
        baseline.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ];
    args.extend_from_slice(extra);
    report(results, &args)
}

fn read_json(path: &Path) -> Value {
    serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
}

/// The cell of `figure` against `parameter` in the first group.
fn cell<'a>(report: &'a Value, figure: &str, parameter: &str) -> &'a Value {
    let group = &report["sensitivity"]["groups"][0];
    let k = group["parameters"]
        .as_array()
        .unwrap()
        .iter()
        .position(|p| p == parameter)
        .unwrap_or_else(|| panic!("no parameter {parameter}"));
    let row = group["rows"]
        .as_array()
        .unwrap()
        .iter()
        .find(|r| r["figure"] == figure)
        .unwrap_or_else(|| panic!("no figure {figure}"));
    &row["cells"][k]
}

#[test]
fn report_against_itself_exits_0() {
    let dir = tempfile::tempdir().unwrap();
    let a = run_sweep(dir.path(), "small-grid.toml", "a");
    let out = dir.path().join("report");
    let o = report_against(&a, &a, &out, &[]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let md = stdout(&o);
    assert!(md.contains("**No change**"), "{md}");
    assert_eq!(md, std::fs::read_to_string(out.join("report.md")).unwrap());
    let json = read_json(&out.join("report.json"));
    assert_eq!(json["comparison"]["runs_compared"], 6);
    assert_eq!(json["comparison"]["changed"].as_array().unwrap().len(), 0);
    assert_eq!(json["comparison"]["same_plan_hash"], true);
}

#[test]
fn report_against_a_5_percent_stiffer_clutch_exits_1_naming_the_moved_figures() {
    let dir = tempfile::tempdir().unwrap();
    let a = run_sweep(dir.path(), "small-grid.toml", "a");
    let b = run_sweep(dir.path(), "small-grid-stiff-clutch.toml", "b");
    let out = dir.path().join("report");
    let o = report_against(&b, &a, &out, &[]);
    assert_eq!(o.status.code(), Some(1), "{}", stderr(&o));
    let md = stdout(&o);
    let json = read_json(&out.join("report.json"));
    let c = &json["comparison"];
    let changed: Vec<&str> = c["changed"]
        .as_array()
        .unwrap()
        .iter()
        .map(|f| f["figure"].as_str().unwrap())
        .collect();
    // A stiffer clutch shrinks the clutch deflection (the same torque over
    // a stiffer spring) and changes its swing ...
    for moved in ["clutch_defl_peak", "clutch_defl_swing"] {
        assert!(changed.contains(&moved), "{moved} not in {changed:?}");
        assert!(md.contains(&format!("`{moved}`")), "{md}");
        assert!(stderr(&o).contains(moved), "{}", stderr(&o));
    }
    // ... and leaves the steady state alone, and the shuffle mode too: it
    // lives in the axles and tyres, and the clutch, seen through the gear
    // and final drive ratios, is far stiffer than they are (0.01 % here).
    let unchanged: Vec<&str> = c["unchanged"]
        .as_array()
        .unwrap()
        .iter()
        .map(|f| f.as_str().unwrap())
        .collect();
    for still in [
        "speed_limit_mps",
        "speed_limit_kmh",
        "rev_limited_speed_mps",
        "mode1_freq_hz",
        "frf_peak_hz",
    ] {
        assert!(unchanged.contains(&still), "{still} moved: {changed:?}");
    }
    // The clutch deflection peak is torque / stiffness-like: about 5 % less.
    let peak = c["changed"]
        .as_array()
        .unwrap()
        .iter()
        .find(|f| f["figure"] == "clutch_defl_peak")
        .unwrap();
    let largest = peak["largest_relative_change"].as_f64().unwrap();
    assert!((0.02..0.10).contains(&largest), "{largest}");
    assert_eq!(peak["worst"].as_array().unwrap().len(), 5);
    assert!(
        peak["worst"][0]["parameters"]
            .as_str()
            .unwrap()
            .contains("gear = ")
    );
    // The plans differ only in the fixed clutch stiffness, which is listed.
    assert_eq!(c["same_plan_hash"], false);
    let p = &c["parameter_changes"][0];
    assert_eq!(p["parameter"], "clutch_stiffness_nm_rad");
    assert_eq!(p["baseline"], "680");
    assert_eq!(p["current"], "714");
    assert!(md.contains("CHANGED"), "{md}");
}

#[test]
fn max_change_above_the_moves_exits_0() {
    let dir = tempfile::tempdir().unwrap();
    let a = run_sweep(dir.path(), "small-grid.toml", "a");
    let b = run_sweep(dir.path(), "small-grid-stiff-clutch.toml", "b");
    let out = dir.path().join("report");
    // No figure moves by 1000 % (t90 is NaN in both: never reached in 3 s).
    let o = report_against(&b, &a, &out, &["--max-change", "1000", "--format", "json"]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let json: Value = serde_json::from_str(&stdout(&o)).unwrap();
    assert_eq!(json["comparison"]["changed"].as_array().unwrap().len(), 0);
}

#[test]
fn report_against_another_plan_exits_2_with_a_clear_message() {
    let dir = tempfile::tempdir().unwrap();
    let a = run_sweep(dir.path(), "small-grid.toml", "a");
    let c = run_sweep(dir.path(), "small-grid-other-plan.toml", "c");
    let out = dir.path().join("report");
    let o = report_against(&c, &a, &out, &[]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    let err = stderr(&o);
    assert!(err.contains("the plans differ"), "{err}");
    assert!(err.contains("engine_torque_nm"), "{err}");
    assert!(err.contains("same sweep file"), "{err}");
    assert!(!out.join("report.md").exists());
}

#[test]
fn report_of_a_missing_folder_exits_2() {
    let dir = tempfile::tempdir().unwrap();
    let o = report(&dir.path().join("nothing"), &[]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("not a folder"), "{}", stderr(&o));
    let o = report(dir.path(), &[]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("no manifest"), "{}", stderr(&o));
}

/// MODEL.md's steady state, Tm − Bm·N·v/r = (fr·M·g + ½ρCdAf·v²)·r/N at
/// zero grade, differentiated: dTm/dv = Bm·N/r + ρCdAf·v·r/N, so the
/// elasticity d ln v / d ln Tm = (Tm/v) / (dTm/dv).
fn analytic_speed_elasticity(p: &Params, torque_nm: f64, v_mps: f64) -> f64 {
    let n = p.gear_ratio() * p.final_drive_ratio;
    let r = p.wheel_radius_m;
    let dt_dv = p.engine_damping_nms_rad * n / r
        + p.air_density_kg_m3 * p.drag_coefficient * p.frontal_area_m2 * v_mps * r / n;
    torque_nm / v_mps / dt_dv
}

#[test]
fn grid_elasticity_of_the_speed_limit_matches_the_analytic_one() {
    let dir = tempfile::tempdir().unwrap();
    let a = run_sweep(dir.path(), "torque-line.toml", "a");
    let out = dir.path().join("report");
    let o = report(&a, &["--out", out.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let json = read_json(&out.join("report.json"));
    assert_eq!(json["sensitivity"]["method"], "one_at_a_time");
    let group = &json["sensitivity"]["groups"][0];
    // The base point is MODEL.md's default torque.
    assert_eq!(group["base_point"][0], 40.0);
    let c = cell(&json, "speed_limit_mps", "engine_torque_nm");
    assert_eq!(c["scheme"], "central");
    assert_eq!(c["elasticity_runs"], 3);
    let got = c["elasticity"].as_f64().unwrap();
    let row = group["rows"]
        .as_array()
        .unwrap()
        .iter()
        .find(|r| r["figure"] == "speed_limit_mps")
        .unwrap();
    let v0 = row["reference"].as_f64().unwrap();
    let p = Params::default();
    let expected = analytic_speed_elasticity(&p, 40.0, v0);
    // Nearly linear, with an offset (the rolling resistance): the
    // elasticity is a little above 1, and a central difference of ±5 N·m
    // matches the derivative to well within 0.1 %.
    assert!((1.0..1.3).contains(&expected), "{expected}");
    assert!(
        ((got - expected) / expected).abs() < 1e-3,
        "elasticity {got}, analytic {expected}"
    );
    // km/h is the same curve scaled: the same elasticity.
    let kmh = cell(&json, "speed_limit_kmh", "engine_torque_nm")["elasticity"]
        .as_f64()
        .unwrap();
    assert!((kmh - got).abs() < 1e-12);
    // The range along the axis spans the speed limits at 20 and 200 N·m.
    let (lo, hi) = (c["min"].as_f64().unwrap(), c["max"].as_f64().unwrap());
    assert!(lo < v0 && v0 < hi, "{lo} {v0} {hi}");
    assert_eq!(c["range_runs"], 37);
    let md = std::fs::read_to_string(out.join("report.md")).unwrap();
    assert!(md.contains("Normalised elasticity"), "{md}");
    assert!(md.contains("one-at-a-time"), "{md}");
}

#[test]
fn sobol_indices_put_the_speed_limit_on_torque_alone() {
    let dir = tempfile::tempdir().unwrap();
    let a = run_sweep(dir.path(), "sobol-two.toml", "a");
    let out = dir.path().join("report");
    let o = report(&a, &["--out", out.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let json = read_json(&out.join("report.json"));
    assert_eq!(json["sensitivity"]["method"], "sobol");
    assert_eq!(json["sensitivity"]["groups"][0]["runs"], 1024);
    let torque = cell(&json, "speed_limit_mps", "engine_torque_nm");
    let clutch = cell(&json, "speed_limit_mps", "clutch_stiffness_nm_rad");
    // The speed limit ignores the clutch: f(A) = f(AB_clutch) exactly.
    assert_eq!(clutch["total"]["value"], 0.0);
    assert!(clutch["first_order"]["value"].as_f64().unwrap().abs() < 0.05);
    // So torque explains it all.
    let s = torque["first_order"]["value"].as_f64().unwrap();
    let st = torque["total"]["value"].as_f64().unwrap();
    assert!((0.9..1.1).contains(&s), "S = {s}");
    assert!((0.95..1.05).contains(&st), "ST = {st}");
    let (lo, hi) = (
        torque["first_order"]["low"].as_f64().unwrap(),
        torque["first_order"]["high"].as_f64().unwrap(),
    );
    assert!(lo <= s && s <= hi && hi - lo < 0.5, "[{lo}, {hi}]");
    assert_eq!(torque["samples"], 256);
    // The clutch stiffness moves the shuffle frequency.
    let mode = cell(&json, "mode1_freq_hz", "clutch_stiffness_nm_rad");
    assert!(mode["total"]["value"].as_f64().unwrap() > 0.1, "{mode}");
    let md = std::fs::read_to_string(out.join("report.md")).unwrap();
    assert!(md.contains("Saltelli"), "{md}");
    assert!(md.contains("Jansen"), "{md}");
}

#[test]
fn morris_and_lhs_report_their_own_measures() {
    let dir = tempfile::tempdir().unwrap();
    let m = run_sweep(dir.path(), "morris-two.toml", "m");
    let out = dir.path().join("morris-report");
    let o = report(&m, &["--out", out.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let json = read_json(&out.join("report.json"));
    assert_eq!(json["sensitivity"]["method"], "morris");
    let clutch = cell(&json, "speed_limit_mps", "clutch_stiffness_nm_rad");
    assert_eq!(clutch["mu_star"]["value"], 0.0);
    assert_eq!(clutch["trajectories"], 20);
    let torque = cell(&json, "speed_limit_mps", "engine_torque_nm");
    // The speed limit rises by some m/s over 20..200 N·m.
    let mu_star = torque["mu_star"]["value"].as_f64().unwrap();
    assert!(mu_star > 1.0, "{mu_star}");
    assert!(stdout(&o).contains("Morris"), "{}", stdout(&o));

    let l = run_sweep(dir.path(), "lhs-two.toml", "l");
    let out = dir.path().join("lhs-report");
    let o = report(&l, &["--out", out.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let json = read_json(&out.join("report.json"));
    assert_eq!(json["sensitivity"]["method"], "lhs");
    let torque = cell(&json, "speed_limit_mps", "engine_torque_nm");
    // Monotonic in torque alone: rank correlation 1; nearly linear: SRC near 1.
    assert!((torque["spearman"].as_f64().unwrap() - 1.0).abs() < 1e-12);
    assert!(torque["src"].as_f64().unwrap() > 0.95);
    let row = json["sensitivity"]["groups"][0]["rows"]
        .as_array()
        .unwrap()
        .iter()
        .find(|r| r["figure"] == "speed_limit_mps")
        .unwrap()
        .clone();
    assert!(row["r_squared"].as_f64().unwrap() > 0.99, "{row}");
}

fn check_png(path: &Path) {
    let bytes = std::fs::read(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    assert!(
        bytes.starts_with(b"\x89PNG\r\n\x1a\n"),
        "{}",
        path.display()
    );
    // A drawn figure, not a blank canvas, compresses to more than a few KB.
    assert!(
        bytes.len() > 10_000,
        "{}: {} bytes",
        path.display(),
        bytes.len()
    );
}

fn check_svg(path: &Path) {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    assert!(text.contains("<svg"), "{}", path.display());
    assert!(text.contains("<text"), "{}: no text", path.display());
    assert!(
        text.contains("<polyline") || text.contains("<rect"),
        "{}",
        path.display()
    );
    assert!(text.trim_end().ends_with("</svg>"), "{}", path.display());
}

const FIGURES: [&str; 4] = [
    "speed-performance",
    "time-response",
    "frequency-response",
    "oscillation-map",
];

#[test]
fn plot_draws_every_figure_as_png_and_svg() {
    let dir = tempfile::tempdir().unwrap();
    let a = run_sweep(dir.path(), "traced-grid.toml", "a");
    for format in ["png", "svg"] {
        let out = dir.path().join(format);
        let o = drivesweep(&[
            "plot",
            a.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
            "--format",
            format,
        ]);
        assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
        for figure in FIGURES {
            let path = out.join(format!("{figure}.{format}"));
            assert!(
                stdout(&o).contains(&path.display().to_string()),
                "{}",
                stdout(&o)
            );
            if format == "png" {
                check_png(&path);
            } else {
                check_svg(&path);
            }
        }
    }
    // The SVG carries the axis names and units as text.
    let svg = std::fs::read_to_string(dir.path().join("svg/frequency-response.svg")).unwrap();
    assert!(svg.contains("frequency f (Hz)"), "no axis name");
    assert!(svg.contains("main mode"), "no main mode");
    let svg = std::fs::read_to_string(dir.path().join("svg/oscillation-map.svg")).unwrap();
    assert!(svg.contains("clutch_band_rad_s (rad/s)"));
    assert!(svg.contains("clutch_stiffness_nm_rad (N·m/rad)"));
    // One figure, one run, by name.
    let out = dir.path().join("one");
    let o = drivesweep(&[
        "plot",
        a.to_str().unwrap(),
        "--figure",
        "time-response",
        "--run",
        "7",
        "--t-max-s",
        "3",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    check_png(&out.join("time-response.png"));
    assert!(!out.join("speed-performance.png").exists());
}

#[test]
fn plot_draws_from_a_trace_file_and_an_frf_file() {
    let dir = tempfile::tempdir().unwrap();
    let trace = dir.path().join("run.parquet");
    let frf = dir.path().join("frf.parquet");
    let o = drivesweep(&[
        "simulate",
        "--duration-s",
        "4",
        "--trace",
        trace.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let o = drivesweep(&["frf", "--out", frf.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let out = dir.path().join("figures");
    for (input, figure) in [(&trace, "time-response"), (&frf, "frequency-response")] {
        let o = drivesweep(&[
            "plot",
            input.to_str().unwrap(),
            "--figure",
            figure,
            "--out",
            out.to_str().unwrap(),
        ]);
        assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
        check_png(&out.join(format!("{figure}.png")));
    }
    // A trace has no parameters to linearise: a clear refusal.
    let o = drivesweep(&[
        "plot",
        trace.to_str().unwrap(),
        "--figure",
        "frequency-response",
    ]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("drivesweep frf"), "{}", stderr(&o));
}

#[test]
fn plot_refuses_a_run_without_a_trace() {
    let dir = tempfile::tempdir().unwrap();
    let a = run_sweep(dir.path(), "small-grid.toml", "a");
    let o = drivesweep(&["plot", a.to_str().unwrap(), "--figure", "time-response"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("--traces"), "{}", stderr(&o));
    let o = drivesweep(&[
        "plot",
        a.to_str().unwrap(),
        "--figure",
        "time-response",
        "--run",
        "99",
    ]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("no run 99"), "{}", stderr(&o));
}

#[test]
fn report_embeds_the_figures_it_draws() {
    let dir = tempfile::tempdir().unwrap();
    let a = run_sweep(dir.path(), "traced-grid.toml", "a");
    let out = dir.path().join("report");
    let o = report(&a, &["--out", out.to_str().unwrap(), "--format", "json"]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let md = std::fs::read_to_string(out.join("report.md")).unwrap();
    for figure in FIGURES {
        let link = format!("![{figure}](figures/{figure}.png)");
        assert!(md.contains(&link), "{link} not in\n{md}");
        check_png(&out.join(format!("figures/{figure}.png")));
    }
    let json: Value = serde_json::from_str(&stdout(&o)).unwrap();
    assert_eq!(json["figures"].as_array().unwrap().len(), 4);
    assert_eq!(json["runs"], 54);
}
