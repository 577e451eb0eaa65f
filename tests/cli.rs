//! The command line, seen from outside.

use drivesweep::params::PARAM_SPECS;

use crate::util::{drivesweep, stderr, stdout};

#[test]
fn simulate_prints_json_with_every_figure() {
    let o = drivesweep(&["simulate", "--format", "json"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let v: serde_json::Value = serde_json::from_str(stdout(&o).trim()).expect("one JSON object");
    let limit = v["speed_limit_mps"].as_f64().unwrap();
    assert!((limit - 2.97).abs() < 0.005, "{limit}");
    let mode = v["mode1_freq_hz"].as_f64().unwrap();
    assert!((mode - 2.53).abs() < 0.005, "{mode}");
    for column in drivesweep::metrics::FIGURE_COLUMNS {
        assert!(v.get(column).is_some(), "{column} missing");
    }
    assert_eq!(v["status"], "ok");
    // t90 is NaN when the car cannot pull away: JSON null.
    let o = drivesweep(&["simulate", "--format", "json", "--set", "road_grade_pct=20"]);
    let v: serde_json::Value = serde_json::from_str(stdout(&o).trim()).unwrap();
    assert!(v["t90_s"].is_null());
}

#[test]
fn bad_parameters_give_one_line_naming_the_parameter() {
    for (set, name) in [
        ("vehicle_mass_kg=-1400", "vehicle_mass_kg"),
        ("gear=9", "gear"),
        ("engine_torqe_nm=40", "engine_torqe_nm"),
        ("clutch_band_rad_s=narrow", "clutch_band_rad_s"),
        ("road_grade_pct=150", "road_grade_pct"),
        ("gear_ratios=3,-1", "gear_ratios"),
        ("engine_torque_nm", "engine_torque_nm"),
    ] {
        let o = drivesweep(&["simulate", "--set", set]);
        let err = stderr(&o);
        assert_eq!(o.status.code(), Some(2), "{set}: {err}");
        assert_eq!(err.lines().count(), 1, "{set}: {err}");
        assert!(
            err.starts_with("error: ") && err.contains(name),
            "{set}: {err}"
        );
        assert!(
            !err.contains("panicked") && !err.contains("backtrace"),
            "{set}: {err}"
        );
        assert!(stdout(&o).is_empty());
    }
    let o = drivesweep(&["simulate", "--set", "engine_torqe_nm=40"]);
    assert!(stderr(&o).contains("did you mean 'engine_torque_nm'"));
    let o = drivesweep(&["simulate", "--duration-s=-3"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("duration"));
}

#[test]
fn simulate_writes_a_trace_and_frf_writes_responses() {
    let dir = tempfile::tempdir().unwrap();
    let trace = dir.path().join("trace.parquet");
    let o = drivesweep(&[
        "simulate",
        "--duration-s",
        "2",
        "--trace",
        trace.to_str().unwrap(),
        "--trace-dt-s",
        "0.005",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let df = drivesweep::output::parquet::read(&trace).unwrap();
    assert_eq!(df.height(), 401);
    let names: Vec<String> = df
        .get_column_names()
        .iter()
        .map(|s| s.to_string())
        .collect();
    for col in [
        "t",
        "theta_m",
        "omega_m",
        "x",
        "v",
        "clutch_defl",
        "axle_defl",
        "engine_osc",
        "accel",
    ] {
        assert!(
            names.iter().any(|n| n == col),
            "{col} missing from {names:?}"
        );
    }

    let frf = dir.path().join("frf.parquet");
    let o = drivesweep(&["frf", "--out", frf.to_str().unwrap(), "--points", "100"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let text = stdout(&o);
    assert!(
        text.contains("main (shuffle) mode") && text.contains("2.529948"),
        "{text}"
    );
    let df = drivesweep::output::parquet::read(&frf).unwrap();
    assert_eq!(df.height(), 100);
    let gain = df
        .column("axle_defl_gain_rad_per_nm")
        .unwrap()
        .f64()
        .unwrap();
    let peak = gain.iter().flatten().fold(0.0, f64::max);
    assert!((peak - 0.00265).abs() < 0.0001, "{peak}");
}

#[test]
fn params_lists_every_parameter_with_its_default() {
    let o = drivesweep(&["params"]);
    assert!(o.status.success());
    let text = stdout(&o);
    for spec in PARAM_SPECS {
        let line = text
            .lines()
            .find(|l| l.starts_with(spec.name))
            .unwrap_or_else(|| panic!("{}", spec.name));
        assert!(
            line.contains(&drivesweep::params::default_text(spec.name)),
            "{line}"
        );
    }
    assert!(text.contains("duration_s"));
}

/// Where glibc's static libraries are installed, the executable is linked
/// statically (`assets/static-link.sh`): it has no program interpreter, so
/// no loader runs and no shared library is mapped when it starts.
#[test]
#[cfg(all(target_os = "linux", target_arch = "x86_64", target_env = "gnu"))]
fn the_executable_is_static_where_glibc_has_static_libraries() {
    if option_env!("DRIVESWEEP_STATIC_LINK").is_none() {
        eprintln!("linked by a linker of the user's own: not checked");
        return;
    }
    // The script's own test of the system, so that the two cannot differ.
    let script = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/static-link.sh");
    let can = std::process::Command::new(&script)
        .arg("--can-link-static")
        .status()
        .expect("assets/static-link.sh");
    if !can.success() {
        eprintln!(
            "the C compiler finds no static libc or libgcc_eh: linked dynamically, not checked"
        );
        return;
    }
    let elf = std::fs::read(env!("CARGO_BIN_EXE_drivesweep")).expect("the executable");
    let u16_at = |at: usize| u16::from_le_bytes([elf[at], elf[at + 1]]) as usize;
    // ELF64: e_phoff at 0x20, e_phentsize at 0x36, e_phnum at 0x38.
    let program_headers = u64::from_le_bytes(elf[0x20..0x28].try_into().unwrap()) as usize;
    let (entry_size, count) = (u16_at(0x36), u16_at(0x38));
    const PT_INTERP: u32 = 3;
    let interpreted = (0..count).any(|i| {
        let at = program_headers + i * entry_size;
        u32::from_le_bytes(elf[at..at + 4].try_into().unwrap()) == PT_INTERP
    });
    assert!(
        !interpreted,
        "the executable names a program interpreter: assets/static-link.sh did not link it"
    );
}

/// The executable lays out the functions of `assets/link-order.txt`
/// together at the start of its text (build.rs), and that list still names
/// the functions this build defines. It goes stale when the toolchain or a
/// dependency changes the symbols' hashes: the link then quietly skips the
/// names, and a sweep maps several times the text it needs.
#[test]
#[cfg(all(target_os = "linux", target_arch = "x86_64", target_env = "gnu"))]
fn sweep_functions_are_laid_out_together_as_link_order_lists() {
    let listed: Vec<String> = std::fs::read_to_string(
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/link-order.txt"),
    )
    .expect("assets/link-order.txt")
    .lines()
    .filter(|l| !l.is_empty() && !l.starts_with('#'))
    .map(str::to_string)
    .collect();
    let nm = std::process::Command::new("nm")
        .args(["--defined-only", env!("CARGO_BIN_EXE_drivesweep")])
        .output()
        .expect("nm (binutils) lists the executable's symbols");
    assert!(nm.status.success(), "{}", stderr(&nm));
    let mut text_start = u64::MAX;
    let mut address = std::collections::HashMap::new();
    for line in stdout(&nm).lines() {
        let mut f = line.split_whitespace();
        let (Some(a), Some(kind), Some(name)) = (f.next(), f.next(), f.next()) else {
            continue;
        };
        // The kinds of function symbols that benches/link-order.sh lists.
        if matches!(kind, "t" | "T" | "w" | "W") {
            let a = u64::from_str_radix(a, 16).expect("hex address");
            text_start = text_start.min(a);
            address.insert(name.to_string(), a);
        }
    }
    let found: Vec<u64> = listed
        .iter()
        .filter_map(|s| address.get(s).copied())
        .collect();
    // Rust's names carry hashes that go stale; C's (zstd, and glibc's own
    // where the executable is static) do not, and a dynamic build has no
    // glibc functions of its own.
    let rust = |s: &&String| s.starts_with("_ZN") || s.starts_with("_R");
    let rust_listed = listed.iter().filter(rust).count();
    let rust_found = listed
        .iter()
        .filter(rust)
        .filter(|s| address.contains_key(*s))
        .count();
    assert!(
        rust_found * 10 >= rust_listed * 9,
        "only {rust_found} of the {rust_listed} Rust functions in assets/link-order.txt \
         are in this build: run benches/link-order.sh",
    );
    // Without lld (an older rustc, a linker of the user's own), build.rs
    // passes no order, and the functions lie where they fall.
    if option_env!("DRIVESWEEP_LINK_ORDER").is_none() {
        eprintln!("build.rs passed no link order (not linking with lld): layout not checked");
        return;
    }
    // 1.8 MB of functions when they are together; 20 MB of text in all.
    let span = found.iter().max().unwrap() - text_start;
    assert!(
        span < 4 << 20,
        "the listed functions span {span} bytes of text: build.rs did not pass the order"
    );
}
