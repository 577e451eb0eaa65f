//! The integration loop, generic over the lane width.
//!
//! Every lane holds one run with its own time, step size and regions
//! (clutch band, rolling resistance). One pass of the loop attempts one
//! Rodas5P step in every lane at once; then each lane decides for itself:
//! reject and shrink, stop short at a region boundary, or accept, take the
//! step into its figures and propose the next step. A lane whose run ends
//! takes the next run of the slice, so lanes never idle while work is left.
//! Most accepted steps change no region and move no figure in a way that
//! needs a search; those are taken for all lanes at once by the vector fast
//! path ([`fast`]), and only the other lanes are looked at one by one.
//!
//! Region boundaries (|Δω| = a, |v| = v_eps) are located on the dense
//! output and stepped onto exactly; each step then integrates a smooth
//! right-hand side, which keeps the method's order across the kinks and
//! gives the slip time from the crossings themselves.

use crate::lanes::{F64x4, F64x8, Lanes, copy_in_halves, keep_loop_scalar};
use crate::metrics::{Accumulator, Figures, SignalScreen};
use crate::model::clutch::BandRegion;
use crate::model::resistance::{ROLL_SPEED_EPS_MPS, RollRegion};
use crate::model::state::{CLUTCH_ENERGY, LEN, V};
use crate::model::{Coeffs, Driveline, Jets, Mode, WFactor};
use crate::solver::hermite::{JetScale, Quintic, jet_bounds, jet_screen, refine_root};
use crate::solver::{RosenbrockSystem, SolverOptions, error_norm, rodas5p};

use super::{Analysis, RunOutcome, RunSpec, RunStatus};

mod fast;

use fast::FastLanes;

impl<L: Lanes> RosenbrockSystem<L, LEN> for Coeffs<L> {
    type Factor = WFactor<L>;
    #[inline(always)]
    fn rhs(&self, y: &[L; LEN], dy: &mut [L; LEN]) {
        Coeffs::rhs(self, y, dy)
    }
    #[inline(always)]
    fn factor(&self, y: &[L; LEN], hg: L) -> WFactor<L> {
        Coeffs::factor(self, y, hg)
    }
    #[inline(always)]
    fn solve(&self, w: &WFactor<L>, r: &[L; LEN], k: &mut [L; LEN]) {
        Coeffs::solve(self, w, r, k)
    }
}

/// Scale of each state for the absolute tolerance: rad, rad/s, m/s, J.
const ATOL_SCALE: [f64; LEN] = [1e-2, 1.0, 1e-2, 1.0, 1e-2, 0.1, 1e-2, 1e-2];

/// A step that would end within this fraction of its length before a region
/// boundary is taken as landing on it.
const LANDING_SLACK: f64 = 1e-6;
/// Attempts at landing on one boundary before the step is taken as it is.
const MAX_RETARGETS: u32 = 12;
/// Sub-intervals of a step scanned for region exits.
const EXIT_SCAN: usize = 8;

/// Receives every accepted step of a run (for traces).
pub(crate) trait Observer {
    /// Whether [`Observer::step`] wants to be called at all.
    const ACTIVE: bool;
    /// An accepted step from `t0` of length `h`: states, derivatives and
    /// second derivatives at both ends, signal jets at both ends.
    #[allow(clippy::too_many_arguments)]
    fn step(
        &mut self,
        d: &Driveline,
        t0: f64,
        h: f64,
        a: &[[f64; LEN]; 3],
        b: &[[f64; LEN]; 3],
        ja: &Jets<f64>,
        jb: &Jets<f64>,
    );
}

/// No observer.
pub(crate) struct NoTrace;

impl Observer for NoTrace {
    const ACTIVE: bool = false;
    fn step(
        &mut self,
        _: &Driveline,
        _: f64,
        _: f64,
        _: &[[f64; LEN]; 3],
        _: &[[f64; LEN]; 3],
        _: &Jets<f64>,
        _: &Jets<f64>,
    ) {
    }
}

/// One sample of a run's time series.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TraceSample {
    /// Time, s.
    pub t_s: f64,
    /// MODEL.md's state `[θm, ωm, θs, ωs, θt, ωt, x, v]`.
    pub state: [f64; 8],
    /// θm − θs, rad.
    pub clutch_defl: f64,
    /// θs/N − θt, rad.
    pub axle_defl: f64,
    /// ωm − N·v/r, rad/s.
    pub engine_osc: f64,
    /// v̇, m/s².
    pub accel: f64,
}

/// Samples the dense output on a fixed grid.
pub(crate) struct Trace {
    dt_s: f64,
    next: u64,
    /// Vehicle position at the start of the next step, m: the integral of
    /// each step's dense output of v (x is not a state, see
    /// [`crate::model`]).
    x_m: f64,
    samples: Vec<TraceSample>,
}

impl Trace {
    pub(crate) fn new(dt_s: f64) -> Self {
        Self {
            dt_s,
            next: 0,
            x_m: 0.0,
            samples: Vec::new(),
        }
    }

    pub(crate) fn into_samples(self) -> Vec<TraceSample> {
        self.samples
    }
}

impl Observer for Trace {
    const ACTIVE: bool = true;
    fn step(
        &mut self,
        d: &Driveline,
        t0: f64,
        h: f64,
        a: &[[f64; LEN]; 3],
        b: &[[f64; LEN]; 3],
        ja: &Jets<f64>,
        jb: &Jets<f64>,
    ) {
        let t1 = t0 + h;
        let q: [Quintic; LEN] = std::array::from_fn(|i| {
            Quintic::from_jets([a[0][i], a[1][i], a[2][i]], [b[0][i], b[1][i], b[2][i]], h)
        });
        let accel = Quintic::from_jets(ja.accel, jb.accel, h);
        let osc = Quintic::from_jets(ja.engine_osc, jb.engine_osc, h);
        loop {
            let t = self.next as f64 * self.dt_s;
            // The first sample is t = 0; later ones fall in (t0, t1].
            if t > t1 * (1.0 + 1e-12) || (t <= t0 && self.next > 0) {
                break;
            }
            let theta = ((t - t0) / h).clamp(0.0, 1.0);
            let y: [f64; LEN] = std::array::from_fn(|i| q[i].eval(theta));
            self.samples.push(TraceSample {
                t_s: t,
                state: d.model_state(&y, self.x_m + h * q[V].integral(theta)),
                clutch_defl: y[crate::model::state::CLUTCH_DEFL],
                axle_defl: y[crate::model::state::AXLE_DEFL],
                engine_osc: osc.eval(theta),
                accel: accel.eval(theta),
            });
            self.next += 1;
        }
        self.x_m += h * q[V].integral(1.0);
    }
}

/// The per-lane, scalar part of a run in progress.
#[derive(Clone, Copy)]
struct LaneRun {
    job: usize,
    driveline: Driveline,
    analysis: Analysis,
    t: f64,
    h: f64,
    t_end: f64,
    mode: Mode,
    landing: Option<Mode>,
    retargets: u32,
    after_reject: bool,
    steps: u64,
    attempts: u64,
    acc: Accumulator,
}

/// The vector part: states, derivatives, signal jets, constants, one lane
/// per run.
struct LaneState<L> {
    y: [L; LEN],
    f: [L; LEN],
    ypp: [L; LEN],
    jets: Jets<L>,
    coeffs: Coeffs<L>,
    atol: [L; LEN],
}

fn lane_of<L: Lanes>(v: &[L; LEN], i: usize) -> [f64; LEN] {
    std::array::from_fn(|k| v[k].lane(i))
}

fn set_lane_of<L: Lanes>(v: &mut [L; LEN], i: usize, x: &[f64; LEN]) {
    for k in 0..LEN {
        v[k].set_lane(i, x[k]);
    }
}

/// Derivative, second derivative and jets of one lane's state in `mode`.
/// Inlined, as [`switch_mode`] is, into the caller's target features: its
/// fused multiply-adds are calls to `fma` without them.
#[inline(always)]
fn derivatives(d: &Driveline, mode: Mode, y: &[f64; LEN]) -> ([f64; LEN], [f64; LEN], Jets<f64>) {
    let c = Coeffs::<f64>::new(d, mode);
    let mut f = [0.0; LEN];
    let mut ypp = [0.0; LEN];
    c.rhs(y, &mut f);
    c.jac_vec(y, &f, &mut ypp);
    let jets = c.jets(y, &f, &ypp);
    (f, ypp, jets)
}

/// Run every spec in SIMD lanes: eight with AVX-512 (one register), four
/// with AVX2 (one register; at eight, two registers per value doubled the
/// spills of the stage arrays), eight in portable code otherwise. The
/// results are the same bits on every path and at every width: each lane
/// does exactly a scalar run's operations.
pub(crate) fn integrate_lanes(specs: &[RunSpec], options: &SolverOptions, out: &mut [RunOutcome]) {
    #[cfg(target_arch = "x86_64")]
    {
        if std::arch::is_x86_feature_detected!("avx512f") {
            // SAFETY: the CPU has AVX-512F, checked just above.
            unsafe { integrate_avx512::<F64x8>(specs, options, out) };
            return;
        }
        if std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma")
        {
            // SAFETY: the CPU has AVX2 and FMA, checked just above.
            unsafe { integrate_avx2::<F64x4>(specs, options, out) };
            return;
        }
    }
    integrate::<F64x8, _>(specs, options, out, &mut NoTrace);
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f")]
fn integrate_avx512<L: Lanes>(specs: &[RunSpec], options: &SolverOptions, out: &mut [RunOutcome]) {
    integrate::<L, _>(specs, options, out, &mut NoTrace);
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
fn integrate_avx2<L: Lanes>(specs: &[RunSpec], options: &SolverOptions, out: &mut [RunOutcome]) {
    integrate::<L, _>(specs, options, out, &mut NoTrace);
}

/// Integrate every spec, `L::WIDTH` at a time, writing `out[i]` for
/// `specs[i]`.
#[inline(always)]
pub(crate) fn integrate<L: Lanes, O: Observer>(
    specs: &[RunSpec],
    options: &SolverOptions,
    out: &mut [RunOutcome],
    observer: &mut O,
) {
    let width = L::WIDTH;
    let zero = [L::default(); LEN];
    let mut st = LaneState {
        y: zero,
        f: zero,
        ypp: zero,
        jets: Jets::default(),
        coeffs: Coeffs::<L>::default(),
        atol: zero,
    };
    // The closed-form figures first, for every run at once: their
    // frequency-response search vectorises across runs.
    let drivelines: Vec<Driveline> = specs.iter().map(|s| Driveline::new(&s.params)).collect();
    let analyses = Analysis::many::<L>(&drivelines);
    let start = |st: &mut LaneState<L>, i: usize, job: usize| {
        start(
            st,
            i,
            job,
            &specs[job],
            &drivelines[job],
            analyses[job],
            options,
        )
    };
    let mut runs: Vec<Option<LaneRun>> = vec![None; width];
    let mut next_job = 0;
    for (i, run) in runs.iter_mut().enumerate() {
        if next_job < specs.len() {
            *run = Some(start(&mut st, i, next_job));
            next_job += 1;
        }
    }
    let mut fast = FastLanes::<L>::new();
    for (i, run) in runs.iter().enumerate() {
        fast.set_lane(i, run.as_ref(), options);
    }
    let rtol = L::splat(options.rtol);
    let mut y_new = zero;
    let mut err = zero;
    let mut f_new = zero;
    let mut ypp_new = zero;
    let (zero_lanes, one_lanes) = (L::splat(0.0), L::splat(1.0));
    while runs.iter().any(Option::is_some) {
        let h = fast.h;
        rodas5p::step(&st.coeffs, &st.y, &st.f, h, &mut y_new, &mut err);
        let norm = error_norm(&err, &st.y, &y_new, &st.atol, rtol);
        st.coeffs.rhs(&y_new, &mut f_new);
        st.coeffs.jac_vec(&y_new, &f_new, &mut ypp_new);
        let jets_new = st.coeffs.jets(&y_new, &f_new, &ypp_new);
        let screen = Screen::new(&st.jets, &jets_new, h, &y_new);
        let raw_ratio = SolverOptions::raw_step_ratio(norm);
        // The lanes whose step the vector fast path has taken (a traced run
        // is looked at every step), and 1 in the lanes that need `decide`,
        // 0 in those taken on a fast path, whose states are blended in
        // after the loop.
        let (taken_bits, mut slow) = if O::ACTIVE {
            (0, one_lanes)
        } else {
            let taken = fast.step(&screen, &jets_new, (norm, raw_ratio), options);
            (L::bits(taken), L::select(taken, zero_lanes, one_lanes))
        };
        // Indexed: a lane that ends refills its slot from the queue.
        #[allow(clippy::needless_range_loop)]
        for i in 0..width {
            if taken_bits >> i & 1 == 1 {
                continue;
            }
            let Some(run) = runs[i].as_mut() else {
                continue;
            };
            fast.write_lane(i, run);
            if !O::ACTIVE
                && fast_step(
                    run,
                    &screen,
                    (&st.jets, &jets_new),
                    i,
                    (norm.lane(i), raw_ratio.lane(i)),
                    options,
                )
            {
                slow.set_lane(i, 0.0);
                fast.set_lane(i, Some(run), options);
                continue;
            }
            let ended = decide(
                run,
                &mut st,
                i,
                norm.lane(i),
                &y_new,
                &f_new,
                &ypp_new,
                &jets_new,
                options,
                observer,
            );
            if let Some(outcome) = ended {
                out[run.job] = outcome;
                runs[i] = if next_job < specs.len() {
                    next_job += 1;
                    Some(start(&mut st, i, next_job - 1))
                } else {
                    None
                };
            }
            fast.set_lane(i, runs[i].as_ref(), options);
        }
        let half = L::splat(0.5);
        // Three passes in four take every lane's step on a fast path: then
        // the new states are copied whole. LLVM makes a blend whose result
        // goes back where one of its operands was loaded from into a
        // masked store, which on AVX2 (vmaskmovpd) takes some 7 cycles on
        // AMD's Zen 2 against about 1.4 for a blend and a store, and every
        // pass made 42 of them here (eight states, their two derivatives
        // and the 18 jets). The other passes keep them: a blend
        // from a copy that LLVM cannot see through (`black_box`) was
        // slower, as it loads back vectors whose lanes `decide` has just
        // written one by one.
        if L::all(slow.lt(half)) {
            copy_in_halves(&mut st.y, &y_new);
            copy_in_halves(&mut st.f, &f_new);
            copy_in_halves(&mut st.ypp, &ypp_new);
            st.jets.copy_from(&jets_new);
        } else {
            for k in 0..LEN {
                st.y[k] = slow.select_lt(half, y_new[k], st.y[k]);
                st.f[k] = slow.select_lt(half, f_new[k], st.f[k]);
                st.ypp[k] = slow.select_lt(half, ypp_new[k], st.ypp[k]);
                keep_loop_scalar();
            }
            st.jets.blend(slow, &jets_new);
        }
    }
}

/// What the vector part of a step says about each lane before any lane is
/// looked at on its own: the Bernstein bounds of every signal's dense
/// output, whether the tracked ones are monotone, and whether the new state
/// is finite.
struct Screen<L: Lanes> {
    /// (lo, hi) of clutch, axle, engine, accel, slip, speed.
    bounds: [(L, L); 6],
    /// Whether clutch, axle, engine and accel are monotone over the step.
    monotone: [L::Mask; 4],
    /// 0 where every component of the new state is finite, NaN elsewhere.
    finite_probe: L,
}

impl<L: Lanes> Screen<L> {
    #[inline(always)]
    fn new(a: &Jets<L>, b: &Jets<L>, h: L, y_new: &[L; LEN]) -> Self {
        let (sa, sb) = (a.signals(), b.signals());
        let scale = JetScale::new(h);
        // Not `array::from_fn` nor a closure: those are not always inlined,
        // and outside the caller's target features they are not vectorised.
        let tracked = [
            jet_screen(&scale, *sa[0], *sb[0]),
            jet_screen(&scale, *sa[1], *sb[1]),
            jet_screen(&scale, *sa[2], *sb[2]),
            jet_screen(&scale, *sa[3], *sb[3]),
        ];
        let bounds = [
            tracked[0].0,
            tracked[1].0,
            tracked[2].0,
            tracked[3].0,
            jet_bounds(&scale, *sa[4], *sb[4]),
            jet_bounds(&scale, *sa[5], *sb[5]),
        ];
        let monotone = [tracked[0].1, tracked[1].1, tracked[2].1, tracked[3].1];
        // 0·x is ±0 for finite x and NaN for infinite or NaN x.
        let zero = L::splat(0.0);
        let mut finite_probe = zero;
        for y in y_new {
            finite_probe = finite_probe + zero * *y;
        }
        Self {
            bounds,
            monotone,
            finite_probe,
        }
    }

    fn lane(&self, s: usize, i: usize) -> (f64, f64) {
        (self.bounds[s].0.lane(i), self.bounds[s].1.lane(i))
    }

    /// Lane `i`'s screen of tracked signal `s` (0..4).
    fn tracked(&self, s: usize, i: usize) -> SignalScreen {
        SignalScreen {
            bounds: self.lane(s, i),
            monotone: L::bits(self.monotone[s]) >> i & 1 == 1,
        }
    }
}

/// For a lane that the vector fast path ([`fast::FastLanes::step`]) left
/// alone, most often because a figure needs the extremum search: take lane
/// `i`'s step on the scalar fast path when the screen proves that
/// [`decide`] would accept it without a region change or the run's end: the
/// error is in tolerance, the state finite, and no region is left. Does
/// what `decide` would, looking at the lane's own jets only for the figures
/// whose bounds say they might move, and returns true; otherwise changes
/// nothing.
#[inline]
fn fast_step<L: Lanes>(
    run: &mut LaneRun,
    screen: &Screen<L>,
    jets: (&Jets<L>, &Jets<L>),
    i: usize,
    (err, raw_ratio): (f64, f64),
    options: &SolverOptions,
) -> bool {
    let (t0, h) = (run.t, run.h);
    // Written so that NaN fails every test.
    if !(err <= 1.0 && screen.finite_probe.lane(i) == 0.0)
        || run.attempts >= options.max_steps
        || run.landing.is_some()
        || t0 + h >= run.t_end * (1.0 - 1e-14)
        || may_exit(
            run.mode,
            run.driveline.band_rad_s,
            screen.lane(4, i),
            screen.lane(5, i),
        )
    {
        return false;
    }
    let tracked = [0, 1, 2, 3].map(|s| screen.tracked(s, i));
    let slipping = run.mode.band.is_slipping();
    let (a, b) = jets;
    let signal_jets = |s: usize| {
        let lane = |j: &[L; 3]| [j[0].lane(i), j[1].lane(i), j[2].lane(i)];
        (lane(a.signals()[s]), lane(b.signals()[s]))
    };
    run.acc
        .step_screened(t0, h, tracked, screen.lane(5, i).1, slipping, signal_jets);
    run.attempts += 1;
    run.t = t0 + h;
    run.steps += 1;
    let ratio = SolverOptions::step_ratio_given(err, raw_ratio, run.after_reject);
    run.after_reject = false;
    run.h = next_step(run, h, ratio, options);
    true
}

/// Whether a step whose slip and speed stay within these bounds might leave
/// its regions: false only when both stay inside their regions' spans,
/// which is every guard of `mode` having g ≤ 0 over the whole step, which
/// [`exit_time`] takes as no exit (its tolerance is ≥ 0).
#[inline]
fn may_exit(mode: Mode, band: f64, slip: (f64, f64), speed: (f64, f64)) -> bool {
    let (slip_lo, slip_hi) = slip_span(mode.band, band);
    let (speed_lo, speed_hi) = speed_span(mode.roll);
    // Written so that NaN bounds count as a possible exit.
    !(slip.0 >= slip_lo && slip.1 <= slip_hi && speed.0 >= speed_lo && speed.1 <= speed_hi)
}

/// The clutch slip (rad/s) over which band region `region` holds; an
/// infinite end is no boundary.
#[inline]
fn slip_span(region: BandRegion, band: f64) -> (f64, f64) {
    match region {
        BandRegion::Band => (-band, band),
        BandRegion::SlipForward => (band, f64::INFINITY),
        BandRegion::SlipBackward => (f64::NEG_INFINITY, -band),
    }
}

/// The vehicle speed (m/s) over which rolling region `region` holds.
#[inline]
fn speed_span(region: RollRegion) -> (f64, f64) {
    let eps = ROLL_SPEED_EPS_MPS;
    match region {
        RollRegion::Creep => (-eps, eps),
        RollRegion::Forward => (eps, f64::INFINITY),
        RollRegion::Backward => (f64::NEG_INFINITY, -eps),
    }
}

/// The step after an accepted one of length `h` that ended at `run.t`.
#[inline]
fn next_step(run: &LaneRun, h: f64, ratio: f64, options: &SolverOptions) -> f64 {
    let remaining = run.t_end - run.t;
    let next = (h * ratio).min(options.max_step_s);
    // Stretch the last step rather than leave a sliver.
    if next >= remaining * (1.0 - 1e-3) {
        remaining
    } else {
        next
    }
}

/// Put run `job` into lane `i` at t = 0.
fn start<L: Lanes>(
    st: &mut LaneState<L>,
    i: usize,
    job: usize,
    spec: &RunSpec,
    d: &Driveline,
    analysis: Analysis,
    options: &SolverOptions,
) -> LaneRun {
    let d = *d;
    let mode = Mode::START;
    let y = [0.0; LEN];
    let (f, ypp, jets) = derivatives(&d, mode, &y);
    set_lane_of(&mut st.y, i, &y);
    set_lane_of(&mut st.f, i, &f);
    set_lane_of(&mut st.ypp, i, &ypp);
    st.jets.set_lane(i, &jets);
    st.coeffs.set_lane(i, &d, mode);
    let atol: [f64; LEN] = std::array::from_fn(|k| options.atol * ATOL_SCALE[k]);
    set_lane_of(&mut st.atol, i, &atol);
    LaneRun {
        job,
        driveline: d,
        analysis,
        t: 0.0,
        h: options
            .initial_step_s
            .min(spec.duration_s)
            .min(options.max_step_s),
        t_end: spec.duration_s,
        mode,
        landing: None,
        retargets: 0,
        after_reject: false,
        steps: 0,
        attempts: 0,
        acc: Accumulator::new(&jets, analysis.period_s(), analysis.speed_limit_mps),
    }
}

/// One lane's verdict on the step just attempted. Returns the outcome when
/// the run has ended.
#[allow(clippy::too_many_arguments)]
#[inline]
fn decide<L: Lanes, O: Observer>(
    run: &mut LaneRun,
    st: &mut LaneState<L>,
    i: usize,
    err: f64,
    y_new: &[L; LEN],
    f_new: &[L; LEN],
    ypp_new: &[L; LEN],
    jets_new: &Jets<L>,
    options: &SolverOptions,
    observer: &mut O,
) -> Option<RunOutcome> {
    run.attempts += 1;
    if run.attempts > options.max_steps {
        return Some(failed(
            run,
            RunStatus::StepLimit {
                t_s: run.t,
                steps: run.steps,
            },
        ));
    }
    let y1 = lane_of(y_new, i);
    let finite = y1.iter().all(|x| x.is_finite());
    let h = run.h;
    if !(finite && err <= 1.0) {
        run.h = h * SolverOptions::step_ratio(if finite { err } else { f64::INFINITY }, true);
        run.after_reject = true;
        run.landing = None;
        if run.h < options.min_step_s {
            let status = if finite {
                RunStatus::StepSizeUnderflow { t_s: run.t }
            } else {
                RunStatus::NonFinite { t_s: run.t }
            };
            return Some(failed(run, status));
        }
        return None;
    }
    let jets0 = st.jets.lane(i);
    let jets1 = jets_new.lane(i);
    if let Some((theta, target)) = first_exit(run.mode, &run.driveline, &jets0, &jets1, h) {
        if theta < 1.0 - LANDING_SLACK && run.retargets < MAX_RETARGETS {
            run.retargets += 1;
            if theta * h < options.min_step_s {
                // Already on the boundary: switch without stepping.
                run.h = run.h.min(switch_mode(run, st, i, target, options));
            } else {
                run.h = theta * h;
                run.landing = Some(target);
            }
            return None;
        }
        run.landing = Some(target);
    }

    // Accept.
    let t0 = run.t;
    let reaches_end = t0 + h >= run.t_end * (1.0 - 1e-14);
    run.acc
        .step(t0, h, &jets0, &jets1, run.mode.band.is_slipping());
    if O::ACTIVE {
        let a = [lane_of(&st.y, i), lane_of(&st.f, i), lane_of(&st.ypp, i)];
        let b = [y1, lane_of(f_new, i), lane_of(ypp_new, i)];
        observer.step(&run.driveline, t0, h, &a, &b, &jets0, &jets1);
    }
    run.t = if reaches_end { run.t_end } else { t0 + h };
    run.steps += 1;
    for k in 0..LEN {
        st.y[k].set_lane(i, y1[k]);
        st.f[k].set_lane(i, f_new[k].lane(i));
        st.ypp[k].set_lane(i, ypp_new[k].lane(i));
    }
    st.jets.set_lane(i, &jets1);
    // A region switch restarts the step size: no growth, as after a
    // reject, and no longer than `switch_mode` returns. The kink in the
    // right-hand side starts a fast transient (the tyre and clutch
    // dampers, ~1 ms) that Rodas5P's embedded estimate does not see at
    // hλ in the tens: both solutions damp it alike, and the error it
    // leaves in the slow modes is common to both. A step grown fourfold
    // from a short landing step passed its estimate at 0.44 and put the
    // traced acceleration 2e-4 of its range off (paper default, atol
    // 2e-5).
    let ratio = SolverOptions::step_ratio(err, run.after_reject || run.landing.is_some());
    run.after_reject = false;
    let mut restart = f64::INFINITY;
    if let Some(target) = run.landing.take() {
        restart = switch_mode(run, st, i, target, options);
    }
    if reaches_end {
        return Some(finished(run, &y1));
    }
    run.h = next_step(run, h, ratio, options).min(restart);
    None
}

/// Enter region `target` at lane `i`'s current state, and return the
/// longest first step there: where neglecting the jump Δÿ of the second
/// derivative, ½·Δÿ·h², stays within the error norm's tolerance. The kink
/// starts a transient of about a millisecond that the step after it must
/// resolve (see `decide`), and landing steps alone did not bound that
/// step: a landing step of 14 ms (torque 44 N·m) left the creep exit's
/// transient unresolved and the traced acceleration 5e-5 of its range
/// off. This makes the first step some 0.5 ms there, near the 0.7 ms that
/// the controller takes at tolerances of 1e-9.
#[inline(always)]
fn switch_mode<L: Lanes>(
    run: &mut LaneRun,
    st: &mut LaneState<L>,
    i: usize,
    target: Mode,
    options: &SolverOptions,
) -> f64 {
    run.mode = target;
    run.retargets = 0;
    let y = lane_of(&st.y, i);
    let ypp_before = lane_of(&st.ypp, i);
    let (f, ypp, jets) = derivatives(&run.driveline, target, &y);
    set_lane_of(&mut st.f, i, &f);
    set_lane_of(&mut st.ypp, i, &ypp);
    st.coeffs.set_lane(i, &run.driveline, target);
    st.jets.set_lane(i, &jets);
    let jump: [f64; LEN] = std::array::from_fn(|k| ypp[k] - ypp_before[k]);
    let atol = lane_of(&st.atol, i);
    let jump = error_norm(&jump, &y, &y, &atol, options.rtol);
    if jump > 0.0 {
        (2.0 / jump).sqrt()
    } else {
        f64::INFINITY
    }
}

/// A region boundary a step may cross: g = sign·(p − level), where p is the
/// slip (`on_slip`) or the speed; the step stays in its region while g ≤ 0,
/// and enters `target` when g turns positive.
#[derive(Clone, Copy)]
struct Guard {
    sign: f64,
    level: f64,
    target: Mode,
    on_slip: bool,
}

/// The guards of `mode` (the first `n` of the array): one per finite end of
/// the slip's span, then of the speed's, upper end first.
fn guards(mode: Mode, band: f64) -> ([Guard; 4], usize) {
    let unused = Guard {
        sign: 0.0,
        level: 0.0,
        target: mode,
        on_slip: false,
    };
    let mut guards = [unused; 4];
    let mut n = 0;
    let mut push = |(lo, hi): (f64, f64), on_slip: bool, past: &dyn Fn(bool) -> Mode| {
        for (sign, level, above) in [(1.0, hi, true), (-1.0, lo, false)] {
            if level.is_finite() {
                guards[n] = Guard {
                    sign,
                    level,
                    target: past(above),
                    on_slip,
                };
                n += 1;
            }
        }
    };
    // Past either end of the band's span, the clutch slips that way; past
    // the end of a slipping region's span, it is back in the band. So for
    // creep and rolling.
    push(slip_span(mode.band, band), true, &|above| Mode {
        band: match (mode.band, above) {
            (BandRegion::Band, true) => BandRegion::SlipForward,
            (BandRegion::Band, false) => BandRegion::SlipBackward,
            _ => BandRegion::Band,
        },
        ..mode
    });
    push(speed_span(mode.roll), false, &|above| Mode {
        roll: match (mode.roll, above) {
            (RollRegion::Creep, true) => RollRegion::Forward,
            (RollRegion::Creep, false) => RollRegion::Backward,
            _ => RollRegion::Creep,
        },
        ..mode
    });
    (guards, n)
}

/// g's upper bound over a step whose guarded signal stays within
/// `(lo, hi)`, as [`exit_time`] computes it.
#[inline]
fn guard_max(g: &Guard, (lo, hi): (f64, f64)) -> f64 {
    if g.sign > 0.0 {
        hi - g.level
    } else {
        g.level - lo
    }
}

/// The earliest θ in [0, 1] at which the step leaves its regions, and the
/// regions it enters.
fn first_exit(
    mode: Mode,
    d: &Driveline,
    a: &Jets<f64>,
    b: &Jets<f64>,
    h: f64,
) -> Option<(f64, Mode)> {
    let slip = Quintic::from_jets(a.slip, b.slip, h);
    let speed = Quintic::from_jets(a.speed, b.speed, h);
    let (guards, n) = guards(mode, d.band_rad_s);
    // Two guards share each polynomial: bound it once.
    let slip = (slip, slip.bounds());
    let speed = (speed, speed.bounds());
    let mut best: Option<(f64, Mode)> = None;
    for g in &guards[..n] {
        let (q, bounds) = if g.on_slip { &slip } else { &speed };
        let scale = g.level.abs() + q.c[0].abs();
        if let Some(theta) = exit_time(q, *bounds, g, 1e-9 * scale)
            && best.is_none_or(|(t, _)| theta < t)
        {
            best = Some((theta, g.target));
        }
    }
    best
}

/// First θ at which the guard's g exceeds `tol` after being ≤ 0, or 0 when
/// the step starts outside by more than `tol`. `bounds` are q's bounds on
/// [0, 1] ([`Quintic::bounds`]).
fn exit_time(q: &Quintic, bounds: (f64, f64), guard: &Guard, tol: f64) -> Option<f64> {
    // Cheap bound: the step cannot leave when its Bernstein bound says so.
    if guard_max(guard, bounds) <= tol {
        return None;
    }
    let (sign, level) = (guard.sign, guard.level);
    let g = |theta: f64| sign * (q.eval(theta) - level);
    let mut prev = (0.0, g(0.0));
    for k in 1..=EXIT_SCAN {
        let theta = k as f64 / EXIT_SCAN as f64;
        let gk = g(theta);
        if gk > tol {
            let (pt, pg) = prev;
            if pg > tol {
                return Some(pt);
            }
            if pg > 0.0 {
                return Some(pt);
            }
            // Root of g between pt (g ≤ 0) and theta (g > 0), by regula
            // falsi: some 9 evaluations where bisection to 1e-14 took 47,
            // and located exits were 6 % of a run. Which side of the root
            // it ends on does not matter: the step is retried to end there,
            // and a retried step that stops short by less than the
            // tolerance lands all the same.
            return Some(refine_root(&g, pt, theta, pg, gk));
        }
        prev = (theta, gk);
    }
    None
}

fn finished(run: &LaneRun, y: &[f64; LEN]) -> RunOutcome {
    let ([clutch_defl, axle_defl, engine_osc, accel], t90_s, slip_time_s) = run.acc.finish();
    let an = &run.analysis;
    let (mode1_freq_hz, mode1_natural_hz, mode1_zeta) = match an.main_mode {
        Some(m) => (m.damped_hz, m.natural_hz, m.zeta),
        None => (f64::NAN, f64::NAN, f64::NAN),
    };
    RunOutcome {
        figures: Figures {
            speed_limit_mps: an.speed_limit_mps,
            rev_limited_speed_mps: an.rev_limited_speed_mps,
            final_speed_mps: y[V],
            t90_s,
            clutch_defl,
            axle_defl,
            engine_osc,
            accel,
            clutch_slip_time_s: slip_time_s,
            clutch_energy_j: y[CLUTCH_ENERGY],
            mode1_freq_hz,
            mode1_natural_hz,
            mode1_zeta,
            frf_peak_hz: an.frf_peak.0,
            frf_peak_gain: an.frf_peak.1,
        },
        status: RunStatus::Ok,
        steps: run.steps,
    }
}

fn failed(run: &LaneRun, status: RunStatus) -> RunOutcome {
    RunOutcome {
        figures: Figures::nan(),
        status,
        steps: run.steps,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every lane width, in portable code as in the dispatched paths, gives
    /// each run the bits it gets alone: eleven runs fill no width evenly,
    /// so lanes also refill and idle.
    #[test]
    fn every_lane_width_gives_the_bits_of_single_runs() {
        let specs: Vec<RunSpec> = (0..11)
            .map(|k| {
                let mut spec = RunSpec::paper_default();
                spec.params.engine_torque_nm = 20.0 + 17.0 * k as f64;
                spec.params.clutch_band_rad_s = [3.0, 0.05, 0.5][k % 3];
                spec.duration_s = 8.0;
                spec
            })
            .collect();
        let options = SolverOptions::default();
        let run = |f: fn(&[RunSpec], &SolverOptions, &mut [RunOutcome])| {
            let mut out = vec![super::super::empty_outcome(); specs.len()];
            f(&specs, &options, &mut out);
            out
        };
        let single: Vec<RunOutcome> = specs
            .iter()
            .map(|s| super::super::simulate(s, &options))
            .collect();
        let widths = [
            run(|s, o, out| integrate::<F64x8, _>(s, o, out, &mut NoTrace)),
            run(|s, o, out| integrate::<F64x4, _>(s, o, out, &mut NoTrace)),
            run(integrate_lanes),
        ];
        for outcomes in &widths {
            for (one, lane) in single.iter().zip(outcomes) {
                assert_eq!(one.steps, lane.steps);
                for (x, y) in one.figures.values().iter().zip(lane.figures.values()) {
                    assert_eq!(x.to_bits(), y.to_bits());
                }
            }
        }
    }

    fn guard(sign: f64, level: f64) -> Guard {
        Guard {
            sign,
            level,
            target: Mode::START,
            on_slip: true,
        }
    }

    /// q(θ) = c₀ + c₁θ + … as a quintic.
    fn quintic(c: [f64; 6]) -> Quintic {
        Quintic { c }
    }

    #[test]
    fn exit_time_locates_the_first_crossing_of_either_end() {
        // q(θ) = 2θ − θ²·0.5 crosses 0.9 at θ = 2 − √2.2 (its first root).
        let q = quintic([0.0, 2.0, -0.5, 0.0, 0.0, 0.0]);
        let want = 2.0 - 2.2f64.sqrt();
        let theta = exit_time(&q, q.bounds(), &guard(1.0, 0.9), 1e-12).expect("an exit");
        assert!((theta - want).abs() < 1e-13, "{theta} against {want}");
        // The lower end: −(q − level) turns positive where q falls below it.
        let q = quintic([1.0, -3.0, 0.0, 1.0, 0.0, 0.0]);
        let theta = exit_time(&q, q.bounds(), &guard(-1.0, 0.2), 1e-12).expect("an exit");
        assert!(
            (q.eval(theta) - 0.2).abs() < 1e-14,
            "q({theta}) = {}",
            q.eval(theta)
        );
        assert!(theta > 0.0 && theta < 1.0);
    }

    #[test]
    fn exit_time_sees_a_brief_excursion_and_a_start_outside() {
        // Out of the span and back within one step: 4θ(1 − θ) peaks at 1
        // at θ = 0.5 and is above 0.96 on (0.4, 0.6).
        let q = quintic([0.0, 4.0, -4.0, 0.0, 0.0, 0.0]);
        let theta = exit_time(&q, q.bounds(), &guard(1.0, 0.96), 1e-12).expect("an exit");
        assert!((theta - 0.4).abs() < 1e-12, "{theta}");
        // Never out: the bound says so without a scan.
        assert_eq!(exit_time(&q, q.bounds(), &guard(1.0, 1.5), 1e-12), None);
        // Already outside at θ = 0 by more than the tolerance.
        let q = quintic([2.0, 0.0, 0.0, 0.0, 0.0, 0.0]);
        assert_eq!(exit_time(&q, q.bounds(), &guard(1.0, 1.0), 1e-9), Some(0.0));
    }
}
