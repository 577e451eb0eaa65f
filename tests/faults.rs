//! Faults a long sweep meets on shared hardware: SIGKILL at any moment,
//! truncated or corrupt parts, a full disk, a read-only folder, two writers,
//! a sweep file changed between shards, an incomplete set of shards. After
//! each, `run --resume` or `merge` gives the exact table of an uninterrupted
//! run, or refuses with a clear message; never a silently short table.

use std::fs;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};
use std::sync::OnceLock;
use std::time::Duration;

use drivesweep::output::manifest::Manifest;
use drivesweep::output::runs::{inspect_run_part, list_parts};
use drivesweep::sweep::shard::{Shard, part_count};
use drivesweep::sweep::{Plan, SweepSpec};

use crate::util::{drivesweep, stderr};

/// 4096 runs of 1.5 s in parts of 64 rows: 64 parts, and with one thread
/// a window of 512 runs, so the parts reach the disk in eight bursts and a
/// kill can land between or inside them.
fn sweep_text(name: &str, torque_stop: u32) -> String {
    format!(
        r#"name = "{name}"
duration_s = 1.5
[grid]
engine_torque_nm = {{ start = 20, stop = {torque_stop}, count = 256 }}
gear = [1, 2]
clutch_band_rad_s = {{ start = 0.5, stop = 20, count = 8, scale = "log" }}
[output]
chunk_runs = 64
"#
    )
}

const RUNS: u64 = 256 * 2 * 8;
const CHUNK: u64 = 64;

fn write_sweep(dir: &Path, name: &str, torque_stop: u32) -> PathBuf {
    let path = dir.join(format!("{name}.toml"));
    fs::write(&path, sweep_text(name, torque_stop)).unwrap();
    path
}

fn s(p: &Path) -> &str {
    p.to_str().expect("UTF-8 path")
}

/// `drivesweep run FILE --out OUT --quiet --threads 1` with more arguments.
fn run(file: &Path, out: &Path, more: &[&str]) -> Output {
    let mut args = vec!["run", s(file), "--out", s(out), "--quiet", "--threads", "1"];
    args.extend_from_slice(more);
    drivesweep(&args)
}

fn spawn_run(file: &Path, out: &Path, more: &[&str], log: &Path) -> Child {
    Command::new(env!("CARGO_BIN_EXE_drivesweep"))
        .args(["run", s(file), "--out", s(out), "--quiet", "--threads", "1"])
        .args(more)
        .stdout(Stdio::null())
        .stderr(fs::File::create(log).unwrap())
        .spawn()
        .expect("start drivesweep")
}

fn assert_ok(o: &Output, what: &str) {
    assert!(o.status.success(), "{what}: {:?}\n{}", o.status, stderr(o));
}

/// A refusal: exit status 2, one `error:` message containing every one of
/// `needles`, and no panic.
fn assert_refused(o: &Output, needles: &[&str]) -> String {
    let err = stderr(o);
    assert_eq!(o.status.code(), Some(2), "expected a refusal, got:\n{err}");
    assert!(err.starts_with("error: "), "{err}");
    assert!(!err.contains("panicked"), "{err}");
    for n in needles {
        assert!(err.contains(n), "{n:?} not in:\n{err}");
    }
    err
}

/// The runs table of an output folder, every value exactly: floats by
/// their bits, rows in run_id order, with the column names.
fn table(out: &Path) -> (Vec<String>, Vec<Vec<String>>) {
    use polars::prelude::*;
    let mut whole: Option<DataFrame> = None;
    for (_, path) in list_parts(&out.join("runs.parquet")).unwrap() {
        let df = drivesweep::output::parquet::read(&path).unwrap();
        match &mut whole {
            None => whole = Some(df),
            Some(w) => {
                w.vstack_mut(&df).unwrap();
            }
        }
    }
    let df = whole.expect("a runs table");
    let names = df
        .get_column_names()
        .iter()
        .map(|n| n.to_string())
        .collect();
    let columns = df
        .columns()
        .iter()
        .map(|c| {
            c.as_materialized_series()
                .iter()
                .map(|v| match v {
                    AnyValue::Float64(x) => format!("{:016x}", x.to_bits()),
                    other => format!("{other:?}"),
                })
                .collect()
        })
        .collect();
    (names, columns)
}

/// The bytes of every part, by file name: the parts are a function of the
/// plan alone, so equal tables are equal files.
fn part_bytes(out: &Path) -> Vec<(String, Vec<u8>)> {
    list_parts(&out.join("runs.parquet"))
        .unwrap()
        .into_iter()
        .map(|(_, p)| {
            (
                p.file_name().unwrap().to_string_lossy().into_owned(),
                fs::read(&p).unwrap(),
            )
        })
        .collect()
}

/// The folder of an uninterrupted whole-plan run of `sweep_text("faults",
/// 200)`, made once for every test.
fn reference() -> &'static Path {
    static REF: OnceLock<PathBuf> = OnceLock::new();
    REF.get_or_init(|| {
        let root = Path::new(env!("CARGO_TARGET_TMPDIR")).join("faults-reference");
        let _ = fs::remove_dir_all(&root);
        fs::create_dir_all(&root).unwrap();
        let file = write_sweep(&root, "faults", 200);
        let out = root.join("out");
        assert_ok(&run(&file, &out, &[]), "reference run");
        out
    })
}

fn assert_same_table(out: &Path) {
    let (want_names, want) = table(reference());
    let (names, got) = table(out);
    assert_eq!(names, want_names);
    assert_eq!(got[0].len() as u64, RUNS, "{}: rows", out.display());
    for (k, name) in names.iter().enumerate() {
        assert!(
            got[k] == want[k],
            "{}: column {name} differs",
            out.display()
        );
    }
    let want_bytes = part_bytes(reference());
    let got_bytes = part_bytes(out);
    assert_eq!(got_bytes.len(), want_bytes.len());
    for ((n1, b1), (n2, b2)) in got_bytes.iter().zip(&want_bytes) {
        assert_eq!(n1, n2);
        assert!(b1 == b2, "{n1}: bytes differ from the reference");
    }
}

fn manifest(out: &Path) -> Manifest {
    drivesweep::output::manifest::read_json(&out.join("manifest.json")).unwrap()
}

/// Every part on disk is whole (the atomic writes), and no visible file
/// in the table folder is anything but a whole part.
fn assert_parts_whole(out: &Path) -> usize {
    let parts = list_parts(&out.join("runs.parquet")).unwrap();
    for (_, p) in &parts {
        inspect_run_part(p).unwrap_or_else(|e| panic!("a broken part on disk: {e}"));
    }
    parts.len()
}

fn count_parts(out: &Path) -> usize {
    list_parts(&out.join("runs.parquet")).map_or(0, |p| p.len())
}

/// A small deterministic generator (splitmix64): the kill moments are the
/// same in every run of the test.
struct Rng(u64);

impl Rng {
    fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^ (z >> 31)
    }

    fn below(&mut self, n: u64) -> u64 {
        self.next() % n.max(1)
    }
}

/// Start a sweep, wait until `parts` parts are on disk (or it ends), wait
/// `extra` more, then SIGKILL it. True when the kill found it running.
fn kill_after(child: &mut Child, out: &Path, parts: usize, extra: Duration) -> bool {
    loop {
        if child.try_wait().unwrap().is_some() {
            return false;
        }
        if count_parts(out) >= parts {
            break;
        }
        std::thread::sleep(Duration::from_millis(1));
    }
    std::thread::sleep(extra);
    let running = child.try_wait().unwrap().is_none();
    let _ = child.kill(); // SIGKILL on Unix
    child.wait().unwrap();
    running
}

#[test]
fn sigkill_at_random_moments_then_resume_gives_the_same_table() {
    let dir = tempfile::tempdir().unwrap();
    let file = write_sweep(dir.path(), "faults", 200);
    let out = dir.path().join("out");
    let log = dir.path().join("log");
    let total = part_count(RUNS, CHUNK) as usize;
    let mut rng = Rng(0x5eed_0006);
    let mut kills_mid_run = 0;
    for _ in 0..8 {
        let now = count_parts(&out);
        if now >= total {
            break;
        }
        // Anywhere from the start (planning, taking the lock) to a few
        // bursts on, then up to 3 ms into the writes of the next one: a
        // part is a millisecond or two of this machine's time, and a
        // longer wait let the sweep finish before the kill.
        let target = now + rng.below(((total - now) / 3) as u64 + 1) as usize;
        let extra = Duration::from_micros(rng.below(3_000));
        let mut child = spawn_run(&file, &out, &["--resume"], &log);
        if kill_after(&mut child, &out, target, extra) {
            kills_mid_run += 1;
        }
        let whole = assert_parts_whole(&out);
        assert!(whole <= total);
    }
    // The kills are placed by the parts on disk, not by the clock: they
    // land mid-sweep whatever the machine's speed.
    assert!(
        kills_mid_run >= 4,
        "only {kills_mid_run} kills found the sweep running"
    );
    let o = run(&file, &out, &["--resume"]);
    assert_ok(&o, "final resume");
    assert_same_table(&out);
    let m = manifest(&out);
    assert_eq!(
        (m.runs_present, m.plan_runs, m.partial),
        (RUNS, RUNS, false)
    );
    // The interrupted attempts are on record too (all but those killed
    // before they wrote the shard's manifest), and the counts are of the
    // runs on disk, not of the attempts that lived to count them.
    let shard = &m.shards[0];
    assert!(shard.attempts.len() >= 2, "{shard:?}");
    assert_eq!(shard.runs_ok + shard.runs_failed, RUNS, "{shard:?}");
    assert_eq!((m.runs_ok + m.runs_failed), RUNS);
    let leftovers: Vec<_> = fs::read_dir(out.join("runs.parquet"))
        .unwrap()
        .flatten()
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .filter(|n| n.starts_with('.'))
        .collect();
    assert!(leftovers.is_empty(), "temporary files left: {leftovers:?}");
}

#[test]
fn sigkilled_shards_resume_and_merge_to_the_same_table() {
    let dir = tempfile::tempdir().unwrap();
    let file = write_sweep(dir.path(), "faults", 200);
    let out = dir.path().join("shared");
    let log = dir.path().join("log");
    // Shard 2/3 is killed mid-run; 1/3 and 3/3 finish.
    assert_ok(&run(&file, &out, &["--shard", "1/3"]), "shard 1/3");
    let mut child = spawn_run(&file, &out, &["--shard", "2/3"], &log);
    let before = count_parts(&out);
    kill_after(&mut child, &out, before + 1, Duration::from_millis(5));
    assert_ok(&run(&file, &out, &["--shard", "3/3"]), "shard 3/3");
    let o = drivesweep(&["merge", s(&out)]);
    let parts_total = part_count(RUNS, CHUNK);
    let mine = Shard { index: 2, count: 3 }.parts(parts_total);
    let err = assert_refused(
        &o,
        &["incomplete plan", "shard 2/3 (did not finish)", "--resume"],
    );
    // The missing runs are named, and they are within shard 2's.
    let line = err
        .lines()
        .find(|l| l.contains("shard 2/3"))
        .expect("a line for shard 2/3");
    assert!(line.contains("runs "), "{line}");
    assert!(
        !err.contains("shard 1/3") && !err.contains("shard 3/3"),
        "{err}"
    );
    let (lo, hi) = (mine.start * CHUNK, mine.end * CHUNK);
    for range in line.split("runs ").skip(1) {
        let range = range.trim_end_matches(|c: char| !c.is_ascii_digit());
        let (a, b) = range.split_once("..").expect("a..b");
        let (a, b): (u64, u64) = (a.parse().unwrap(), b.parse().unwrap());
        assert!(lo <= a && a < b && b <= hi, "{line}: not within {lo}..{hi}");
    }
    assert!(!out.join("manifest.json").exists());
    assert_ok(
        &run(&file, &out, &["--shard", "2/3", "--resume"]),
        "resume 2/3",
    );
    let o = drivesweep(&["merge", s(&out)]);
    assert_ok(&o, "merge");
    assert_same_table(&out);
    assert!(!manifest(&out).partial);
}

#[test]
fn truncated_and_corrupt_parts_are_refused_by_merge_and_redone_by_resume() {
    let dir = tempfile::tempdir().unwrap();
    let file = write_sweep(dir.path(), "faults", 200);
    let out = dir.path().join("out");
    assert_ok(&run(&file, &out, &["--shard", "1/2"]), "shard 1/2");
    assert_ok(&run(&file, &out, &["--shard", "2/2"]), "shard 2/2");
    let runs_dir = out.join("runs.parquet");
    // A kill during a write on a filesystem without atomic rename: half a
    // file; a torn page: same length, garbage in the middle; an empty file.
    let truncated = runs_dir.join("part-000003.parquet");
    let len = fs::metadata(&truncated).unwrap().len();
    fs::File::options()
        .write(true)
        .open(&truncated)
        .unwrap()
        .set_len(len / 2)
        .unwrap();
    let corrupt = runs_dir.join("part-000040.parquet");
    let mut bytes = fs::read(&corrupt).unwrap();
    let mid = bytes.len() / 2;
    for b in &mut bytes[mid - 200..mid + 200] {
        *b ^= 0x5a;
    }
    fs::write(&corrupt, bytes).unwrap();
    let empty = runs_dir.join("part-000063.parquet");
    fs::write(&empty, b"").unwrap();
    // A leftover temporary file is not a part.
    fs::write(runs_dir.join(".part-000010.parquet.tmp-99999"), b"junk").unwrap();

    let o = drivesweep(&["merge", s(&out)]);
    let err = assert_refused(
        &o,
        &[
            "incomplete plan",
            "runs 192..256",
            "runs 2560..2624",
            "runs 4032..4096",
            "broken: ",
            "part-000003.parquet",
            "part-000040.parquet",
            "part-000063.parquet",
        ],
    );
    assert!(
        err.contains("shard 1/2") && err.contains("shard 2/2"),
        "{err}"
    );
    assert!(
        !out.join("manifest.json").exists(),
        "no tables from a broken set"
    );

    for shard in ["1/2", "2/2"] {
        let o = run(&file, &out, &["--shard", shard, "--resume"]);
        assert_ok(&o, shard);
        assert!(
            stderr(&o).contains("truncated or corrupt, redoing it"),
            "{}",
            stderr(&o)
        );
    }
    assert!(!runs_dir.join(".part-000010.parquet.tmp-99999").exists());
    assert_ok(&drivesweep(&["merge", s(&out)]), "merge");
    assert_same_table(&out);

    // The same for a whole-plan run: --resume finds the broken part.
    let whole = dir.path().join("whole");
    assert_ok(&run(&file, &whole, &[]), "whole run");
    let part = whole.join("runs.parquet/part-000020.parquet");
    let len = fs::metadata(&part).unwrap().len();
    fs::File::options()
        .write(true)
        .open(&part)
        .unwrap()
        .set_len(len - 9)
        .unwrap();
    let o = run(&file, &whole, &["--resume"]);
    assert_ok(&o, "whole resume");
    assert!(stderr(&o).contains("part-000020.parquet: truncated or corrupt"));
    assert_same_table(&whole);
}

#[test]
fn merge_of_an_incomplete_set_names_what_is_missing_unless_partial_is_allowed() {
    let dir = tempfile::tempdir().unwrap();
    let file = write_sweep(dir.path(), "faults", 200);
    let out = dir.path().join("out");
    assert_ok(&run(&file, &out, &["--shard", "1/3"]), "1/3");
    assert_ok(&run(&file, &out, &["--shard", "3/3"]), "3/3");
    let parts_total = part_count(RUNS, CHUNK);
    let p = Shard { index: 2, count: 3 }.parts(parts_total);
    let (first, end) = (p.start * CHUNK, p.end * CHUNK);
    let missing =
        format!("shard 2/3 (no manifest: never ran, or ran elsewhere): runs {first}..{end}");
    assert_refused(
        &drivesweep(&["merge", s(&out)]),
        &[
            &format!("{} of {RUNS} runs missing", end - first),
            &missing,
            "--allow-partial",
        ],
    );
    assert!(!out.join("manifest.json").exists());

    // Parts deleted after a shard said it was complete.
    let elsewhere = dir.path().join("gone");
    assert_ok(&run(&file, &elsewhere, &["--shard", "2/3"]), "2/3");
    fs::remove_file(elsewhere.join(format!("runs.parquet/part-{:06}.parquet", p.start))).unwrap();
    assert_refused(
        &drivesweep(&["merge", s(&out), s(&elsewhere)]),
        &[&format!(
            "shard 2/3 (manifest says complete, parts are gone): runs {first}..{}",
            first + CHUNK
        )],
    );

    let o = drivesweep(&["merge", s(&out), "--allow-partial"]);
    assert_ok(&o, "partial merge");
    assert!(stderr(&o).contains("PARTIAL"), "{}", stderr(&o));
    let m = manifest(&out);
    assert!(m.partial);
    assert_eq!(m.missing_runs, vec![[first, end]]);
    assert_eq!(m.runs_present, RUNS - (end - first));
    let (_, cols) = table(&out);
    assert_eq!(cols[0].len() as u64, RUNS - (end - first));
}

#[test]
fn two_writers_into_one_shard_are_refused_other_shards_may_share_the_folder() {
    let dir = tempfile::tempdir().unwrap();
    let file = write_sweep(dir.path(), "faults", 200);
    let out = dir.path().join("out");
    let log = dir.path().join("log");
    let mut a = Stopped(spawn_run(
        &file,
        &out,
        &["--shard", "1/2", "--resume"],
        &log,
    ));
    // Once its manifest is written A holds the lock; stop it there so that
    // it is still writing, whatever the speed of the machine.
    let manifest_path = out.join("shards/shard-0001-of-0002.json");
    while !manifest_path.exists() {
        assert!(
            a.0.try_wait().unwrap().is_none(),
            "A ended early: {}",
            fs::read_to_string(&log).unwrap()
        );
        std::thread::sleep(Duration::from_millis(1));
    }
    a.signal("-STOP");
    let m: drivesweep::output::manifest::ShardManifest =
        drivesweep::output::manifest::read_json(&manifest_path).unwrap();
    assert!(!m.complete, "A finished before it could be stopped");
    let b = run(&file, &out, &["--shard", "1/2", "--resume"]);
    assert_refused(
        &b,
        &[
            "another drivesweep process is writing shard 1/2 into this folder",
            s(&out),
        ],
    );
    // Another shard writes into the same folder at the same time.
    let c = run(&file, &out, &["--shard", "2/2"]);
    assert_ok(&c, "shard 2/2 beside a running shard 1/2");
    a.signal("-CONT");
    let a_status = a.0.wait().unwrap();
    assert!(a_status.success(), "A: {a_status:?}");
    assert_ok(&drivesweep(&["merge", s(&out)]), "merge");
    assert_same_table(&out);
}

#[test]
fn sweep_file_changed_between_shards_and_shards_of_other_plans_are_refused() {
    let dir = tempfile::tempdir().unwrap();
    let file = write_sweep(dir.path(), "faults", 200);
    let out = dir.path().join("out");
    assert_ok(&run(&file, &out, &["--shard", "1/2"]), "1/2");
    // The file is edited between the array's tasks.
    fs::write(&file, sweep_text("faults", 190)).unwrap();
    assert_refused(
        &run(&file, &out, &["--shard", "2/2"]),
        &["holds results of another plan", "faults.toml"],
    );
    // Into a folder of its own, it runs; the merge refuses the mix.
    let other = dir.path().join("other");
    assert_ok(&run(&file, &other, &["--shard", "2/2"]), "2/2 elsewhere");
    assert_refused(
        &drivesweep(&["merge", s(&out), s(&other)]),
        &[
            "shards of different plans",
            "a sweep file changed between shards",
        ],
    );
    // Another sweep altogether, and a part of it dropped among ours.
    let file_b = write_sweep(dir.path(), "faults-b", 150);
    let b = dir.path().join("b");
    assert_ok(&run(&file_b, &b, &["--shard", "2/2"]), "other sweep");
    assert_refused(
        &drivesweep(&["merge", s(&out), s(&b)]),
        &["shards of different plans", "faults-b.toml"],
    );
    fs::copy(
        b.join("runs.parquet/part-000040.parquet"),
        out.join("runs.parquet/part-000040.parquet"),
    )
    .unwrap();
    assert_refused(
        &drivesweep(&["merge", s(&out)]),
        &["part-000040.parquet: belongs to another plan"],
    );
    // Equal plans from different folders are one set: no false alarm.
    fs::remove_file(out.join("runs.parquet/part-000040.parquet")).unwrap();
    fs::write(&file, sweep_text("faults", 200)).unwrap();
    let rest = dir.path().join("rest");
    assert_ok(&run(&file, &rest, &["--shard", "2/2"]), "2/2 again");
    assert_ok(
        &drivesweep(&["merge", s(&out), s(&rest)]),
        "merge of two folders",
    );
    assert_same_table(&out);
}

/// A child process that is resumed and killed if a test fails while it
/// is stopped.
struct Stopped(Child);

impl Stopped {
    fn signal(&self, sig: &str) {
        let pid = self.0.id().to_string();
        assert!(
            Command::new("kill")
                .args([sig, &pid])
                .status()
                .unwrap()
                .success()
        );
    }
}

impl Drop for Stopped {
    fn drop(&mut self) {
        if self.0.try_wait().ok().flatten().is_none() {
            let _ = Command::new("kill")
                .args(["-CONT", &self.0.id().to_string()])
                .status();
            let _ = self.0.kill();
            let _ = self.0.wait();
        }
    }
}

fn is_root() -> bool {
    fs::read_to_string("/proc/self/status")
        .unwrap_or_default()
        .lines()
        .find(|l| l.starts_with("Uid:"))
        .and_then(|l| l.split_whitespace().nth(2))
        == Some("0")
}

/// A tmpfs mounted for a test, unmounted when dropped.
struct Mount(PathBuf);

impl Mount {
    fn tmpfs(at: &Path, options: &str) -> Result<Mount, String> {
        fs::create_dir_all(at).unwrap();
        let o = Command::new("mount")
            .args(["-t", "tmpfs", "-o", options, "tmpfs", s(at)])
            .output()
            .map_err(|e| e.to_string())?;
        if o.status.success() {
            Ok(Mount(at.to_path_buf()))
        } else {
            Err(String::from_utf8_lossy(&o.stderr).trim().to_string())
        }
    }

    fn remount(&self, options: &str) {
        let o = Command::new("mount")
            .args(["-o", &format!("remount,{options}"), s(&self.0)])
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    }
}

impl Drop for Mount {
    fn drop(&mut self) {
        let _ = Command::new("umount").arg(&self.0).status();
    }
}

fn skipped(test: &str, why: &str) {
    eprintln!("SKIPPED: faults::{test}: {why}");
}

#[test]
fn full_disk_is_a_clear_error_and_resume_finishes_once_there_is_room() {
    if !is_root() {
        return skipped(
            "full_disk_is_a_clear_error_and_resume_finishes_once_there_is_room",
            "needs root to mount a small tmpfs",
        );
    }
    let dir = tempfile::tempdir().unwrap();
    let file = write_sweep(dir.path(), "faults", 200);
    let at = dir.path().join("disk");
    let bytes: u64 = part_bytes(reference())
        .iter()
        .map(|(_, b)| b.len() as u64)
        .sum();
    // Room for about a third of the parts.
    let mount = match Mount::tmpfs(&at, &format!("size={}", bytes / 3)) {
        Ok(m) => m,
        Err(e) => {
            return skipped(
                "full_disk_is_a_clear_error_and_resume_finishes_once_there_is_room",
                &format!("cannot mount a tmpfs: {e}"),
            );
        }
    };
    let out = at.join("out");
    let o = run(&file, &out, &[]);
    let err = assert_refused(&o, &["No space left on device"]);
    assert!(err.contains(s(&out)), "the error names the file: {err}");
    // What reached the disk is whole, and no tables claim to be final.
    let whole = assert_parts_whole(&out);
    assert!(whole < part_count(RUNS, CHUNK) as usize);
    assert!(!out.join("manifest.json").exists());
    assert_refused(&drivesweep(&["merge", s(&out)]), &["incomplete plan"]);
    mount.remount(&format!("size={}", bytes * 4 + (8 << 20)));
    assert_ok(&run(&file, &out, &["--resume"]), "resume with room");
    assert_same_table(&out);
    drop(mount);
}

#[test]
fn read_only_output_folder_is_a_clear_error() {
    let dir = tempfile::tempdir().unwrap();
    let file = write_sweep(dir.path(), "faults", 200);
    // Root ignores permission bits: run as nobody then, with a copy of the
    // binary it can reach (the target folder may sit under /root).
    let root = is_root();
    let bin = dir.path().join("drivesweep");
    fs::copy(env!("CARGO_BIN_EXE_drivesweep"), &bin).unwrap();
    use std::os::unix::fs::PermissionsExt;
    use std::os::unix::process::CommandExt;
    fs::set_permissions(dir.path(), fs::Permissions::from_mode(0o755)).unwrap();
    fs::set_permissions(&file, fs::Permissions::from_mode(0o644)).unwrap();
    let locked = dir.path().join("locked");
    fs::create_dir(&locked).unwrap();
    let finished = dir.path().join("finished");
    assert_ok(
        &run(&file, &finished, &["--shard", "1/2"]),
        "a shard to resume",
    );
    for d in [
        &locked,
        &finished,
        &finished.join("runs.parquet"),
        &finished.join("shards"),
    ] {
        fs::set_permissions(d, fs::Permissions::from_mode(0o555)).unwrap();
    }
    let as_user = |args: &[&str]| {
        let mut c = Command::new(&bin);
        c.args(args);
        if root {
            c.uid(65534).gid(65534);
        }
        c.output().unwrap()
    };
    // A new folder inside a read-only one, the read-only folder itself,
    // and the resume of a shard in a read-only folder.
    for (out, extra) in [
        (locked.join("new"), vec![]),
        (locked.clone(), vec![]),
        (finished.clone(), vec!["--shard", "2/2", "--resume"]),
    ] {
        let mut args = vec!["run", s(&file), "--out", s(&out), "--quiet"];
        args.extend(extra);
        let o = as_user(&args);
        let err = assert_refused(&o, &["Permission denied"]);
        assert!(
            err.contains(s(&locked)) || err.contains(s(&finished)),
            "{err}"
        );
    }
    assert!(!locked.join("new").exists());
    // Merge into a read-only folder: the same.
    let o = as_user(&["merge", s(&finished), "--allow-partial"]);
    assert_refused(&o, &["Permission denied", s(&finished)]);
    // Without root the temporary folder could not be deleted otherwise.
    for d in [
        &locked,
        &finished,
        &finished.join("runs.parquet"),
        &finished.join("shards"),
    ] {
        fs::set_permissions(d, fs::Permissions::from_mode(0o755)).unwrap();
    }

    if !root {
        return skipped(
            "read_only_output_folder_is_a_clear_error (read-only mount)",
            "needs root",
        );
    }
    // A read-only filesystem stops root as well.
    let at = dir.path().join("ro");
    match Mount::tmpfs(&at, "size=1m,ro") {
        Ok(_mount) => {
            let o = run(&file, &at.join("out"), &[]);
            assert_refused(&o, &["Read-only file system", s(&at)]);
        }
        Err(e) => skipped(
            "read_only_output_folder_is_a_clear_error (read-only mount)",
            &e,
        ),
    }
}

/// The sweep file of these tests plans what this module assumes.
#[test]
fn the_fault_sweep_has_the_assumed_shape() {
    let spec = SweepSpec::parse(Path::new("faults.toml"), &sweep_text("faults", 200)).unwrap();
    let plan = Plan::new(&spec).unwrap();
    assert_eq!((plan.len(), spec.output.chunk_runs), (RUNS, CHUNK));
}
