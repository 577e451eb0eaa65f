//! The peak of the gain from engine torque to axle deflection (the
//! `frf_peak_hz` and `frf_peak_gain` figures), for many linear models at
//! once in SIMD lanes.
//!
//! Every run of a sweep needs it, so it is shaped for throughput: the gain
//! is evaluated on a fixed log grid (the same frequencies for every run),
//! each local maximum of the grid is refined by a golden-section search of
//! a fixed number of iterations, and both phases run a lane group's width
//! of models (or of candidate brackets) at once. Each lane does exactly the scalar
//! arithmetic, so a model's peak is the same bits alone or in a batch.
//!
//! Both phases take the gain as a ratio of polynomials in ω² whose
//! coefficients come from the driveline's chain of elements
//! ([`ModelLanes`]): some 20 operations a point for the gain and 40 for
//! its slope, where the complex continuants of the dynamic stiffness,
//! which this replaced, took some 70 and 200.

use std::sync::OnceLock;

use super::linear::{FRF_MAX_HZ, FRF_MIN_HZ, LinearModel};
use crate::lanes::Lanes;

/// Points of the log grid over [`FRF_MIN_HZ`, `FRF_MAX_HZ`]: neighbours
/// 2.6 % apart, so a peak is bracketed even at the lightest damping the
/// parameter domain allows.
pub const GRID_POINTS: usize = 240;
/// Golden-section iterations: they shrink a bracket of two grid spacings
/// (5.2 % of its frequency) to 1.6·10⁻⁴ of its frequency, where gains differ
/// far above rounding even on the flattest peaks; the root of the gain's
/// slope in what is left ([`ModelLanes::axle_gain_slope`]) is the peak.
pub const GOLDEN_ITERATIONS: usize = 12;
/// Regula falsi iterations on the slope after golden section: from a
/// bracket of 1.6·10⁻⁴ relative they bring the peak within some 10⁻¹² of
/// its frequency, where the slope's rounding leaves it (5·10⁻¹³ at worst
/// over 20,000 random models, against sixty iterations, with the slope of
/// the continuants; the chain form's peaks are within 7·10⁻¹³ of theirs on
/// the shipped sweeps). Eight leave 4·10⁻¹¹; golden section alone left
/// 10⁻⁷ on the golden cases.
pub const ROOT_ITERATIONS: usize = 14;

/// The grid's angular frequencies, rad/s; the ends are exactly 2π·0.1 and
/// 2π·50.
fn grid_rad_s() -> &'static [f64; GRID_POINTS] {
    static GRID: OnceLock<[f64; GRID_POINTS]> = OnceLock::new();
    GRID.get_or_init(|| {
        let (lo, hi) = (FRF_MIN_HZ.ln(), FRF_MAX_HZ.ln());
        let two_pi = 2.0 * std::f64::consts::PI;
        std::array::from_fn(|i| {
            if i == 0 {
                two_pi * FRF_MIN_HZ
            } else if i + 1 == GRID_POINTS {
                two_pi * FRF_MAX_HZ
            } else {
                two_pi * (lo + (hi - lo) * i as f64 / (GRID_POINTS - 1) as f64).exp()
            }
        })
    })
}

/// |axle deflection / Tm|² of up to `L::WIDTH` linear models, one per
/// lane, as a ratio of polynomials in ω².
///
/// In the chain's coordinates ([`crate::model::modes::Chain`]: θm, θs,
/// N·θt, N·x/r) the dynamic stiffness is tridiagonal, with diagonal hᵢ +
/// zᵢ₋₁ + zᵢ and off-diagonal −zᵢ, where hᵢ = λ²Jᵢ + λcᵢ is an inertia
/// with its ground damper and zᵢ = λbᵢ + kᵢ a link. Driven at the engine,
/// its adjugate gives the axle link's deflection N·(θs/N − θt) as
/// z₀·(h₂h₃ + (h₂ + h₃)·z₂)/det, and det = λ·Q(λ) with Q the chain's
/// characteristic polynomial. h₂ and h₃ share the factor λ (J₂λ + c₂ and
/// J₃λ + c₃ left), which cancels that of det, so
///
/// gain² = |z₀(jω)|²·|R(jω)|² / (N²·|Q(jω)|²), R = λ·g₂g₃ + (g₂ + g₃)·z₂,
///
/// with gᵢ = Jᵢλ + cᵢ. Every coefficient is a sum of products of the
/// elements, which are ≥ 0, so they carry no cancellation, however stiff
/// or soft the driveline. A polynomial p(λ) at λ = jω is re(ω²) +
/// jω·im(ω²), its even and odd coefficients in alternating signs, and
/// |p|² = re² + ω²·im²: only the two sums cancel near a resonance, as the
/// entries k − ω²m of the dynamic stiffness do. The gain agrees with a
/// complex solve of the dynamic stiffness to 5·10⁻¹¹ at worst over the
/// parameter domain ([`tests`]).
#[derive(Clone, Copy, Default)]
struct ModelLanes<L> {
    /// k₀² and b₀² of the clutch link: |z₀(jω)|² = k₀² + ω²·b₀².
    clutch_spring_sq: L,
    clutch_damper_sq: L,
    /// R's even and odd coefficients, signs alternating, lowest first.
    downstream_even: [L; 2],
    downstream_odd: [L; 2],
    /// Q's, likewise.
    det_even: [L; 4],
    det_odd: [L; 4],
    inv_n_sq: L,
}

/// |p(jω)|² = re(x)² + x·im(x)² for x = ω², from p's even and odd
/// coefficients in alternating signs, lowest first (see [`ModelLanes`]).
/// Its own loop: written as [`norm_sq_and_derivative_at`]'s value, the
/// unused derivative was not all dropped (0.35 M more instructions a W1
/// process, in the grid scan).
#[inline(always)]
fn norm_sq_at<L: Lanes, const N: usize>(even: &[L; N], odd: &[L; N], x: L) -> L {
    let (mut re, mut im) = (even[N - 1], odd[N - 1]);
    for k in (0..N - 1).rev() {
        re = re.mul_add(x, even[k]);
        im = im.mul_add(x, odd[k]);
    }
    re.mul_add(re, x * im * im)
}

/// [`norm_sq_at`] and its derivative in x, 2·(re·re' + x·im·im') + im².
#[inline(always)]
fn norm_sq_and_derivative_at<L: Lanes, const N: usize>(
    even: &[L; N],
    odd: &[L; N],
    x: L,
) -> (L, L) {
    let (mut re, mut im) = (even[N - 1], odd[N - 1]);
    let (mut dre, mut dim) = (L::splat(0.0), L::splat(0.0));
    for k in (0..N - 1).rev() {
        dre = dre.mul_add(x, re);
        dim = dim.mul_add(x, im);
        re = re.mul_add(x, even[k]);
        im = im.mul_add(x, odd[k]);
    }
    let value = re.mul_add(re, x * im * im);
    let derivative = L::splat(2.0).mul_add(re.mul_add(dre, x * im * dim), im * im);
    (value, derivative)
}

impl ModelLanes<f64> {
    /// One model's coefficients. Inlined into the caller's target
    /// features: the characteristic polynomial's fused multiply-adds are
    /// calls to `fma` without them.
    #[inline(always)]
    fn of(m: &LinearModel) -> Self {
        let c = &m.chain;
        let (j2, j3) = (c.inertia[2], c.inertia[3]);
        let (c2, c3) = (c.ground_damper[2], c.ground_damper[3]);
        let (k2, b2) = (c.link_spring[2], c.link_damper[2]);
        // R = (c₂+c₃)k₂ + (c₂c₃ + (J₂+J₃)k₂ + (c₂+c₃)b₂)·λ
        //     + (J₂c₃ + c₂J₃ + (J₂+J₃)b₂)·λ² + J₂J₃·λ³.
        let downstream = [
            (c2 + c3) * k2,
            c2 * c3 + (j2 + j3) * k2 + (c2 + c3) * b2,
            j2 * c3 + c2 * j3 + (j2 + j3) * b2,
            j2 * j3,
        ];
        let det = c.characteristic_polynomial();
        let alternate = |k: usize| if k.is_multiple_of(2) { 1.0 } else { -1.0 };
        Self {
            clutch_spring_sq: c.link_spring[0] * c.link_spring[0],
            clutch_damper_sq: c.link_damper[0] * c.link_damper[0],
            downstream_even: std::array::from_fn(|k| alternate(k) * downstream[2 * k]),
            downstream_odd: std::array::from_fn(|k| alternate(k) * downstream[2 * k + 1]),
            det_even: std::array::from_fn(|k| alternate(k) * det[2 * k]),
            det_odd: std::array::from_fn(|k| alternate(k) * det[2 * k + 1]),
            inv_n_sq: 1.0 / (m.n * m.n),
        }
    }
}

impl<L: Lanes> ModelLanes<L> {
    /// Put a model's coefficients ([`ModelLanes::of`]) into lane `i`.
    #[inline(always)]
    fn set_lane(&mut self, i: usize, m: &ModelLanes<f64>) {
        self.clutch_spring_sq.set_lane(i, m.clutch_spring_sq);
        self.clutch_damper_sq.set_lane(i, m.clutch_damper_sq);
        for k in 0..2 {
            self.downstream_even[k].set_lane(i, m.downstream_even[k]);
            self.downstream_odd[k].set_lane(i, m.downstream_odd[k]);
        }
        for k in 0..4 {
            self.det_even[k].set_lane(i, m.det_even[k]);
            self.det_odd[k].set_lane(i, m.det_odd[k]);
        }
        self.inv_n_sq.set_lane(i, m.inv_n_sq);
    }

    /// |z₀|² = k₀² + x·b₀² of the clutch link at x = ω².
    #[inline(always)]
    fn clutch_sq(&self, x: L) -> L {
        self.clutch_damper_sq.mul_add(x, self.clutch_spring_sq)
    }

    /// |axle deflection / Tm|² at angular frequency `w`, rad/s.
    #[inline(always)]
    fn axle_gain_sq(&self, w: L) -> L {
        let x = w * w;
        let clutch = self.clutch_sq(x);
        let downstream = norm_sq_at(&self.downstream_even, &self.downstream_odd, x);
        let det = norm_sq_at(&self.det_even, &self.det_odd, x);
        clutch * downstream * self.inv_n_sq / det
    }

    /// A quantity with the sign of d|axle deflection / Tm|²/dω at `w` > 0:
    /// with the gain² written as Z·R/Q over x = ω² (Z = |z₀|², R = |R|², Q
    /// = |Q|², see [`ModelLanes`]), it is (Z'·R + Z·R')·Q − Z·R·Q', the
    /// numerator of its derivative in x, which has the sign of that in ω.
    ///
    /// The peak is where this changes sign. Its root is located to rounding,
    /// where comparing gains near a maximum, which is flat to second order,
    /// tells frequencies apart only to the square root of it (some 10⁻⁸
    /// relative, 1.1·10⁻⁷ on the flattest peak of the golden cases).
    #[inline(always)]
    fn axle_gain_slope(&self, w: L) -> L {
        let x = w * w;
        let clutch = self.clutch_sq(x);
        let (r, dr) = norm_sq_and_derivative_at(&self.downstream_even, &self.downstream_odd, x);
        let (q, dq) = norm_sq_and_derivative_at(&self.det_even, &self.det_odd, x);
        let numerator = clutch * r;
        let d_numerator = self.clutch_damper_sq.mul_add(r, clutch * dr);
        d_numerator.mul_add(q, -(numerator * dq))
    }

    /// The peak in each lane's bracket `(lo, hi)`: where the slope is
    /// positive at `lo` and negative at `hi`, its root by
    /// [`ROOT_ITERATIONS`] of Illinois regula falsi, which keeps the
    /// bracket; elsewhere, or should the root be no maximum (a gain below
    /// golden section's by more than rounding), `golden`, as (ω, gain²).
    ///
    /// The method of [`crate::solver::hermite::refine_root`], lane-wise and
    /// with a fixed count instead of its early exit, so that a lane's bits
    /// do not depend on its batch: calling that one bracket at a time cost
    /// 2.2 µs a model, more than the whole search does now.
    #[inline(always)]
    fn polish(&self, (mut lo, mut hi): (L, L), golden: (L, L)) -> (L, L) {
        let (zero, half, one) = (L::splat(0.0), L::splat(0.5), L::splat(1.0));
        let mut s_lo = self.axle_gain_slope(lo);
        let mut s_hi = self.axle_gain_slope(hi);
        // 1 where the bracket holds a falling zero of the slope.
        let falls = zero.select_lt(s_lo, s_hi.select_lt(zero, one, zero), zero);
        // Which end the last step moved: 1 for lo, −1 for hi.
        let mut side = zero;
        let mut x = golden.0;
        for _ in 0..ROOT_ITERATIONS {
            let mid = half * (lo + hi);
            let secant = (lo * s_hi - hi * s_lo) / (s_hi - s_lo);
            // The secant point when strictly inside (never NaN then).
            x = lo.select_lt(secant, secant.select_lt(hi, secant, mid), mid);
            let s = self.axle_gain_slope(x);
            // 1 where the slope still rises at x: the peak is above it.
            let rises = zero.select_lt(s, one, zero);
            // Illinois: an end kept twice running has its slope halved.
            let halve_hi = half.select_lt(side, half, one);
            let halve_lo = side.select_lt(-half, half, one);
            lo = half.select_lt(rises, x, lo);
            s_hi = half.select_lt(rises, s_hi * halve_hi, s);
            s_lo = half.select_lt(rises, s, s_lo * halve_lo);
            hi = half.select_lt(rises, hi, x);
            side = half.select_lt(rises, one, -one);
        }
        let gain_sq = self.axle_gain_sq(x);
        // Near a maximum two points' gains differ by rounding only.
        let floor = golden.1 * L::splat(1.0 - 1e-9);
        let keep = half.select_lt(falls, gain_sq.select_lt(floor, zero, one), zero);
        (
            half.select_lt(keep, x, golden.0),
            half.select_lt(keep, gain_sq, golden.1),
        )
    }
}

/// A bracket around one local maximum of a model's grid.
#[derive(Clone, Copy)]
struct Candidate {
    model: usize,
    lo_rad_s: f64,
    hi_rad_s: f64,
}

/// Frequency (Hz) and gain (rad/(N·m)) of the peak of |axle deflection /
/// Tm| over [`FRF_MIN_HZ`, `FRF_MAX_HZ`] for every model, `L::WIDTH` at a
/// time. The highest of the refined local maxima and the two ends wins
/// (the first in frequency order on a tie).
pub fn axle_gain_peaks<L: Lanes>(models: &[LinearModel]) -> Vec<(f64, f64)> {
    #[cfg(target_arch = "x86_64")]
    {
        if std::arch::is_x86_feature_detected!("avx512f") {
            // SAFETY: the CPU has AVX-512F, checked just above.
            return unsafe { peaks_avx512::<L>(models) };
        }
        if std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma")
        {
            // SAFETY: the CPU has AVX2 and FMA, checked just above.
            return unsafe { peaks_avx2::<L>(models) };
        }
    }
    peaks::<L>(models)
}

// Compiled for the wider registers the lanes need; the same IEEE
// operations, so the same bits on every path. The fused multiply-adds
// round once on every path too; without the FMA feature each is a call.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f")]
fn peaks_avx512<L: Lanes>(models: &[LinearModel]) -> Vec<(f64, f64)> {
    peaks::<L>(models)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
fn peaks_avx2<L: Lanes>(models: &[LinearModel]) -> Vec<(f64, f64)> {
    peaks::<L>(models)
}

#[inline(always)]
fn peaks<L: Lanes>(models: &[LinearModel]) -> Vec<(f64, f64)> {
    let grid = grid_rad_s();
    let last = GRID_POINTS - 1;
    let width = L::WIDTH;
    // Once a model: its candidates' lanes take them again. A loop, not a
    // `collect`, whose closure would be compiled outside the caller's
    // target features (the polynomial's fused multiply-adds as calls).
    let mut coefficients: Vec<ModelLanes<f64>> = Vec::with_capacity(models.len());
    for m in models {
        coefficients.push(ModelLanes::of(m));
    }
    // Best so far per model, as (ω, gain²): the ends first.
    let mut best = vec![(f64::NAN, f64::NEG_INFINITY); models.len()];
    let mut candidates: Vec<Candidate> = Vec::new();
    // Brackets of the grid maxima of the current chunk, as (lane, (lo, hi)
    // grid indices), in grid order; sorted by lane below, so that
    // candidates come model by model.
    let mut hits: Vec<(usize, (usize, usize))> = Vec::new();
    #[inline(always)]
    fn push_hits(hits: &mut Vec<(usize, (usize, usize))>, mut lanes: u32, bracket: (usize, usize)) {
        while lanes != 0 {
            hits.push((lanes.trailing_zeros() as usize, bracket));
            lanes &= lanes - 1;
        }
    }

    for (chunk_index, chunk) in coefficients.chunks(width).enumerate() {
        let mut lanes = ModelLanes::<L>::default();
        // Unused lanes repeat the first model: finite, and ignored.
        for i in 0..width {
            lanes.set_lane(i, chunk.get(i).unwrap_or(&chunk[0]));
        }
        // The grid is scanned with three points in hand and the local
        // maxima tested in all lanes at once: g[j] >= g[j - 1] and
        // g[j] >= g[j + 1], false where a gain is NaN.
        // The lanes holding models (a chunk has at most eight).
        let used = (1u32 << chunk.len()) - 1;
        // Not a closure: outside the caller's target features it would not
        // be vectorised.
        let first = lanes.axle_gain_sq(L::splat(grid[0]));
        let (mut before, mut here) = (first, lanes.axle_gain_sq(L::splat(grid[1])));
        hits.clear();
        // An end at least as high as its neighbour has a maximum between
        // them where the gain still rises into the grid there, which no
        // interior point brackets (a random model's at 0.10026 Hz, 10⁻⁵
        // above the end's gain): that interval is a candidate too.
        let zero = L::splat(0.0);
        let (w_first, w_last) = (L::splat(grid[0]), L::splat(grid[last]));
        let rises_in = here.le(first) & zero.lt(lanes.axle_gain_slope(w_first));
        push_hits(&mut hits, L::bits(rises_in) & used, (0, 1));
        for j in 1..last {
            let after = lanes.axle_gain_sq(L::splat(grid[j + 1]));
            let peaks = L::bits(before.le(here) & after.le(here)) & used;
            push_hits(&mut hits, peaks, (j - 1, j + 1));
            (before, here) = (here, after);
        }
        let falls_out = before.le(here) & lanes.axle_gain_slope(w_last).lt(zero);
        push_hits(&mut hits, L::bits(falls_out) & used, (last - 1, last));
        hits.sort_by_key(|&(lane, _)| lane);
        for (i, model) in (chunk_index * width..).enumerate().take(chunk.len()) {
            let (g0, g_last) = (first.lane(i), here.lane(i));
            best[model] = if g_last > g0 {
                (grid[last], g_last)
            } else {
                (grid[0], g0)
            };
        }
        candidates.extend(hits.iter().map(|&(lane, (lo, hi))| Candidate {
            model: chunk_index * width + lane,
            lo_rad_s: grid[lo],
            hi_rad_s: grid[hi],
        }));
    }

    // Refine the candidates, `width` brackets (of any models) at a time.
    let ratio = L::splat((5f64.sqrt() - 1.0) / 2.0);
    for batch in candidates.chunks(width) {
        let mut lanes = ModelLanes::<L>::default();
        let (mut a, mut b) = (L::default(), L::default());
        for i in 0..width {
            let c = batch[i.min(batch.len() - 1)];
            lanes.set_lane(i, &coefficients[c.model]);
            a.set_lane(i, c.lo_rad_s);
            b.set_lane(i, c.hi_rad_s);
        }
        let mut x1 = b - ratio * (b - a);
        let mut x2 = a + ratio * (b - a);
        let mut f1 = lanes.axle_gain_sq(x1);
        let mut f2 = lanes.axle_gain_sq(x2);
        for _ in 0..GOLDEN_ITERATIONS {
            // f1 < f2: the maximum is in [x1, b]; else in [a, x2].
            let a_next = f1.select_lt(f2, x1, a);
            let b_next = f1.select_lt(f2, b, x2);
            let probe = f1.select_lt(
                f2,
                a_next + ratio * (b_next - a_next),
                b_next - ratio * (b_next - a_next),
            );
            let kept_x = f1.select_lt(f2, x2, x1);
            let kept_f = f1.select_lt(f2, f2, f1);
            let f_probe = lanes.axle_gain_sq(probe);
            let go_right = f1.select_lt(f2, L::splat(1.0), L::splat(0.0));
            let right = L::splat(0.5);
            x1 = right.select_lt(go_right, kept_x, probe);
            f1 = right.select_lt(go_right, kept_f, f_probe);
            x2 = right.select_lt(go_right, probe, kept_x);
            f2 = right.select_lt(go_right, f_probe, kept_f);
            a = a_next;
            b = b_next;
        }
        // Golden section's best point, then the root of the slope in what
        // is left of its bracket where the slope falls through zero there.
        let golden_x = f2.select_lt(f1, x1, x2);
        let golden_f = f2.select_lt(f1, f1, f2);
        let (x, f) = lanes.polish((a, b), (golden_x, golden_f));
        for (i, c) in batch.iter().enumerate() {
            let (x, f) = (x.lane(i), f.lane(i));
            if f > best[c.model].1 {
                best[c.model] = (x, f);
            }
        }
    }

    let two_pi = 2.0 * std::f64::consts::PI;
    best.into_iter()
        .map(|(w, g2)| (w / two_pi, g2.sqrt()))
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::lanes::F64x8;
    use crate::model::Driveline;
    use crate::params::{ParamValue, Params};

    fn model(set: &[(&str, f64)]) -> LinearModel {
        let mut p = Params::default();
        for (k, v) in set {
            p.set(k, &ParamValue::Number(*v)).unwrap();
        }
        LinearModel::new(&Driveline::new(&p))
    }

    fn one(m: &LinearModel) -> ModelLanes<f64> {
        ModelLanes::of(m)
    }

    /// Models with sharp and flat peaks: the paper's, the narrowest band of
    /// the golden cases (whose peak golden section alone put 1.1·10⁻⁷ off),
    /// a wide band, and stiff and soft drivelines.
    fn assorted() -> Vec<LinearModel> {
        vec![
            model(&[]),
            model(&[("clutch_band_rad_s", 0.02)]),
            model(&[("clutch_band_rad_s", 30.0), ("engine_torque_nm", 200.0)]),
            model(&[
                ("axle_stiffness_nm_rad", 1e5),
                ("tyre_stiffness_nm_rad", 1e6),
            ]),
            model(&[("clutch_stiffness_nm_rad", 100.0), ("gear", 3.0)]),
        ]
    }

    /// The assorted models and many spread over the parameter domain.
    fn every_kind(random: usize) -> Vec<LinearModel> {
        let mut models = assorted();
        models.extend(crate::model::test_random_models(random));
        models
    }

    /// |axle deflection / Tm| by a complex solve of the dynamic stiffness
    /// in the model's own coordinates ([`LinearModel::response`]).
    fn solved_gain(m: &LinearModel, w: f64) -> f64 {
        m.response(w / (2.0 * std::f64::consts::PI))
            .axle_defl
            .norm()
    }

    #[test]
    fn gain_matches_the_complex_solve() {
        let mut worst = 0f64;
        for m in every_kind(500) {
            let l = one(&m);
            for &w in grid_rad_s().iter().step_by(3) {
                let (exact, fast) = (solved_gain(&m, w), l.axle_gain_sq(w).sqrt());
                let off = (fast / exact - 1.0).abs();
                assert!(off < 1e-10, "{w} rad/s: {fast} vs {exact}");
                worst = worst.max(off);
            }
        }
        eprintln!("chain-form gain against the complex solve: {worst:e} at worst");
    }

    /// No frequency of a scan ten times finer than the grid has a higher
    /// gain by the complex solve than the peak, the peak's gain is the
    /// complex solve's there, and its near neighbours' gains are lower.
    #[test]
    fn peak_is_the_maximum_of_the_response() {
        let models = every_kind(300);
        let peaks = axle_gain_peaks::<f64>(&models);
        let (lo, hi) = (FRF_MIN_HZ.ln(), FRF_MAX_HZ.ln());
        let fine = 10 * GRID_POINTS;
        for (m, &(hz, gain)) in models.iter().zip(&peaks) {
            assert!((FRF_MIN_HZ..=FRF_MAX_HZ).contains(&hz), "{hz}");
            let w = 2.0 * std::f64::consts::PI * hz;
            assert!((solved_gain(m, w) / gain - 1.0).abs() < 1e-10, "{hz} Hz");
            for k in 0..fine {
                let f = (lo + (hi - lo) * k as f64 / (fine - 1) as f64).exp();
                let g = m.response(f).axle_defl.norm();
                assert!(
                    g <= gain * (1.0 + 1e-10),
                    "{f} Hz: {g} above {gain} at {hz} Hz"
                );
            }
            // The neighbours by the same form: the two forms differ by
            // more than the gain does within 10⁻⁶ of the peak.
            let l = one(m);
            for d in [1e-4, 1e-6] {
                for k in [-1.0, 1.0] {
                    if !(FRF_MIN_HZ..=FRF_MAX_HZ).contains(&(hz * (1.0 + k * d))) {
                        continue;
                    }
                    let near = l.axle_gain_sq(w * (1.0 + k * d)).sqrt();
                    assert!(near <= gain * (1.0 + 1e-13), "{hz} Hz, {k}·{d}");
                }
            }
        }
    }

    #[test]
    fn slope_has_the_sign_of_the_gain_s_derivative() {
        for m in every_kind(50) {
            let l = one(&m);
            for k in 0..200 {
                let w = 2.0 * std::f64::consts::PI * 0.1 * 500f64.powf(k as f64 / 199.0);
                let (lo, hi) = (w * (1.0 - 1e-6), w * (1.0 + 1e-6));
                let difference = (l.axle_gain_sq(hi) - l.axle_gain_sq(lo)) / (hi - lo);
                // Away from turning points, where the difference is sure.
                if difference.abs() * w > 1e-6 * l.axle_gain_sq(w) {
                    let slope = l.axle_gain_slope(w);
                    assert_eq!(
                        slope > 0.0,
                        difference > 0.0,
                        "{w} rad/s: {slope} {difference}"
                    );
                }
            }
        }
    }

    #[test]
    fn peak_is_where_the_slope_falls_through_zero() {
        for m in every_kind(300) {
            let (hz, gain) = axle_gain_peaks::<f64>(&[m])[0];
            if !(FRF_MIN_HZ * 1.001..=FRF_MAX_HZ * 0.999).contains(&hz) {
                continue;
            }
            let w = 2.0 * std::f64::consts::PI * hz;
            let l = one(&m);
            assert!(l.axle_gain_slope(w * (1.0 - 1e-10)) > 0.0, "{hz} Hz");
            assert!(l.axle_gain_slope(w * (1.0 + 1e-10)) < 0.0, "{hz} Hz");
            // The same point, up to the rounding of ω → Hz → ω, to which
            // the gain is not quite flat at its rounding (some 10⁻¹²).
            let again = l.axle_gain_sq(w).sqrt();
            assert!(
                (gain / again - 1.0).abs() < 1e-11,
                "{hz} Hz: {gain} {again}"
            );
        }
    }

    #[test]
    fn lanes_give_the_scalar_bits() {
        let models: Vec<LinearModel> = (0..11)
            .map(|i| {
                model(&[
                    ("engine_torque_nm", 20.0 + 17.0 * i as f64),
                    ("clutch_band_rad_s", 0.01 * 3f64.powi(i)),
                ])
            })
            .collect();
        let scalar = axle_gain_peaks::<f64>(&models);
        let lanes = axle_gain_peaks::<F64x8>(&models);
        for (s, l) in scalar.iter().zip(&lanes) {
            assert_eq!(s.0.to_bits(), l.0.to_bits());
            assert_eq!(s.1.to_bits(), l.1.to_bits());
        }
    }
}
