//! Manifests: what a sweep (or one shard of it) was, and what it did.
//! Everything that varies between two runs of the same plan (times, hosts,
//! thread counts, scheduler ids) lives here, never in the tables.

use std::fs::{self, File};
use std::io::Write;
use std::path::{Path, PathBuf};
use std::time::{SystemTime, UNIX_EPOCH};

use serde::{Deserialize, Serialize};

use super::OutputError;
use super::atomic::{Staged, stage, stage_aside, stage_without_sync};

/// Folder of the shard manifests inside an output folder.
pub const SHARDS_DIR: &str = "shards";
/// The final manifest of an output folder.
pub const MANIFEST: &str = "manifest.json";

/// The sweep file a plan came from.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SweepSource {
    /// Sweep name.
    pub name: String,
    /// Path as given.
    pub path: String,
    /// sha256 of the file's text.
    pub file_hash: String,
    /// The file's text.
    pub text: String,
}

/// Where a process ran and under which scheduler.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Execution {
    /// Host name.
    pub host: String,
    /// Process id.
    pub pid: u32,
    /// Worker threads.
    pub threads: usize,
    /// `SLURM_JOB_ID`, `SLURM_ARRAY_JOB_ID`, `SLURM_ARRAY_TASK_ID`,
    /// `JOB_COMPLETION_INDEX` and the like, when set.
    pub scheduler: std::collections::BTreeMap<String, String>,
}

impl Execution {
    /// This process.
    pub fn current(threads: usize) -> Self {
        let host = fs::read_to_string("/proc/sys/kernel/hostname")
            .map(|s| s.trim().to_string())
            .or_else(|_| std::env::var("HOSTNAME"))
            .unwrap_or_default();
        let scheduler = [
            "SLURM_JOB_ID",
            "SLURM_ARRAY_JOB_ID",
            "SLURM_ARRAY_TASK_ID",
            "SLURM_ARRAY_TASK_COUNT",
            "SLURM_ARRAY_TASK_MIN",
            "SLURMD_NODENAME",
            "JOB_COMPLETION_INDEX",
            "HOSTNAME",
        ]
        .iter()
        .filter_map(|k| std::env::var(k).ok().map(|v| (k.to_string(), v)))
        .collect();
        Self {
            host,
            pid: std::process::id(),
            threads,
            scheduler,
        }
    }
}

/// One shard's record: `shards/shard-K-of-N.json`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ShardManifest {
    /// drivesweep's version.
    pub drivesweep_version: String,
    /// The sweep file.
    pub sweep: SweepSource,
    /// Hash of the plan (the runs), see `sweep::plan`.
    pub plan_hash: String,
    /// Runs in the whole plan.
    pub plan_runs: u64,
    /// Rows per part.
    pub chunk_runs: u64,
    /// Parts in the whole plan.
    pub parts_total: u64,
    /// This shard, 1-based.
    pub shard_index: u64,
    /// Number of shards.
    pub shard_count: u64,
    /// The parts of this shard: `first..end`.
    pub parts: [u64; 2],
    /// The run ids of this shard: `first..end`.
    pub runs: [u64; 2],
    /// Whether every part of the shard is on disk.
    pub complete: bool,
    /// Runs finished with status ok, over every attempt.
    pub runs_ok: u64,
    /// Runs finished with another status.
    pub runs_failed: u64,
    /// Whether traces were written.
    pub traces: bool,
    /// When the first attempt started (UTC, RFC 3339).
    pub started_at: String,
    /// When the last attempt ended, if it did.
    pub finished_at: Option<String>,
    /// Each attempt (the first run and every resume).
    pub attempts: Vec<Execution>,
}

/// The final record of an output folder: `manifest.json`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Manifest {
    /// drivesweep's version.
    pub drivesweep_version: String,
    /// The sweep file.
    pub sweep: SweepSource,
    /// Hash of the plan.
    pub plan_hash: String,
    /// Runs in the plan.
    pub plan_runs: u64,
    /// Rows per part.
    pub chunk_runs: u64,
    /// Number of shards the plan ran in.
    pub shard_count: u64,
    /// Runs in the tables.
    pub runs_present: u64,
    /// Runs with status ok.
    pub runs_ok: u64,
    /// Runs with another status.
    pub runs_failed: u64,
    /// True when the tables were built from an incomplete plan
    /// (`merge --allow-partial`).
    pub partial: bool,
    /// Run ranges missing from the tables, `[first, end)`.
    pub missing_runs: Vec<[u64; 2]>,
    /// Earliest start of any shard.
    pub started_at: String,
    /// When the tables were built.
    pub finished_at: String,
    /// The shards' records.
    pub shards: Vec<ShardManifest>,
    /// Tables in the folder.
    pub tables: Vec<String>,
}

/// The path of shard K's manifest (1-based K).
pub fn shard_manifest_path(out_dir: &Path, index: u64, count: u64) -> PathBuf {
    out_dir
        .join(SHARDS_DIR)
        .join(format!("shard-{index:04}-of-{count:04}.json"))
}

/// Write JSON atomically.
pub fn write_json<T: Serialize>(path: &Path, value: &T) -> Result<(), OutputError> {
    write_text_atomic(path, &pretty_json(path, value)?)
}

/// Write text atomically (temporary file, fsync, rename).
pub fn write_text_atomic(path: &Path, text: &str) -> Result<(), OutputError> {
    stage(path, text_with_newline(text))?.commit()
}

/// `value` as pretty JSON, written atomically but not synced (see
/// [`stage_without_sync`]).
pub fn write_json_unsynced<T: Serialize>(path: &Path, value: &T) -> Result<(), OutputError> {
    stage_json_unsynced(path, value)?.commit()
}

/// `value` as pretty JSON, synced aside (see [`stage_aside`]), for the
/// caller to commit beside other files.
pub fn stage_json<T: Serialize>(path: &Path, value: &T) -> Result<Staged, OutputError> {
    stage_aside(path, text_with_newline(&pretty_json(path, value)?))
}

/// `value` as pretty JSON, staged unsynced (see [`stage_without_sync`]),
/// for the caller to commit beside other files: for a manifest that a
/// synced file committed after it repeats.
pub fn stage_json_unsynced<T: Serialize>(path: &Path, value: &T) -> Result<Staged, OutputError> {
    stage_without_sync(path, text_with_newline(&pretty_json(path, value)?))
}

fn pretty_json<T: Serialize>(path: &Path, value: &T) -> Result<String, OutputError> {
    serde_json::to_string_pretty(value).map_err(|e| OutputError::table(path, e))
}

/// What writes `text`, with a final newline, into a staged file.
fn text_with_newline(text: &str) -> impl FnOnce(&mut File, &Path) -> Result<(), OutputError> {
    move |f, tmp| {
        f.write_all(text.as_bytes())
            .map_err(|e| OutputError::io(tmp, e))?;
        if !text.ends_with('\n') {
            f.write_all(b"\n").map_err(|e| OutputError::io(tmp, e))?;
        }
        Ok(())
    }
}

/// Read a JSON manifest.
pub fn read_json<T: for<'de> Deserialize<'de>>(path: &Path) -> Result<T, OutputError> {
    parse_json(path, &read_text(path)?)
}

fn read_text(path: &Path) -> Result<String, OutputError> {
    fs::read_to_string(path).map_err(|e| OutputError::io(path, e))
}

/// `text`, read from `path`, as a manifest.
fn parse_json<T: for<'de> Deserialize<'de>>(path: &Path, text: &str) -> Result<T, OutputError> {
    serde_json::from_str(text).map_err(|e| OutputError::Invalid {
        path: path.to_path_buf(),
        message: format!("not a drivesweep manifest: {e}"),
    })
}

/// Every shard manifest in an output folder.
pub fn read_shard_manifests(out_dir: &Path) -> Result<Vec<(PathBuf, ShardManifest)>, OutputError> {
    let dir = out_dir.join(SHARDS_DIR);
    let mut out = Vec::new();
    let entries = match fs::read_dir(&dir) {
        Ok(e) => e,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(out),
        Err(e) => return Err(OutputError::io(&dir, e)),
    };
    let mut paths: Vec<PathBuf> = entries
        .flatten()
        .map(|e| e.path())
        .filter(|p| {
            p.extension().is_some_and(|x| x == "json")
                && p.file_name()
                    .is_some_and(|n| n.to_string_lossy().starts_with("shard-"))
        })
        .collect();
    paths.sort();
    for p in paths {
        if let Some(m) = read_shard_manifest(&p)? {
            out.push((p, m));
        }
    }
    Ok(out)
}

/// A shard manifest, or `None` for an empty file: what a crash can leave
/// of a first manifest, which is not synced ([`write_json_unsynced`]); the
/// parts on disk say what that attempt did. Any other unreadable file is an
/// error.
pub fn read_shard_manifest(path: &Path) -> Result<Option<ShardManifest>, OutputError> {
    let text = read_text(path)?;
    if text.is_empty() {
        return Ok(None);
    }
    parse_json(path, &text).map(Some)
}

/// Now, UTC, RFC 3339 to the second.
pub fn now_utc() -> String {
    let secs = SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map_or(0, |d| d.as_secs());
    let days = (secs / 86_400) as i64;
    let rem = secs % 86_400;
    // Civil date from days since 1970-01-01 (Howard Hinnant's algorithm).
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z.rem_euclid(146_097);
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let day = doy - (153 * mp + 2) / 5 + 1;
    let month = if mp < 10 { mp + 3 } else { mp - 9 };
    let year = yoe + era * 400 + i64::from(month <= 2);
    format!(
        "{year:04}-{month:02}-{day:02}T{:02}:{:02}:{:02}Z",
        rem / 3600,
        (rem % 3600) / 60,
        rem % 60
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    fn shard_manifest() -> ShardManifest {
        ShardManifest {
            drivesweep_version: "0.1.0".into(),
            sweep: SweepSource {
                name: "s".into(),
                path: "s.toml".into(),
                file_hash: "h".into(),
                text: "name = \"s\"".into(),
            },
            plan_hash: "p".into(),
            plan_runs: 4,
            chunk_runs: 2,
            parts_total: 2,
            shard_index: 1,
            shard_count: 1,
            parts: [0, 2],
            runs: [0, 4],
            complete: false,
            runs_ok: 0,
            runs_failed: 0,
            traces: false,
            started_at: now_utc(),
            finished_at: None,
            attempts: vec![Execution::default()],
        }
    }

    #[test]
    fn an_unsynced_first_manifest_reads_back_and_an_empty_one_is_none() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("shard-0001-of-0001.json");
        let m = shard_manifest();
        write_json_unsynced(&path, &m).unwrap();
        assert_eq!(read_shard_manifest(&path).unwrap(), Some(m.clone()));
        // What a crash can leave of it: an empty file, taken as no manifest.
        fs::write(&path, "").unwrap();
        assert_eq!(read_shard_manifest(&path).unwrap(), None);
        // Anything else unreadable is still an error naming the file.
        fs::write(&path, "{ not json").unwrap();
        let e = read_shard_manifest(&path).unwrap_err().to_string();
        assert!(
            e.contains("shard-0001-of-0001.json") && e.contains("not a drivesweep manifest"),
            "{e}"
        );
    }

    #[test]
    fn an_empty_shard_manifest_is_left_out_of_the_folder_s_shards() {
        let dir = tempfile::tempdir().unwrap();
        let shards = dir.path().join(SHARDS_DIR);
        fs::create_dir(&shards).unwrap();
        let m = shard_manifest();
        write_json_unsynced(&shards.join("shard-0001-of-0002.json"), &m).unwrap();
        fs::write(shards.join("shard-0002-of-0002.json"), "").unwrap();
        let found = read_shard_manifests(dir.path()).unwrap();
        assert_eq!(found.len(), 1);
        assert_eq!(found[0].1, m);
    }

    #[test]
    fn timestamps_look_like_rfc3339() {
        let t = now_utc();
        assert_eq!(t.len(), 20, "{t}");
        assert!(t.starts_with("20") && t.ends_with('Z'), "{t}");
    }
}
