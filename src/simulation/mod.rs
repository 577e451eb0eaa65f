//! One pull-away run: the closed forms (speed limit, linearised modes, FRF
//! peak) and the integration, turned into one row of figures.
//!
//! [`simulate`] runs one spec; [`simulate_many`] runs a slice of specs with
//! eight runs side by side in SIMD lanes where the CPU has them. Each lane
//! keeps its own time, step size and regions, so a run's figures do not
//! depend on which runs shared its lanes: both give the same bits.

mod driver;

use std::fmt;

use crate::lanes::Lanes;
use crate::metrics::Figures;
use crate::model::Driveline;
use crate::model::frf_peak::axle_gain_peaks;
use crate::model::linear::{LinearModel, ModeInfo};
use crate::model::modes::main_modes;
use crate::model::steady::{rev_limited_speed_mps, speed_limit_mps};
use crate::params::Params;
use crate::solver::SolverOptions;

pub use driver::TraceSample;

/// One run to do: parameters and duration.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RunSpec {
    /// Model parameters (valid, see [`Params::validate`]).
    pub params: Params,
    /// Simulated time T, s.
    pub duration_s: f64,
}

impl RunSpec {
    /// The paper's defaults over the default duration.
    pub fn paper_default() -> Self {
        Self {
            params: Params::default(),
            duration_s: crate::params::DEFAULT_DURATION_S,
        }
    }
}

/// How a run ended.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum RunStatus {
    /// Integrated to the end.
    Ok,
    /// The state went non-finite and smaller steps did not help.
    NonFinite {
        /// Time of the last good state, s.
        t_s: f64,
    },
    /// The step size fell below the solver's minimum.
    StepSizeUnderflow {
        /// Time reached, s.
        t_s: f64,
    },
    /// More steps than the solver's limit.
    StepLimit {
        /// Time reached, s.
        t_s: f64,
        /// Steps taken.
        steps: u64,
    },
}

impl RunStatus {
    /// The text of [`RunStatus::Ok`] in the runs table's `status` column.
    pub const OK_TEXT: &'static str = "ok";

    /// Whether the run succeeded.
    pub fn is_ok(&self) -> bool {
        matches!(self, RunStatus::Ok)
    }

    /// The status as text: [`RunStatus::OK_TEXT`] without formatting,
    /// since nearly every run has it.
    pub fn text(&self) -> std::borrow::Cow<'static, str> {
        match self {
            RunStatus::Ok => Self::OK_TEXT.into(),
            failed => failed.to_string().into(),
        }
    }
}

impl fmt::Display for RunStatus {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            RunStatus::Ok => f.write_str(Self::OK_TEXT),
            RunStatus::NonFinite { t_s } => write!(f, "non-finite state at t={t_s:.6} s"),
            RunStatus::StepSizeUnderflow { t_s } => {
                write!(f, "step-size underflow at t={t_s:.6} s")
            }
            RunStatus::StepLimit { t_s, steps } => {
                write!(f, "step limit of {steps} steps reached at t={t_s:.6} s")
            }
        }
    }
}

/// The result of one run.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RunOutcome {
    /// Every figure of METRICS.md; all NaN when the run failed.
    pub figures: Figures,
    /// How the run ended.
    pub status: RunStatus,
    /// Integrator steps accepted.
    pub steps: u64,
}

/// The closed-form figures of a run, computed before integrating.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Analysis {
    /// Speed limit, m/s.
    pub speed_limit_mps: f64,
    /// Speed limit capped by the engine speed limit, m/s.
    pub rev_limited_speed_mps: f64,
    /// The main (shuffle) mode, if any.
    pub main_mode: Option<ModeInfo>,
    /// Frequency and gain of the axle-deflection FRF peak.
    pub frf_peak: (f64, f64),
}

impl Analysis {
    /// Analyse a driveline.
    pub fn new(d: &Driveline) -> Self {
        Self::many::<f64>(std::slice::from_ref(d))[0]
    }

    /// Analyse many drivelines, `L::WIDTH` frequency-response searches at a
    /// time; each result is the same bits as [`Analysis::new`]'s.
    pub fn many<L: Lanes>(drivelines: &[Driveline]) -> Vec<Self> {
        let models: Vec<LinearModel> = drivelines.iter().map(LinearModel::new).collect();
        let peaks = axle_gain_peaks::<L>(&models);
        let modes = main_modes::<L>(&models);
        drivelines
            .iter()
            .zip(modes)
            .zip(peaks)
            .map(|((d, main_mode), frf_peak)| Self {
                speed_limit_mps: speed_limit_mps(d),
                rev_limited_speed_mps: rev_limited_speed_mps(d),
                main_mode,
                frf_peak,
            })
            .collect()
    }

    /// T1, the main mode's period; 1 s where there is no main mode.
    pub fn period_s(&self) -> f64 {
        self.main_mode.map_or(1.0, |m| 1.0 / m.damped_hz)
    }
}

/// Simulate one run.
pub fn simulate(spec: &RunSpec, options: &SolverOptions) -> RunOutcome {
    let mut out = [placeholder()];
    driver::integrate::<f64, _>(
        std::slice::from_ref(spec),
        options,
        &mut out,
        &mut driver::NoTrace,
    );
    out[0]
}

/// Simulate one run and sample its time series every `sample_dt_s`
/// (from the dense output, so the samples are as exact as the steps).
pub fn simulate_traced(
    spec: &RunSpec,
    options: &SolverOptions,
    sample_dt_s: f64,
) -> (RunOutcome, Vec<TraceSample>) {
    let mut out = [placeholder()];
    let mut trace = driver::Trace::new(sample_dt_s);
    driver::integrate::<f64, _>(std::slice::from_ref(spec), options, &mut out, &mut trace);
    (out[0], trace.into_samples())
}

/// Simulate every spec, writing `out[i]` for `specs[i]`. Uses SIMD
/// lanes; the figures are bit for bit those of [`simulate`].
pub fn simulate_many(specs: &[RunSpec], options: &SolverOptions, out: &mut [RunOutcome]) {
    assert_eq!(specs.len(), out.len(), "one outcome per spec");
    driver::integrate_lanes(specs, options, out);
}

fn placeholder() -> RunOutcome {
    RunOutcome {
        figures: Figures::nan(),
        status: RunStatus::Ok,
        steps: 0,
    }
}

/// An outcome slot to fill, for callers that allocate output buffers.
pub fn empty_outcome() -> RunOutcome {
    placeholder()
}
