//! The figures of METRICS.md, accumulated step by step from the dense
//! output while integrating: no trajectory is kept.
//!
//! Each step hands over the signal jets (value and two derivatives) at both
//! of its ends; the quintic through them is searched for the extrema, the
//! t90 crossing and the window ends, so the figures are those of the
//! continuous solution, not of samples.

use crate::lanes::Lanes;
use crate::model::Jets;
use crate::solver::hermite::{JetScale, Quintic, jet_bounds, jet_screen};

/// Names of the figure columns, in METRICS.md order.
pub const FIGURE_COLUMNS: [&str; 24] = [
    "speed_limit_mps",
    "speed_limit_kmh",
    "rev_limited_speed_mps",
    "final_speed_mps",
    "t90_s",
    "clutch_defl_peak",
    "clutch_defl_peak_time_s",
    "clutch_defl_swing",
    "axle_defl_peak",
    "axle_defl_peak_time_s",
    "axle_defl_swing",
    "engine_osc_peak",
    "engine_osc_peak_time_s",
    "engine_osc_swing",
    "accel_peak",
    "accel_peak_time_s",
    "accel_swing",
    "clutch_slip_time_s",
    "clutch_energy_j",
    "mode1_freq_hz",
    "mode1_natural_hz",
    "mode1_zeta",
    "frf_peak_hz",
    "frf_peak_gain",
];

/// Unit of each figure column, in [`FIGURE_COLUMNS`] order.
pub const FIGURE_UNITS: [&str; 24] = [
    "m/s",
    "km/h",
    "m/s",
    "m/s",
    "s",
    "rad",
    "s",
    "rad",
    "rad",
    "s",
    "rad",
    "rad/s",
    "s",
    "rad/s",
    "m/s²",
    "s",
    "m/s²",
    "s",
    "J",
    "Hz",
    "Hz",
    "",
    "Hz",
    "rad/(N·m)",
];

/// Peak, its time and swing of one signal.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Oscillation {
    /// max of s(t) over [0, T].
    pub peak: f64,
    /// First t of that maximum, s.
    pub peak_time_s: f64,
    /// Peak less the minimum over [t_peak, min(t_peak + T1, T)].
    pub swing: f64,
}

/// Every figure of one run (METRICS.md), NaN where undefined.
#[derive(Clone, Copy, Debug, PartialEq)]
#[allow(missing_docs)]
pub struct Figures {
    pub speed_limit_mps: f64,
    pub rev_limited_speed_mps: f64,
    pub final_speed_mps: f64,
    pub t90_s: f64,
    pub clutch_defl: Oscillation,
    pub axle_defl: Oscillation,
    pub engine_osc: Oscillation,
    pub accel: Oscillation,
    pub clutch_slip_time_s: f64,
    pub clutch_energy_j: f64,
    pub mode1_freq_hz: f64,
    pub mode1_natural_hz: f64,
    pub mode1_zeta: f64,
    pub frf_peak_hz: f64,
    pub frf_peak_gain: f64,
}

impl Figures {
    /// Every figure NaN: the row of a failed run.
    pub fn nan() -> Self {
        let o = Oscillation {
            peak: f64::NAN,
            peak_time_s: f64::NAN,
            swing: f64::NAN,
        };
        Self {
            speed_limit_mps: f64::NAN,
            rev_limited_speed_mps: f64::NAN,
            final_speed_mps: f64::NAN,
            t90_s: f64::NAN,
            clutch_defl: o,
            axle_defl: o,
            engine_osc: o,
            accel: o,
            clutch_slip_time_s: f64::NAN,
            clutch_energy_j: f64::NAN,
            mode1_freq_hz: f64::NAN,
            mode1_natural_hz: f64::NAN,
            mode1_zeta: f64::NAN,
            frf_peak_hz: f64::NAN,
            frf_peak_gain: f64::NAN,
        }
    }

    /// The figures in [`FIGURE_COLUMNS`] order.
    pub fn values(&self) -> [f64; 24] {
        let o = |x: &Oscillation| [x.peak, x.peak_time_s, x.swing];
        let [cp, ct, cs] = o(&self.clutch_defl);
        let [ap, at, asw] = o(&self.axle_defl);
        let [ep, et, es] = o(&self.engine_osc);
        let [vp, vt, vs] = o(&self.accel);
        [
            self.speed_limit_mps,
            self.speed_limit_mps * 3.6,
            self.rev_limited_speed_mps,
            self.final_speed_mps,
            self.t90_s,
            cp,
            ct,
            cs,
            ap,
            at,
            asw,
            ep,
            et,
            es,
            vp,
            vt,
            vs,
            self.clutch_slip_time_s,
            self.clutch_energy_j,
            self.mode1_freq_hz,
            self.mode1_natural_hz,
            self.mode1_zeta,
            self.frf_peak_hz,
            self.frf_peak_gain,
        ]
    }

    /// A figure by column name.
    pub fn get(&self, column: &str) -> Option<f64> {
        let i = FIGURE_COLUMNS.iter().position(|c| *c == column)?;
        Some(self.values()[i])
    }
}

/// Running maximum of a signal and the minimum in the window of one main
/// period after it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PeakTracker {
    peak: f64,
    peak_time_s: f64,
    trough: f64,
    window_end_s: f64,
    period_s: f64,
}

impl PeakTracker {
    /// Start at t = 0 with value `s0`; `period_s` is T1.
    pub fn new(s0: f64, period_s: f64) -> Self {
        Self {
            peak: s0,
            peak_time_s: 0.0,
            trough: s0,
            window_end_s: period_s,
            period_s,
        }
    }

    /// Visit a point; between two visits the signal must be monotone.
    #[inline]
    fn visit(&mut self, t: f64, s: f64) {
        if s > self.peak {
            self.peak = s;
            self.peak_time_s = t;
            self.trough = s;
            self.window_end_s = t + self.period_s;
        } else if t <= self.window_end_s && s < self.trough {
            self.trough = s;
        }
    }

    /// Whether a step from `t0` whose signal stays within `(lo, hi)` can
    /// change nothing: it stays below the peak, and is past the trough's
    /// window or above the trough. False for NaN bounds.
    #[inline]
    fn unchanged_by(&self, t0: f64, bounds: (f64, f64)) -> bool {
        leaves_unchanged(self.peak, self.trough, self.window_end_s, t0, bounds)
    }

    /// Take in the step [t0, t0 + h] with dense output `q` and end value
    /// `s1`.
    pub fn step(&mut self, t0: f64, h: f64, q: &Quintic, s1: f64) {
        // Most steps can change nothing; the Bernstein bounds prove that
        // without looking for the step's extrema.
        if self.unchanged_by(t0, q.bounds()) {
            return;
        }
        self.search_step(t0, h, q, s1);
    }

    /// [`PeakTracker::step`] once its bounds have said that the step might
    /// change something: visit the step's critical points and its end.
    fn search_step(&mut self, t0: f64, h: f64, q: &Quintic, s1: f64) {
        let mut roots = [0.0; 8];
        let n = q.critical_points(&mut roots);
        let mut prev = t0;
        #[allow(clippy::needless_range_loop)] // k = n is the step's end
        for k in 0..=n {
            let (t, s) = if k < n {
                (t0 + roots[k] * h, q.eval(roots[k]))
            } else {
                (t0 + h, s1)
            };
            // The window may close between two visits; the signal is
            // monotone there, so its value at the window end is the last one
            // that counts.
            if closes_inside(self.window_end_s, prev, t) {
                let at_end = q.eval((self.window_end_s - t0) / h);
                self.trough = self.trough.min(at_end);
            }
            self.visit(t, s);
            prev = t;
        }
    }

    /// Take in a step from `t0` over which the signal is monotone (see
    /// [`crate::solver::hermite::is_monotone`]) and ends at `s1`: what
    /// [`PeakTracker::step`] does when the step has no critical point,
    /// without building its quintic. Returns false, changing nothing, when
    /// the trough's window closes inside the step: the value there needs
    /// the quintic.
    #[inline]
    fn step_monotone(&mut self, t0: f64, h: f64, s1: f64) -> bool {
        let t = t0 + h;
        if closes_inside(self.window_end_s, t0, t) {
            return false;
        }
        self.visit(t, s1);
        true
    }

    /// Take in a step whose screen is known: nothing when its bounds say
    /// it changes nothing, the step's end when it is monotone, else the
    /// search of [`PeakTracker::search_step`]; `jets` gives the jets at
    /// both ends, looked at only when needed.
    #[inline]
    fn step_screened(
        &mut self,
        t0: f64,
        h: f64,
        screen: SignalScreen,
        jets: impl FnOnce() -> ([f64; 3], [f64; 3]),
    ) {
        if self.unchanged_by(t0, screen.bounds) {
            return;
        }
        let (ja, jb) = jets();
        if !(screen.monotone && self.step_monotone(t0, h, jb[0])) {
            self.search_step(t0, h, &Quintic::from_jets(ja, jb, h), jb[0]);
        }
    }

    /// Peak, time and swing so far.
    pub fn result(&self) -> Oscillation {
        Oscillation {
            peak: self.peak,
            peak_time_s: self.peak_time_s,
            swing: self.peak - self.trough,
        }
    }
}

/// Whether a step from `t0` whose signal stays within `(lo, hi)` leaves a
/// tracker with this peak, trough and window end unchanged: it stays below
/// the peak, and is past the trough's window or above the trough. False
/// for NaN bounds. Lane by lane, for [`PeakTracker`] and [`TrackerLanes`].
#[inline(always)]
fn leaves_unchanged<L: Lanes>(
    peak: L,
    trough: L,
    window_end_s: L,
    t0: L,
    (lo, hi): (L, L),
) -> L::Mask {
    hi.le(peak) & (window_end_s.le(t0) | trough.le(lo))
}

/// Whether the trough's window ends strictly inside the step from `t0` to
/// `t1`, lane by lane.
#[inline(always)]
fn closes_inside<L: Lanes>(window_end_s: L, t0: L, t1: L) -> L::Mask {
    t0.lt(window_end_s) & window_end_s.lt(t1)
}

/// What a step's dense output says about one signal before it is looked
/// at: the Bernstein bounds of the signal and whether its slope's keep one
/// sign.
#[derive(Clone, Copy, Debug)]
pub struct SignalScreen {
    /// (min, max) bounds of the signal over the step.
    pub bounds: (f64, f64),
    /// The signal is monotone over the step.
    pub monotone: bool,
}

impl SignalScreen {
    /// The screen of the step whose factors are `scale` between jets `j0`
    /// and `j1`.
    #[inline(always)]
    fn of(scale: &JetScale<f64>, j0: [f64; 3], j1: [f64; 3]) -> Self {
        let (bounds, monotone) = jet_screen(scale, j0, j1);
        Self { bounds, monotone }
    }
}

/// The time-domain figures of one run, accumulated step by step.
#[derive(Clone, Copy, Debug)]
pub struct Accumulator {
    clutch_defl: PeakTracker,
    axle_defl: PeakTracker,
    engine_osc: PeakTracker,
    accel: PeakTracker,
    t90_level_mps: f64,
    t90_s: f64,
    slip_time_s: f64,
}

impl Accumulator {
    /// Start from the jets at t = 0, with main period `period_s` (T1) and
    /// speed limit `speed_limit_mps`.
    pub fn new(start: &Jets<f64>, period_s: f64, speed_limit_mps: f64) -> Self {
        let tracker = |j: &[f64; 3]| PeakTracker::new(j[0], period_s);
        let level = if speed_limit_mps > 0.0 {
            0.9 * speed_limit_mps
        } else {
            f64::NAN
        };
        Self {
            clutch_defl: tracker(&start.clutch_defl),
            axle_defl: tracker(&start.axle_defl),
            engine_osc: tracker(&start.engine_osc),
            accel: tracker(&start.accel),
            t90_level_mps: level,
            t90_s: if start.speed[0] >= level {
                0.0
            } else {
                f64::NAN
            },
            slip_time_s: 0.0,
        }
    }

    /// Take in an accepted step [t0, t0 + h] between jets `a` and `b`
    /// (both on the step's side of any region change); `slipping` says
    /// whether the clutch was outside its band during the step.
    ///
    /// Inlined into the integrator's target features (AVX2 and FMA, or
    /// AVX-512): compiled apart, its screens ran in baseline x86-64 code.
    #[inline(always)]
    pub fn step(&mut self, t0: f64, h: f64, a: &Jets<f64>, b: &Jets<f64>, slipping: bool) {
        let (sa, sb) = (a.signals(), b.signals());
        let scale = JetScale::new(h);
        self.step_screened(
            t0,
            h,
            [
                SignalScreen::of(&scale, *sa[0], *sb[0]),
                SignalScreen::of(&scale, *sa[1], *sb[1]),
                SignalScreen::of(&scale, *sa[2], *sb[2]),
                SignalScreen::of(&scale, *sa[3], *sb[3]),
            ],
            jet_bounds(&scale, *sa[5], *sb[5]).1,
            slipping,
            |s| (*sa[s], *sb[s]),
        );
    }

    /// Take in a step as [`Accumulator::step`] does, with the screens of
    /// its four tracked signals (clutch, axle, engine, accel) and the upper
    /// bound of its speed already known: only the signals whose bounds say
    /// they might move a figure are looked at, through `jets(s)`, which
    /// gives the jets at both ends of signal `s` in [`Jets::signals`] order
    /// (0..4 as above, 5 the speed), and of those only the ones that are
    /// not monotone over the step are searched for their extrema.
    #[inline]
    pub fn step_screened(
        &mut self,
        t0: f64,
        h: f64,
        screens: [SignalScreen; 4],
        speed_hi: f64,
        slipping: bool,
        jets: impl Fn(usize) -> ([f64; 3], [f64; 3]),
    ) {
        let trackers = [
            &mut self.clutch_defl,
            &mut self.axle_defl,
            &mut self.engine_osc,
            &mut self.accel,
        ];
        for (s, (tr, screen)) in trackers.into_iter().zip(screens).enumerate() {
            tr.step_screened(t0, h, screen, || jets(s));
        }
        if self.t90_s.is_nan() && self.t90_level_mps.is_finite() && speed_hi >= self.t90_level_mps {
            let (ja, jb) = jets(5);
            self.t90_crossing(t0, h, &Quintic::from_jets(ja, jb, h));
        }
        if slipping {
            self.slip_time_s += h;
        }
    }

    fn t90_crossing(&mut self, t0: f64, h: f64, speed: &Quintic) {
        if let Some(theta) = speed.first_crossing(self.t90_level_mps, 0.0, 1.0, 8) {
            self.t90_s = t0 + theta * h;
        }
    }

    /// The time-domain figures: (clutch, axle, engine, accel), t90, slip time.
    pub fn finish(&self) -> ([Oscillation; 4], f64, f64) {
        (
            [
                self.clutch_defl.result(),
                self.axle_defl.result(),
                self.engine_osc.result(),
                self.accel.result(),
            ],
            self.t90_s,
            self.slip_time_s,
        )
    }
}

/// One signal's [`PeakTracker`] in every lane, so that the steps that need
/// no search are taken for all lanes at once.
#[derive(Clone, Copy, Debug, Default)]
struct TrackerLanes<L> {
    peak: L,
    peak_time_s: L,
    trough: L,
    window_end_s: L,
    period_s: L,
}

impl<L: Lanes> TrackerLanes<L> {
    fn set_lane(&mut self, i: usize, tr: &PeakTracker) {
        self.peak.set_lane(i, tr.peak);
        self.peak_time_s.set_lane(i, tr.peak_time_s);
        self.trough.set_lane(i, tr.trough);
        self.window_end_s.set_lane(i, tr.window_end_s);
        self.period_s.set_lane(i, tr.period_s);
    }

    fn lane(&self, i: usize) -> PeakTracker {
        PeakTracker {
            peak: self.peak.lane(i),
            peak_time_s: self.peak_time_s.lane(i),
            trough: self.trough.lane(i),
            window_end_s: self.window_end_s.lane(i),
            period_s: self.period_s.lane(i),
        }
    }

    #[inline(always)]
    fn select(mask: L::Mask, a: &Self, b: &Self) -> Self {
        Self {
            peak: L::select(mask, a.peak, b.peak),
            peak_time_s: L::select(mask, a.peak_time_s, b.peak_time_s),
            trough: L::select(mask, a.trough, b.trough),
            window_end_s: L::select(mask, a.window_end_s, b.window_end_s),
            period_s: a.period_s,
        }
    }

    /// [`PeakTracker::step_screened`] in every lane for a step from `t0` to
    /// `t1` whose `screen` says the signal stays within `(lo, hi)`, is
    /// monotone where `monotone` and ends at `s1`, where that needs no
    /// search: the step changes nothing, or it is monotone and does not
    /// close the trough's window.
    /// Returns the trackers after the step and the lanes where they are
    /// right; the others need the scalar search.
    #[inline(always)]
    fn step(&self, t0: L, t1: L, screen: &SignalScreenLanes<L>) -> (Self, L::Mask) {
        let ((lo, hi), monotone, s1) = (screen.bounds, screen.monotone, screen.end);
        // The predicates the scalar tracker uses, and the comparisons of
        // `visit` as it writes them.
        let unchanged = leaves_unchanged(self.peak, self.trough, self.window_end_s, t0, (lo, hi));
        let closes = closes_inside(self.window_end_s, t0, t1);
        let rise = self.peak.lt(s1);
        let fall = t1.le(self.window_end_s) & s1.lt(self.trough);
        let visited = Self {
            peak: L::select(rise, s1, self.peak),
            peak_time_s: L::select(rise, t1, self.peak_time_s),
            trough: L::select(rise | fall, s1, self.trough),
            window_end_s: L::select(rise, t1 + self.period_s, self.window_end_s),
            period_s: self.period_s,
        };
        (
            Self::select(unchanged, self, &visited),
            unchanged | (monotone & !closes),
        )
    }
}

/// What a step's vector screen says about one tracked signal in every
/// lane: the Bernstein bounds of the signal, whether it is monotone, and
/// its value at the step's end.
#[derive(Clone, Copy)]
pub struct SignalScreenLanes<L: Lanes> {
    /// (min, max) bounds of the signal over the step.
    pub bounds: (L, L),
    /// The signal is monotone over the step.
    pub monotone: L::Mask,
    /// The signal at the step's end.
    pub end: L,
}

/// The part of every lane's [`Accumulator`] that a step can change without
/// looking at the lane alone: its four trackers and the clutch slip time,
/// and the speed that would start the t90 search. A lane is set from its
/// accumulator with [`AccumulatorLanes::set_lane`] and written back with
/// [`AccumulatorLanes::write_lane`] before the accumulator is used again.
#[derive(Clone, Copy, Debug, Default)]
pub struct AccumulatorLanes<L> {
    trackers: [TrackerLanes<L>; 4],
    /// The speed from which a step needs the t90 search, +∞ when it never
    /// does again.
    t90_search_from_mps: L,
    slip_time_s: L,
}

impl<L: Lanes> AccumulatorLanes<L> {
    /// Set lane `i` from `acc`.
    pub fn set_lane(&mut self, i: usize, acc: &Accumulator) {
        let trackers = [
            &acc.clutch_defl,
            &acc.axle_defl,
            &acc.engine_osc,
            &acc.accel,
        ];
        for (lanes, tr) in self.trackers.iter_mut().zip(trackers) {
            lanes.set_lane(i, tr);
        }
        let search = acc.t90_s.is_nan() && acc.t90_level_mps.is_finite();
        self.t90_search_from_mps.set_lane(
            i,
            if search {
                acc.t90_level_mps
            } else {
                f64::INFINITY
            },
        );
        self.slip_time_s.set_lane(i, acc.slip_time_s);
    }

    /// Write lane `i`'s trackers and slip time back into `acc`, the
    /// accumulator it was set from.
    pub fn write_lane(&self, i: usize, acc: &mut Accumulator) {
        let trackers = [
            &mut acc.clutch_defl,
            &mut acc.axle_defl,
            &mut acc.engine_osc,
            &mut acc.accel,
        ];
        for (lanes, tr) in self.trackers.iter().zip(trackers) {
            *tr = lanes.lane(i);
        }
        acc.slip_time_s = self.slip_time_s.lane(i);
    }

    /// Lane-wise `if mask { a } else { b }`.
    #[inline(always)]
    pub fn select(mask: L::Mask, a: &Self, b: &Self) -> Self {
        Self {
            // Not `array::map`: a closure is not always inlined into the
            // caller's target features.
            trackers: [
                TrackerLanes::select(mask, &a.trackers[0], &b.trackers[0]),
                TrackerLanes::select(mask, &a.trackers[1], &b.trackers[1]),
                TrackerLanes::select(mask, &a.trackers[2], &b.trackers[2]),
                TrackerLanes::select(mask, &a.trackers[3], &b.trackers[3]),
            ],
            t90_search_from_mps: L::select(mask, a.t90_search_from_mps, b.t90_search_from_mps),
            slip_time_s: L::select(mask, a.slip_time_s, b.slip_time_s),
        }
    }

    /// [`Accumulator::step_screened`] in every lane, for the step from `t0`
    /// to `t1 = t0 + h`, where it needs no scalar work: no tracker needs a
    /// search and the speed stays below the t90 search's level. `screens`
    /// are the tracked signals' (clutch, axle, engine, accel), `speed_hi`
    /// the upper bound of the speed, `slipping` the lanes whose clutch is
    /// outside its band. Returns the lanes' state after the step and the
    /// lanes where it is right.
    #[inline(always)]
    pub fn step(
        &self,
        (t0, t1, h): (L, L, L),
        screens: &[SignalScreenLanes<L>; 4],
        speed_hi: L,
        slipping: L::Mask,
    ) -> (Self, L::Mask) {
        // Built field by field, not from a copy of `self` that the trackers
        // then overwrite: the copy was a call to memcpy of the whole
        // struct (1.4 KB with AVX-512) at every step of every lane group.
        let [clutch, axle, engine, accel] = &self.trackers;
        let (clutch, clutch_fine) = clutch.step(t0, t1, &screens[0]);
        let (axle, axle_fine) = axle.step(t0, t1, &screens[1]);
        let (engine, engine_fine) = engine.step(t0, t1, &screens[2]);
        let (accel, accel_fine) = accel.step(t0, t1, &screens[3]);
        let next = Self {
            trackers: [clutch, axle, engine, accel],
            t90_search_from_mps: self.t90_search_from_mps,
            slip_time_s: L::select(slipping, self.slip_time_s + h, self.slip_time_s),
        };
        let ok = speed_hi.lt(self.t90_search_from_mps)
            & clutch_fine
            & axle_fine
            & engine_fine
            & accel_fine;
        (next, ok)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A decaying sine stepped in pieces: the tracker must find the first
    /// peak and the trough half a period later, whatever the step size.
    #[test]
    fn tracker_finds_peak_and_windowed_trough() {
        let (w, decay) = (2.0 * std::f64::consts::PI, 0.5);
        let s = |t: f64| (-decay * t).exp() * (w * t).sin();
        let ds = |t: f64| (-decay * t).exp() * (w * (w * t).cos() - decay * (w * t).sin());
        let dds = |t: f64| {
            (-decay * t).exp()
                * ((decay * decay - w * w) * (w * t).sin() - 2.0 * decay * w * (w * t).cos())
        };
        for h in [0.01, 0.037, 0.1] {
            let mut tr = PeakTracker::new(0.0, 1.0);
            let mut t = 0.0;
            while t < 3.0 {
                let q =
                    Quintic::from_jets([s(t), ds(t), dds(t)], [s(t + h), ds(t + h), dds(t + h)], h);
                tr.step(t, h, &q, s(t + h));
                t += h;
            }
            let r = tr.result();
            let t_peak = (w / decay).atan() / w;
            assert!((r.peak_time_s - t_peak).abs() < 1e-6, "{h}: {r:?}");
            assert!((r.peak - s(t_peak)).abs() < 1e-6 * r.peak, "{h}: {r:?}");
            let t_trough = t_peak + 0.5;
            assert!(
                (r.swing - (r.peak - s(t_trough))).abs() < 1e-5,
                "{h}: {r:?}"
            );
        }
    }

    #[test]
    fn monotone_shortcut_gives_the_full_search_bits() {
        // A decaying sine over steps long enough that some close the trough's
        // window inside a monotone stretch, which the shortcut declines.
        let (w, decay) = (2.0 * std::f64::consts::PI, 0.5);
        let s = |t: f64| (-decay * t).exp() * (w * t).sin() + 0.1 * t;
        let ds = |t: f64| (-decay * t).exp() * (w * (w * t).cos() - decay * (w * t).sin()) + 0.1;
        let dds = |t: f64| {
            (-decay * t).exp()
                * ((decay * decay - w * w) * (w * t).sin() - 2.0 * decay * w * (w * t).cos())
        };
        let (mut shortcuts, mut declined) = (0, 0);
        for (h, period) in [(0.01, 1.0), (0.037, 0.3), (0.1, 0.55)] {
            let (mut full, mut fast) =
                (PeakTracker::new(0.0, period), PeakTracker::new(0.0, period));
            let mut t = 0.0;
            while t < 4.0 {
                let q =
                    Quintic::from_jets([s(t), ds(t), dds(t)], [s(t + h), ds(t + h), dds(t + h)], h);
                full.step(t, h, &q, s(t + h));
                let screen = SignalScreen::of(
                    &JetScale::new(h),
                    [s(t), ds(t), dds(t)],
                    [s(t + h), ds(t + h), dds(t + h)],
                );
                if screen.monotone && !fast.unchanged_by(t, screen.bounds) {
                    let window_inside = fast.window_end_s > t && fast.window_end_s < t + h;
                    if window_inside {
                        declined += 1;
                    } else {
                        shortcuts += 1;
                    }
                }
                let jets = ([s(t), ds(t), dds(t)], [s(t + h), ds(t + h), dds(t + h)]);
                fast.step_screened(t, h, screen, || jets);
                assert_eq!(full, fast, "h {h} at t {t}");
                t += h;
            }
        }
        assert!(shortcuts > 10 && declined > 0, "{shortcuts} {declined}");
    }

    #[test]
    fn window_end_inside_a_monotone_stretch_counts() {
        // s falls linearly after its peak at 0: the window of T1 = 0.25 ends
        // inside one long step, and the trough is s(0.25), not s(1).
        let mut tr = PeakTracker::new(1.0, 0.25);
        let q = Quintic::from_jets([1.0, -1.0, 0.0], [0.0, -1.0, 0.0], 1.0);
        tr.step(0.0, 1.0, &q, 0.0);
        let r = tr.result();
        assert_eq!(r.peak_time_s, 0.0);
        assert!((r.swing - 0.25).abs() < 1e-12, "{r:?}");
    }

    #[test]
    fn lanes_step_as_the_scalar_accumulator_where_they_say_so() {
        use crate::lanes::F64x8;
        // Eight lanes of drifting sines of growing amplitude (so that new
        // peaks keep coming), one frequency and phase each; every signal of
        // a lane is the same sine, scaled.
        let signal = |lane: usize, t: f64| {
            let (w, grow, drift) = (3.0 + lane as f64, 0.1 + 0.02 * lane as f64, 0.05);
            let a = 1.0 + grow * t;
            let (sn, cs) = (w * t + lane as f64).sin_cos();
            [
                a * sn + drift * t,
                grow * sn + a * w * cs + drift,
                2.0 * grow * w * cs - a * w * w * sn,
            ]
        };
        let scale = [1.0, -0.5, 2.0, 0.25];
        let jets_at = |lane: usize, t: f64| -> Jets<f64> {
            let j = signal(lane, t);
            let sc = |k: f64| [k * j[0], k * j[1], k * j[2]];
            Jets {
                clutch_defl: sc(scale[0]),
                axle_defl: sc(scale[1]),
                engine_osc: sc(scale[2]),
                accel: sc(scale[3]),
                slip: sc(1.0),
                speed: [t, 1.0, 0.0],
            }
        };
        let mut accs: Vec<Accumulator> = (0..8)
            .map(|i| Accumulator::new(&jets_at(i, 0.0), 0.4 + 0.05 * i as f64, 2.0))
            .collect();
        let mut lanes = AccumulatorLanes::<F64x8>::default();
        for (i, acc) in accs.iter().enumerate() {
            lanes.set_lane(i, acc);
        }
        let (mut taken, mut declined) = (0, 0);
        let mut t = 0.0;
        for n in 0..400 {
            let h = 0.01 + 0.08 * ((n % 7) as f64 / 7.0);
            let (a, b): (Vec<_>, Vec<_>) =
                (0..8).map(|i| (jets_at(i, t), jets_at(i, t + h))).unzip();
            // The vector screens of every lane at once, as the integrator
            // makes them, and each lane's scalar screen, which must agree
            // bit for bit.
            let scale = JetScale::new(F64x8::splat(h));
            let lanes_of = |jets: &[Jets<f64>], s: usize| -> [F64x8; 3] {
                std::array::from_fn(|k| F64x8(std::array::from_fn(|i| jets[i].signals()[s][k])))
            };
            let screens: [SignalScreenLanes<F64x8>; 4] = std::array::from_fn(|s| {
                let (ja, jb) = (lanes_of(&a, s), lanes_of(&b, s));
                let (bounds, monotone) = jet_screen(&scale, ja, jb);
                SignalScreenLanes {
                    bounds,
                    monotone,
                    end: jb[0],
                }
            });
            let speed_hi = jet_bounds(&scale, lanes_of(&a, 5), lanes_of(&b, 5)).1;
            let mut scalar = Vec::new();
            for i in 0..8 {
                let (sa, sb) = (a[i].signals(), b[i].signals());
                let one = JetScale::new(h);
                let per_signal: [SignalScreen; 4] =
                    std::array::from_fn(|s| SignalScreen::of(&one, *sa[s], *sb[s]));
                let speed = jet_bounds(&one, *sa[5], *sb[5]).1;
                for (s, screen) in per_signal.iter().enumerate() {
                    let (lo, hi) = screens[s].bounds;
                    assert_eq!(screen.bounds.0.to_bits(), lo.lane(i).to_bits());
                    assert_eq!(screen.bounds.1.to_bits(), hi.lane(i).to_bits());
                    assert_eq!(
                        screen.monotone,
                        F64x8::bits(screens[s].monotone) >> i & 1 == 1
                    );
                }
                assert_eq!(speed.to_bits(), speed_hi.lane(i).to_bits());
                scalar.push((per_signal, speed));
            }
            let slipping =
                F64x8(std::array::from_fn(|i| (i % 3) as f64)).lt(F64x8::splat(n as f64 % 2.0));
            let times = (
                F64x8::splat(t),
                F64x8::splat(t) + F64x8::splat(h),
                F64x8::splat(h),
            );
            let (next, ok) = lanes.step(times, &screens, speed_hi, slipping);
            for (i, acc) in accs.iter_mut().enumerate() {
                let (sa, sb) = (a[i].signals(), b[i].signals());
                let (per_signal, speed) = scalar[i];
                acc.step_screened(
                    t,
                    h,
                    per_signal,
                    speed,
                    F64x8::bits(slipping) >> i & 1 == 1,
                    |s| (*sa[s], *sb[s]),
                );
                if F64x8::bits(ok) >> i & 1 == 1 {
                    taken += 1;
                    let mut from_lanes = *acc;
                    next.write_lane(i, &mut from_lanes);
                    // Debug prints every f64 exactly, and NaN (t90 before
                    // the crossing) equal to itself.
                    let same = format!("{from_lanes:?}") == format!("{acc:?}");
                    assert!(same, "lane {i} step {n}: {from_lanes:?} against {acc:?}");
                } else {
                    declined += 1;
                }
            }
            lanes = AccumulatorLanes::select(ok, &next, &lanes);
            for (i, acc) in accs.iter().enumerate() {
                if F64x8::bits(ok) >> i & 1 == 0 {
                    lanes.set_lane(i, acc);
                }
            }
            t += h;
        }
        assert!(
            taken > 1000 && declined > 100,
            "{taken} taken, {declined} declined"
        );
    }
}
