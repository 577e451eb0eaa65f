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
use crate::simulation::{RunSpec, simulate, simulate_traced};
use crate::solver::SolverOptions;

/// drivesweep: design-space sweeps of a vehicle driveline pull-away
/// (Güçlü & Yağız 2000).
#[derive(Debug, Parser)]
#[command(name = "drivesweep", version, about, long_about = None)]
#[command(after_help = "Exit status: 0 success; 1 finished but runs failed (report: figures changed); 2 bad input or error.")]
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
    }
}

fn parse_params(args: &ParamArgs) -> Result<params::Params> {
    params::from_assignments(&args.set).map_err(|errors| anyhow::anyhow!(errors.join("\n")))
}

fn simulate_cmd(args: SimulateArgs) -> Result<ExitCode> {
    let params = parse_params(&args.params)?;
    check_duration(args.duration_s).map_err(|e| anyhow::anyhow!("--duration-s: {e}"))?;
    if !(args.trace_dt_s.is_finite() && args.trace_dt_s > 0.0) {
        bail!("--trace-dt-s: expected a number > 0 s, got {}", args.trace_dt_s);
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
    Ok(if outcome.status.is_ok() { ExitCode::SUCCESS } else { ExitCode::from(1) })
}

fn frf_cmd(args: FrfArgs) -> Result<ExitCode> {
    let params = parse_params(&args.params)?;
    let model = LinearModel::new(&Driveline::new(&params));
    let main = model.main_mode();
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
