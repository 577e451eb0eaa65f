//! Cluster jobs for a sweep: a Slurm job array with a dependent merge job,
//! or a Kubernetes Indexed Job with a merge Job. Each task runs one shard
//! of the plan into a shared output folder with `--resume`, so a task that
//! is lost (node failure, pre-emption, `scancel`) is finished by running
//! the same task again; the merge then checks that every part is there.
//!
//! drivesweep brings no scheduler of its own: this module only writes the
//! files the cluster's own tools take, and (when asked) runs those tools.
//!
//! The shard of a task comes from the scheduler's index alone:
//! `--shard $((SLURM_ARRAY_TASK_ID + 1))/N` for an array `0..N-1`, and
//! `JOB_COMPLETION_INDEX` with `--shards N` on Kubernetes. It never comes
//! from `SLURM_ARRAY_TASK_COUNT` or `SLURM_ARRAY_TASK_MIN`, because a task
//! resubmitted alone (`sbatch --array=K`) sees a count of 1 and a minimum
//! of K, and would otherwise run the wrong shard.

use std::fs;
use std::path::{Path, PathBuf};
use std::process::Command;

use super::file::SweepSpec;
use super::plan::Plan;
use super::shard::part_count;
use crate::output::manifest::read_shard_manifests;

/// Tasks of an array when `--tasks` is not given (fewer when the plan has
/// fewer parts).
pub const DEFAULT_TASKS: u64 = 8;

/// A job could not be written or submitted.
#[derive(Debug, thiserror::Error)]
pub enum SubmitError {
    /// The options do not make a job (too many tasks, a bad path, ...).
    #[error("{0}")]
    Invalid(String),
    /// A file or folder could not be written.
    #[error("{path}: {source}")]
    Io {
        /// The file or folder.
        path: PathBuf,
        /// What the OS said.
        source: std::io::Error,
    },
    /// `sbatch` or `kubectl` is missing or failed.
    #[error("{0}")]
    Command(String),
}

fn io(path: &Path, source: std::io::Error) -> SubmitError {
    SubmitError::Io {
        path: path.to_path_buf(),
        source,
    }
}

/// A Slurm job array for a sweep.
#[derive(Clone, Debug)]
pub struct SlurmJob {
    /// Array tasks (shards); [`DEFAULT_TASKS`] or the plan's parts when
    /// fewer, if `None`.
    pub tasks: Option<u64>,
    /// The shared output folder every task writes into (made absolute).
    pub out_dir: PathBuf,
    /// Where the scripts go [default: `<out_dir>/slurm`].
    pub script_dir: Option<PathBuf>,
    /// CPUs of each task (its worker threads).
    pub cpus_per_task: u32,
    /// The drivesweep binary the tasks run (a path the compute nodes see).
    pub drivesweep: PathBuf,
    /// Further `#SBATCH` options for both jobs (`--partition=short`, ...).
    pub sbatch_options: Vec<String>,
}

/// A Kubernetes Indexed Job for a sweep.
#[derive(Clone, Debug)]
pub struct K8sJob {
    /// Completions (shards); as for [`SlurmJob::tasks`] when `None`.
    pub tasks: Option<u64>,
    /// Pods at once [default: every index].
    pub parallelism: Option<u64>,
    /// Container image holding the drivesweep binary.
    pub image: String,
    /// The drivesweep command inside the image.
    pub drivesweep: String,
    /// PersistentVolumeClaim (ReadWriteMany) shared by every pod.
    pub pvc: String,
    /// Where the claim is mounted in the pods.
    pub mount_path: String,
    /// The output folder inside the pods [default: `<mount_path>/<name>`].
    pub out_dir: Option<String>,
    /// CPUs requested by each pod (its worker threads).
    pub cpus: u32,
    /// Memory requested by each pod, as Kubernetes writes it (`2Gi`).
    pub memory: Option<String>,
    /// Namespace of every object [default: kubectl's].
    pub namespace: Option<String>,
    /// Where the manifests go.
    pub manifest_dir: PathBuf,
}

/// What was written, and how to submit it.
#[derive(Clone, Debug)]
pub struct Written {
    /// Each file with a line saying what it is.
    pub files: Vec<(PathBuf, String)>,
    /// The command that submits the job (argv).
    pub submit: Vec<String>,
    /// Further commands and hints for the user, one a line.
    pub notes: Vec<String>,
}

/// The number of tasks: as asked, or the default, and never more than the
/// plan's parts (a task without parts would only wait in the queue).
fn task_count(spec: &SweepSpec, plan: &Plan, asked: Option<u64>) -> Result<u64, SubmitError> {
    let parts = part_count(plan.len(), spec.output.chunk_runs);
    if parts == 0 {
        return Err(SubmitError::Invalid(format!(
            "{}: the plan has no runs",
            spec.path.display()
        )));
    }
    match asked {
        None => Ok(DEFAULT_TASKS.min(parts)),
        Some(0) => Err(SubmitError::Invalid(
            "--tasks: expected at least 1 task".into(),
        )),
        Some(n) if n > parts => Err(SubmitError::Invalid(format!(
            "--tasks {n}: the plan of {} has {} runs in {parts} parts of output.chunk_runs = {}, \
             so at most {parts} tasks have work; use --tasks {parts} or less, or a smaller chunk_runs",
            spec.path.display(),
            plan.len(),
            spec.output.chunk_runs
        ))),
        Some(n) => Ok(n),
    }
}

/// Refuse an output folder that already holds shards of another plan:
/// every task would be refused after waiting in the queue.
fn check_out_dir(out_dir: &Path, plan: &Plan) -> Result<(), SubmitError> {
    let found = read_shard_manifests(out_dir)
        .map_err(|e| SubmitError::Invalid(format!("{}: {e}", out_dir.display())))?;
    if let Some((path, m)) = found.iter().find(|(_, m)| m.plan_hash != plan.hash()) {
        return Err(SubmitError::Invalid(format!(
            "{}: holds results of another plan ({} has plan hash {}, this sweep plans {}); \
             use another --out",
            out_dir.display(),
            path.display(),
            &m.plan_hash[..12.min(m.plan_hash.len())],
            &plan.hash()[..12]
        )));
    }
    Ok(())
}

/// `path` made absolute against the current folder (it may not exist yet,
/// so it is not canonicalized).
fn absolute(path: &Path) -> Result<PathBuf, SubmitError> {
    std::path::absolute(path).map_err(|e| io(path, e))
}

/// Quote a word for sh.
pub fn sh_quote(word: &str) -> String {
    if !word.is_empty()
        && word
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || "/._-+=:,@%".contains(c))
    {
        return word.to_string();
    }
    format!("'{}'", word.replace('\'', r"'\''"))
}

fn path_text(path: &Path) -> Result<String, SubmitError> {
    path.to_str()
        .map(str::to_string)
        .ok_or_else(|| SubmitError::Invalid(format!("{}: not UTF-8", path.display())))
}

fn write_file(path: &Path, text: &str, executable: bool) -> Result<(), SubmitError> {
    fs::write(path, text).map_err(|e| io(path, e))?;
    if executable {
        use std::os::unix::fs::PermissionsExt;
        fs::set_permissions(path, fs::Permissions::from_mode(0o755)).map_err(|e| io(path, e))?;
    }
    Ok(())
}

/// Copy the sweep file beside the job: the tasks run this copy, so editing
/// the original while the array waits in the queue cannot mix two plans
/// (the merge would refuse them, but only after the work was done).
fn freeze_sweep(spec: &SweepSpec, dir: &Path) -> Result<PathBuf, SubmitError> {
    let name = spec
        .path
        .file_name()
        .map(|n| n.to_os_string())
        .unwrap_or_else(|| format!("{}.toml", spec.name).into());
    let copy = dir.join(name);
    write_file(&copy, &spec.text, false)?;
    Ok(copy)
}

/// The `#SBATCH` lines of the user's options: `--partition short` given as
/// two words becomes one line.
fn sbatch_lines(options: &[String]) -> Result<Vec<String>, SubmitError> {
    let mut lines: Vec<String> = Vec::new();
    for o in options {
        if o.contains('\n') {
            return Err(SubmitError::Invalid(format!(
                "sbatch option {o:?}: has a line break"
            )));
        }
        match lines.last_mut() {
            Some(last) if !o.starts_with('-') => {
                last.push(' ');
                last.push_str(o);
            }
            _ if !o.starts_with('-') => {
                return Err(SubmitError::Invalid(format!(
                    "sbatch option {o:?}: expected an option such as --partition=short"
                )));
            }
            _ => lines.push(o.clone()),
        }
    }
    for l in &lines {
        for ours in ["--array", "--dependency", "--output", "--job-name"] {
            if l == ours || l.starts_with(&format!("{ours}=")) || l.starts_with(&format!("{ours} "))
            {
                return Err(SubmitError::Invalid(format!(
                    "sbatch option {l}: drivesweep sets {ours} itself"
                )));
            }
        }
    }
    Ok(lines.into_iter().map(|l| format!("#SBATCH {l}")).collect())
}

/// A name the scheduler accepts: letters, digits, '-', '_' and '.'.
fn job_name(name: &str) -> String {
    name.chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || matches!(c, '-' | '_' | '.') {
                c
            } else {
                '-'
            }
        })
        .collect()
}

/// Write the sbatch scripts of a sweep: the array, the merge, and
/// `submit.sh`, which submits the array and then the merge with
/// `--dependency=afterok:<array job>`.
pub fn slurm(spec: &SweepSpec, plan: &Plan, job: &SlurmJob) -> Result<Written, SubmitError> {
    let tasks = task_count(spec, plan, job.tasks)?;
    if job.cpus_per_task == 0 {
        return Err(SubmitError::Invalid(
            "--cpus-per-task: expected at least 1".into(),
        ));
    }
    let out_dir = absolute(&job.out_dir)?;
    check_out_dir(&out_dir, plan)?;
    let script_dir = absolute(
        &job.script_dir
            .clone()
            .unwrap_or_else(|| out_dir.join("slurm")),
    )?;
    let logs = script_dir.join("logs");
    let logs_text = path_text(&logs)?;
    // #SBATCH lines are not read by a shell: keep their paths plain.
    if logs_text
        .chars()
        .any(|c| c.is_whitespace() || "'\"\\".contains(c))
    {
        return Err(SubmitError::Invalid(format!(
            "{logs_text}: sbatch cannot take a log folder with spaces or quotes; choose another --script-dir"
        )));
    }
    // Slurm does not create the log folder: a task whose log cannot be
    // opened fails without a word.
    fs::create_dir_all(&logs).map_err(|e| io(&logs, e))?;
    fs::create_dir_all(&out_dir).map_err(|e| io(&out_dir, e))?;
    let sweep = freeze_sweep(spec, &script_dir)?;
    let extra = sbatch_lines(&job.sbatch_options)?;
    let name = job_name(&spec.name);
    let exe = sh_quote(&path_text(&job.drivesweep)?);
    let sweep_q = sh_quote(&path_text(&sweep)?);
    let out_q = sh_quote(&path_text(&out_dir)?);
    let parts = part_count(plan.len(), spec.output.chunk_runs);
    let version = env!("CARGO_PKG_VERSION");
    let extra_text: String = extra.iter().map(|l| format!("{l}\n")).collect();

    let array_path = script_dir.join(format!("{name}.array.sbatch"));
    let array_q = sh_quote(&path_text(&array_path)?);
    let merge_path = script_dir.join(format!("{name}.merge.sbatch"));
    let merge_q = sh_quote(&path_text(&merge_path)?);
    let array = format!(
        r#"#!/bin/bash
# Written by `drivesweep submit slurm` (drivesweep {version}) for sweep {sweep_name}:
# {runs} runs in {parts} parts, as an array of {tasks} tasks. Task K (0 to {last})
# runs shard K+1/{tasks} into {out}.
# Run a lost task again (it resumes): sbatch --array=K {array_q}
#SBATCH --job-name={name}
#SBATCH --array=0-{last}
#SBATCH --ntasks=1
#SBATCH --cpus-per-task={cpus}
#SBATCH --output={logs_text}/%x-%A_%a.out
{extra_text}set -u
# The shard comes from the task id alone: a task resubmitted by itself sees
# SLURM_ARRAY_TASK_COUNT=1 and SLURM_ARRAY_TASK_MIN=K, which must not change it.
shard=$((SLURM_ARRAY_TASK_ID + 1))
{exe} run {sweep_q} --out {out_q} --shard "$shard/{tasks}" --resume --threads "${{SLURM_CPUS_PER_TASK:-{cpus}}}"
status=$?
# 1 means the shard is complete but some runs failed: their rows carry the
# status. That is a result, so let the merge run.
if [ "$status" -eq 1 ]; then exit 0; fi
exit "$status"
"#,
        sweep_name = spec.name,
        runs = plan.len(),
        last = tasks - 1,
        out = out_dir.display(),
        cpus = job.cpus_per_task,
    );
    write_file(&array_path, &array, true)?;

    let merge = format!(
        r#"#!/bin/bash
# Written by `drivesweep submit slurm` (drivesweep {version}): builds the final
# tables of sweep {sweep_name} from the shards in {out}.
# submit.sh queues it with --dependency=afterok:<array job>; after
# rerunning lost tasks, submit it again: sbatch {merge_q}
#SBATCH --job-name={name}-merge
#SBATCH --ntasks=1
#SBATCH --cpus-per-task=1
#SBATCH --output={logs_text}/%x-%j.out
#SBATCH --kill-on-invalid-dep=yes
{extra_text}set -u
{exe} merge {out_q}
status=$?
if [ "$status" -eq 1 ]; then exit 0; fi
exit "$status"
"#,
        sweep_name = spec.name,
        out = out_dir.display(),
    );
    write_file(&merge_path, &merge, true)?;

    let submit_path = script_dir.join("submit.sh");
    let submit = format!(
        r#"#!/bin/sh
# Written by `drivesweep submit slurm`: queues the array of sweep {sweep_name}, then
# the merge job, which starts when every task has succeeded.
set -eu
array_job=$(sbatch --parsable {array_q})
array_job=${{array_job%%;*}}
merge_job=$(sbatch --parsable --dependency=afterok:"$array_job" {merge_q})
merge_job=${{merge_job%%;*}}
echo "submitted array job $array_job ({tasks} tasks) and merge job $merge_job (after every task succeeded)"
echo "watch: squeue -j $array_job,$merge_job; logs in {logs_q}"
echo "a lost task K (0 to {last}): sbatch --array=K {array_q}; then, if the merge was cancelled: sbatch {merge_q}"
echo "results: {out}"
"#,
        sweep_name = spec.name,
        last = tasks - 1,
        logs_q = sh_quote(&logs_text),
        out = out_dir.display(),
    );
    write_file(&submit_path, &submit, true)?;

    let runs_per_task = plan.len().div_ceil(tasks);
    Ok(Written {
        files: vec![
            (
                sweep.clone(),
                "the sweep file the tasks run (a frozen copy)".into(),
            ),
            (
                array_path.clone(),
                format!(
                    "job array of {tasks} tasks, about {runs_per_task} runs each, {} CPU(s) per task",
                    job.cpus_per_task
                ),
            ),
            (
                merge_path,
                "merge job: drivesweep merge of the shared output folder".into(),
            ),
            (
                submit_path.clone(),
                "submits the array, then the merge with --dependency=afterok".into(),
            ),
        ],
        submit: vec!["sh".into(), path_text(&submit_path)?],
        notes: vec![
            format!("results: {}", out_dir.display()),
            format!(
                "rerun a lost task K (0 to {}): sbatch --array=K {array_q}",
                tasks - 1
            ),
        ],
    })
}

/// A Kubernetes object name: lowercase letters, digits and '-', at most
/// 40 characters, so that the pods' names (job name, index and a random
/// suffix) stay within the 63 of a label.
fn k8s_name(name: &str) -> String {
    let mut s: String = format!("drivesweep-{name}")
        .chars()
        .map(|c| {
            let c = c.to_ascii_lowercase();
            if c.is_ascii_alphanumeric() { c } else { '-' }
        })
        .collect();
    s.truncate(40);
    s.trim_end_matches('-').to_string()
}

/// A YAML scalar: JSON's quoted string, which YAML reads the same way.
fn y(s: &str) -> String {
    serde_json::to_string(s).expect("a string serializes")
}

/// The `metadata:` block of an object.
fn metadata(name: &str, namespace: Option<&str>, sweep: &str) -> String {
    let mut m = format!(
        "metadata:\n  name: {}\n  labels:\n    app.kubernetes.io/name: drivesweep\n    drivesweep/sweep: {}\n",
        y(name),
        y(&job_name(sweep))
    );
    if let Some(ns) = namespace {
        m.push_str(&format!("  namespace: {}\n", y(ns)));
    }
    m
}

/// A pod template running `script` with the sweep's ConfigMap and the
/// shared claim mounted.
fn pod_spec(job: &K8sJob, config_map: &str, script: &str, cpus: u32) -> String {
    let mut resources = format!("            cpu: {}\n", y(&cpus.to_string()));
    if let Some(mem) = &job.memory {
        resources.push_str(&format!("            memory: {}\n", y(mem)));
    }
    format!(
        r#"  template:
    metadata:
      labels:
        app.kubernetes.io/name: drivesweep
    spec:
      restartPolicy: Never
      containers:
      - name: drivesweep
        image: {image}
        command: ["sh", "-c", {script}]
        resources:
          requests:
{resources}        volumeMounts:
        - name: sweep
          mountPath: "/sweep"
          readOnly: true
        - name: results
          mountPath: {mount}
      volumes:
      - name: sweep
        configMap:
          name: {config_map}
      - name: results
        persistentVolumeClaim:
          claimName: {pvc}
"#,
        image = y(&job.image),
        script = y(script),
        mount = y(&job.mount_path),
        config_map = y(config_map),
        pvc = y(&job.pvc),
    )
}

/// Write the Kubernetes manifests of a sweep: `job.yaml` (a ConfigMap
/// holding the sweep file, and an Indexed Job whose index K runs shard
/// K+1/N) and `merge.yaml` (a Job running `drivesweep merge`, applied once
/// the first Job is complete; Kubernetes has no dependencies between Jobs).
pub fn k8s(spec: &SweepSpec, plan: &Plan, job: &K8sJob) -> Result<Written, SubmitError> {
    let tasks = task_count(spec, plan, job.tasks)?;
    let parallelism = job.parallelism.unwrap_or(tasks);
    if parallelism == 0 || job.cpus == 0 {
        return Err(SubmitError::Invalid(
            "--parallelism and --cpus: expected at least 1".into(),
        ));
    }
    if !job.mount_path.starts_with('/') {
        return Err(SubmitError::Invalid(format!(
            "--mount {}: expected an absolute path inside the pods",
            job.mount_path
        )));
    }
    let name = k8s_name(&spec.name);
    let config_map = format!("{name}-sweep");
    let file_name = spec
        .path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .filter(|n| {
            n.chars()
                .all(|c| c.is_ascii_alphanumeric() || "-_.".contains(c))
        })
        .unwrap_or_else(|| format!("{}.toml", job_name(&spec.name)));
    let out = job.out_dir.clone().unwrap_or_else(|| {
        format!(
            "{}/{}",
            job.mount_path.trim_end_matches('/'),
            job_name(&spec.name)
        )
    });
    let ns = job.namespace.as_deref();
    let exe = sh_quote(&job.drivesweep);
    let out_q = sh_quote(&out);
    let sweep_q = sh_quote(&format!("/sweep/{file_name}"));
    // JOB_COMPLETION_INDEX (0-based, set by Kubernetes in Indexed mode)
    // picks the shard; exit 1 (complete, some runs failed) is a result,
    // not a pod failure to retry.
    let run_script = format!(
        "{exe} run {sweep_q} --out {out_q} --shards {tasks} --resume --threads {cpus}; \
         s=$?; if [ $s -eq 1 ]; then exit 0; fi; exit $s",
        cpus = job.cpus
    );
    let merge_script =
        format!("{exe} merge {out_q}; s=$?; if [ $s -eq 1 ]; then exit 0; fi; exit $s");
    let version = env!("CARGO_PKG_VERSION");
    let job_yaml = format!(
        r#"# Written by `drivesweep submit k8s` (drivesweep {version}) for sweep {sweep_name}:
# {runs} runs as an Indexed Job of {tasks} completions; index K runs shard K+1/{tasks}
# into {out} on the claim {pvc} (ReadWriteMany).
apiVersion: v1
kind: ConfigMap
{cm_meta}data:
  {file_key}: {text}
---
apiVersion: batch/v1
kind: Job
{job_meta}spec:
  completionMode: Indexed
  completions: {tasks}
  parallelism: {parallelism}
  backoffLimit: {backoff}
{pod}"#,
        sweep_name = spec.name,
        runs = plan.len(),
        pvc = job.pvc,
        cm_meta = metadata(&config_map, ns, &spec.name),
        file_key = y(&file_name),
        text = y(&spec.text),
        job_meta = metadata(&name, ns, &spec.name),
        // A few retries per index: a pod lost with its node resumes.
        backoff = 3 * tasks,
        pod = pod_spec(job, &config_map, &run_script, job.cpus),
    );
    let merge_name = format!("{name}-merge");
    let merge_yaml = format!(
        r#"# Written by `drivesweep submit k8s`: builds the final tables of sweep {sweep_name}
# in {out}. Apply it once job/{name} is complete.
apiVersion: batch/v1
kind: Job
{meta}spec:
  completions: 1
  backoffLimit: 2
{pod}"#,
        sweep_name = spec.name,
        meta = metadata(&merge_name, ns, &spec.name),
        pod = pod_spec(job, &config_map, &merge_script, 1),
    );
    fs::create_dir_all(&job.manifest_dir).map_err(|e| io(&job.manifest_dir, e))?;
    let job_path = absolute(&job.manifest_dir.join("job.yaml"))?;
    let merge_path = absolute(&job.manifest_dir.join("merge.yaml"))?;
    write_file(&job_path, &job_yaml, false)?;
    write_file(&merge_path, &merge_yaml, false)?;
    let ns_flag = ns
        .map(|n| format!(" -n {}", sh_quote(n)))
        .unwrap_or_default();
    Ok(Written {
        files: vec![
            (
                job_path.clone(),
                format!(
                    "ConfigMap {config_map} (the sweep file) and Indexed Job {name} of {tasks} completions, {parallelism} at once"
                ),
            ),
            (
                merge_path.clone(),
                format!("Job {merge_name}: drivesweep merge {out}"),
            ),
        ],
        submit: vec![
            "kubectl".into(),
            "apply".into(),
            "-f".into(),
            path_text(&job_path)?,
        ],
        notes: vec![
            format!(
                "then merge: kubectl{ns_flag} wait --for=condition=complete --timeout=-1s job/{name} && kubectl apply -f {}",
                sh_quote(&path_text(&merge_path)?)
            ),
            format!(
                "a failed index K is retried by the Job; after the Job failed, delete it and apply {} again (finished parts are kept)",
                sh_quote(&path_text(&job_path)?)
            ),
        ],
    })
}

/// Whether `program` is on PATH.
fn on_path(program: &str) -> bool {
    std::env::var_os("PATH").is_some_and(|paths| {
        std::env::split_paths(&paths).any(|dir| {
            let p = dir.join(program);
            p.is_file()
                && fs::metadata(&p).is_ok_and(|m| {
                    use std::os::unix::fs::PermissionsExt;
                    m.permissions().mode() & 0o111 != 0
                })
        })
    })
}

/// Run the submit command of `written` (its output goes to the terminal).
/// `tool` is the scheduler's client the command needs (`sbatch`, `kubectl`).
pub fn submit(written: &Written, tool: &str) -> Result<(), SubmitError> {
    let command = written.submit.join(" ");
    if !on_path(tool) {
        return Err(SubmitError::Command(format!(
            "{tool} not found on PATH: run this where the cluster's tools are, or submit later with: {command}"
        )));
    }
    let status = Command::new(&written.submit[0])
        .args(&written.submit[1..])
        .status()
        .map_err(|e| SubmitError::Command(format!("{command}: {e}")))?;
    if !status.success() {
        return Err(SubmitError::Command(format!(
            "{command}: failed ({status}); the files are written, fix the cause and run it again"
        )));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn spec(text: &str) -> (SweepSpec, Plan) {
        let spec = SweepSpec::parse(Path::new("/x/demo sweep.toml"), text).unwrap();
        let plan = Plan::new(&spec).unwrap();
        (spec, plan)
    }

    const SWEEP: &str = "name = \"demo\"\nduration_s = 2\n[grid]\nengine_torque_nm = { start = 10, stop = 200, step = 10 }\ngear = [1, 2, 3, 4, 5]\n[output]\nchunk_runs = 16\n";

    #[test]
    fn slurm_scripts_run_one_shard_per_task_and_merge_after() {
        let dir = tempfile::tempdir().unwrap();
        let (spec, plan) = spec(SWEEP);
        let job = SlurmJob {
            tasks: Some(4),
            out_dir: dir.path().join("out"),
            script_dir: None,
            cpus_per_task: 2,
            drivesweep: PathBuf::from("/opt/drive sweep/bin/drivesweep"),
            sbatch_options: vec!["--partition".into(), "short".into(), "--time=10".into()],
        };
        let w = slurm(&spec, &plan, &job).unwrap();
        let scripts = dir.path().join("out/slurm");
        assert!(scripts.join("logs").is_dir());
        assert_eq!(
            fs::read_to_string(scripts.join("demo sweep.toml")).unwrap(),
            SWEEP
        );
        let array = fs::read_to_string(scripts.join("demo.array.sbatch")).unwrap();
        for want in [
            "#SBATCH --array=0-3\n",
            "#SBATCH --cpus-per-task=2\n",
            "#SBATCH --partition short\n",
            "#SBATCH --time=10\n",
            "shard=$((SLURM_ARRAY_TASK_ID + 1))\n",
            "'/opt/drive sweep/bin/drivesweep' run ",
            "--shard \"$shard/4\" --resume",
        ] {
            assert!(array.contains(want), "{want:?} not in\n{array}");
        }
        let merge = fs::read_to_string(scripts.join("demo.merge.sbatch")).unwrap();
        assert!(merge.contains(" merge "), "{merge}");
        let submit = fs::read_to_string(scripts.join("submit.sh")).unwrap();
        assert!(
            submit.contains("--dependency=afterok:\"$array_job\""),
            "{submit}"
        );
        assert_eq!(w.submit[0], "sh");
        assert_eq!(w.files.len(), 4);
    }

    #[test]
    fn task_counts_are_checked_against_the_parts() {
        let dir = tempfile::tempdir().unwrap();
        let (spec, plan) = spec(SWEEP);
        // 100 runs in parts of 16: 7 parts.
        let mut job = SlurmJob {
            tasks: Some(8),
            out_dir: dir.path().to_path_buf(),
            script_dir: None,
            cpus_per_task: 1,
            drivesweep: PathBuf::from("drivesweep"),
            sbatch_options: vec![],
        };
        let e = slurm(&spec, &plan, &job).unwrap_err().to_string();
        assert!(e.contains("at most 7 tasks"), "{e}");
        job.tasks = None;
        slurm(&spec, &plan, &job).unwrap();
        let array = fs::read_to_string(dir.path().join("slurm/demo.array.sbatch")).unwrap();
        assert!(array.contains("--array=0-6\n"), "{array}");
        job.sbatch_options = vec!["--array=1-3".into()];
        let e = slurm(&spec, &plan, &job).unwrap_err().to_string();
        assert!(e.contains("sets --array itself"), "{e}");
        job.sbatch_options = vec!["short".into()];
        assert!(slurm(&spec, &plan, &job).is_err());
    }

    #[test]
    fn k8s_manifest_is_an_indexed_job_with_the_sweep_in_a_config_map() {
        let dir = tempfile::tempdir().unwrap();
        let (spec, plan) = spec(SWEEP);
        let job = K8sJob {
            tasks: Some(5),
            parallelism: Some(2),
            image: "registry.example/drivesweep:0.1".into(),
            drivesweep: "drivesweep".into(),
            pvc: "sweeps".into(),
            mount_path: "/results".into(),
            out_dir: None,
            cpus: 4,
            memory: Some("2Gi".into()),
            namespace: Some("sim".into()),
            manifest_dir: dir.path().to_path_buf(),
        };
        let w = k8s(&spec, &plan, &job).unwrap();
        let text = fs::read_to_string(dir.path().join("job.yaml")).unwrap();
        for want in [
            "completionMode: Indexed\n",
            "completions: 5\n",
            "parallelism: 2\n",
            "name: \"drivesweep-demo\"\n",
            "namespace: \"sim\"\n",
            "--shards 5 --resume --threads 4",
            "/results/demo",
            "claimName: \"sweeps\"",
            "memory: \"2Gi\"",
            "  \"demo.toml\": ",
        ] {
            assert!(text.contains(want), "{want:?} not in\n{text}");
        }
        // The sweep's text survives the quoting.
        let line = text
            .lines()
            .find(|l| l.starts_with("  \"demo.toml\": "))
            .unwrap();
        let value: String =
            serde_json::from_str(line.split_once(": ").unwrap().1).expect("a JSON string");
        assert_eq!(value, SWEEP);
        let merge = fs::read_to_string(dir.path().join("merge.yaml")).unwrap();
        assert!(merge.contains("drivesweep merge /results/demo"), "{merge}");
        assert_eq!(w.submit[..3], ["kubectl", "apply", "-f"]);
    }

    #[test]
    fn quoting_survives_the_shell() {
        for word in ["plain", "with space", "it's", "$HOME", "a\"b", ""] {
            let out = Command::new("sh")
                .arg("-c")
                .arg(format!("printf %s {}", sh_quote(word)))
                .output()
                .unwrap();
            assert_eq!(String::from_utf8(out.stdout).unwrap(), word);
        }
    }
}
