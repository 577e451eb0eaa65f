//! The vector fast path: the accepted steps that change no region, end no
//! run and move no figure in a way that needs a search are taken for all
//! lanes at once, with no lane looked at alone.
//!
//! Most steps of a run are such steps, and [`super::fast_step`] took them
//! one lane at a time: some twenty scalar comparisons and branches per lane
//! and step, which cost more than half as much as the Rodas5P step itself.
//! [`FastLanes`] keeps a vector copy of what those steps read and write, and
//! makes the same comparisons with the same operations, so a run's bits do
//! not depend on which path took its steps.

use crate::lanes::Lanes;
use crate::metrics::{AccumulatorLanes, SignalScreenLanes};
use crate::model::Jets;
use crate::solver::SolverOptions;

use super::{LaneRun, Screen, slip_span, speed_span};

/// The vector copy of each lane's [`LaneRun`] that the fast path needs.
///
/// The `LaneRun` stays the record; a lane's copy is set from it with
/// [`FastLanes::set_lane`] whenever scalar code has changed it, and written
/// back with [`FastLanes::write_lane`] before scalar code looks at it.
#[derive(Default)]
pub(super) struct FastLanes<L: Lanes> {
    /// The lane's time, s.
    pub(super) t: L,
    /// The step to attempt next, s.
    pub(super) h: L,
    t_end: L,
    /// `t_end·(1 − 1e-14)`: a step that reaches it ends the run.
    end_guard: L,
    /// Slip (rad/s) and speed (m/s) spans of the lane's regions.
    slip_span: (L, L),
    speed_span: (L, L),
    /// 1 where the lane's run may take a fast step: there is one, it has no
    /// landing pending and its last attempt was not rejected; else 0.
    open: L,
    /// 1 where the clutch slips in the lane's mode, else 0.
    slipping: L,
    /// Attempts left before the step limit, and fast steps taken since the
    /// lane was last set.
    budget: L,
    taken: L,
    acc: AccumulatorLanes<L>,
}

impl<L: Lanes> FastLanes<L> {
    /// Every lane closed. A lane without a run still steps, with h = 1.
    pub(super) fn new() -> Self {
        Self {
            h: L::splat(1.0),
            ..Self::default()
        }
    }

    /// Set lane `i` from its run, or close it when it has none.
    pub(super) fn set_lane(&mut self, i: usize, run: Option<&LaneRun>, options: &SolverOptions) {
        self.taken.set_lane(i, 0.0);
        let Some(run) = run else {
            self.open.set_lane(i, 0.0);
            return;
        };
        self.t.set_lane(i, run.t);
        self.h.set_lane(i, run.h);
        self.t_end.set_lane(i, run.t_end);
        self.end_guard.set_lane(i, run.t_end * (1.0 - 1e-14));
        let band = run.driveline.band_rad_s;
        let slip = slip_span(run.mode.band, band);
        let speed = speed_span(run.mode.roll);
        self.slip_span.0.set_lane(i, slip.0);
        self.slip_span.1.set_lane(i, slip.1);
        self.speed_span.0.set_lane(i, speed.0);
        self.speed_span.1.set_lane(i, speed.1);
        let open = run.landing.is_none() && !run.after_reject;
        self.open.set_lane(i, f64::from(u8::from(open)));
        let slipping = run.mode.band.is_slipping();
        self.slipping.set_lane(i, f64::from(u8::from(slipping)));
        let budget = options.max_steps.saturating_sub(run.attempts);
        self.budget.set_lane(i, budget as f64);
        self.acc.set_lane(i, &run.acc);
    }

    /// Write what the fast path has changed in lane `i` back into its run.
    pub(super) fn write_lane(&self, i: usize, run: &mut LaneRun) {
        let taken = self.taken.lane(i) as u64;
        run.t = self.t.lane(i);
        run.h = self.h.lane(i);
        run.steps += taken;
        run.attempts += taken;
        self.acc.write_lane(i, &mut run.acc);
    }

    /// Take the step just attempted (error norm `norm`, step ratio before
    /// its limits `raw_ratio`, screen `screen`, jets at its end `jets_new`)
    /// in every lane where [`super::fast_step`] would take it without a
    /// search; returns those lanes. Their states are the caller's to
    /// advance.
    #[inline(always)]
    pub(super) fn step(
        &mut self,
        screen: &Screen<L>,
        jets_new: &Jets<L>,
        (norm, raw_ratio): (L, L),
        options: &SolverOptions,
    ) -> L::Mask {
        let (zero, one) = (L::splat(0.0), L::splat(1.0));
        let t1 = self.t + self.h;
        let (slip, speed) = (screen.bounds[4], screen.bounds[5]);
        // `fast_step`'s tests, written the same way round so that NaN
        // fails them here too.
        let routine = norm.le(one)
            & screen.finite_probe.le(zero)
            & zero.le(screen.finite_probe)
            & zero.lt(self.open)
            & self.taken.lt(self.budget)
            & t1.lt(self.end_guard)
            & self.slip_span.0.le(slip.0)
            & slip.1.le(self.slip_span.1)
            & self.speed_span.0.le(speed.0)
            & speed.1.le(self.speed_span.1);
        let screens = [
            tracked(screen, jets_new, 0),
            tracked(screen, jets_new, 1),
            tracked(screen, jets_new, 2),
            tracked(screen, jets_new, 3),
        ];
        let (acc, figures_fine) = self.acc.step(
            (self.t, t1, self.h),
            &screens,
            speed.1,
            zero.lt(self.slipping),
        );
        let take = routine & figures_fine;
        // `next_step` after `step_ratio_given(err, raw, false)`.
        let ratio = SolverOptions::accepted_step_ratio(norm, raw_ratio);
        let remaining = self.t_end - t1;
        let next = (self.h * ratio).min(L::splat(options.max_step_s));
        let h_next = L::select((remaining * L::splat(1.0 - 1e-3)).le(next), remaining, next);
        // Assigned whole when every lane takes its step, as most do: a
        // blend stored back over one of its operands is a slow masked
        // store on AVX2 (see `super::integrate`).
        if L::all(take) {
            self.t = t1;
            self.h = h_next;
            self.taken = self.taken + one;
            self.acc = acc;
        } else {
            self.t = L::select(take, t1, self.t);
            self.h = L::select(take, h_next, self.h);
            self.taken = L::select(take, self.taken + one, self.taken);
            self.acc = AccumulatorLanes::select(take, &acc, &self.acc);
        }
        take
    }
}

/// The screen of tracked signal `s`. Not a closure: those are not always
/// inlined into the caller's target features.
#[inline(always)]
fn tracked<L: Lanes>(screen: &Screen<L>, jets_new: &Jets<L>, s: usize) -> SignalScreenLanes<L> {
    SignalScreenLanes {
        bounds: screen.bounds[s],
        monotone: screen.monotone[s],
        end: jets_new.signals()[s][0],
    }
}
