//! The command line: clap definitions and the translation of flags into
//! library calls. No logic of its own.
//!
//! Exit status: 0 success; 1 finished, but runs failed (or, for `report`,
//! figures changed beyond the threshold); 2 bad input or an error.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::{Context, Result, bail};
use clap::{Args, Parser, Subcommand, ValueEnum};

use crate::model::Driveline;
use crate::model::linear::{FRF_MAX_HZ, FRF_MIN_HZ, LinearModel};
use crate::output::{parquet, text};
use crate::params::{self, check_duration};
use crate::progress::ProgressMode;
use crate::report::{self, plot};
use crate::simulation::{RunSpec, simulate, simulate_traced};
use crate::solver::SolverOptions;
use crate::sweep::exec::{RunOptions, run_sweep};
use crate::sweep::file::{SweepSpec, TraceSelection};
use crate::sweep::merge::{MergeOptions, merge};
use crate::sweep::plan::Plan;
use crate::sweep::shard::Shard;
use crate::sweep::submit;

/// drivesweep: design-space sweeps of a vehicle driveline pull-away
/// (Güçlü & Yağız 2000).
#[derive(Debug, Parser)]
#[command(name = "drivesweep", version, about, long_about = None)]
#[command(
    after_help = "Exit status: 0 success; 1 finished but runs failed (report: figures changed); 2 bad input or error."
)]
pub struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Simulate one pull-away run and print every figure of METRICS.md.
    Simulate(SimulateArgs),
    /// Modes and frequency responses of the linearised model (the paper's Fig. 5).
    Frf(FrfArgs),
    /// List every model parameter with its unit, default, range and meaning.
    Params,
    /// Run a sweep file: every run of its plan, in parallel, into Parquet tables.
    Run(RunArgs),
    /// Check a sweep file and print its plan (axes, number of runs, time estimate); runs nothing.
    Plan(PlanArgs),
    /// Check that the shards of one plan are all there, once, and build the final tables.
    Merge(MergeArgs),
    /// Write (and with --submit, submit) a cluster job: one shard per task, then a merge.
    Submit(SubmitArgs),
    /// Draw the paper's figures (and an oscillation map) from a results folder or a file.
    Plot(PlotArgs),
    /// Sensitivity report of a results folder, optionally compared run by run with a baseline.
    Report(ReportArgs),
}

#[derive(Debug, Args)]
struct RunArgs {
    /// The sweep file (TOML).
    file: PathBuf,
    /// Output folder [default: results/<sweep name>].
    #[arg(long, value_name = "DIR")]
    out: Option<PathBuf>,
    /// Worker threads [default: every core].
    #[arg(long, value_name = "N", value_parser = clap::value_parser!(u32).range(1..=4096))]
    threads: Option<u32>,
    /// Finish an interrupted sweep: keep the whole parts on disk, redo the rest.
    #[arg(long, conflicts_with = "force")]
    resume: bool,
    /// Delete earlier results in the output folder (of this shard) and start over.
    #[arg(long)]
    force: bool,
    /// Run the K-th of N disjoint parts of the plan (1 <= K <= N). Without it,
    /// SLURM_ARRAY_TASK_ID/SLURM_ARRAY_TASK_COUNT or JOB_COMPLETION_INDEX
    /// (with --shards) choose the shard.
    #[arg(long, value_name = "K/N")]
    shard: Option<String>,
    /// Number of shards when the index comes from JOB_COMPLETION_INDEX
    /// (Kubernetes Indexed Job) or overrides SLURM_ARRAY_TASK_COUNT.
    #[arg(long, value_name = "N")]
    shards: Option<u64>,
    /// Runs to keep time series of: none, all, or a comma-separated list of
    /// case names and run ids [default: the sweep file's output.traces].
    #[arg(long, value_name = "WHICH")]
    traces: Option<String>,
    /// Trace sampling interval, s [default: the sweep file's output.trace_dt_s].
    #[arg(long, value_name = "S")]
    trace_dt_s: Option<f64>,
    /// No progress output.
    #[arg(long, short)]
    quiet: bool,
}

#[derive(Debug, Args)]
struct PlanArgs {
    /// The sweep file (TOML).
    file: PathBuf,
    /// Threads the time estimate assumes [default: every core].
    #[arg(long, value_name = "N")]
    threads: Option<u32>,
}

#[derive(Debug, Args)]
struct MergeArgs {
    /// Output folders holding the shards (a shared folder, or one per shard).
    #[arg(required = true, value_name = "DIR")]
    dirs: Vec<PathBuf>,
    /// Where to build the final tables [default: the first DIR].
    #[arg(long, value_name = "DIR")]
    out: Option<PathBuf>,
    /// Build the tables even if runs are missing; the manifest marks them partial.
    #[arg(long)]
    allow_partial: bool,
}

#[derive(Debug, Args)]
struct SubmitArgs {
    #[command(subcommand)]
    target: SubmitTarget,
}

#[derive(Debug, Subcommand)]
enum SubmitTarget {
    /// A Slurm job array (task K runs shard K+1 of N) and a merge job that
    /// depends on it (--dependency=afterok).
    Slurm(SlurmArgs),
    /// A Kubernetes Indexed Job (index K runs shard K+1 of N) and a merge Job.
    K8s(K8sArgs),
}

#[derive(Debug, Args)]
struct SlurmArgs {
    /// The sweep file (TOML).
    file: PathBuf,
    /// Array tasks, one shard each [default: 8, or the plan's parts if fewer].
    #[arg(long, value_name = "N")]
    tasks: Option<u64>,
    /// The output folder shared by every task [default: results/<sweep name>].
    #[arg(long, value_name = "DIR")]
    out: Option<PathBuf>,
    /// Where the scripts and logs go [default: <out>/slurm].
    #[arg(long, value_name = "DIR")]
    script_dir: Option<PathBuf>,
    /// CPUs (worker threads) of each task.
    #[arg(long, value_name = "N", default_value_t = 1)]
    cpus_per_task: u32,
    /// The drivesweep binary the tasks run [default: this one].
    #[arg(long, value_name = "PATH")]
    drivesweep: Option<PathBuf>,
    /// Submit the jobs with sbatch now.
    #[arg(long)]
    submit: bool,
    /// Further sbatch options for both jobs, after `--`, e.g.
    /// `-- --partition=short --time=02:00:00`.
    #[arg(last = true, value_name = "SBATCH OPTIONS")]
    sbatch: Vec<String>,
}

#[derive(Debug, Args)]
struct K8sArgs {
    /// The sweep file (TOML).
    file: PathBuf,
    /// Completions (shards) [default: 8, or the plan's parts if fewer].
    #[arg(long, value_name = "N")]
    tasks: Option<u64>,
    /// Pods running at once [default: every index].
    #[arg(long, value_name = "N")]
    parallelism: Option<u64>,
    /// Container image with drivesweep in it.
    #[arg(long, value_name = "IMAGE")]
    image: String,
    /// The drivesweep command inside the image.
    #[arg(long, value_name = "CMD", default_value = "drivesweep")]
    drivesweep: String,
    /// PersistentVolumeClaim (ReadWriteMany) shared by every pod.
    #[arg(long, value_name = "NAME")]
    pvc: String,
    /// Where the claim is mounted in the pods.
    #[arg(long, value_name = "DIR", default_value = "/results")]
    mount: String,
    /// The output folder inside the pods [default: <mount>/<sweep name>].
    #[arg(long, value_name = "DIR")]
    out: Option<String>,
    /// CPUs (worker threads) of each pod.
    #[arg(long, value_name = "N", default_value_t = 1)]
    cpus: u32,
    /// Memory request of each pod, e.g. 2Gi.
    #[arg(long, value_name = "SIZE")]
    memory: Option<String>,
    /// Namespace of the objects [default: kubectl's].
    #[arg(long, value_name = "NS")]
    namespace: Option<String>,
    /// Where the manifests go [default: k8s/<sweep name>].
    #[arg(long, value_name = "DIR")]
    manifest_dir: Option<PathBuf>,
    /// Apply the Job with kubectl now.
    #[arg(long)]
    submit: bool,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
enum FigureArg {
    SpeedPerformance,
    TimeResponse,
    FrequencyResponse,
    OscillationMap,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
enum ImageArg {
    Png,
    Svg,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
enum ReportFormatArg {
    Markdown,
    Json,
}

#[derive(Debug, Args)]
struct PlotArgs {
    /// A results folder of `drivesweep run`, a trace of `drivesweep simulate
    /// --trace` or a frequency response of `drivesweep frf`.
    #[arg(value_name = "RESULTS_DIR|FILE")]
    input: PathBuf,
    /// Figure to draw (repeatable) [default: every figure the input allows].
    #[arg(long = "figure", value_enum, value_name = "NAME")]
    figures: Vec<FigureArg>,
    /// Where the images go [default: RESULTS_DIR/figures, or beside FILE].
    #[arg(long, value_name = "DIR")]
    out: Option<PathBuf>,
    /// Image format.
    #[arg(long, value_enum, default_value_t = ImageArg::Png)]
    format: ImageArg,
    /// The run of time-response and frequency-response, by run id
    /// [default: the first traced run; run 0 for frequency-response].
    #[arg(long = "run", value_name = "ID", conflicts_with = "case")]
    run_id: Option<u64>,
    /// Or the first run of this case.
    #[arg(long, value_name = "NAME")]
    case: Option<String>,
    /// oscillation-map: parameter on the x axis [default: clutch_band_rad_s
    /// if swept, else the first swept parameter].
    #[arg(long, value_name = "PARAM")]
    map_x: Option<String>,
    /// oscillation-map: parameter on the y axis [default:
    /// clutch_stiffness_nm_rad if swept, else the next swept parameter].
    #[arg(long, value_name = "PARAM")]
    map_y: Option<String>,
    /// oscillation-map: the figure shown [default: clutch_defl_swing].
    #[arg(long, value_name = "FIGURE")]
    map_figure: Option<String>,
    /// End of the time axis of the time figures, s [default: 5 s for
    /// time-response, the whole run for speed-performance from a trace].
    #[arg(long, value_name = "S")]
    t_max_s: Option<f64>,
}

#[derive(Debug, Args)]
struct ReportArgs {
    /// The results folder of a sweep.
    #[arg(value_name = "RESULTS_DIR")]
    results: PathBuf,
    /// Compare run by run with this results folder of the same plan; exit
    /// status 1 when a figure changed by more than --max-change.
    #[arg(long, value_name = "DIR")]
    baseline: Option<PathBuf>,
    /// Where report.md, report.json and figures/ go [default: RESULTS_DIR/report].
    #[arg(long, value_name = "DIR")]
    out: Option<PathBuf>,
    /// Largest change of a figure, in percent of its baseline value, that
    /// is no change.
    #[arg(long, value_name = "PCT", default_value_t = 1.0)]
    max_change: f64,
    /// What to print on stdout (both files are always written).
    #[arg(long, value_enum, default_value_t = ReportFormatArg::Markdown)]
    format: ReportFormatArg,
    /// Image format of the figures beside the report.
    #[arg(long, value_enum, default_value_t = ImageArg::Png)]
    figure_format: ImageArg,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
enum Format {
    Table,
    Json,
}

#[derive(Debug, Args)]
struct ParamArgs {
    /// Override a parameter of MODEL.md, e.g. --set engine_torque_nm=80;
    /// gear_ratios takes a comma-separated list. Repeatable.
    #[arg(long = "set", value_name = "NAME=VALUE")]
    set: Vec<String>,
}

#[derive(Debug, Args)]
struct SimulateArgs {
    #[command(flatten)]
    params: ParamArgs,
    /// Simulated time T, s.
    #[arg(long, value_name = "S", default_value_t = params::DEFAULT_DURATION_S)]
    duration_s: f64,
    /// Write the time series (t, the 8 states, the signals) to this Parquet file.
    #[arg(long, value_name = "FILE")]
    trace: Option<PathBuf>,
    /// Sampling interval of the trace, s.
    #[arg(long, value_name = "S", default_value_t = 0.01)]
    trace_dt_s: f64,
    /// Output format on stdout.
    #[arg(long, value_enum, default_value_t = Format::Table)]
    format: Format,
}

#[derive(Debug, Args)]
struct FrfArgs {
    #[command(flatten)]
    params: ParamArgs,
    /// Write the frequency responses to this Parquet file.
    #[arg(long, value_name = "FILE", default_value = "results/frf.parquet")]
    out: PathBuf,
    /// Number of log-spaced frequencies from 0.1 to 50 Hz.
    #[arg(long, value_name = "N", default_value_t = 500, value_parser = clap::value_parser!(u32).range(2..=1_000_000))]
    points: u32,
}

/// Run the command line and map errors to exit status 2.
pub fn main() -> ExitCode {
    let cli = Cli::parse();
    match run(cli) {
        Ok(code) => code,
        Err(e) => {
            for line in format!("{e:#}").lines() {
                eprintln!("error: {line}");
            }
            ExitCode::from(2)
        }
    }
}

fn run(cli: Cli) -> Result<ExitCode> {
    match cli.command {
        Command::Simulate(args) => simulate_cmd(args),
        Command::Frf(args) => frf_cmd(args),
        Command::Params => {
            print!("{}", text::params_table());
            Ok(ExitCode::SUCCESS)
        }
        Command::Run(args) => run_cmd(args),
        Command::Plan(args) => plan_cmd(args),
        Command::Merge(args) => merge_cmd(args),
        Command::Submit(args) => submit_cmd(args),
        Command::Plot(args) => plot_cmd(args),
        Command::Report(args) => report_cmd(args),
    }
}

/// Load a sweep file and its plan, printing its warnings.
fn load_plan(file: &std::path::Path) -> Result<(SweepSpec, Plan)> {
    let spec = SweepSpec::load(file).map_err(|e| anyhow::anyhow!("{e}"))?;
    for w in &spec.warnings {
        eprintln!("warning: {w}");
    }
    let plan = Plan::new(&spec).map_err(|e| anyhow::anyhow!("{e}"))?;
    Ok((spec, plan))
}

fn run_cmd(args: RunArgs) -> Result<ExitCode> {
    let (spec, plan) = load_plan(&args.file)?;
    let shard = match &args.shard {
        Some(text) => Shard::parse(text).map_err(anyhow::Error::msg)?,
        None => Shard::from_env(|k| std::env::var(k).ok(), args.shards)
            .map_err(anyhow::Error::msg)?
            .unwrap_or(Shard::WHOLE),
    };
    let traces = match &args.traces {
        Some(text) => {
            TraceSelection::parse_list(text).map_err(|e| anyhow::anyhow!("--traces {text}: {e}"))?
        }
        None => spec.output.traces.clone(),
    };
    let trace_dt_s = args.trace_dt_s.unwrap_or(spec.output.trace_dt_s);
    if !(trace_dt_s.is_finite() && trace_dt_s > 0.0) {
        bail!("--trace-dt-s: expected a number > 0 s, got {trace_dt_s}");
    }
    let out_dir = args
        .out
        .clone()
        .unwrap_or_else(|| PathBuf::from("results").join(&spec.name));
    let options = RunOptions {
        out_dir: out_dir.clone(),
        threads: args.threads.map(|t| t as usize),
        shard,
        resume: args.resume,
        force: args.force,
        traces,
        trace_dt_s,
        progress: if args.quiet {
            ProgressMode::Quiet
        } else {
            ProgressMode::Auto
        },
        solver: SolverOptions::default(),
    };
    let summary = run_sweep(&spec, &plan, &options)?;
    // With the whole plan, every run in the folder counts (resumed ones too).
    let failed = summary
        .manifest
        .as_ref()
        .map_or(summary.failed_runs, |m| m.runs_failed);
    if !args.quiet {
        let rate = if summary.elapsed_s > 0.0 {
            summary.computed_runs as f64 / summary.elapsed_s
        } else {
            0.0
        };
        let resumed = if summary.resumed_runs > 0 {
            format!(", {} already done", summary.resumed_runs)
        } else {
            String::new()
        };
        let what = if shard == Shard::WHOLE {
            String::new()
        } else {
            format!(" shard {shard}")
        };
        eprintln!(
            "{}{what}: {} runs ({} failed{resumed}) in {:.2} s, {rate:.0} runs/s -> {}",
            spec.name,
            summary.computed_runs,
            summary.failed_runs,
            summary.elapsed_s,
            out_dir.display()
        );
        if shard != Shard::WHOLE {
            eprintln!(
                "when every shard is done: drivesweep merge {}",
                out_dir.display()
            );
        }
    }
    Ok(if failed > 0 {
        ExitCode::from(1)
    } else {
        ExitCode::SUCCESS
    })
}

fn plan_cmd(args: PlanArgs) -> Result<ExitCode> {
    let (spec, plan) = load_plan(&args.file)?;
    let threads = args
        .threads
        .map(|t| t as usize)
        .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()));
    print!("{}", text::plan_summary(&spec, &plan, threads));
    Ok(ExitCode::SUCCESS)
}

fn merge_cmd(args: MergeArgs) -> Result<ExitCode> {
    let out_dir = args.out.clone().unwrap_or_else(|| args.dirs[0].clone());
    let manifest = merge(&MergeOptions {
        inputs: args.dirs.clone(),
        out_dir: out_dir.clone(),
        allow_partial: args.allow_partial,
    })?;
    let partial = if manifest.partial {
        format!(
            " (PARTIAL: {} runs missing)",
            manifest
                .missing_runs
                .iter()
                .map(|r| r[1] - r[0])
                .sum::<u64>()
        )
    } else {
        String::new()
    };
    eprintln!(
        "{}: {} of {} runs from {} shard(s), {} failed{partial} -> {}",
        manifest.sweep.name,
        manifest.runs_present,
        manifest.plan_runs,
        manifest.shards.len(),
        manifest.runs_failed,
        out_dir.display()
    );
    Ok(if manifest.runs_failed > 0 {
        ExitCode::from(1)
    } else {
        ExitCode::SUCCESS
    })
}

fn submit_cmd(args: SubmitArgs) -> Result<ExitCode> {
    let (written, tool, now) = match args.target {
        SubmitTarget::Slurm(a) => {
            let (spec, plan) = load_plan(&a.file)?;
            let drivesweep = match a.drivesweep {
                Some(p) => p,
                None => std::env::current_exe().context("cannot tell this binary's path")?,
            };
            let job = submit::SlurmJob {
                tasks: a.tasks,
                out_dir: a
                    .out
                    .unwrap_or_else(|| PathBuf::from("results").join(&spec.name)),
                script_dir: a.script_dir,
                cpus_per_task: a.cpus_per_task,
                drivesweep,
                sbatch_options: a.sbatch,
            };
            (submit::slurm(&spec, &plan, &job)?, "sbatch", a.submit)
        }
        SubmitTarget::K8s(a) => {
            let (spec, plan) = load_plan(&a.file)?;
            let job = submit::K8sJob {
                tasks: a.tasks,
                parallelism: a.parallelism,
                image: a.image,
                drivesweep: a.drivesweep,
                pvc: a.pvc,
                mount_path: a.mount,
                out_dir: a.out,
                cpus: a.cpus,
                memory: a.memory,
                namespace: a.namespace,
                manifest_dir: a
                    .manifest_dir
                    .unwrap_or_else(|| PathBuf::from("k8s").join(&spec.name)),
            };
            (submit::k8s(&spec, &plan, &job)?, "kubectl", a.submit)
        }
    };
    for (path, what) in &written.files {
        println!("wrote {}: {what}", path.display());
    }
    let command: Vec<String> = written.submit.iter().map(|w| submit::sh_quote(w)).collect();
    println!("submit with: {}", command.join(" "));
    for note in &written.notes {
        println!("{note}");
    }
    if now {
        submit::submit(&written, tool)?;
    }
    Ok(ExitCode::SUCCESS)
}

fn image_format(arg: ImageArg) -> plot::ImageFormat {
    match arg {
        ImageArg::Png => plot::ImageFormat::Png,
        ImageArg::Svg => plot::ImageFormat::Svg,
    }
}

fn plot_cmd(args: PlotArgs) -> Result<ExitCode> {
    let out_dir = match &args.out {
        Some(dir) => dir.clone(),
        None if args.input.is_dir() => args.input.join("figures"),
        None => args
            .input
            .parent()
            .map_or_else(|| PathBuf::from("."), PathBuf::from),
    };
    let options = plot::PlotOptions {
        out_dir,
        format: image_format(args.format),
        figures: args
            .figures
            .iter()
            .map(|f| match f {
                FigureArg::SpeedPerformance => plot::FigureName::SpeedPerformance,
                FigureArg::TimeResponse => plot::FigureName::TimeResponse,
                FigureArg::FrequencyResponse => plot::FigureName::FrequencyResponse,
                FigureArg::OscillationMap => plot::FigureName::OscillationMap,
            })
            .collect(),
        run_id: args.run_id,
        case: args.case,
        map_x: args.map_x,
        map_y: args.map_y,
        map_figure: args.map_figure,
        t_max_s: args.t_max_s,
    };
    let outcome = plot::plot(&args.input, &options)?;
    for (figure, path) in &outcome.written {
        println!("wrote {}: {}", path.display(), figure.name());
    }
    for (figure, why) in &outcome.skipped {
        eprintln!("skipped {}: {why}", figure.name());
    }
    if outcome.written.is_empty() {
        bail!("{}: no figure could be drawn", args.input.display());
    }
    Ok(ExitCode::SUCCESS)
}

fn report_cmd(args: ReportArgs) -> Result<ExitCode> {
    let options = report::ReportOptions {
        out_dir: args
            .out
            .clone()
            .unwrap_or_else(|| args.results.join("report")),
        results: args.results,
        baseline: args.baseline,
        max_change: args.max_change / 100.0,
        figure_format: image_format(args.figure_format),
    };
    let outcome = report::report(&options)?;
    match args.format {
        ReportFormatArg::Markdown => print!("{}", outcome.markdown),
        ReportFormatArg::Json => println!("{}", outcome.json),
    }
    eprintln!(
        "wrote {} and {}",
        outcome.markdown_path.display(),
        outcome.json_path.display()
    );
    Ok(if outcome.changed() {
        let names: Vec<&str> = outcome
            .report
            .comparison
            .iter()
            .flat_map(|c| c.changed.iter().map(|f| f.figure.as_str()))
            .collect();
        eprintln!(
            "changed beyond {} %: {}",
            args.max_change,
            if names.is_empty() {
                "run statuses or run sets".to_string()
            } else {
                names.join(", ")
            }
        );
        ExitCode::from(1)
    } else {
        ExitCode::SUCCESS
    })
}

fn parse_params(args: &ParamArgs) -> Result<params::Params> {
    params::from_assignments(&args.set).map_err(|errors| anyhow::anyhow!(errors.join("\n")))
}

fn simulate_cmd(args: SimulateArgs) -> Result<ExitCode> {
    let params = parse_params(&args.params)?;
    check_duration(args.duration_s).map_err(|e| anyhow::anyhow!("--duration-s: {e}"))?;
    if !(args.trace_dt_s.is_finite() && args.trace_dt_s > 0.0) {
        bail!(
            "--trace-dt-s: expected a number > 0 s, got {}",
            args.trace_dt_s
        );
    }
    let spec = RunSpec {
        params,
        duration_s: args.duration_s,
    };
    let options = SolverOptions::default();
    let outcome = match &args.trace {
        Some(path) => {
            let (outcome, samples) = simulate_traced(&spec, &options, args.trace_dt_s);
            ensure_parent(path)?;
            parquet::write_frame(path, parquet::trace_frame(&samples), &[])?;
            eprintln!("wrote {} ({} samples)", path.display(), samples.len());
            outcome
        }
        None => simulate(&spec, &options),
    };
    match args.format {
        Format::Json => println!("{}", text::outcome_json(0, &outcome)),
        Format::Table => print!("{}", text::outcome_table(&outcome)),
    }
    Ok(if outcome.status.is_ok() {
        ExitCode::SUCCESS
    } else {
        ExitCode::from(1)
    })
}

fn frf_cmd(args: FrfArgs) -> Result<ExitCode> {
    let params = parse_params(&args.params)?;
    let model = LinearModel::new(&Driveline::new(&params));
    // The table lists the QR iteration's spectrum, so its main mode is
    // marked from the same eigenvalues (the sweeps' figures come from the
    // characteristic polynomial's roots, equal to some 10⁻¹⁴).
    let main = model.main_mode_by_qr();
    print!("{}", text::modes_table(&model.modes(), main.as_ref()));
    let (hz, gain) = model.axle_gain_peak();
    println!(
        "\naxle deflection FRF peak: {} Hz, {} rad/(N·m) (drag linearised at v* = {} m/s)",
        text::format_value(hz),
        text::format_value(gain),
        text::format_value(model.v_star_mps)
    );
    let freqs = parquet::log_frequencies(FRF_MIN_HZ, FRF_MAX_HZ, args.points as usize);
    ensure_parent(&args.out)?;
    parquet::write_frame(&args.out, parquet::frf_frame(&model, &freqs), &[])?;
    eprintln!("wrote {} ({} frequencies)", args.out.display(), freqs.len());
    Ok(ExitCode::SUCCESS)
}

fn ensure_parent(path: &std::path::Path) -> Result<()> {
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::CommandFactory;

    #[test]
    fn cli_definition_is_consistent() {
        Cli::command().debug_assert();
    }
}
