//! Integration: a Rosenbrock method written once over [`Lanes`], so one
//! step advances one run or a lane group's side by side, and the dense output the
//! figures are taken from.
//!
//! The solver knows stages, error control and step sizes; the model
//! supplies f(y) and the solution of (I/(hγ) − J)·k = r through
//! [`RosenbrockSystem`], because only the model knows the structure that
//! makes that solve cheap.

pub mod hermite;
pub mod rodas5p;

use crate::lanes::Lanes;

/// A system a Rosenbrock method can integrate.
pub trait RosenbrockSystem<L: Lanes, const N: usize> {
    /// The factored matrix I/(hγ) − J(y).
    type Factor;
    /// dy = f(y).
    fn rhs(&self, y: &[L; N], dy: &mut [L; N]);
    /// Factor I/(hγ) − J(y) for `hg` = hγ.
    fn factor(&self, y: &[L; N], hg: L) -> Self::Factor;
    /// Solve (I/(hγ) − J)·k = r.
    fn solve(&self, w: &Self::Factor, r: &[L; N], k: &mut [L; N]);
}

/// Settings of the integrator. The defaults are the ones every golden case
/// of `../shared/reference` is checked at; there is no faster, less
/// accurate mode.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SolverOptions {
    /// Relative tolerance on the local error estimate. Default 1e-6: the
    /// golden cases then sit at under 7 % of their tolerances. At 1e-8
    /// W1 took 233 steps a run against 110 (atol 1e-6, longest step 1 s),
    /// for margins nobody needs; at 2e-6 the worst margin tripled
    /// (clutch_defl_swing, to 19 %) for 4 % fewer steps.
    pub rtol: f64,
    /// Absolute tolerance, in units of each state's scale (the driver's
    /// `ATOL_SCALE`: 0.01 rad for deflections, 1 rad/s for most speeds).
    /// Default 2e-5: at 1e-6 W1 took 110 steps a run instead of 96
    /// (longest step 1 s) for the same golden margins (5.4 against 6.1 %
    /// of the tolerance at worst); at 5e-5 the traces drift towards the
    /// 1e-5 of their range that `tests/reference.rs` allows.
    pub atol: f64,
    /// First step tried, s. Default 1e-5.
    pub initial_step_s: f64,
    /// Longest step, s. Default 1.5: past the shuffle's transient the
    /// car only gathers speed, and the error estimate asks for steps of
    /// several seconds, but the quintic dense output of the acceleration
    /// is then off by more than 1e-5 of its range between the step's ends
    /// (1.3e-5 at steps of 2 s, third gear at 200 N·m, against 8.5e-6 at
    /// 1.5 s). At 1 s W1 took 98 steps a run against 90; the golden
    /// margins are the same at 1, 1.5 and 10 s.
    pub max_step_s: f64,
    /// Steps (accepted and rejected) before a run is given up. Default 1e6.
    pub max_steps: u64,
    /// Shortest step before a run fails with a step-size underflow, s.
    /// Default 1e-12.
    pub min_step_s: f64,
}

impl Default for SolverOptions {
    fn default() -> Self {
        Self {
            rtol: 1e-6,
            atol: 2e-5,
            initial_step_s: 1e-5,
            max_step_s: 1.5,
            max_steps: 1_000_000,
            min_step_s: 1e-12,
        }
    }
}

/// Safety factor on the optimal step-size estimate.
pub const SAFETY: f64 = 0.9;
/// Smallest step-size ratio between two steps.
pub const FAC_MIN: f64 = 0.2;
/// Largest step-size ratio between two steps.
pub const FAC_MAX: f64 = 5.0;

impl SolverOptions {
    /// Step-size ratio for an error norm `err` (1 is on target).
    pub fn step_ratio(err: f64, after_reject: bool) -> f64 {
        Self::step_ratio_given(err, Self::raw_step_ratio(err), after_reject)
    }

    /// SAFETY·err^(−1/5), lane-wise, before the limits that
    /// [`SolverOptions::step_ratio_given`] applies: computed for several
    /// lanes at once, it is the same bits as for one.
    #[inline(always)]
    pub fn raw_step_ratio<L: Lanes>(err: L) -> L {
        L::splat(SAFETY) * inv_fifth_root(err)
    }

    /// [`SolverOptions::step_ratio`] from `raw` =
    /// [`SolverOptions::raw_step_ratio`]`(err)`.
    #[inline]
    pub fn step_ratio_given(err: f64, raw: f64, after_reject: bool) -> f64 {
        let max = if after_reject { 1.0 } else { FAC_MAX };
        if !err.is_finite() {
            return FAC_MIN;
        }
        // Below this the ratio is FAC_MAX anyway (and subnormals would
        // upset the bit trick of `inv_fifth_root`).
        if err < 1e-30 {
            return max;
        }
        raw.clamp(FAC_MIN, max)
    }

    /// [`SolverOptions::step_ratio_given`] after an accepted step, in
    /// every lane, for error norms `0 ≤ err ≤ 1` (the only ones it is used
    /// for): the same bits as the scalar call without a reject before.
    #[inline(always)]
    pub fn accepted_step_ratio<L: Lanes>(err: L, raw: L) -> L {
        // `raw` is finite here, where `max` then `min` is `clamp`.
        let clamped = raw.max(L::splat(FAC_MIN)).min(L::splat(FAC_MAX));
        L::select(err.lt(L::splat(1e-30)), L::splat(FAC_MAX), clamped)
    }
}

const _: () = assert!(
    rodas5p::ERROR_ORDER == 5.0,
    "inv_fifth_root is err^(-1/ERROR_ORDER)"
);

/// x^(−1/5) for normal x > 0, to about 1e-12 relative: the step-size
/// controller needs it every step, and libm's `pow` was 6 % of a sweep. A
/// bit-level first guess (within 20 %) and six Newton steps on y⁵·x = 1.
#[inline(always)]
fn inv_fifth_root<L: Lanes>(x: L) -> L {
    const ONE_BITS: u64 = 0x3ff0_0000_0000_0000;
    // The guess is integer work on each lane's bits; the Newton steps run
    // on all lanes at once.
    let mut y = L::splat(0.0);
    for i in 0..L::WIDTH {
        let guess_bits = ONE_BITS / 5 * 6 - x.lane(i).to_bits() / 5;
        y.set_lane(i, f64::from_bits(guess_bits));
    }
    let (six, fifth) = (L::splat(6.0), L::splat(0.2));
    for _ in 0..6 {
        let y2 = y * y;
        // × 0.2, not ÷ 5: a division would be most of the latency.
        y = y * (six - x * y2 * y2 * y) * fifth;
    }
    y
}

/// RMS of err/(atol + rtol·max(|y|, |y_new|)), lane-wise.
#[inline(always)]
pub fn error_norm<L: Lanes, const N: usize>(
    err: &[L; N],
    y: &[L; N],
    y_new: &[L; N],
    atol: &[L; N],
    rtol: L,
) -> L {
    let mut sum = L::splat(0.0);
    for i in 0..N {
        let scale = rtol.mul_add(y[i].abs().max(y_new[i].abs()), atol[i]);
        let e = err[i] / scale;
        sum = e.mul_add(e, sum);
    }
    (sum / L::splat(N as f64)).sqrt()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn error_norm_is_the_rms_of_scaled_errors() {
        // Scales atol + rtol·max(|y|, |y_new|): 1 + 0.5·2 = 2 and
        // 1 + 0.5·|−6| = 4, so the scaled errors are 3 and 4.
        let norm = error_norm(&[6.0, 16.0], &[2.0, 1.0], &[0.0, -6.0], &[1.0, 1.0], 0.5);
        assert_eq!(norm, (12.5f64).sqrt());
    }

    #[test]
    fn accepted_step_ratio_is_the_scalar_ratio() {
        use crate::lanes::F64x8;
        let errs = [0.0, 1e-31, 1e-30, 3e-12, 1e-5, 0.01, 0.5, 1.0];
        let err = F64x8(errs);
        let ratio = SolverOptions::accepted_step_ratio(err, SolverOptions::raw_step_ratio(err));
        for (i, e) in errs.into_iter().enumerate() {
            let want = SolverOptions::step_ratio(e, false);
            assert_eq!(ratio.lane(i).to_bits(), want.to_bits(), "err {e}");
        }
        // Closed forms: FAC_MAX below 1e-30 and where 0.9·err^(−1/5) > 5,
        // 0.9·err^(−1/5) in between.
        for i in [0, 1, 4] {
            assert_eq!(ratio.lane(i), FAC_MAX, "lane {i}");
        }
        for (i, e) in [(6, 0.5), (7, 1.0)] {
            let want = 0.9 * f64::powf(e, -0.2);
            assert!(
                (ratio.lane(i) - want).abs() < 1e-11 * want,
                "err {e}: {}",
                ratio.lane(i)
            );
        }
    }

    #[test]
    fn inv_fifth_root_matches_pow() {
        for k in -300..300 {
            let x = 1.7f64.powi(k) * 1.2345;
            if !(1e-30..1e30).contains(&x) {
                continue;
            }
            let exact = x.powf(-0.2);
            let fast = inv_fifth_root::<f64>(x);
            assert!((fast / exact - 1.0).abs() < 1e-12, "{x}: {fast} vs {exact}");
        }
    }

    /// The harmonic oscillator y'' = −y, exact solution (cos t, sin t).
    struct Oscillator;

    impl RosenbrockSystem<f64, 3> for Oscillator {
        type Factor = (f64, f64);
        fn rhs(&self, y: &[f64; 3], dy: &mut [f64; 3]) {
            // Third state is time, so the system is autonomous.
            dy[0] = -y[1];
            dy[1] = y[0];
            dy[2] = 1.0;
        }
        fn factor(&self, _y: &[f64; 3], hg: f64) -> (f64, f64) {
            (hg, 1.0 / (1.0 + hg * hg))
        }
        fn solve(&self, w: &(f64, f64), r: &[f64; 3], k: &mut [f64; 3]) {
            // (σI − J)k = r with J = [[0,-1],[1,0]]: k = hg·(I − hg·J)^-1 r.
            let (hg, det) = *w;
            k[0] = hg * (r[0] - hg * r[1]) * det;
            k[1] = hg * (r[1] + hg * r[0]) * det;
            k[2] = hg * r[2];
        }
    }

    fn oscillator_error(steps: usize) -> f64 {
        let sys = Oscillator;
        let t_end = 2.0;
        let h = t_end / steps as f64;
        let mut y = [1.0, 0.0, 0.0];
        for _ in 0..steps {
            let mut f = [0.0; 3];
            sys.rhs(&y, &mut f);
            let (mut yn, mut e) = ([0.0; 3], [0.0; 3]);
            rodas5p::step(&sys, &y, &f, h, &mut yn, &mut e);
            y = yn;
        }
        ((y[0] - t_end.cos()).powi(2) + (y[1] - t_end.sin()).powi(2)).sqrt()
    }

    #[test]
    fn rodas5p_converges_at_fifth_order() {
        let e1 = oscillator_error(20);
        let e2 = oscillator_error(40);
        let order = (e1 / e2).log2();
        assert!(order > 4.7 && order < 6.5, "order {order} ({e1}, {e2})");
    }

    /// The stiff test system y' = λ·(y − cos t) − sin t, exact solution
    /// cos t from y(0) = 1, at λ = −2.7·10⁵ (MODEL.md's narrowest band).
    struct StiffDecay {
        lambda: f64,
    }

    impl RosenbrockSystem<f64, 2> for StiffDecay {
        type Factor = (f64, f64);
        fn rhs(&self, y: &[f64; 2], dy: &mut [f64; 2]) {
            let t = y[1];
            dy[0] = self.lambda * (y[0] - t.cos()) - t.sin();
            dy[1] = 1.0;
        }
        fn factor(&self, y: &[f64; 2], hg: f64) -> (f64, f64) {
            (hg, y[1])
        }
        fn solve(&self, w: &(f64, f64), r: &[f64; 2], k: &mut [f64; 2]) {
            // J = [[λ, λ·sin t − cos t], [0, 0]].
            let (hg, t) = *w;
            k[1] = hg * r[1];
            k[0] = (r[0] + (self.lambda * t.sin() - t.cos()) * k[1]) / (1.0 / hg - self.lambda);
        }
    }

    #[test]
    fn rodas5p_is_stable_far_beyond_the_explicit_limit() {
        // h·|λ| = 2.7e4: an explicit method would explode; L-stability damps
        // the fast mode and the slow solution stays accurate.
        let sys = StiffDecay { lambda: -2.7e5 };
        let h = 0.1;
        let mut y = [1.0, 0.0];
        for _ in 0..10 {
            let mut f = [0.0; 2];
            sys.rhs(&y, &mut f);
            let (mut yn, mut e) = ([0.0; 2], [0.0; 2]);
            rodas5p::step(&sys, &y, &f, h, &mut yn, &mut e);
            y = yn;
        }
        assert!((y[0] - 1.0f64.cos()).abs() < 1e-6, "{}", y[0]);
    }
}
