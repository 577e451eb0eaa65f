//! Building the final tables: after a whole-plan run, or by `merge` from
//! the shards of a job array. `merge` checks that the shards are of one
//! plan and that every part is there exactly once, and refuses otherwise
//! (unless asked for partial tables, which the manifest then marks).

use std::collections::BTreeMap;
use std::fs;
use std::path::{Path, PathBuf};

use super::exec::SweepError;
use super::file::SweepSpec;
use super::plan::{DimensionKind, Plan};
use super::shard::{part_count, part_runs};
use crate::output::OutputError;
use crate::output::aggregate::{OscillationAxis, RunsTable, oscillation, speed_limits};
use crate::output::atomic::Staged;
use crate::output::manifest::{
    MANIFEST, Manifest, SHARDS_DIR, ShardManifest, now_utc, read_shard_manifests, write_json,
};
use crate::output::parquet::stage_table;
use crate::output::runs::{RUNS_DIR, TRACES_DIR, inspect_run_part, list_parts};

/// Name of the speed-limit table.
pub const SPEED_LIMITS: &str = "speed_limits.parquet";
/// Name of the oscillation table.
pub const OSCILLATION: &str = "oscillation.parquet";

/// The axes of `oscillation.parquet`: every grid axis with more than one
/// value, and every design parameter.
pub fn oscillation_axes(plan: &Plan) -> Vec<OscillationAxis> {
    let mut axes: Vec<OscillationAxis> = plan
        .describe()
        .into_iter()
        .filter(|a| a.kind == DimensionKind::Axis && a.count > 1 && a.name != "gear_ratios")
        .map(|a| OscillationAxis::Grid(a.name))
        .collect();
    for r in plan.design_parameters() {
        axes.push(OscillationAxis::Design {
            name: r.name.clone(),
            min: r.min,
            max: r.max,
            log: r.scale == super::design::Scale::Log,
        });
    }
    axes
}

/// Write the aggregated tables and `manifest.json` of a folder whose
/// `runs.parquet` holds the plan's runs (all, or those not in `missing`).
pub fn finalize(
    out_dir: &Path,
    spec: &SweepSpec,
    plan: &Plan,
    shards: Vec<ShardManifest>,
    missing: Vec<[u64; 2]>,
) -> Result<Manifest, SweepError> {
    let runs = RunsTable::open(out_dir)?;
    write_aggregates(out_dir, spec, plan, &runs)?;
    let manifest = final_manifest(out_dir, spec, plan, runs.status_counts(), shards, missing)?;
    write_json(&out_dir.join(MANIFEST), &manifest)?;
    Ok(manifest)
}

/// Build and write `speed_limits.parquet` and `oscillation.parquet` from
/// the runs table.
pub fn write_aggregates(
    out_dir: &Path,
    spec: &SweepSpec,
    plan: &Plan,
    runs: &RunsTable,
) -> Result<(), SweepError> {
    let [limits, osc] = stage_aggregates(out_dir, spec, plan, runs)?;
    limits.commit()?;
    Ok(osc.commit()?)
}

/// [`write_aggregates`] up to the renames: the two tables staged, their
/// syncs going on aside, for the caller to commit with the other files
/// that finish a sweep.
pub fn stage_aggregates(
    out_dir: &Path,
    spec: &SweepSpec,
    plan: &Plan,
    runs: &RunsTable,
) -> Result<[Staged; 2], SweepError> {
    let meta = vec![
        (
            crate::output::runs::META_PLAN_HASH.to_string(),
            plan.hash().to_string(),
        ),
        (
            "drivesweep.version".to_string(),
            env!("CARGO_PKG_VERSION").to_string(),
        ),
    ];
    // The two tables are independent; building and writing one is mostly
    // serial work, so they go side by side.
    let (limits, osc) = rayon::join(
        || -> Result<Staged, SweepError> {
            let mut limits = speed_limits(runs, &spec.output.group_by)?;
            Ok(stage_table(
                &out_dir.join(SPEED_LIMITS),
                &mut limits,
                &meta,
            )?)
        },
        || -> Result<Staged, SweepError> {
            let mut osc = oscillation(runs, &oscillation_axes(plan))?;
            Ok(stage_table(&out_dir.join(OSCILLATION), &mut osc, &meta)?)
        },
    );
    Ok([limits?, osc?])
}

/// The content of `manifest.json`, the last file written to a finished
/// folder: it lists the tables, so a reader that finds it finds them whole.
/// `(present, failed)` counts the rows of the runs table.
pub fn final_manifest(
    out_dir: &Path,
    spec: &SweepSpec,
    plan: &Plan,
    (present, failed): (u64, u64),
    shards: Vec<ShardManifest>,
    missing: Vec<[u64; 2]>,
) -> Result<Manifest, SweepError> {
    let mut tables = vec![
        RUNS_DIR.to_string(),
        SPEED_LIMITS.to_string(),
        OSCILLATION.to_string(),
    ];
    if out_dir.join(TRACES_DIR).is_dir() && !list_parts(&out_dir.join(TRACES_DIR))?.is_empty() {
        tables.push(TRACES_DIR.to_string());
    }
    let started_at = shards
        .iter()
        .map(|s| s.started_at.clone())
        .min()
        .unwrap_or_else(now_utc);
    let manifest = Manifest {
        drivesweep_version: env!("CARGO_PKG_VERSION").to_string(),
        sweep: super::exec::sweep_source(spec),
        plan_hash: plan.hash().to_string(),
        plan_runs: plan.len(),
        chunk_runs: spec.output.chunk_runs,
        shard_count: shards.iter().map(|s| s.shard_count).max().unwrap_or(1),
        runs_present: present,
        runs_ok: present - failed,
        runs_failed: failed,
        partial: !missing.is_empty(),
        missing_runs: missing,
        started_at,
        finished_at: now_utc(),
        shards,
        tables,
    };
    Ok(manifest)
}

/// How to merge.
#[derive(Clone, Debug)]
pub struct MergeOptions {
    /// Output folders of the shards (one shared folder, or one per shard).
    pub inputs: Vec<PathBuf>,
    /// Where the final tables go (default: the first input).
    pub out_dir: PathBuf,
    /// Build the tables even when runs are missing.
    pub allow_partial: bool,
}

/// Merge the shards of one plan into final tables.
pub fn merge(options: &MergeOptions) -> Result<Manifest, SweepError> {
    let refuse = |m: String| Err(SweepError::Refused(m));
    // Every shard manifest, from every folder, keyed by shard.
    let mut shards: BTreeMap<(u64, u64), (PathBuf, ShardManifest)> = BTreeMap::new();
    for dir in &options.inputs {
        let found = read_shard_manifests(dir)?;
        if found.is_empty() {
            return refuse(format!(
                "{}: no shard manifests in {SHARDS_DIR}/ (not a drivesweep output folder?)",
                dir.display()
            ));
        }
        for (path, m) in found {
            let key = (m.shard_count, m.shard_index);
            if let Some((other, _)) = shards.get(&key)
                && other != &path
            {
                return refuse(format!(
                    "shard {}/{} appears twice: {} and {}",
                    m.shard_index,
                    m.shard_count,
                    other.display(),
                    path.display()
                ));
            }
            shards.insert(key, (path, m));
        }
    }
    let (first_path, first) = shards
        .values()
        .next()
        .cloned()
        .expect("at least one manifest");
    for (path, m) in shards.values() {
        if m.plan_hash != first.plan_hash {
            return refuse(format!(
                "shards of different plans: {} has plan hash {} ({}), {} has {} ({}); \
                 a sweep file changed between shards, or the folders hold different sweeps",
                first_path.display(),
                &first.plan_hash[..12],
                first.sweep.path,
                path.display(),
                &m.plan_hash[..12.min(m.plan_hash.len())],
                m.sweep.path
            ));
        }
        if m.chunk_runs != first.chunk_runs {
            return refuse(format!(
                "{} was written with chunk_runs = {}, {} with {}: parts do not line up",
                path.display(),
                m.chunk_runs,
                first_path.display(),
                first.chunk_runs
            ));
        }
    }
    let spec = SweepSpec::parse(Path::new(&first.sweep.path), &first.sweep.text).map_err(|e| {
        SweepError::Refused(format!(
            "{}: its sweep file no longer parses: {e}",
            first_path.display()
        ))
    })?;
    let plan = Plan::new(&spec)
        .map_err(|e| SweepError::Refused(format!("{}: {e}", first_path.display())))?;
    if plan.hash() != first.plan_hash {
        return refuse(format!(
            "{}: its sweep file plans other runs with this drivesweep version (hash {} != {})",
            first_path.display(),
            &plan.hash()[..12],
            &first.plan_hash[..12]
        ));
    }
    let chunk = first.chunk_runs;
    let parts_total = part_count(plan.len(), chunk);

    // Every part, once.
    let mut parts: BTreeMap<u64, PathBuf> = BTreeMap::new();
    let mut broken = Vec::new();
    for dir in &options.inputs {
        for (index, path) in list_parts(&dir.join(RUNS_DIR))? {
            if index >= parts_total {
                return refuse(format!(
                    "{}: part {index} is beyond the plan's {parts_total} parts",
                    path.display()
                ));
            }
            let want = part_runs(index, plan.len(), chunk);
            match inspect_run_part(&path) {
                Ok(info)
                    if info.plan_hash == plan.hash()
                        && info.first_run_id == want.start
                        && info.runs == want.end - want.start => {}
                Ok(info) if info.plan_hash != plan.hash() => {
                    return refuse(format!(
                        "{}: belongs to another plan (hash {})",
                        path.display(),
                        &info.plan_hash[..12]
                    ));
                }
                Ok(_) => {
                    broken.push(format!(
                        "{}: holds other runs than part {index} should",
                        path.display()
                    ));
                    continue;
                }
                Err(e) => {
                    broken.push(format!("{e}"));
                    continue;
                }
            }
            if let Some(other) = parts.get(&index)
                && fs::canonicalize(other).ok() != fs::canonicalize(&path).ok()
            {
                return refuse(format!(
                    "part {index} is in two folders: {} and {}",
                    other.display(),
                    path.display()
                ));
            }
            parts.insert(index, path);
        }
    }
    let missing_parts: Vec<u64> = (0..parts_total)
        .filter(|p| !parts.contains_key(p))
        .collect();
    let missing = ranges(&missing_parts, plan.len(), chunk);
    if !missing.is_empty() && !options.allow_partial {
        let mut msg = format!(
            "incomplete plan: {} of {} runs missing ({} of {parts_total} parts):",
            missing.iter().map(|r| r[1] - r[0]).sum::<u64>(),
            plan.len(),
            missing_parts.len()
        );
        for line in describe_missing(&missing_parts, &shards, plan.len(), chunk) {
            msg.push_str("\n  ");
            msg.push_str(&line);
        }
        for b in &broken {
            msg.push_str("\n  broken: ");
            msg.push_str(b);
        }
        msg.push_str("\nrun the missing shards again with --resume, or merge with --allow-partial");
        return refuse(msg);
    }

    // Gather the parts into the output folder.
    let out = &options.out_dir;
    for sub in [RUNS_DIR, SHARDS_DIR] {
        let d = out.join(sub);
        fs::create_dir_all(&d).map_err(|e| OutputError::io(&d, e))?;
    }
    for (index, path) in &parts {
        let target = out
            .join(RUNS_DIR)
            .join(crate::output::runs::part_name(*index));
        place(path, &target)?;
    }
    for dir in &options.inputs {
        for (first_run, path) in list_parts(&dir.join(TRACES_DIR))? {
            let target_dir = out.join(TRACES_DIR);
            fs::create_dir_all(&target_dir).map_err(|e| OutputError::io(&target_dir, e))?;
            place(&path, &crate::output::runs::trace_part_path(out, first_run))?;
        }
    }
    for (path, _) in shards.values() {
        let target = out.join(SHARDS_DIR).join(path.file_name().expect("file"));
        place(path, &target)?;
    }
    let manifests: Vec<ShardManifest> = shards.into_values().map(|(_, m)| m).collect();
    finalize(out, &spec, &plan, manifests, missing)
}

/// Hard-link `from` at `to` (copy across filesystems); nothing when they
/// are the same file.
fn place(from: &Path, to: &Path) -> Result<(), SweepError> {
    if fs::canonicalize(from).ok() == fs::canonicalize(to).ok() {
        return Ok(());
    }
    if to.exists() {
        fs::remove_file(to).map_err(|e| OutputError::io(to, e))?;
    }
    if fs::hard_link(from, to).is_err() {
        fs::copy(from, to).map_err(|e| OutputError::io(to, e))?;
    }
    Ok(())
}

/// Run ranges `[first, end)` of a sorted list of parts.
fn ranges(parts: &[u64], runs: u64, chunk: u64) -> Vec<[u64; 2]> {
    let mut out: Vec<[u64; 2]> = Vec::new();
    for &p in parts {
        let r = part_runs(p, runs, chunk);
        match out.last_mut() {
            Some(last) if last[1] == r.start => last[1] = r.end,
            _ => out.push([r.start, r.end]),
        }
    }
    out
}

/// One line per shard that misses parts, naming its runs.
fn describe_missing(
    missing: &[u64],
    shards: &BTreeMap<(u64, u64), (PathBuf, ShardManifest)>,
    runs: u64,
    chunk: u64,
) -> Vec<String> {
    let count = shards.keys().map(|k| k.0).max().unwrap_or(1);
    let parts_total = part_count(runs, chunk);
    let mut lines = Vec::new();
    for index in 1..=count {
        let shard = super::shard::Shard { index, count };
        let mine: Vec<u64> = missing
            .iter()
            .copied()
            .filter(|p| shard.parts(parts_total).contains(p))
            .collect();
        if mine.is_empty() {
            continue;
        }
        let state = match shards.get(&(count, index)) {
            None => "no manifest: never ran, or ran elsewhere".to_string(),
            Some((_, m)) if m.complete => "manifest says complete, parts are gone".to_string(),
            Some(_) => "did not finish".to_string(),
        };
        let rs: Vec<String> = ranges(&mine, runs, chunk)
            .iter()
            .map(|r| format!("runs {}..{}", r[0], r[1]))
            .collect();
        lines.push(format!(
            "shard {index}/{count} ({state}): {}",
            rs.join(", ")
        ));
    }
    lines
}
