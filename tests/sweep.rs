//! The sweep engine seen from the command line: bad sweep files are refused
//! before anything runs, the table is the same bit for bit whatever the
//! thread count or shard split, a non-empty output is not overwritten by
//! accident, and memory does not grow with the size of the plan.

use std::fs;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use crate::util::{drivesweep, stderr, stdout};

fn s(p: &Path) -> &str {
    p.to_str().expect("UTF-8 path")
}

/// Every file of a folder (not recursive), by name: the tables of a run.
fn files_of(dir: &Path) -> Vec<(String, Vec<u8>)> {
    let mut out: Vec<_> = fs::read_dir(dir)
        .unwrap_or_else(|e| panic!("{}: {e}", dir.display()))
        .map(|e| e.unwrap().path())
        .filter(|p| p.is_file())
        .map(|p| {
            (
                p.file_name().unwrap().to_string_lossy().into_owned(),
                fs::read(&p).unwrap(),
            )
        })
        .collect();
    out.sort();
    out
}

/// The bytes of what a run leaves that must not vary: every part of the
/// runs table and the aggregated tables (not the manifests, which hold
/// times and host names).
fn tables(out: &Path) -> Vec<(String, Vec<u8>)> {
    let mut all: Vec<_> = files_of(&out.join("runs.parquet"))
        .into_iter()
        .map(|(n, b)| (format!("runs.parquet/{n}"), b))
        .collect();
    for name in ["speed_limits.parquet", "oscillation.parquet"] {
        let path = out.join(name);
        assert!(path.is_file(), "{}: missing", path.display());
        all.push((name.to_string(), fs::read(&path).unwrap()));
    }
    assert!(all.len() > 3, "{}: too few parts", out.display());
    all
}

fn assert_same_tables(a: &Path, b: &Path) {
    let (ta, tb) = (tables(a), tables(b));
    let names_a: Vec<_> = ta.iter().map(|(n, _)| n.as_str()).collect();
    let names_b: Vec<_> = tb.iter().map(|(n, _)| n.as_str()).collect();
    assert_eq!(names_a, names_b, "{} and {}", a.display(), b.display());
    for ((name, x), (_, y)) in ta.iter().zip(&tb) {
        assert!(x == y, "{name}: {} and {} differ", a.display(), b.display());
    }
}

fn assert_ok(o: &std::process::Output, what: &str) {
    assert!(
        o.status.success(),
        "{what}: exit {:?}\nstdout: {}\nstderr: {}",
        o.status.code(),
        stdout(o),
        stderr(o)
    );
}

/// 640 runs of 4 s over torque, gear and clutch band (narrow bands too, so
/// the lanes of one group take different steps), in parts of 48 rows.
const DETERMINISM_SWEEP: &str = r#"
name = "determinism"
duration_s = 4
[grid]
engine_torque_nm = { start = 20, stop = 200, count = 40 }
gear = [1, 2]
clutch_band_rad_s = { start = 0.05, stop = 20, count = 8, scale = "log" }
[output]
chunk_runs = 48
"#;

fn write(dir: &Path, name: &str, text: &str) -> PathBuf {
    let path = dir.join(name);
    fs::write(&path, text).unwrap();
    path
}

#[test]
fn one_thread_two_threads_and_three_shards_give_the_same_tables_bit_for_bit() {
    let dir = tempfile::tempdir().unwrap();
    let file = write(dir.path(), "determinism.toml", DETERMINISM_SWEEP);
    let run = |out: &Path, more: &[&str]| {
        let mut args = vec!["run", s(&file), "--out", s(out), "--quiet"];
        args.extend_from_slice(more);
        let o = drivesweep(&args);
        assert_ok(&o, &format!("run {more:?}"));
    };
    let one = dir.path().join("one-thread");
    run(&one, &["--threads", "1"]);
    let two = dir.path().join("two-threads");
    run(&two, &["--threads", "2"]);
    assert_same_tables(&one, &two);

    // Three shards into one shared folder, in an odd order and on
    // different thread counts, then merged.
    let shared = dir.path().join("shards");
    run(&shared, &["--shard", "3/3", "--threads", "2"]);
    run(&shared, &["--shard", "1/3", "--threads", "1"]);
    run(&shared, &["--shard", "2/3", "--threads", "2"]);
    assert!(
        !shared.join("speed_limits.parquet").exists(),
        "shards alone must not build the final tables"
    );
    let o = drivesweep(&["merge", s(&shared)]);
    assert_ok(&o, "merge");
    assert_same_tables(&one, &shared);

    // Three shards in three folders, merged into a fourth.
    let mut dirs = Vec::new();
    for k in 1..=3 {
        let out = dir.path().join(format!("shard-{k}"));
        run(&out, &["--shard", &format!("{k}/3")]);
        dirs.push(out);
    }
    let merged = dir.path().join("merged");
    let mut args = vec!["merge"];
    args.extend(dirs.iter().map(|d| s(d)));
    args.extend(["--out", s(&merged)]);
    assert_ok(&drivesweep(&args), "merge into --out");
    assert_same_tables(&one, &merged);
}

#[test]
fn shards_running_at_once_into_one_folder_all_finish_and_merge_to_the_same_tables() {
    // The shards of a job array start together and share the folder: none
    // may clean up another's writes in flight. Several rounds, as the
    // windows are short.
    let dir = tempfile::tempdir().unwrap();
    let file = write(dir.path(), "determinism.toml", DETERMINISM_SWEEP);
    let one = dir.path().join("one");
    assert_ok(
        &drivesweep(&["run", s(&file), "--out", s(&one), "--quiet"]),
        "one process",
    );
    for round in 0..3 {
        let shared = dir.path().join(format!("shared-{round}"));
        let children: Vec<_> = (1..=4)
            .map(|k| {
                Command::new(env!("CARGO_BIN_EXE_drivesweep"))
                    .args(["run", s(&file), "--out", s(&shared), "--quiet"])
                    .args(["--threads", "1", "--shard", &format!("{k}/4")])
                    .stderr(std::process::Stdio::piped())
                    .spawn()
                    .unwrap()
            })
            .collect();
        for (k, child) in children.into_iter().enumerate() {
            let o = child.wait_with_output().unwrap();
            assert_ok(&o, &format!("round {round}, shard {}/4", k + 1));
        }
        assert_ok(&drivesweep(&["merge", s(&shared)]), "merge");
        assert_same_tables(&one, &shared);
    }
}

#[test]
fn a_non_empty_output_is_refused_without_resume_or_force() {
    let dir = tempfile::tempdir().unwrap();
    let file = write(dir.path(), "determinism.toml", DETERMINISM_SWEEP);
    let out = dir.path().join("out");
    let args = ["run", s(&file), "--out", s(&out), "--quiet"];
    assert_ok(&drivesweep(&args), "first run");
    let before = tables(&out);

    let o = drivesweep(&args);
    assert_eq!(o.status.code(), Some(2), "second run: {}", stderr(&o));
    let err = stderr(&o);
    assert!(err.contains(s(&out)), "names the folder: {err}");
    assert!(
        err.contains("--resume") && err.contains("--force"),
        "says what to do: {err}"
    );
    assert!(!err.contains("panicked"), "{err}");
    assert_eq!(tables(&out), before, "a refused run changed the output");

    // --resume of a finished sweep redoes nothing; --force starts over.
    // Both end with the same tables.
    let mut resume = args.to_vec();
    resume.push("--resume");
    assert_ok(&drivesweep(&resume), "resume of a finished sweep");
    assert_eq!(tables(&out), before);
    let mut force = args.to_vec();
    force.push("--force");
    assert_ok(&drivesweep(&force), "forced rerun");
    assert_eq!(tables(&out), before);
}

/// A sweep run whole ends with its shard's manifest unsynced, because the
/// folder's manifest, synced and renamed after it, repeats it: a crash may
/// leave the shard's empty. So the two must hold the same manifest, and a
/// resume of a folder whose shard manifest is empty must compute nothing
/// (its parts keep their files) and write that manifest again.
#[test]
fn the_folders_manifest_repeats_the_shards_and_an_emptied_one_costs_no_runs() {
    use std::os::unix::fs::MetadataExt;
    let dir = tempfile::tempdir().unwrap();
    let file = write(dir.path(), "determinism.toml", DETERMINISM_SWEEP);
    let out = dir.path().join("out");
    let args = ["run", s(&file), "--out", s(&out), "--quiet"];
    assert_ok(&drivesweep(&args), "sweep");
    let json = |path: &Path| -> serde_json::Value {
        serde_json::from_str(&fs::read_to_string(path).unwrap()).unwrap()
    };
    let shard_path = drivesweep::output::manifest::shard_manifest_path(&out, 1, 1);
    let shard = json(&shard_path);
    assert_eq!(shard["complete"], true, "{shard}");
    assert_eq!(json(&out.join("manifest.json"))["shards"][0], shard);

    let parts = || -> Vec<(String, u64)> {
        let mut parts: Vec<_> = fs::read_dir(out.join("runs.parquet"))
            .unwrap()
            .flatten()
            .map(|e| {
                let name = e.file_name().to_string_lossy().into_owned();
                (name, e.metadata().unwrap().ino())
            })
            .collect();
        parts.sort();
        parts
    };
    let (before, tables_before) = (parts(), tables(&out));
    // What a crash before the shard manifest's writeback may leave.
    fs::write(&shard_path, "").unwrap();
    let mut resume = args.to_vec();
    resume.push("--resume");
    assert_ok(&drivesweep(&resume), "resume");
    assert_eq!(parts(), before, "a part was written again");
    assert_eq!(tables(&out), tables_before);
    let shard = json(&shard_path);
    assert_eq!(shard["complete"], true, "{shard}");
    assert_eq!(json(&out.join("manifest.json"))["shards"][0], shard);
}

/// The bad sweep files of tests/fixtures/sweeps.
fn bad_fixtures() -> Vec<PathBuf> {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/sweeps");
    let mut files: Vec<_> = fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "toml"))
        .collect();
    files.sort();
    assert!(files.len() >= 20, "{}: too few fixtures", dir.display());
    files
}

/// `file:LINE` somewhere in `text`, with LINE a positive number.
fn names_file_and_line(text: &str, file: &Path) -> bool {
    let shown = file.display().to_string();
    text.match_indices(&shown).any(|(at, m)| {
        let rest = &text[at + m.len()..];
        rest.strip_prefix(':').is_some_and(|r| {
            let digits: String = r.chars().take_while(char::is_ascii_digit).collect();
            digits.parse::<u64>().is_ok_and(|n| n >= 1)
        })
    })
}

#[test]
fn every_bad_sweep_file_is_refused_naming_file_line_and_key_before_any_run() {
    let dir = tempfile::tempdir().unwrap();
    let mut failures = Vec::new();
    for file in bad_fixtures() {
        let name = file.file_name().unwrap().to_string_lossy().into_owned();
        let out = dir.path().join(name.trim_end_matches(".toml"));
        for command in ["run", "plan"] {
            let o = if command == "run" {
                drivesweep(&["run", s(&file), "--out", s(&out), "--quiet"])
            } else {
                drivesweep(&["plan", s(&file)])
            };
            let err = stderr(&o);
            let mut why = Vec::new();
            if o.status.code() != Some(2) {
                why.push(format!("exit {:?}, expected 2", o.status.code()));
            }
            if !names_file_and_line(&err, &file) {
                why.push("no file:line".to_string());
            }
            if err.contains("panicked") || err.contains("RUST_BACKTRACE") {
                why.push("a panic".to_string());
            }
            if out.exists() {
                why.push(format!("left {}", out.display()));
            }
            if !why.is_empty() {
                failures.push(format!("{command} {name}: {}\n{err}", why.join(", ")));
            }
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}

#[test]
fn bad_sweep_file_errors_name_the_key_and_what_was_expected() {
    // A few kinds seen from the command line (the unit tests of
    // sweep::file check every fixture's key and message).
    let cases: &[(&str, &str, &str)] = &[
        (
            "unknown_key.toml",
            "base.engine_torqe_nm",
            "engine_torque_nm",
        ),
        ("negative_mass.toml", "base.vehicle_mass_kg", "-1400"),
        (
            "backwards_range.toml",
            "grid.engine_torque_nm",
            "start 200 > stop 20",
        ),
        (
            "typo_in_case.toml",
            "clutch_frcition_nm",
            "clutch_friction_nm",
        ),
        ("gear_out_of_range.toml", "gear", "6"),
    ];
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/sweeps");
    for (name, key, expected) in cases {
        let file = dir.join(name);
        let o = drivesweep(&["plan", s(&file)]);
        let err = stderr(&o);
        assert_eq!(o.status.code(), Some(2), "{name}: {err}");
        assert!(
            err.contains(key),
            "{name}: the error does not name {key}:\n{err}"
        );
        assert!(
            err.contains(expected),
            "{name}: the error lacks {expected:?}:\n{err}"
        );
    }
}

/// 5,000 short runs in parts of 16 rows: on one thread, more than two
/// windows of parts, so that handing parts to the writer has to wait for
/// it while it encodes them.
const MANY_PARTS_SWEEP: &str = r#"
name = "many-parts"
duration_s = 0.2
[grid]
engine_torque_nm = { start = 20, stop = 200, count = 250 }
gear = [1, 2]
clutch_band_rad_s = { start = 0.05, stop = 20, count = 10, scale = "log" }
[output]
chunk_runs = 16
"#;

/// Run drivesweep, failing the test if it has not ended within `limit`
/// (a deadlock would otherwise hang the test run).
fn run_within(args: &[&str], limit: Duration) {
    let mut child = Command::new(env!("CARGO_BIN_EXE_drivesweep"))
        .args(args)
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .expect("run drivesweep");
    let started = Instant::now();
    loop {
        if let Some(status) = child.try_wait().expect("wait for drivesweep") {
            let mut err = String::new();
            if let Some(mut pipe) = child.stderr.take() {
                let _ = std::io::Read::read_to_string(&mut pipe, &mut err);
            }
            assert!(status.success(), "{args:?}: exit {status}\n{err}");
            return;
        }
        if started.elapsed() > limit {
            let _ = child.kill();
            let _ = child.wait();
            panic!("{args:?} had not ended after {limit:?}");
        }
        std::thread::sleep(Duration::from_millis(20));
    }
}

#[test]
fn many_parts_on_one_thread_finish_and_match_two_threads() {
    let dir = tempfile::tempdir().unwrap();
    let file = write(dir.path(), "many-parts.toml", MANY_PARTS_SWEEP);
    let mut outs = Vec::new();
    for threads in ["1", "2"] {
        let out = dir.path().join(format!("threads-{threads}"));
        let args = [
            "run",
            s(&file),
            "--out",
            s(&out),
            "--quiet",
            "--threads",
            threads,
        ];
        // Both take under a second here.
        run_within(&args, Duration::from_secs(120));
        outs.push(out);
    }
    let parts = fs::read_dir(outs[0].join("runs.parquet")).unwrap().count();
    assert_eq!(parts, 5_000usize.div_ceil(16), "parts of the runs table");
    assert_same_tables(&outs[0], &outs[1]);
}

/// Peak resident memory of `drivesweep ARGS` in KiB, from the kernel's own
/// accounting of the finished child (getrusage through Python's resource
/// module, which every CI machine of this project has).
fn peak_rss_kib(args: &[&str]) -> u64 {
    let script = "import resource, subprocess, sys\n\
                  r = subprocess.run(sys.argv[1:], stdout=subprocess.DEVNULL)\n\
                  assert r.returncode == 0, r.returncode\n\
                  print(resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss)";
    let o = Command::new("python3")
        .arg("-c")
        .arg(script)
        .arg(env!("CARGO_BIN_EXE_drivesweep"))
        .args(args)
        .output()
        .expect("python3 (the memory test measures the child with it)");
    assert!(o.status.success(), "{args:?}: {}", stderr(&o));
    stdout(&o).trim().parse().expect("ru_maxrss")
}

#[test]
fn peak_memory_grows_with_the_runs_only_by_what_the_aggregates_hold() {
    let dir = tempfile::tempdir().unwrap();
    // 50 torques × 4 gears × N clutch stiffnesses: the aggregated tables
    // have the same 200 speed-limit rows whatever N.
    let sweep = |runs: u64| {
        format!(
            "name = \"memory-{runs}\"\nduration_s = 0.5\n[grid]\n\
             engine_torque_nm = {{ start = 20, stop = 200, count = 50 }}\n\
             gear = [1, 2, 3, 4]\n\
             clutch_stiffness_nm_rad = {{ start = 340, stop = 1360, count = {}, scale = \"log\" }}\n",
            runs / 200
        )
    };
    let mut peaks = Vec::new();
    for runs in [2_000u64, 200_000] {
        let file = write(dir.path(), &format!("m{runs}.toml"), &sweep(runs));
        let out = dir.path().join(format!("m{runs}"));
        let kib = peak_rss_kib(&["run", s(&file), "--out", s(&out), "--quiet"]);
        peaks.push(kib);
    }
    let (small, large) = (peaks[0], peaks[1]);
    // What may grow with the runs is what the aggregates summarise: a
    // median needs every value of its group, so the figures and keys of
    // `speed_limits` and `oscillation` are held, some 100 bytes a run
    // (93 measured). Parts are written as they come and not kept.
    let per_run_bytes = (large.saturating_sub(small) * 1024) / (200_000 - 2_000);
    assert!(
        per_run_bytes <= 128 && large < 256 * 1024,
        "peak RSS {large} KiB for 200,000 runs against {small} KiB for 2,000: \
         {per_run_bytes} bytes a run"
    );
}

/// The aggregated tables against what they summarise: the speed limit is
/// the closed-form steady state of MODEL.md (it depends on neither the
/// clutch band nor its stiffness), and each oscillation row's min, median
/// and max are those of the runs with that axis value, computed here from
/// `runs.parquet` without the aggregation code.
#[test]
fn aggregated_tables_match_the_closed_form_and_the_runs_they_summarise() {
    use drivesweep::params::Params;
    use polars::prelude::*;

    let dir = tempfile::tempdir().unwrap();
    let file = write(dir.path(), "determinism.toml", DETERMINISM_SWEEP);
    let out = dir.path().join("out");
    assert_ok(
        &drivesweep(&["run", s(&file), "--out", s(&out), "--quiet"]),
        "run",
    );
    let read = |name: &str| drivesweep::output::parquet::read(&out.join(name)).unwrap();
    let f64s = |df: &DataFrame, c: &str| -> Vec<f64> {
        df.column(c)
            .unwrap()
            .f64()
            .unwrap()
            .iter()
            .map(|v| v.unwrap_or(f64::NAN))
            .collect()
    };

    // Speed limits: MODEL.md's steady state, Tm·N/r = fr·M·g + ½ρCdA·v²
    // + Bm·N²·v/r², solved for v.
    let limits = read("speed_limits.parquet");
    assert_eq!(limits.height(), 40 * 2);
    let gears: Vec<i64> = limits
        .column("gear")
        .unwrap()
        .i64()
        .unwrap()
        .into_no_null_iter()
        .collect();
    let torques = f64s(&limits, "engine_torque_nm");
    let runs: Vec<u32> = limits
        .column("runs")
        .unwrap()
        .u32()
        .unwrap()
        .into_no_null_iter()
        .collect();
    for k in 0..limits.height() {
        let p = Params {
            engine_torque_nm: torques[k],
            gear: gears[k] as u32,
            ..Params::default()
        };
        let n = p.gear_ratio() * p.final_drive_ratio;
        let r = p.wheel_radius_m;
        let a = 0.5 * p.air_density_kg_m3 * p.drag_coefficient * p.frontal_area_m2;
        let b = p.engine_damping_nms_rad * n * n / (r * r);
        let c =
            p.rolling_resistance * p.vehicle_mass_kg * p.gravity_m_s2 - p.engine_torque_nm * n / r;
        let v = if c >= 0.0 {
            0.0
        } else {
            (-b + (b * b - 4.0 * a * c).sqrt()) / (2.0 * a)
        };
        assert_eq!(runs[k], 8, "row {k}");
        for stat in ["min", "median", "max"] {
            let got = f64s(&limits, &format!("speed_limit_mps_{stat}"))[k];
            assert!(
                (got - v).abs() <= 1e-9 * v.max(1.0),
                "gear {} torque {}: speed_limit_mps_{stat} {got}, closed form {v}",
                gears[k],
                torques[k]
            );
        }
    }

    // Oscillation along the clutch band: the runs grouped by band here,
    // with min, median (the mean of the middle two of an even count) and
    // max taken from the sorted values.
    let osc = read("oscillation.parquet");
    let axis: Vec<String> = osc
        .column("axis")
        .unwrap()
        .str()
        .unwrap()
        .iter()
        .map(|v| v.unwrap().to_string())
        .collect();
    let band_rows: Vec<usize> = (0..osc.height())
        .filter(|&i| axis[i] == "clutch_band_rad_s")
        .collect();
    assert_eq!(band_rows.len(), 8);
    let mut by_band: std::collections::BTreeMap<u64, Vec<f64>> = Default::default();
    for entry in fs::read_dir(out.join("runs.parquet")).unwrap() {
        let part = read(entry.unwrap().path().to_str().unwrap());
        for (band, swing) in f64s(&part, "clutch_band_rad_s")
            .into_iter()
            .zip(f64s(&part, "axle_defl_swing"))
        {
            // Bands are positive, so their bits sort as the values do.
            by_band.entry(band.to_bits()).or_default().push(swing);
        }
    }
    let stats = |mut v: Vec<f64>| -> [f64; 3] {
        v.sort_by(f64::total_cmp);
        let n = v.len();
        let median = if n % 2 == 1 {
            v[n / 2]
        } else {
            (v[n / 2 - 1] + v[n / 2]) / 2.0
        };
        [v[0], median, v[n - 1]]
    };
    let want: Vec<(f64, [f64; 3])> = by_band
        .into_iter()
        .map(|(band, v)| (f64::from_bits(band), stats(v)))
        .collect();
    let value = f64s(&osc, "value");
    assert_eq!(
        band_rows.iter().map(|&i| value[i]).collect::<Vec<_>>(),
        want.iter().map(|(band, _)| *band).collect::<Vec<_>>()
    );
    for (k, stat) in ["min", "median", "max"].into_iter().enumerate() {
        let got = f64s(&osc, &format!("axle_defl_swing_{stat}"));
        for (&i, (_, w)) in band_rows.iter().zip(&want) {
            let (g, w) = (got[i], w[k]);
            assert!(
                (g - w).abs() <= 1e-15 * w.abs(),
                "axle_defl_swing_{stat}: {g} against {w}"
            );
        }
    }
}
