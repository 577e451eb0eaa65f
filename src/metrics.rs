//! The figures of METRICS.md, accumulated step by step from the dense
//! output while integrating: no trajectory is kept.
//!
//! Each step hands over the signal jets (value and two derivatives) at both
//! of its ends; the quintic through them is searched for the extrema, the
//! t90 crossing and the window ends, so the figures are those of the
//! continuous solution, not of samples.

use crate::model::Jets;
use crate::solver::hermite::{Quintic, is_monotone, slope_bounds};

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
    fn unchanged_by(&self, t0: f64, (lo, hi): (f64, f64)) -> bool {
        hi <= self.peak && (self.window_end_s <= t0 || lo >= self.trough)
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
            if self.window_end_s > prev && self.window_end_s < t {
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
        if self.window_end_s > t0 && self.window_end_s < t {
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
    pub fn step(&mut self, t0: f64, h: f64, a: &Jets<f64>, b: &Jets<f64>, slipping: bool) {
        let (sa, sb) = (a.signals(), b.signals());
        let screen = |s: usize| {
            let q = Quintic::from_jets(*sa[s], *sb[s], h);
            SignalScreen {
                bounds: q.bounds(),
                monotone: is_monotone(slope_bounds(&q.c)),
            }
        };
        self.step_screened(
            t0,
            h,
            [screen(0), screen(1), screen(2), screen(3)],
            screen(5).bounds.1,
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
                let screen = SignalScreen {
                    bounds: q.bounds(),
                    monotone: is_monotone(slope_bounds(&q.c)),
                };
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
}
