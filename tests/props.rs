//! Property tests of the sweep parser and planner, and of `--set`: random
//! and mutated sweep files never make them panic, every error names the
//! file, the line and the key, and a valid grid plans exactly the runs it
//! describes. Seeded, so a failure is the same on every machine; proptest
//! shrinks it to a small input.

use std::path::{Path, PathBuf};

use drivesweep::params::{Domain, PARAM_SPECS, from_assignments};
use drivesweep::sweep::{Plan, SweepSpec};
use proptest::prelude::*;
use proptest::sample::{Index, select};
use proptest::test_runner::{Config, RngSeed};

fn config(cases: u32, seed: u64) -> Config {
    Config {
        cases,
        rng_seed: RngSeed::Fixed(seed),
        // Regressions are kept as tests here, not written into the tree.
        failure_persistence: None,
        ..Config::default()
    }
}

/// Parse and plan `text` as the file `path`; on success decode a few runs
/// and check they are valid runs. The errors of either step, checked to
/// name the file, the line and the key. `Err` says what property failed.
fn parse_and_plan(path: &Path, text: &str) -> Result<(), String> {
    let errors = match SweepSpec::parse(path, text) {
        Ok(spec) => match Plan::new(&spec) {
            Ok(plan) => {
                let n = plan.len();
                for id in [0, n / 3, n / 2, n.saturating_sub(1)] {
                    if id >= n {
                        continue;
                    }
                    let run = plan.run(id);
                    if run.run_id != id {
                        return Err(format!("run {id} decodes as {}", run.run_id));
                    }
                    if let Err(e) = run.spec.params.validate() {
                        return Err(format!("run {id} of a valid plan is invalid: {e:?}"));
                    }
                    let d = run.spec.duration_s;
                    if !(d.is_finite() && d > 0.0) {
                        return Err(format!("run {id}: duration {d}"));
                    }
                }
                return Ok(());
            }
            Err(e) => e,
        },
        Err(e) => e,
    };
    if errors.0.is_empty() {
        return Err("an error without any message".into());
    }
    let lines = text.lines().count().max(1);
    for e in &errors.0 {
        let shown = e.to_string();
        if e.path != path {
            return Err(format!(
                "error names {} not {}: {shown}",
                e.path.display(),
                path.display()
            ));
        }
        if e.line == 0 || e.line > lines + 1 || e.column == 0 {
            return Err(format!(
                "error at line {} column {} of {lines} lines: {shown}",
                e.line, e.column
            ));
        }
        if e.key.is_empty() {
            return Err(format!("error names no key: {shown}"));
        }
        let at = format!("{}:{}:{}: ", path.display(), e.line, e.column);
        if !shown.starts_with(&at) || !shown.contains(&e.key) || e.message.trim().is_empty() {
            return Err(format!(
                "error text does not say {at}, the key {} and a message: {shown}",
                e.key
            ));
        }
    }
    Ok(())
}

fn param_names() -> Vec<&'static str> {
    PARAM_SPECS.iter().map(|s| s.name).collect()
}

/// Keys a sweep file may hold somewhere, a few that it may not, and typos.
fn key() -> impl Strategy<Value = String> {
    let mut known: Vec<&'static str> = param_names();
    known.extend([
        "name",
        "description",
        "duration_s",
        "start",
        "stop",
        "step",
        "count",
        "scale",
        "method",
        "samples",
        "seed",
        "levels",
        "ranges",
        "min",
        "max",
        "traces",
        "trace_dt_s",
        "group_by",
        "chunk_runs",
        "case",
        "grid",
        "base",
    ]);
    prop_oneof![
        4 => select(known).prop_map(str::to_string),
        1 => "[a-z][a-z_]{0,24}",
        1 => (select(param_names()), "[a-z_]{0,2}").prop_map(|(k, t)| format!("{k}{t}")),
    ]
}

fn float_text(x: f64) -> String {
    if x.is_nan() {
        "nan".into()
    } else if x.is_infinite() {
        if x > 0.0 { "inf".into() } else { "-inf".into() }
    } else {
        // Debug is the shortest text that reads back as x, and always
        // a TOML float ("1.0", "1e-7", "-0.0").
        format!("{x:?}")
    }
}

fn number() -> BoxedStrategy<String> {
    prop_oneof![
        (-3i64..300).prop_map(|i| i.to_string()),
        any::<i64>().prop_map(|i| i.to_string()),
        (-10.0f64..1000.0).prop_map(float_text),
        any::<f64>().prop_map(float_text),
        select(vec![
            "0", "1", "5", "8", "1e400", "0x1F", "1_000", "+3", "1e-320", "nan", "-0.0"
        ])
        .prop_map(str::to_string),
    ]
    .boxed()
}

/// A TOML value of any type, numbers the most often.
fn value() -> BoxedStrategy<String> {
    let leaf = prop_oneof![
        6 => number(),
        1 => Just("true".to_string()),
        1 => "[a-zA-Z0-9 _./-]{0,12}".prop_map(|s| format!("\"{s}\"")),
        1 => select(vec!["\"log\"", "\"linear\"", "\"sobol\"", "\"lhs\"", "\"morris\"", "\"all\"", "\"none\""])
            .prop_map(str::to_string),
        1 => select(vec!["1979-05-27", "07:32:00", "1979-05-27T07:32:00Z"]).prop_map(str::to_string),
    ];
    leaf.prop_recursive(3, 24, 5, |inner| {
        prop_oneof![
            prop::collection::vec(inner.clone(), 0..6).prop_map(|v| format!("[{}]", v.join(", "))),
            prop::collection::vec((key(), inner), 0..4).prop_map(|kv| {
                let items: Vec<String> = kv.iter().map(|(k, v)| format!("{k} = {v}")).collect();
                format!("{{ {} }}", items.join(", "))
            }),
        ]
    })
    .boxed()
}

/// A grid axis: mostly plausible ranges and lists, sometimes anything.
fn axis_value() -> BoxedStrategy<String> {
    let range = (
        number(),
        number(),
        prop::option::of(number()),
        prop::option::of(number()),
        prop::option::of(select(vec!["\"log\"", "\"linear\"", "\"cubic\"", "3"])),
    )
        .prop_map(|(a, b, step, count, scale)| {
            let mut items = vec![format!("start = {a}"), format!("stop = {b}")];
            if let Some(s) = step {
                items.push(format!("step = {s}"));
            }
            if let Some(c) = count {
                items.push(format!("count = {c}"));
            }
            if let Some(s) = scale {
                items.push(format!("scale = {s}"));
            }
            format!("{{ {} }}", items.join(", "))
        });
    prop_oneof![
        3 => range,
        3 => prop::collection::vec(number(), 0..6).prop_map(|v| format!("[{}]", v.join(", "))),
        1 => value(),
    ]
    .boxed()
}

fn table(header: &str, entries: &[(String, String)]) -> String {
    let mut t = format!("{header}\n");
    for (k, v) in entries {
        t.push_str(&format!("{k} = {v}\n"));
    }
    t
}

/// A random sweep file: every part optional, keys and values from the
/// file's vocabulary and beyond.
fn sweep_file() -> impl Strategy<Value = String> {
    let entries = |v: BoxedStrategy<String>, n: usize| prop::collection::vec((key(), v), 0..n);
    let design = (
        prop::option::of(select(vec![
            "\"sobol\"",
            "\"lhs\"",
            "\"morris\"",
            "\"grid\"",
            "4",
        ])),
        prop::option::of(number()),
        prop::option::of(number()),
        prop::option::of(number()),
        prop::collection::vec(
            (
                key(),
                number(),
                number(),
                prop::option::of(select(vec!["\"log\"", "\"linear\""])),
            ),
            0..3,
        ),
    )
        .prop_map(|(method, samples, seed, levels, ranges)| {
            let mut t = String::from("[design]\n");
            let method = method.map(str::to_string);
            for (k, v) in [
                ("method", method),
                ("samples", samples),
                ("seed", seed),
                ("levels", levels),
            ] {
                if let Some(v) = v {
                    t.push_str(&format!("{k} = {v}\n"));
                }
            }
            if !ranges.is_empty() {
                t.push_str("[design.ranges]\n");
                for (k, lo, hi, scale) in ranges {
                    let scale = scale.map(|s| format!(", scale = {s}")).unwrap_or_default();
                    t.push_str(&format!("{k} = {{ min = {lo}, max = {hi}{scale} }}\n"));
                }
            }
            t
        });
    (
        entries(value(), 4),
        prop::option::of(entries(value(), 5)),
        prop::option::of(entries(axis_value(), 4)),
        prop::collection::vec(entries(value(), 4), 0..3),
        prop::option::of(design),
        prop::option::of(entries(value(), 3)),
        any::<bool>(),
    )
        .prop_map(|(top, base, grid, cases, design, output, named)| {
            let mut t = String::new();
            if named {
                t.push_str("name = \"prop\"\n");
            }
            t.push_str(&table("# top", &top));
            if let Some(b) = base {
                t.push_str(&table("[base]", &b));
            }
            if let Some(g) = grid {
                t.push_str(&table("[grid]", &g));
            }
            for (i, c) in cases.iter().enumerate() {
                t.push_str(&format!("[[case]]\nname = \"c{i}\"\n"));
                t.push_str(&table("", c));
            }
            if let Some(d) = design {
                t.push_str(&d);
            }
            if let Some(o) = output {
                t.push_str(&table("[output]", &o));
            }
            t
        })
}

/// The sweep files that ship and the fixtures of bad ones: the seeds of
/// the mutations.
fn seed_files() -> Vec<(String, String)> {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let mut out = Vec::new();
    for dir in ["sweeps", "tests/fixtures/sweeps"] {
        let mut paths: Vec<PathBuf> = std::fs::read_dir(root.join(dir))
            .unwrap()
            .flatten()
            .map(|e| e.path())
            .filter(|p| p.extension().is_some_and(|x| x == "toml"))
            .collect();
        paths.sort();
        for p in paths {
            let name = p.file_name().unwrap().to_string_lossy().into_owned();
            out.push((name, std::fs::read_to_string(&p).unwrap()));
        }
    }
    assert!(out.len() > 10, "seed files: {}", out.len());
    out
}

#[derive(Clone, Debug)]
enum Mutation {
    /// Delete up to n characters.
    Delete(Index, usize),
    /// Insert a token.
    Insert(Index, String),
    /// Repeat a line.
    DuplicateLine(Index),
    /// Swap two lines.
    SwapLines(Index, Index),
    /// Put another number where a number was.
    ReplaceNumber(Index, String),
    /// Cut the file short.
    Truncate(Index),
}

fn mutation() -> impl Strategy<Value = Mutation> {
    let token = prop_oneof![
        select(vec![
            "=",
            "[",
            "]",
            "[[",
            "{",
            "}",
            "\"",
            "'",
            ",",
            "\n",
            "#",
            "-",
            ".",
            "0",
            "9",
            " ",
            "= 1",
            "\n[grid]\n",
            "\n[[case]]\n",
            "\n[base]\n",
            "x = 1\n",
            "é",
            "\u{0}",
            "\t",
            "\"\"\"",
            "1e999",
            "inf",
            "{ start = 1, stop = 0, step = 1 }",
            "[[[[[[[[",
        ])
        .prop_map(str::to_string),
        key(),
        number(),
    ];
    prop_oneof![
        2 => (any::<Index>(), 1usize..12).prop_map(|(i, n)| Mutation::Delete(i, n)),
        3 => (any::<Index>(), token).prop_map(|(i, t)| Mutation::Insert(i, t)),
        1 => any::<Index>().prop_map(Mutation::DuplicateLine),
        1 => (any::<Index>(), any::<Index>()).prop_map(|(a, b)| Mutation::SwapLines(a, b)),
        3 => (any::<Index>(), number()).prop_map(|(i, n)| Mutation::ReplaceNumber(i, n)),
        1 => any::<Index>().prop_map(Mutation::Truncate),
    ]
}

fn apply(text: &str, m: &Mutation) -> String {
    let chars: Vec<char> = text.chars().collect();
    let at = |i: &Index| i.index(chars.len() + 1);
    match m {
        Mutation::Delete(i, n) => {
            let a = at(i);
            let b = (a + n).min(chars.len());
            chars[..a].iter().chain(&chars[b..]).collect()
        }
        Mutation::Insert(i, t) => {
            let a = at(i);
            let mut s: String = chars[..a].iter().collect();
            s.push_str(t);
            s.extend(&chars[a..]);
            s
        }
        Mutation::Truncate(i) => chars[..at(i)].iter().collect(),
        Mutation::DuplicateLine(i) | Mutation::SwapLines(i, _) => {
            let mut lines: Vec<&str> = text.lines().collect();
            if lines.is_empty() {
                return text.to_string();
            }
            let a = i.index(lines.len());
            if let Mutation::SwapLines(_, j) = m {
                let b = j.index(lines.len());
                lines.swap(a, b);
            } else {
                lines.insert(a, lines[a]);
            }
            lines.join("\n") + "\n"
        }
        Mutation::ReplaceNumber(i, n) => {
            // The spans of digits in the text; replace one.
            let mut spans = Vec::new();
            let mut k = 0;
            while k < chars.len() {
                if chars[k].is_ascii_digit() {
                    let s = k;
                    while k < chars.len() && (chars[k].is_ascii_digit() || chars[k] == '.') {
                        k += 1;
                    }
                    spans.push((s, k));
                } else {
                    k += 1;
                }
            }
            if spans.is_empty() {
                return text.to_string();
            }
            let (a, b) = spans[i.index(spans.len())];
            let mut s: String = chars[..a].iter().collect();
            s.push_str(n);
            s.extend(&chars[b..]);
            s
        }
    }
}

proptest! {
    #![proptest_config(config(600, 0x6_0001))]

    #[test]
    fn random_sweep_files_never_panic_and_every_error_is_located(text in sweep_file()) {
        let path = Path::new("sweeps/random.toml");
        if let Err(why) = parse_and_plan(path, &text) {
            return Err(TestCaseError::fail(format!("{why}\n--- file ---\n{text}")));
        }
    }
}

proptest! {
    #![proptest_config(config(1500, 0x6_0002))]

    #[test]
    fn mutated_sweep_files_never_panic_and_every_error_is_located(
        seed in any::<Index>(),
        mutations in prop::collection::vec(mutation(), 1..5),
    ) {
        let seeds = seed_files();
        let (name, original) = &seeds[seed.index(seeds.len())];
        let mut text = original.clone();
        for m in &mutations {
            text = apply(&text, m);
        }
        let path = PathBuf::from(format!("mutated/{name}"));
        if let Err(why) = parse_and_plan(&path, &text) {
            return Err(TestCaseError::fail(format!("{why}\n--- file ---\n{text}")));
        }
    }
}

/// A value inside a parameter's domain (for the valid-grid property).
fn in_domain(domain: Domain) -> BoxedStrategy<f64> {
    match domain {
        Domain::Positive => (1e-3f64..1e4).boxed(),
        Domain::NonNegative => (0.0f64..1e4).boxed(),
        Domain::Between(lo, hi) => (lo..=hi).boxed(),
        Domain::GearIndex => (1u32..=5).prop_map(f64::from).boxed(),
        Domain::PositiveList => Just(1.0).boxed(),
    }
}

/// Up to four distinct scalar parameters, each with one to five values.
fn valid_grid() -> impl Strategy<Value = Vec<(&'static str, Vec<f64>)>> {
    let scalars: Vec<&'static drivesweep::params::ParamSpec> = PARAM_SPECS
        .iter()
        .filter(|s| s.name != "gear_ratios")
        .collect();
    prop::sample::subsequence(scalars, 1..=4)
        .prop_flat_map(|specs| {
            specs
                .into_iter()
                .map(|s| {
                    let name = s.name;
                    prop::collection::vec(in_domain(s.domain), 1..=5).prop_map(move |v| (name, v))
                })
                .collect::<Vec<_>>()
        })
        .prop_shuffle()
}

proptest! {
    #![proptest_config(config(300, 0x6_0003))]

    /// The plan of a valid grid is the product of its axes in nested-loop
    /// order, last axis fastest, with every value exactly as written.
    #[test]
    fn a_valid_grid_plans_every_combination_in_order(axes in valid_grid(), pick in any::<Index>()) {
        let mut text = String::from("name = \"grid\"\nduration_s = 2\n[grid]\n");
        for (name, values) in &axes {
            let v: Vec<String> = values
                .iter()
                .map(|&x| if *name == "gear" { format!("{}", x as u32) } else { float_text(x) })
                .collect();
            text.push_str(&format!("{name} = [{}]\n", v.join(", ")));
        }
        let spec = SweepSpec::parse(Path::new("grid.toml"), &text)
            .map_err(|e| TestCaseError::fail(format!("{e}\n{text}")))?;
        let plan = Plan::new(&spec).map_err(|e| TestCaseError::fail(format!("{e}\n{text}")))?;
        let runs: u64 = axes.iter().map(|(_, v)| v.len() as u64).product();
        prop_assert_eq!(plan.len(), runs);
        let id = pick.index(runs as usize) as u64;
        let run = plan.run(id);
        let mut rest = id;
        for (name, values) in axes.iter().rev() {
            let n = values.len() as u64;
            let want = values[(rest % n) as usize];
            rest /= n;
            let got = run.spec.params.get(name).unwrap();
            prop_assert_eq!(got.to_bits(), want.to_bits(), "{} of run {}\n{}", name, id, text);
        }
        prop_assert_eq!(run.spec.duration_s, 2.0);
    }
}

/// `--set` words: parameter names, typos and junk, with or without `=`.
fn assignment() -> impl Strategy<Value = String> {
    let name = prop_oneof![
        4 => select(param_names()).prop_map(str::to_string),
        1 => "[a-z_]{0,20}",
        1 => Just(" engine_torque_nm ".to_string()),
    ];
    let val = prop_oneof![
        4 => number(),
        1 => prop::collection::vec(number(), 0..6).prop_map(|v| v.join(",")),
        1 => "[ -~]{0,10}",
    ];
    prop_oneof![
        8 => (name, val).prop_map(|(n, v)| format!("{n}={v}")),
        1 => "[ -~]{0,16}",
    ]
}

proptest! {
    #![proptest_config(config(1000, 0x6_0004))]

    /// Every rejected `--set` is reported, by its own text, in the errors
    /// of the whole command line; an accepted one gives valid parameters.
    #[test]
    fn set_values_never_panic_and_each_error_names_its_assignment(
        words in prop::collection::vec(assignment(), 0..6),
    ) {
        match from_assignments(&words) {
            Ok(p) => prop_assert!(p.validate().is_ok()),
            Err(errors) => {
                prop_assert!(!errors.is_empty());
                for e in &errors {
                    prop_assert!(e.starts_with("--set"), "{}", e);
                    let named = words.iter().any(|w| e.contains(w.as_str()))
                        || PARAM_SPECS.iter().any(|s| e.contains(s.name));
                    prop_assert!(named, "names neither an assignment nor a parameter: {}", e);
                }
                // A word is checked on its own (only the gear against the
                // ratios is checked across words, as "--set: ..."): one
                // rejected alone is rejected, by its text, among others.
                for w in &words {
                    let shown = format!("--set {w}:");
                    let alone = from_assignments(std::slice::from_ref(w)).err().unwrap_or_default();
                    if alone.iter().any(|e| e.starts_with(&shown)) {
                        prop_assert!(
                            errors.iter().any(|e| e.starts_with(&shown)),
                            "{} rejected alone, not reported with the others: {:?}", w, errors
                        );
                    }
                }
            }
        }
    }
}
