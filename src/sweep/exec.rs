//! Running a plan: rayon over every core, rows streamed to Parquet parts,
//! resumable, one shard at a time.
//!
//! The runs of a shard are computed in blocks of [`BLOCK_RUNS`] (the SIMD
//! lanes, eight or four, each get a slice of the block), a window of blocks at a time so
//! that memory stays bounded whatever the plan's size. A writer thread
//! turns finished parts into Parquet while the workers go on. A part is on
//! disk whole or not at all (temporary file, then rename), so an
//! interrupted sweep leaves only whole parts, and `--resume` skips exactly
//! those. A whole plan computed in one go ends here too: its aggregated
//! tables are built from the parts' frames while the writer syncs them,
//! and `manifest.json`, renamed last, says that everything is in place.

use std::fs::{self, File};
use std::path::{Path, PathBuf};
use std::sync::Mutex;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::mpsc::{channel, sync_channel};
use std::time::Instant;

use polars::prelude::DataFrame;

use super::file::{SweepSpec, TraceSelection};
use super::merge::{final_manifest, finalize, stage_aggregates};
use super::plan::Plan;
use super::shard::{Shard, part_count, part_runs, parts_runs};
use crate::output::OutputError;
use crate::output::aggregate::RunsTable;
use crate::output::atomic::{Staged, start_sync_threads};
use crate::output::manifest::{
    Execution, MANIFEST, Manifest, SHARDS_DIR, ShardManifest, SweepSource, now_utc, read_json,
    read_shard_manifest, read_shard_manifests, shard_manifest_path, stage_json,
    stage_json_unsynced, write_json, write_json_unsynced,
};
use crate::output::runs::{
    RUNS_DIR, TRACES_DIR, inspect_run_part, list_parts, part_number, planned_columns,
    remove_temporaries, run_part_frame, write_run_part, write_trace_part,
};
use crate::progress::{Progress, ProgressMode};
use crate::simulation::{
    RunOutcome, RunSpec, TraceSample, empty_outcome, simulate_many, simulate_traced,
};
use crate::solver::SolverOptions;

/// Runs computed together by one worker: a multiple of the lane widths.
pub const BLOCK_RUNS: u64 = 64;
/// The most runs whose aggregates are built from the frames in memory (some
/// 500 bytes a run) rather than read back from the parts.
const AGGREGATE_IN_MEMORY_RUNS: u64 = 1 << 16;
/// Runs in each of the small blocks that end a window (two vectors).
const TAIL_BLOCK_RUNS: u64 = 16;
/// Blocks per worker in a window: enough that the wait for the slowest
/// block at the window's end is small.
const BLOCKS_PER_THREAD: u64 = 32;

/// How to run a sweep.
#[derive(Clone, Debug)]
pub struct RunOptions {
    /// Output folder.
    pub out_dir: PathBuf,
    /// Worker threads; all cores when `None`.
    pub threads: Option<usize>,
    /// Which part of the plan.
    pub shard: Shard,
    /// Finish an interrupted sweep.
    pub resume: bool,
    /// Start over, deleting this shard's earlier results.
    pub force: bool,
    /// Runs to keep time series of.
    pub traces: TraceSelection,
    /// Trace sampling interval, s.
    pub trace_dt_s: f64,
    /// Progress display.
    pub progress: ProgressMode,
    /// Integrator settings.
    pub solver: SolverOptions,
}

/// A sweep (or shard) could not run or finish.
#[derive(Debug, thiserror::Error)]
pub enum SweepError {
    /// The output folder's state forbids running (not empty, another
    /// plan's results, another writer).
    #[error("{0}")]
    Refused(String),
    /// Writing or reading the tables failed.
    #[error(transparent)]
    Output(#[from] OutputError),
}

/// What a run of a sweep (or shard) did.
#[derive(Clone, Debug)]
pub struct SweepSummary {
    /// Output folder.
    pub out_dir: PathBuf,
    /// The shard run.
    pub shard: Shard,
    /// Runs in this shard.
    pub shard_runs: u64,
    /// Runs already on disk from an earlier attempt.
    pub resumed_runs: u64,
    /// Runs computed now.
    pub computed_runs: u64,
    /// Of those, runs that failed.
    pub failed_runs: u64,
    /// Wall time, s, final tables included.
    pub elapsed_s: f64,
    /// The folder's final manifest, when the whole plan ran: its tables are
    /// then built.
    pub manifest: Option<Manifest>,
}

/// The lock of a shard's output: an OS file lock, released by the OS when
/// the process dies, so a killed writer never blocks its own resume.
struct ShardLock {
    _file: File,
}

impl ShardLock {
    fn acquire(out_dir: &Path, shard: Shard) -> Result<Self, SweepError> {
        let path = out_dir.join(SHARDS_DIR).join(format!(
            "shard-{:04}-of-{:04}.lock",
            shard.index, shard.count
        ));
        let file = File::options()
            .create(true)
            .truncate(false)
            .write(true)
            .open(&path)
            .map_err(|e| OutputError::io(&path, e))?;
        match file.try_lock() {
            Ok(()) => Ok(Self { _file: file }),
            Err(fs::TryLockError::WouldBlock) => Err(SweepError::Refused(format!(
                "{}: another drivesweep process is writing shard {shard} into this folder",
                out_dir.display()
            ))),
            Err(fs::TryLockError::Error(e)) => Err(OutputError::io(&path, e).into()),
        }
    }
}

/// Where the parts of a shard stand before running.
struct Existing {
    done: Vec<bool>,
    resumed_runs: u64,
    /// Of the resumed runs, those whose status is not ok.
    resumed_failed: u64,
    manifest: Option<ShardManifest>,
}

/// Run one shard of a plan into `options.out_dir`.
pub fn run_sweep(
    spec: &SweepSpec,
    plan: &Plan,
    options: &RunOptions,
) -> Result<SweepSummary, SweepError> {
    let start = Instant::now();
    // Nothing up to the first manifest needs it in a new folder.
    plan.hash_in_background();
    let out = &options.out_dir;
    let chunk = spec.output.chunk_runs;
    let parts_total = part_count(plan.len(), chunk);
    let my_parts = options.shard.parts(parts_total);
    let my_runs = parts_runs(my_parts.clone(), plan.len(), chunk);
    let shard_runs = my_runs.end - my_runs.start;

    let threads = options
        .threads
        .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()));
    // Built first: its threads start up (stacks, thread-locals) while this
    // one checks and prepares the folder. They compute nothing before
    // `execute` hands them the first window.
    let pool = worker_pool(threads)?;

    let tracing = options.traces != TraceSelection::None;
    // A folder that is not there yet holds nothing to refuse or to resume,
    // so the runs need not wait while it is made: three folders and a lock
    // file, each a new inode, some 0.5 ms here that the workers waited. A
    // worker makes it, in the time it would have waited for the first
    // window; the writer waits for it before the first part, and refuses
    // to go on if it is not the empty folder that was made. The workers
    // write traces themselves, so a traced sweep makes its folder first.
    let deferred = !tracing && is_absent(out);
    // Where the worker making the folder answers.
    let made = deferred.then(|| {
        let (made_tx, made) = sync_channel(1);
        let (spec, plan, options) = (spec.clone(), plan.clone(), options.clone());
        let parts = my_parts.clone();
        pool.spawn(move || {
            let _ = made_tx.send(prepare_folder(&spec, &plan, &options, parts));
        });
        made
    });
    let prepared_now = if deferred {
        None
    } else {
        Some(prepare_folder(spec, plan, options, my_parts.clone())?)
    };
    let todo: Vec<u64> = match &prepared_now {
        Some(p) => my_parts
            .clone()
            .filter(|part| !p.existing.done[(part - my_parts.start) as usize])
            .collect(),
        None => my_parts.clone().collect(),
    };
    let todo_runs: u64 = todo
        .iter()
        .map(|&p| {
            let r = part_runs(p, plan.len(), chunk);
            r.end - r.start
        })
        .sum();
    let label = if options.shard == Shard::WHOLE {
        plan.name().to_string()
    } else {
        format!("{} shard {}", plan.name(), options.shard)
    };
    let progress = Progress::new(todo_runs, options.progress, &label);
    let earlier = prepared_now
        .as_ref()
        .and_then(|p| p.existing.manifest.clone());
    let mut manifest = earlier.unwrap_or_else(|| ShardManifest {
        drivesweep_version: env!("CARGO_PKG_VERSION").to_string(),
        sweep: sweep_source(spec),
        plan_hash: plan.hash().to_string(),
        plan_runs: plan.len(),
        chunk_runs: chunk,
        parts_total,
        shard_index: options.shard.index,
        shard_count: options.shard.count,
        parts: [my_parts.start, my_parts.end],
        runs: [my_runs.start, my_runs.end],
        complete: false,
        runs_ok: 0,
        runs_failed: 0,
        traces: tracing,
        started_at: now_utc(),
        finished_at: None,
        attempts: Vec::new(),
    });
    manifest.complete = false;
    manifest.finished_at = None;
    manifest.attempts.push(Execution::current(threads));
    let manifest_path = shard_manifest_path(out, options.shard.index, options.shard.count);
    // The first manifest only marks the attempt: resume reads the parts
    // themselves. So it is written beside the compute, not before it, and
    // not synced (a crash may leave it empty, which resume takes as no
    // manifest); it is joined before the manifest is written again. Its
    // thread also starts the threads that sync the files ending the sweep,
    // off the threads that compute or write.
    let start_first_manifest = || {
        let (path, first) = (manifest_path.clone(), manifest.clone());
        std::thread::spawn(move || {
            let written = write_json_unsynced(&path, &first);
            start_sync_threads();
            written
        })
    };
    // The folder, once it is ready: its lock, what it held, and the first
    // manifest being written. Filled here, or by the writer for a folder
    // made beside the first window.
    let folder: Mutex<Option<Folder>> = Mutex::new(None);
    let ready = |prepared: Prepared| {
        let first_manifest = start_first_manifest();
        *folder.lock().expect("folder") = Some(Folder {
            prepared,
            first_manifest,
        });
    };
    if let Some(prepared) = prepared_now {
        ready(prepared);
    }
    // The receiver goes to the writer's thread with the closure.
    let make_folder = made.map(|made| {
        let ready = &ready;
        move || -> Result<(), SweepError> {
            let prepared = made.recv().expect("the worker making the folder answers")?;
            if prepared.existing.done.iter().any(|&done| done) {
                return Err(SweepError::Refused(format!(
                    "{}: results appeared in this folder while the sweep started; \
                     use --resume to finish them, or --force to start over",
                    out.display()
                )));
            }
            ready(prepared);
            Ok(())
        }
    });

    let context = Context {
        plan,
        options,
        chunk,
        with_design: plan.design().is_some(),
        design_params: plan
            .design_parameters()
            .iter()
            .map(|r| r.name.clone())
            .collect(),
    };
    // When this process computes every part of the plan and they are few
    // enough to hold, the aggregates are built from the parts' frames while
    // the writer is still encoding and syncing them.
    let in_memory = options.shard == Shard::WHOLE
        && todo.len() as u64 == parts_total
        && shard_runs <= AGGREGATE_IN_MEMORY_RUNS;
    // Everything that ends the sweep, built while the writer finishes: the
    // aggregates, then this shard's last manifest and the folder's, synced
    // side by side and renamed once the parts are in place.
    let finish_in_memory = |(present, failed): (u64, u64),
                            frames: &mut dyn FnMut() -> Option<Vec<(u64, DataFrame)>>|
     -> Result<Option<Finish>, SweepError> {
        let mut done = manifest.clone();
        done.runs_ok = present - failed;
        done.runs_failed = failed;
        mark_complete(&mut done);
        // The manifests first, from this thread: the file system syncs one
        // file at a time (0.3-0.6 ms each here), so the folder's goes on
        // while the tables are encoded, and only the tables' are left for
        // the end. Staged after the tables, they added two syncs to the end
        // of every sweep. Their counts come from the outcomes, so they are
        // staged as soon as the last run is computed, while the writer
        // builds the part's frame and a core would otherwise wait for it.
        //
        // The shard's manifest is not synced: the folder's, synced and
        // committed after it, holds the same manifest in its `shards`, and
        // the parts (synced) are what resume reads. A crash that loses it
        // may leave it empty, which resume takes as no manifest, as for
        // the first one. Its sync was one flush more in the device's queue
        // ahead of the tables': W1 on 2 threads 13.95 → 13.50 ms.
        let shard_manifest = stage_json_unsynced(&manifest_path, &done)?;
        let shards = folder_shards(out, &manifest_path, &done)?;
        let folder = final_manifest(out, spec, plan, (present, failed), shards, Vec::new())?;
        let folder_staged = stage_json(&out.join(MANIFEST), &folder)?;
        let Some(frames) = frames() else {
            // The writer stopped; it reports why.
            return Ok(None);
        };
        let runs = RunsTable::from_frames(out, frames)?;
        debug_assert_eq!(runs.status_counts(), (present, failed));
        let aggregates = pool.install(|| stage_aggregates(out, spec, plan, &runs))?;
        Ok(Some(Finish {
            aggregates,
            shard_manifest,
            folder,
            folder_staged,
        }))
    };
    let result = execute(
        &context,
        &todo,
        threads as u64,
        &pool,
        &progress,
        in_memory.then_some(finish_in_memory),
        make_folder,
    );
    progress.finish();
    let Some(Folder {
        prepared: Prepared { _lock, existing },
        first_manifest,
    }) = folder.into_inner().expect("folder")
    else {
        // The writer could not make the folder; nothing of this sweep is
        // in it, so there is no manifest to keep.
        let Err(e) = result else {
            unreachable!("a folder not made stops the writer with its error")
        };
        return Err(e);
    };
    let (computed, failed) = progress.counts();
    // Counted from what is on disk, not summed over attempts: a killed
    // attempt never got to add its runs.
    manifest.runs_ok = existing.resumed_runs - existing.resumed_failed + computed - failed;
    manifest.runs_failed = existing.resumed_failed + failed;
    let first_written = first_manifest.join().expect("manifest thread");
    let finished = match result {
        Ok(finished) => finished,
        Err(e) => {
            // Keep what was done: the parts on disk stay valid for --resume.
            let _ = write_json(&manifest_path, &manifest);
            return Err(e);
        }
    };
    first_written?;
    let final_manifest = match finished {
        Some(finish) => {
            // The parts are in place (the writer has ended), and the first
            // manifest too: the aggregates go beside them, the shard's last
            // manifest replaces the first, then the folder's manifest says
            // that everything is there.
            for table in finish.aggregates {
                table.commit()?;
            }
            finish.shard_manifest.commit()?;
            finish.folder_staged.commit()?;
            Some(finish.folder)
        }
        None => {
            mark_complete(&mut manifest);
            write_json(&manifest_path, &manifest)?;
            if options.shard == Shard::WHOLE {
                let shards = folder_shards(out, &manifest_path, &manifest)?;
                Some(pool.install(|| finalize(out, spec, plan, shards, Vec::new()))?)
            } else {
                None
            }
        }
    };
    Ok(SweepSummary {
        out_dir: out.clone(),
        shard: options.shard,
        shard_runs,
        resumed_runs: existing.resumed_runs,
        computed_runs: computed,
        failed_runs: failed,
        elapsed_s: start.elapsed().as_secs_f64(),
        manifest: final_manifest,
    })
}

/// An output folder made ready for a shard: locked, checked, and what
/// it already held.
struct Prepared {
    _lock: ShardLock,
    existing: Existing,
}

/// A ready folder and the thread writing the shard's first manifest.
struct Folder {
    prepared: Prepared,
    first_manifest: std::thread::JoinHandle<Result<(), OutputError>>,
}

/// Check the output folder, make it, lock the shard, clear it (`--force`)
/// and see which parts are already there.
fn prepare_folder(
    spec: &SweepSpec,
    plan: &Plan,
    options: &RunOptions,
    my_parts: std::ops::Range<u64>,
) -> Result<Prepared, SweepError> {
    let out = &options.out_dir;
    let chunk = spec.output.chunk_runs;
    check_folder(spec, plan, options)?;
    for dir in [RUNS_DIR, SHARDS_DIR] {
        let d = out.join(dir);
        fs::create_dir_all(&d).map_err(|e| OutputError::io(&d, e))?;
    }
    if options.traces != TraceSelection::None {
        let d = out.join(TRACES_DIR);
        fs::create_dir_all(&d).map_err(|e| OutputError::io(&d, e))?;
    }
    let lock = ShardLock::acquire(out, options.shard)?;
    if options.force {
        clear_shard(out, plan, chunk, my_parts.clone(), options.shard)?;
    }
    let existing = existing_parts(out, plan, chunk, my_parts, options.shard)?;
    Ok(Prepared {
        _lock: lock,
        existing,
    })
}

/// Nothing at `path`, not even a dangling link.
fn is_absent(path: &Path) -> bool {
    matches!(fs::symlink_metadata(path), Err(e) if e.kind() == std::io::ErrorKind::NotFound)
}

/// Mark a shard's manifest as that of a finished shard.
fn mark_complete(manifest: &mut ShardManifest) {
    manifest.complete = true;
    manifest.finished_at = Some(now_utc());
}

/// The shard manifests of the folder's final manifest: the others that the
/// folder holds (earlier attempts of shards whose parts this run redid),
/// and `mine`, which may not be on disk yet, as shard order has them.
fn folder_shards(
    out: &Path,
    mine_path: &Path,
    mine: &ShardManifest,
) -> Result<Vec<ShardManifest>, SweepError> {
    let mut shards: Vec<ShardManifest> = read_shard_manifests(out)?
        .into_iter()
        .filter(|(path, _)| path != mine_path)
        .map(|(_, m)| m)
        .collect();
    shards.push(mine.clone());
    shards.sort_by_key(|m| (m.shard_index, m.shard_count));
    Ok(shards)
}

/// The sweep file as the manifests record it.
pub fn sweep_source(spec: &SweepSpec) -> SweepSource {
    SweepSource {
        name: spec.name.clone(),
        path: spec.path.display().to_string(),
        file_hash: spec.file_hash.clone(),
        text: spec.text.clone(),
    }
}

/// Refuse an output folder that holds another plan's results, or (without
/// `--resume` or `--force`) any results of this shard.
fn check_folder(spec: &SweepSpec, plan: &Plan, options: &RunOptions) -> Result<(), SweepError> {
    let out = &options.out_dir;
    if !out.exists() {
        return Ok(());
    }
    if !out.is_dir() {
        return Err(SweepError::Refused(format!(
            "{}: not a folder",
            out.display()
        )));
    }
    let other_plan = |found: &str, what: &str| {
        SweepError::Refused(format!(
            "{}: holds results of another plan ({what} has plan hash {}, {} plans {}); \
             use another --out, or --force to delete them",
            out.display(),
            short(found),
            spec.path.display(),
            short(plan.hash())
        ))
    };
    if !options.force {
        for (path, m) in read_shard_manifests(out)? {
            if m.plan_hash != plan.hash() {
                return Err(other_plan(&m.plan_hash, &path.display().to_string()));
            }
            if m.chunk_runs != spec.output.chunk_runs {
                return Err(SweepError::Refused(format!(
                    "{}: was written with chunk_runs = {}, {} asks for {}; use the same chunk_runs, or --force",
                    path.display(),
                    m.chunk_runs,
                    spec.path.display(),
                    spec.output.chunk_runs
                )));
            }
        }
        let final_manifest = out.join(crate::output::manifest::MANIFEST);
        if final_manifest.exists() {
            let m: crate::output::manifest::Manifest = read_json(&final_manifest)?;
            if m.plan_hash != plan.hash() {
                return Err(other_plan(
                    &m.plan_hash,
                    &final_manifest.display().to_string(),
                ));
            }
        }
    }
    if options.resume || options.force {
        return Ok(());
    }
    let mine = shard_manifest_path(out, options.shard.index, options.shard.count);
    let parts_total = part_count(plan.len(), spec.output.chunk_runs);
    let my_parts = options.shard.parts(parts_total);
    let has_my_parts = list_parts(&out.join(RUNS_DIR))?
        .iter()
        .any(|(i, _)| my_parts.contains(i));
    let busy = if options.shard == Shard::WHOLE {
        fs::read_dir(out)
            .map_err(|e| OutputError::io(out, e))?
            .next()
            .is_some()
    } else {
        mine.exists() || has_my_parts
    };
    if busy {
        return Err(SweepError::Refused(format!(
            "{}: not empty (results of an earlier run); use --resume to finish it, or --force to start over",
            out.display()
        )));
    }
    Ok(())
}

fn short(hash: &str) -> &str {
    &hash[..hash.len().min(12)]
}

/// Delete this shard's parts and manifest (and for the whole plan, every
/// table of the folder).
fn clear_shard(
    out: &Path,
    plan: &Plan,
    chunk: u64,
    parts: std::ops::Range<u64>,
    shard: Shard,
) -> Result<(), SweepError> {
    for (index, path) in list_parts(&out.join(RUNS_DIR))? {
        if parts.contains(&index) || shard == Shard::WHOLE {
            fs::remove_file(&path).map_err(|e| OutputError::io(&path, e))?;
        }
    }
    let runs = parts_runs(parts.clone(), plan.len(), chunk);
    for (first_run, path) in list_parts(&out.join(TRACES_DIR))? {
        if runs.contains(&first_run) || shard == Shard::WHOLE {
            fs::remove_file(&path).map_err(|e| OutputError::io(&path, e))?;
        }
    }
    let manifest = shard_manifest_path(out, shard.index, shard.count);
    let mut stale = vec![manifest];
    if shard == Shard::WHOLE {
        for (path, _) in read_shard_manifests(out).unwrap_or_default() {
            stale.push(path);
        }
        for name in [
            crate::output::manifest::MANIFEST,
            "speed_limits.parquet",
            "oscillation.parquet",
        ] {
            stale.push(out.join(name));
        }
    }
    for path in stale {
        if path.exists() {
            fs::remove_file(&path).map_err(|e| OutputError::io(&path, e))?;
        }
    }
    Ok(())
}

/// Which of this shard's parts are on disk and whole; broken ones (a kill
/// during a write on a filesystem without atomic rename) are removed so
/// that they are redone.
fn existing_parts(
    out: &Path,
    plan: &Plan,
    chunk: u64,
    parts: std::ops::Range<u64>,
    shard: Shard,
) -> Result<Existing, SweepError> {
    // Only this shard's leftovers: it holds the shard's lock, so no live
    // process is writing them.
    let runs = parts_runs(parts.clone(), plan.len(), chunk);
    remove_temporaries(&out.join(RUNS_DIR), |name| {
        part_number(name).is_some_and(|p| parts.contains(&p))
    })?;
    remove_temporaries(&out.join(TRACES_DIR), |name| {
        part_number(name).is_some_and(|r| runs.contains(&r))
    })?;
    let manifest_path = shard_manifest_path(out, shard.index, shard.count);
    let manifest_name = manifest_path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    remove_temporaries(&out.join(SHARDS_DIR), |name| name == manifest_name)?;
    let mut done = vec![false; (parts.end - parts.start) as usize];
    let mut resumed_runs = 0;
    let mut resumed_failed = 0;
    for (index, path) in list_parts(&out.join(RUNS_DIR))? {
        if !parts.contains(&index) {
            continue;
        }
        let want = part_runs(index, plan.len(), chunk);
        match inspect_run_part(&path) {
            Ok(info)
                if info.plan_hash == plan.hash()
                    && info.first_run_id == want.start
                    && info.runs == want.end - want.start =>
            {
                done[(index - parts.start) as usize] = true;
                resumed_runs += info.runs;
                resumed_failed += info.failed;
            }
            Ok(info) if info.plan_hash != plan.hash() => {
                return Err(SweepError::Refused(format!(
                    "{}: belongs to another plan (hash {}); use another --out, or --force",
                    path.display(),
                    short(&info.plan_hash)
                )));
            }
            _ => {
                eprintln!(
                    "drivesweep: {}: truncated or corrupt, redoing it",
                    path.display()
                );
                fs::remove_file(&path).map_err(|e| OutputError::io(&path, e))?;
            }
        }
    }
    let manifest = if manifest_path.exists() {
        read_shard_manifest(&manifest_path)?.filter(|m| m.plan_hash == plan.hash())
    } else {
        None
    };
    Ok(Existing {
        done,
        resumed_runs,
        resumed_failed,
        manifest,
    })
}

struct Context<'a> {
    plan: &'a Plan,
    options: &'a RunOptions,
    chunk: u64,
    with_design: bool,
    design_params: Vec<String>,
}

/// The end of a sweep built in memory: the aggregated tables, the
/// folder's manifest, and the shard's and the folder's manifest files,
/// staged (their syncs going on aside) to be put in place.
struct Finish {
    aggregates: [Staged; 2],
    shard_manifest: Staged,
    folder: Manifest,
    folder_staged: Staged,
}

/// A part whose runs are all computed, for the writer: their outcomes in
/// the blocks they were computed in, in order. Handed over as they are,
/// not copied into one vector, on the way from the last run to the disk.
struct FinishedPart {
    index: u64,
    blocks: Vec<Vec<RunOutcome>>,
}

/// Compute the parts `todo` and write them. With `while_writing`, the
/// writer also hands over each part's frame as soon as it is built, before
/// encoding it. Once every run is computed, `while_writing` runs on this
/// thread, while the writer finishes, with the counts of runs computed and
/// failed and a function that waits for every part's frame (`None` when the
/// writer stopped early). With `make_folder`, the writer first waits for the
/// output folder to be made.
fn execute<T>(
    cx: &Context<'_>,
    todo: &[u64],
    threads: u64,
    pool: &rayon::ThreadPool,
    progress: &Progress,
    while_writing: Option<
        impl FnOnce(
            (u64, u64),
            &mut dyn FnMut() -> Option<Vec<(u64, DataFrame)>>,
        ) -> Result<Option<T>, SweepError>,
    >,
    make_folder: Option<impl FnOnce() -> Result<(), SweepError> + Send>,
) -> Result<Option<T>, SweepError> {
    let plan = cx.plan;
    let window_runs = (threads * BLOCKS_PER_THREAD * BLOCK_RUNS).max(cx.chunk);
    let parts_per_window = (window_runs / cx.chunk).max(1) as usize;
    let failure: Mutex<Option<SweepError>> = Mutex::new(None);
    // Room for two windows of parts: handing a window over never waits
    // for the writer unless it is a whole window behind.
    let (tx, rx) = sync_channel::<FinishedPart>(2 * parts_per_window);
    let (frames_tx, frames_rx) = channel::<(u64, DataFrame)>();
    let keep_frames = while_writing.is_some();
    // Says that the output folder is ready; closed unsent if it could not
    // be made.
    let (folder_tx, folder_rx) = sync_channel::<()>(1);
    let mut handed_over = None;
    // Runs computed and, of those, failed.
    let mut computed = (0u64, 0u64);
    std::thread::scope(|scope| {
        let writer = scope.spawn(|| -> Result<(), SweepError> {
            // Owned, so that the frames channel closes when the writer stops.
            let (frames_tx, rx, folder_tx) = (frames_tx, rx, folder_tx);
            if let Some(make_folder) = make_folder {
                make_folder()?;
            }
            let _ = folder_tx.send(());
            // Built for the first part that is not the last.
            let mut encoders: Option<rayon::ThreadPool> = None;
            // Parts arrive in `todo` order, so the columns that the plan
            // alone decides are built for the next part while its runs are
            // computed; only the outcomes' are left for when it arrives.
            for &index in todo {
                let columns = planned_columns(
                    part_runs(index, plan.len(), cx.chunk).map(|id| plan.run(id)),
                    cx.with_design,
                    &cx.design_params,
                );
                let Ok(part) = rx.recv() else {
                    // The workers stopped early; they report why.
                    break;
                };
                assert_eq!(part.index, index, "parts are handed over in todo order");
                let out = &cx.options.out_dir;
                let mut df = run_part_frame(out, part.index, columns, &part.blocks)?;
                if keep_frames {
                    // Columns are shared, so the clone copies no data.
                    let _ = frames_tx.send((part.index, df.clone()));
                }
                // The columns are encoded side by side on `threads` threads
                // (from this thread, their `par_iter` would start rayon's
                // global pool: a thread per core, whatever `--threads`
                // says). The last part goes to the sweep's workers, idle
                // by then and warm. The others go to threads of their own,
                // which the system runs beside the workers: as jobs of the
                // workers' pool they held up the end of each window, and
                // the million runs took 5-10 % longer.
                let encode = || write_run_part(out, part.index, plan.hash(), &mut df);
                if Some(&index) == todo.last() {
                    pool.install(encode)?;
                } else {
                    built(&mut encoders, threads)?.install(encode)?;
                }
                let (runs, failed) = run_counts(part.blocks.iter().flatten());
                progress.add(runs, failed);
            }
            Ok(())
        });
        // The windows are handed out from this thread, outside the pool:
        // while it waits for the writer to take a part, no worker is held
        // up, so the last part's encoding always finds one free.
        'windows: for window in todo.chunks(parts_per_window) {
            if failure.lock().expect("lock").is_some() {
                break;
            }
            let ranges: Vec<std::ops::Range<u64>> = window
                .iter()
                .map(|&p| part_runs(p, plan.len(), cx.chunk))
                .collect();
            let blocks = window_blocks(&ranges, threads * BLOCK_RUNS);
            let results = pool.install(|| run_blocks(&blocks, |r| compute_block(cx, r)));
            let mut per_part: Vec<Vec<Vec<RunOutcome>>> = vec![Vec::new(); ranges.len()];
            for ((w, _), res) in blocks.iter().zip(results) {
                match res {
                    Ok(outcomes) => {
                        let (runs, failed) = run_counts(outcomes.iter());
                        computed = (computed.0 + runs, computed.1 + failed);
                        per_part[*w].push(outcomes);
                    }
                    Err(e) => {
                        failure.lock().expect("lock").get_or_insert(e);
                    }
                }
            }
            if failure.lock().expect("lock").is_some() {
                break;
            }
            for (&index, blocks) in window.iter().zip(per_part) {
                if tx.send(FinishedPart { index, blocks }).is_err() {
                    // The writer stopped on an error; it reports it.
                    break 'windows;
                }
            }
        }
        drop(tx);
        // The writer's error, if it stops, is the one to report: what ends
        // the sweep here may fail only because of it.
        let mut finish_error = None;
        if let Some(while_writing) = while_writing
            && failure.lock().expect("lock").is_none()
            // At once in practice: the folder was made while the runs were.
            && folder_rx.recv().is_ok()
        {
            let mut frames = || {
                // Ends early when the writer stops on an error.
                let frames: Vec<(u64, DataFrame)> = frames_rx.iter().take(todo.len()).collect();
                (frames.len() == todo.len()).then_some(frames)
            };
            match while_writing(computed, &mut frames) {
                Ok(t) => handed_over = t,
                Err(e) => finish_error = Some(e),
            }
        }
        let written = writer.join().expect("writer thread");
        let mut failure = failure.lock().expect("lock");
        if let Err(e) = written {
            failure.get_or_insert(e);
        }
        if let Some(e) = finish_error {
            failure.get_or_insert(e);
        }
    });
    match failure.into_inner().expect("lock") {
        Some(e) => Err(e),
        None => Ok(handed_over),
    }
}

/// The sweep's workers: `threads` threads, each started on a CPU of its
/// own when there are as many as CPUs ([`super::placement`]).
fn worker_pool(threads: usize) -> Result<rayon::ThreadPool, SweepError> {
    super::placement::build_spread(threads).map_err(|e| pool_error(threads, "worker", e))
}

/// `threads` threads that encode parts beside the workers, started where
/// the scheduler puts them.
fn encoder_pool(threads: usize) -> Result<rayon::ThreadPool, SweepError> {
    rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .map_err(|e| pool_error(threads, "encoding", e))
}

fn pool_error(threads: usize, purpose: &str, e: rayon::ThreadPoolBuildError) -> SweepError {
    SweepError::Refused(format!("cannot start {threads} {purpose} threads: {e}"))
}

/// The pool in `slot`, built with `threads` threads if it is not yet.
fn built(
    slot: &mut Option<rayon::ThreadPool>,
    threads: u64,
) -> Result<&rayon::ThreadPool, SweepError> {
    if slot.is_none() {
        *slot = Some(encoder_pool(threads as usize)?);
    }
    Ok(slot.as_ref().expect("built just above"))
}

/// Cut a window's part ranges into blocks of [`BLOCK_RUNS`], each inside
/// one part, tagged with the part's place in the window; the window's last
/// `tail_runs` runs go into blocks of [`TAIL_BLOCK_RUNS`]. With those last
/// in the queue, a worker that finishes its last big block while another
/// is still on one has small ones left to take, so the window ends with
/// the workers at most a small block apart instead of a big one.
fn window_blocks(
    ranges: &[std::ops::Range<u64>],
    tail_runs: u64,
) -> Vec<(usize, std::ops::Range<u64>)> {
    let total: u64 = ranges.iter().map(|r| r.end - r.start).sum();
    let tail_start = total.saturating_sub(tail_runs);
    let mut blocks = Vec::new();
    let mut offset = 0;
    for (w, r) in ranges.iter().enumerate() {
        let mut s = r.start;
        while s < r.end {
            let at = offset + (s - r.start);
            let len = if at >= tail_start {
                TAIL_BLOCK_RUNS
            } else {
                // A big block stops where the tail starts.
                BLOCK_RUNS.min(tail_start - at)
            };
            let e = (s + len).min(r.end);
            blocks.push((w, s..e));
            s = e;
        }
        offset += r.end - r.start;
    }
    blocks
}

/// Run `compute` on every block, on every thread of the current pool, each
/// worker taking the next block in order; the results in the blocks'
/// order. Taking them in order, not by rayon's halving, is what makes the
/// small blocks of [`window_blocks`]'s tail the last ones taken.
fn run_blocks<T: Send>(
    blocks: &[(usize, std::ops::Range<u64>)],
    compute: impl Fn(std::ops::Range<u64>) -> T + Sync,
) -> Vec<T> {
    let next = AtomicUsize::new(0);
    let mut done: Vec<(usize, T)> = rayon::broadcast(|_| {
        let mut mine = Vec::new();
        loop {
            let i = next.fetch_add(1, Ordering::Relaxed);
            let Some((_, r)) = blocks.get(i) else {
                return mine;
            };
            mine.push((i, compute(r.clone())));
        }
    })
    .into_iter()
    .flatten()
    .collect();
    done.sort_unstable_by_key(|(i, _)| *i);
    done.into_iter().map(|(_, t)| t).collect()
}

/// How many `outcomes` there are, and how many of them failed.
fn run_counts<'a>(outcomes: impl Iterator<Item = &'a RunOutcome>) -> (u64, u64) {
    outcomes.fold((0, 0), |(runs, failed), o| {
        (runs + 1, failed + u64::from(!o.status.is_ok()))
    })
}

/// Compute one block of runs; traced runs also write their trace part.
fn compute_block(
    cx: &Context<'_>,
    runs: std::ops::Range<u64>,
) -> Result<Vec<RunOutcome>, SweepError> {
    let plan = cx.plan;
    let opts = cx.options;
    let specs: Vec<RunSpec> = runs.clone().map(|id| plan.run(id).spec).collect();
    let mut outcomes = vec![empty_outcome(); specs.len()];
    simulate_many(&specs, &opts.solver, &mut outcomes);
    if opts.traces != TraceSelection::None {
        let mut traces: Vec<(u64, Vec<TraceSample>)> = Vec::new();
        for (k, id) in runs.clone().enumerate() {
            let planned = plan.run(id);
            if opts.traces.selects(planned.case, id) {
                // Same code path as the batch, so the same figures.
                let (outcome, samples) = simulate_traced(&specs[k], &opts.solver, opts.trace_dt_s);
                outcomes[k] = outcome;
                traces.push((id, samples));
            }
        }
        if !traces.is_empty() {
            write_trace_part(&opts.out_dir, runs.start, plan.hash(), &traces)?;
        }
    }
    Ok(outcomes)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn window_blocks_cover_every_run_once_with_a_tail_of_small_blocks() {
        let ranges = [0..1000, 1000..1100, 1100..1130];
        let blocks = window_blocks(&ranges, 128);
        let mut next = 0;
        for (w, r) in &blocks {
            assert_eq!(r.start, next, "{blocks:?}");
            assert!(ranges[*w].start <= r.start && r.end <= ranges[*w].end);
            next = r.end;
        }
        assert_eq!(next, 1130);
        // Before the last 128 runs, big blocks; from there, small ones.
        for (_, r) in &blocks {
            let len = r.end - r.start;
            if r.end <= 1002 {
                assert!(len == BLOCK_RUNS || r.end == 1000 || r.end == 1002, "{r:?}");
            } else {
                assert!(len <= TAIL_BLOCK_RUNS, "{r:?}");
            }
        }
        assert!(blocks.iter().any(|(_, r)| r.start == 1002));
    }

    #[test]
    fn run_blocks_keeps_the_blocks_order_on_many_threads() {
        let blocks = window_blocks(&[0..300, 300..700], 64);
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(3)
            .build()
            .unwrap();
        let got = pool.install(|| run_blocks(&blocks, |r| (r.start, r.end)));
        let want: Vec<(u64, u64)> = blocks.iter().map(|(_, r)| (r.start, r.end)).collect();
        assert_eq!(got, want);
    }
}
