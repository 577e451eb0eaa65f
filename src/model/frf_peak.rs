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
/// over 20,000 random models, against sixty iterations). Eight leave
/// 4·10⁻¹¹; golden section alone left 10⁻⁷ on the golden cases.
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

/// The coefficients of up to `L::WIDTH` linear models, one per lane.
#[derive(Clone, Copy, Default)]
struct ModelLanes<L> {
    mass: [L; 4],
    damping_diag: [L; 4],
    damping_off: [L; 3],
    stiffness_diag: [L; 4],
    stiffness_off: [L; 3],
    inv_n: L,
}

impl<L: Lanes> ModelLanes<L> {
    fn set_lane(&mut self, i: usize, m: &LinearModel) {
        for k in 0..4 {
            self.mass[k].set_lane(i, m.mass[k]);
            self.damping_diag[k].set_lane(i, m.damping.diag[k]);
            self.stiffness_diag[k].set_lane(i, m.stiffness.diag[k]);
        }
        for k in 0..3 {
            self.damping_off[k].set_lane(i, m.damping.off[k]);
            self.stiffness_off[k].set_lane(i, m.stiffness.off[k]);
        }
        self.inv_n.set_lane(i, 1.0 / m.n);
    }

    /// |axle deflection / Tm|² at angular frequency `w`, rad/s.
    ///
    /// The dynamic stiffness D(jω) = K − ω²M + jωC is complex symmetric
    /// tridiagonal and the input enters at the engine (e₁). Its continuants
    /// from the vehicle end, P₃ = D₃₃, P₂ = D₂₂P₃ − D₂₃², P₁ = D₁₁P₂ −
    /// D₁₂²P₃ and P₀ = D₀₀P₁ − D₀₁²P₂ = det D, are the products of the
    /// pivots of eliminating from that end (eₖ = Pₖ/Pₖ₊₁). So q₁ =
    /// −D₀₁·P₂/P₀, q₂ = −D₁₂·q₁·P₃/P₂, and the axle deflection q₁/N − q₂ =
    /// −D₀₁·(P₂/N + D₁₂·P₃)/P₀: one division a point where the pivots
    /// took four (W1's grid went from 2.65 to 1.57 µs a model). P₀ is a
    /// sum of products of four entries of D, so even its squared modulus
    /// stays far inside the double range.
    #[inline(always)]
    fn axle_gain_sq(&self, w: L) -> L {
        let w2 = w * w;
        let diag = |k: usize| {
            (
                self.stiffness_diag[k] - w2 * self.mass[k],
                w * self.damping_diag[k],
            )
        };
        let off = |k: usize| (self.stiffness_off[k], w * self.damping_off[k]);
        let mul = |(a, b): (L, L), (c, d): (L, L)| (a * c - b * d, a * d + b * c);
        let sub = |(a, b): (L, L), (c, d): (L, L)| (a - c, b - d);
        let norm_sq = |(a, b): (L, L)| a * a + b * b;

        let (o0, o1) = (off(0), off(1));
        let (p0, p2, p3) = continuants(
            [diag(0), diag(1), diag(2), diag(3)],
            [o0, o1, off(2)],
            mul,
            sub,
        );
        let (ta, tb) = mul(o1, p3);
        let tail = (p2.0.mul_add(self.inv_n, ta), p2.1.mul_add(self.inv_n, tb));
        norm_sq(o0) * norm_sq(tail) / norm_sq(p0)
    }

    /// A quantity with the sign of d|axle deflection / Tm|²/dω at `w`: with
    /// the gain written as |A|²/|P₀|² (A = −D₀₁·(P₂/N + D₁₂·P₃), see
    /// [`ModelLanes::axle_gain_sq`]), it is Re(Ā·A')·|P₀|² − |A|²·Re(P̄₀·P₀'),
    /// the derivatives carried through the continuants.
    ///
    /// The peak is where this changes sign. Its root is located to rounding,
    /// where comparing gains near a maximum, which is flat to second order,
    /// tells frequencies apart only to the square root of it (some 10⁻⁸
    /// relative, 1.1·10⁻⁷ on the flattest peak of the golden cases).
    #[inline(always)]
    fn axle_gain_slope(&self, w: L) -> L {
        let two = L::splat(2.0);
        let w2 = w * w;
        // (value, derivative) pairs of complex numbers.
        let diag = |k: usize| {
            (
                (
                    self.stiffness_diag[k] - w2 * self.mass[k],
                    w * self.damping_diag[k],
                ),
                (-(two * w * self.mass[k]), self.damping_diag[k]),
            )
        };
        let off = |k: usize| {
            (
                (self.stiffness_off[k], w * self.damping_off[k]),
                (L::splat(0.0), self.damping_off[k]),
            )
        };
        let add = |(a, b): (L, L), (c, d): (L, L)| (a + c, b + d);
        let sub = |(a, b): (L, L), (c, d): (L, L)| (a - c, b - d);
        let cmul = |(a, b): (L, L), (c, d): (L, L)| (a * c - b * d, a * d + b * c);
        type Dual<L> = ((L, L), (L, L));
        let mul = |(x, dx): Dual<L>, (y, dy): Dual<L>| (cmul(x, y), add(cmul(dx, y), cmul(x, dy)));
        let dsub = |(x, dx): Dual<L>, (y, dy): Dual<L>| (sub(x, y), sub(dx, dy));
        let re_dot = |(a, b): (L, L), (c, d): (L, L)| a * c + b * d;

        let (o0, o1) = (off(0), off(1));
        let (p0, p2, p3) = continuants(
            [diag(0), diag(1), diag(2), diag(3)],
            [o0, o1, off(2)],
            mul,
            dsub,
        );
        let scale = |(a, b): (L, L), k: L| (a * k, b * k);
        let (t, dt) = mul(o1, p3);
        let tail = (
            add(scale(p2.0, self.inv_n), t),
            add(scale(p2.1, self.inv_n), dt),
        );
        let (a, da) = mul(o0, tail);
        let (p, dp) = p0;
        re_dot(a, da) * re_dot(p, p) - re_dot(a, a) * re_dot(p, dp)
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

/// The continuants P₀ = det, P₂ and P₃ of the tridiagonal matrix with
/// diagonal `d` and off-diagonal `o`, from its last row up (see
/// [`ModelLanes::axle_gain_sq`]), in whatever numbers `mul` and `sub`
/// multiply and subtract: complex ones for the gain, complex values with
/// their derivatives for its slope.
#[inline(always)]
fn continuants<T: Copy>(
    d: [T; 4],
    o: [T; 3],
    mul: impl Fn(T, T) -> T,
    sub: impl Fn(T, T) -> T,
) -> (T, T, T) {
    let p3 = d[3];
    let p2 = sub(mul(d[2], p3), mul(o[2], o[2]));
    let p1 = sub(mul(d[1], p2), mul(mul(o[1], o[1]), p3));
    let p0 = sub(mul(d[0], p1), mul(mul(o[0], o[0]), p2));
    (p0, p2, p3)
}

/// A bracket around one interior local maximum of a model's grid.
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
    let width = L::WIDTH;
    // Best so far per model, as (ω, gain²): the ends first.
    let mut best = vec![(f64::NAN, f64::NEG_INFINITY); models.len()];
    let mut candidates: Vec<Candidate> = Vec::new();
    // Interior grid maxima of the current chunk, as (lane, index), in grid
    // order; sorted by lane below, so that candidates come model by model.
    let mut hits: Vec<(usize, usize)> = Vec::new();

    for (chunk_index, chunk) in models.chunks(width).enumerate() {
        let mut lanes = ModelLanes::<L>::default();
        for (i, m) in chunk.iter().enumerate() {
            lanes.set_lane(i, m);
        }
        // Unused lanes repeat the first model: finite, and ignored.
        for i in chunk.len()..width {
            lanes.set_lane(i, &chunk[0]);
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
        let last = GRID_POINTS - 1;
        hits.clear();
        for j in 1..last {
            let after = lanes.axle_gain_sq(L::splat(grid[j + 1]));
            let mut peaks = L::bits(before.le(here) & after.le(here)) & used;
            while peaks != 0 {
                hits.push((peaks.trailing_zeros() as usize, j));
                peaks &= peaks - 1;
            }
            (before, here) = (here, after);
        }
        hits.sort_by_key(|&(lane, _)| lane);
        for (i, model) in (chunk_index * width..).enumerate().take(chunk.len()) {
            let (g0, g_last) = (first.lane(i), here.lane(i));
            best[model] = if g_last > g0 {
                (grid[last], g_last)
            } else {
                (grid[0], g0)
            };
        }
        candidates.extend(hits.iter().map(|&(lane, j)| Candidate {
            model: chunk_index * width + lane,
            lo_rad_s: grid[j - 1],
            hi_rad_s: grid[j + 1],
        }));
    }

    // Refine the candidates, `width` brackets (of any models) at a time.
    let ratio = L::splat((5f64.sqrt() - 1.0) / 2.0);
    for batch in candidates.chunks(width) {
        let mut lanes = ModelLanes::<L>::default();
        let (mut a, mut b) = (L::default(), L::default());
        for i in 0..width {
            let c = batch[i.min(batch.len() - 1)];
            lanes.set_lane(i, &models[c.model]);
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

    #[test]
    fn gain_matches_the_complex_solve() {
        let m = model(&[]);
        let lanes = {
            let mut l = ModelLanes::<f64>::default();
            l.set_lane(0, &m);
            l
        };
        for hz in [0.1, 1.0, 2.53, 7.0, 50.0] {
            let exact = m.response(hz).axle_defl.norm();
            let w = 2.0 * std::f64::consts::PI * hz;
            let fast = lanes.axle_gain_sq(w).sqrt();
            assert!(
                (fast / exact - 1.0).abs() < 1e-12,
                "{hz} Hz: {fast} vs {exact}"
            );
        }
    }

    #[test]
    fn peak_is_a_maximum_of_the_response() {
        let m = model(&[]);
        let (hz, gain) = axle_gain_peaks::<f64>(&[m])[0];
        assert!((2.0..3.0).contains(&hz), "{hz}");
        for k in [-1.0, 1.0] {
            let near = m.response(hz * (1.0 + k * 1e-4)).axle_defl.norm();
            assert!(near <= gain * (1.0 + 1e-15));
        }
    }

    fn one(m: &LinearModel) -> ModelLanes<f64> {
        let mut l = ModelLanes::<f64>::default();
        l.set_lane(0, m);
        l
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

    #[test]
    fn slope_has_the_sign_of_the_gain_s_derivative() {
        for m in assorted() {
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
        for m in assorted() {
            let (hz, gain) = axle_gain_peaks::<f64>(&[m])[0];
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
