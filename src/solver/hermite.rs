//! Dense output between the ends of a step: the quintic Hermite polynomial
//! through the value, first and second derivative at both ends. A cubic
//! from values and slopes misses the swings by more than METRICS.md allows
//! at the step sizes the integrator takes; the quintic's error is of the
//! same order as the integrator's own local error.

use crate::lanes::Lanes;

/// Monomial coefficients c₀…c₅ of the quintic with jets `[s, ds/dt,
/// d²s/dt²]` at θ = 0 and θ = 1 for a step of length `h`: the form that
/// the searches evaluate. The lanes' screens take the Bernstein form from
/// the jets instead ([`JetScale`]).
#[inline(always)]
fn coefficients(j0: [f64; 3], j1: [f64; 3], h: f64) -> [f64; 6] {
    let (p0, d0, s0) = (j0[0], j0[1] * h, j0[2] * h * h);
    let (p1, d1, s1) = (j1[0], j1[1] * h, j1[2] * h * h);
    let dp = p1 - p0;
    [
        p0,
        d0,
        0.5 * s0,
        10.0 * dp - 6.0 * d0 - 4.0 * d1 - 1.5 * s0 + 0.5 * s1,
        -15.0 * dp + 8.0 * d0 + 7.0 * d1 + 1.5 * s0 - s1,
        6.0 * dp - 3.0 * d0 - 3.0 * d1 - 0.5 * s0 + 0.5 * s1,
    ]
}

/// What turns a step's jets into the Bernstein coefficients of its dense
/// output: h/5, 2h/5, h²/20 and h/4, computed once per step for every
/// signal. The coefficients come straight from the jets, without the
/// monomial form: 6 fused multiply-adds a signal, where the monomials and
/// their conversion took some 35 operations, and the screens ran for ten
/// signals at every step.
#[derive(Clone, Copy, Debug)]
pub struct JetScale<L> {
    fifth: L,
    two_fifths: L,
    twentieth_sq: L,
    quarter: L,
}

impl<L: Lanes> JetScale<L> {
    /// The factors for a step of length `h`.
    #[inline(always)]
    pub fn new(h: L) -> Self {
        let k = L::splat;
        Self {
            fifth: k(0.2) * h,
            two_fifths: k(0.4) * h,
            twentieth_sq: k(0.05) * (h * h),
            quarter: k(0.25) * h,
        }
    }

    /// The Bernstein coefficients b₀…b₅ on [0, 1] of the quintic with jets
    /// `[s, ds/dt, d²s/dt²]` `j0` at θ = 0 and `j1` at θ = 1: b₀ and b₅ are
    /// the ends, b₁ and b₄ follow from the end slopes (p′ = 5·(b₁ − b₀)),
    /// b₂ and b₃ from the curvatures (p″ = 20·(b₂ − 2b₁ + b₀)). The
    /// polynomial stays between the extreme ones (convex hull property).
    /// 0.2, 0.4 and 0.05 are rounded, which moves a bound by an ulp or so.
    #[inline(always)]
    pub fn bernstein(&self, j0: [L; 3], j1: [L; 3]) -> [L; 6] {
        let (p0, p1) = (j0[0], j1[0]);
        [
            p0,
            j0[1].mul_add(self.fifth, p0),
            j0[1].mul_add(self.two_fifths, j0[2].mul_add(self.twentieth_sq, p0)),
            (-j1[1]).mul_add(self.two_fifths, j1[2].mul_add(self.twentieth_sq, p1)),
            (-j1[1]).mul_add(self.fifth, p1),
            p1,
        ]
    }

    /// Positive multiples of the Bernstein coefficients of dp/dθ (which
    /// are 5·(bₖ₊₁ − bₖ) for `b` = [`JetScale::bernstein`]`(j0, j1)`):
    /// the same signs, which is all that [`is_monotone`] asks of them. The
    /// outer ones come from the jets without the cancellation of bₖ₊₁ − bₖ
    /// near the signal's value: the end slopes themselves, and
    /// p′ + p″·h/4 and p′ − p″·h/4 at the ends (h/4 is exact).
    #[inline(always)]
    pub fn slope_signs(&self, j0: [L; 3], j1: [L; 3], b: &[L; 6]) -> [L; 5] {
        [
            j0[1],
            j0[2].mul_add(self.quarter, j0[1]),
            b[3] - b[2],
            (-j1[2]).mul_add(self.quarter, j1[1]),
            j1[1],
        ]
    }
}

/// Bounds (min, max) over [0, 1] of the quintic with jets `j0`, `j1`
/// under `scale`, and whether its slope keeps one strict sign there: the
/// screen of a signal over a step, for one lane or many with the same
/// bits.
#[inline(always)]
pub fn jet_screen<L: Lanes>(scale: &JetScale<L>, j0: [L; 3], j1: [L; 3]) -> ((L, L), L::Mask) {
    let b = scale.bernstein(j0, j1);
    (hull(&b), is_monotone(hull(&scale.slope_signs(j0, j1, &b))))
}

/// Bounds (min, max) over [0, 1] of the quintic with jets `j0`, `j1`
/// under `scale`: [`jet_screen`] without the slope.
#[inline(always)]
pub fn jet_bounds<L: Lanes>(scale: &JetScale<L>, j0: [L; 3], j1: [L; 3]) -> (L, L) {
    hull(&scale.bernstein(j0, j1))
}

/// The Bernstein coefficients on [0, 1] of the quintic with monomial
/// coefficients `c`: b_k = Σ_j C(k, j)/C(5, j)·c_j, as products (0.2 and
/// 0.1 are rounded, which moves a bound by an ulp or so).
#[inline(always)]
fn monomial_bernstein(c: &[f64; 6]) -> [f64; 6] {
    [
        c[0],
        c[0] + 0.2 * c[1],
        c[0] + 0.4 * c[1] + 0.1 * c[2],
        c[0] + 0.6 * c[1] + 0.3 * c[2] + 0.1 * c[3],
        c[0] + 0.8 * c[1] + 0.6 * c[2] + 0.4 * c[3] + 0.2 * c[4],
        c[0] + c[1] + c[2] + c[3] + c[4] + c[5],
    ]
}

/// Whether slope bounds (or values with the signs of the slope's Bernstein
/// coefficients, [`JetScale::slope_signs`]) keep one strict sign, lane by
/// lane.
#[inline(always)]
pub fn is_monotone<L: Lanes>((lo, hi): (L, L)) -> L::Mask {
    let zero = L::splat(0.0);
    zero.lt(lo) | hi.lt(zero)
}

/// (min, max) of a polynomial's Bernstein coefficients, which bound it on
/// [0, 1].
#[inline(always)]
fn hull<L: Lanes, const N: usize>(b: &[L; N]) -> (L, L) {
    // Compare and select rather than `min`/`max`: those also order NaN and
    // signed zeros, which costs two more instructions a lane. Bounds are
    // only compared, and the bounds of a step whose state is not finite are
    // never used, so neither matters here.
    let (mut lo, mut hi) = (b[0], b[0]);
    for &x in &b[1..] {
        lo = L::select(x.lt(lo), x, lo);
        hi = L::select(hi.lt(x), x, hi);
    }
    (lo, hi)
}

/// p(θ) = Σ cₖ·θᵏ over θ ∈ [0, 1], t = t₀ + θ·h.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Quintic {
    /// Monomial coefficients c₀…c₅.
    pub c: [f64; 6],
}

impl Quintic {
    /// The quintic with jets `[s, ds/dt, d²s/dt²]` at θ = 0 and θ = 1 for a
    /// step of length `h`.
    #[inline]
    pub fn from_jets(j0: [f64; 3], j1: [f64; 3], h: f64) -> Self {
        Self {
            c: coefficients(j0, j1, h),
        }
    }

    /// Bounds (min, max) of p over [0, 1]: the extreme coefficients of its
    /// Bernstein form, between which the polynomial stays (convex hull
    /// property). Where the jets are at hand, [`jet_bounds`] is cheaper.
    #[inline]
    pub fn bounds(&self) -> (f64, f64) {
        hull(&monomial_bernstein(&self.c))
    }

    /// p(θ).
    #[inline]
    pub fn eval(&self, theta: f64) -> f64 {
        let c = &self.c;
        c[0] + theta * (c[1] + theta * (c[2] + theta * (c[3] + theta * (c[4] + theta * c[5]))))
    }

    /// ∫₀^θ p(s) ds.
    #[inline]
    pub fn integral(&self, theta: f64) -> f64 {
        let c = &self.c;
        theta
            * (c[0]
                + theta
                    * (c[1] / 2.0
                        + theta
                            * (c[2] / 3.0
                                + theta
                                    * (c[3] / 4.0 + theta * (c[4] / 5.0 + theta * c[5] / 6.0)))))
    }

    /// dp/dθ.
    #[inline]
    pub fn slope(&self, theta: f64) -> f64 {
        let c = &self.c;
        c[1] + theta
            * (2.0 * c[2] + theta * (3.0 * c[3] + theta * (4.0 * c[4] + theta * 5.0 * c[5])))
    }

    /// dp/dθ and d²p/dθ² at θ, by one Horner pass for both.
    #[inline]
    pub fn slope_and_curvature(&self, theta: f64) -> (f64, f64) {
        let c = &self.c;
        let mut s = 5.0 * c[5];
        let mut ds = 0.0;
        for k in [4.0 * c[4], 3.0 * c[3], 2.0 * c[2], c[1]] {
            ds = ds * theta + s;
            s = s * theta + k;
        }
        (s, ds)
    }

    /// p(θ) and dp/dθ, by one Horner pass for both.
    #[inline]
    pub fn value_and_slope(&self, theta: f64) -> (f64, f64) {
        let c = &self.c;
        let mut p = c[5];
        let mut dp = 0.0;
        for &k in c[..5].iter().rev() {
            dp = dp * theta + p;
            p = p * theta + k;
        }
        (p, dp)
    }

    /// The first θ in (lo, hi] where `g(θ) = p(θ) − level` changes sign from
    /// the sign it has at `lo`, when p crosses `level` there; refined to
    /// about 1e-14 in θ. Scans `scan` subintervals so that a crossing and
    /// re-crossing within one step is still found.
    pub fn first_crossing(&self, level: f64, lo: f64, hi: f64, scan: usize) -> Option<f64> {
        let g = |t: f64| self.eval(t) - level;
        let newton = |t: f64| {
            let (p, dp) = self.value_and_slope(t);
            (p - level, dp)
        };
        let g_lo = g(lo);
        let mut a = lo;
        let mut ga = g_lo;
        for i in 1..=scan {
            let b = lo + (hi - lo) * i as f64 / scan as f64;
            let gb = g(b);
            if crosses(ga, gb) {
                return Some(refine_root_newton(&newton, a, b, ga, gb));
            }
            a = b;
            ga = gb;
        }
        None
    }

    /// Every θ in (0, 1) where dp/dθ changes sign, in increasing order.
    /// Returns the count written to `out`.
    pub fn critical_points(&self, out: &mut [f64; 8]) -> usize {
        const SCAN: usize = 4;
        // A slope whose Bernstein bounds keep one sign has no sign change
        // at the scan points either: most steps are monotone.
        let b = slope_bernstein(&self.c);
        if is_monotone(hull(&b)) {
            return 0;
        }
        // One sign change in the slope's Bernstein coefficients, from a
        // nonzero first to a nonzero last, is exactly one root in (0, 1)
        // (the variation-diminishing property: the roots there are at most
        // the sign changes, with the same parity). Most steps that turn
        // are so: the root is refined on the whole step, without the scan.
        // Coefficients within rounding of zero could hide two more sign
        // changes, so every one must be clearly away from it.
        let changes = b
            .windows(2)
            .filter(|w| (w[0] < 0.0) != (w[1] < 0.0))
            .count();
        let scale = b.iter().fold(0.0f64, |m, x| m.max(x.abs()));
        if changes == 1 && b.iter().all(|&x| x.abs() > 1e-12 * scale) {
            // b₀ is the slope at 0 (c₁), and not zero.
            let (s0, s1) = (b[0], self.slope(1.0));
            if s1 != 0.0 && (s0 < 0.0) != (s1 < 0.0) {
                let curvature = |t| self.slope_and_curvature(t);
                let root = refine_root_newton(&curvature, 0.0, 1.0, s0, s1);
                if root > 0.0 && root < 1.0 {
                    out[0] = root;
                    return 1;
                }
            }
        }
        let d = |t: f64| self.slope(t);
        let mut n = 0;
        let mut a = 0.0;
        let mut da = d(0.0);
        for i in 1..=SCAN {
            let b = i as f64 / SCAN as f64;
            let db = d(b);
            if da != 0.0 && db != 0.0 && (da < 0.0) != (db < 0.0) {
                let root = refine_root_newton(&|t| self.slope_and_curvature(t), a, b, da, db);
                if root > 0.0 && root < 1.0 && n < out.len() {
                    out[n] = root;
                    n += 1;
                }
            }
            a = b;
            da = db;
        }
        n
    }
}

/// The Bernstein coefficients on [0, 1] of the quartic with monomial
/// coefficients `c`.
#[inline(always)]
fn quartic_bernstein<L: Lanes>(c: &[L; 5]) -> [L; 5] {
    let k = L::splat;
    // b_k = Σ_j C(k, j)/C(4, j)·c_j.
    [
        c[0],
        c[0] + k(0.25) * c[1],
        c[0] + k(0.5) * c[1] + k(1.0 / 6.0) * c[2],
        c[0] + k(0.75) * c[1] + k(0.5) * c[2] + k(0.25) * c[3],
        c[0] + c[1] + c[2] + c[3] + c[4],
    ]
}

/// The Bernstein coefficients on [0, 1] of the slope dp/dθ of the quintic
/// with coefficients `c`, whose extremes bound it.
#[inline(always)]
fn slope_bernstein<L: Lanes>(c: &[L; 6]) -> [L; 5] {
    let k = L::splat;
    quartic_bernstein(&[
        c[1],
        k(2.0) * c[2],
        k(3.0) * c[3],
        k(4.0) * c[4],
        k(5.0) * c[5],
    ])
}

fn crosses(ga: f64, gb: f64) -> bool {
    (ga < 0.0 && gb >= 0.0) || (ga > 0.0 && gb <= 0.0) || (ga == 0.0 && gb != 0.0)
}

/// A root of `g` in [a, b] with g(a), g(b) of opposite signs (or g(b) = 0):
/// Illinois regula falsi, which keeps the bracket and converges
/// superlinearly.
pub fn refine_root(
    g: &impl Fn(f64) -> f64,
    mut a: f64,
    mut b: f64,
    mut ga: f64,
    mut gb: f64,
) -> f64 {
    if gb == 0.0 {
        return b;
    }
    let mut side = 0;
    for _ in 0..60 {
        let c = (a * gb - b * ga) / (gb - ga);
        let c = if c > a && c < b { c } else { 0.5 * (a + b) };
        let gc = g(c);
        if gc == 0.0 || (b - a) < 1e-15 {
            return c;
        }
        if (gc < 0.0) == (gb < 0.0) {
            b = c;
            gb = gc;
            if side == -1 {
                ga *= 0.5;
            }
            side = -1;
        } else {
            a = c;
            ga = gc;
            if side == 1 {
                gb *= 0.5;
            }
            side = 1;
        }
    }
    0.5 * (a + b)
}

/// A root of `g` in [a, b] with g(a), g(b) of opposite signs (or g(b) = 0),
/// where `g_dg` gives g and its derivative: Newton's steps from the secant
/// point, each kept inside the bracket (which every value narrows) or
/// replaced by bisection. It ends when a step moves θ by at most 1e-15, in
/// some 4 evaluations where [`refine_root`] took 10 to 15 to narrow its
/// bracket as far: the roots here are simple, where Newton converges
/// quadratically, and each evaluation waits on a division.
pub fn refine_root_newton(
    g_dg: &impl Fn(f64) -> (f64, f64),
    mut a: f64,
    mut b: f64,
    ga: f64,
    gb: f64,
) -> f64 {
    if gb == 0.0 {
        return b;
    }
    let b_negative = gb < 0.0;
    let secant = (a * gb - b * ga) / (gb - ga);
    let mut x = if secant > a && secant < b {
        secant
    } else {
        0.5 * (a + b)
    };
    for _ in 0..60 {
        let (gx, dgx) = g_dg(x);
        if gx == 0.0 {
            return x;
        }
        if (gx < 0.0) == b_negative {
            b = x;
        } else {
            a = x;
        }
        let newton = x - gx / dgx;
        // Also where the derivative vanishes (an infinite or NaN step).
        let next = if newton > a && newton < b {
            newton
        } else {
            0.5 * (a + b)
        };
        if (next - x).abs() <= 1e-15 || b - a < 1e-15 {
            return next;
        }
        x = next;
    }
    x
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reproduces_a_quintic_exactly() {
        let p =
            |t: f64| 1.0 + 2.0 * t - t * t + 0.5 * t.powi(3) - 0.25 * t.powi(4) + 0.1 * t.powi(5);
        let dp = |t: f64| 2.0 - 2.0 * t + 1.5 * t * t - t.powi(3) + 0.5 * t.powi(4);
        let ddp = |t: f64| -2.0 + 3.0 * t - 3.0 * t * t + 2.0 * t.powi(3);
        let (t0, h) = (0.3, 0.7);
        let q = Quintic::from_jets(
            [p(t0), dp(t0), ddp(t0)],
            [p(t0 + h), dp(t0 + h), ddp(t0 + h)],
            h,
        );
        // ∫ p dt from t0, in the step's time: h·∫₀^θ q.
        let antiderivative = |t: f64| {
            t + t * t - t.powi(3) / 3.0 + 0.125 * t.powi(4) - 0.05 * t.powi(5) + t.powi(6) / 60.0
        };
        for i in 0..=10 {
            let th = i as f64 / 10.0;
            assert!((q.eval(th) - p(t0 + th * h)).abs() < 1e-13);
            assert!((q.slope(th) - h * dp(t0 + th * h)).abs() < 1e-13);
            let integral = antiderivative(t0 + th * h) - antiderivative(t0);
            assert!((h * q.integral(th) - integral).abs() < 1e-12, "{th}");
        }
        assert_eq!(q.integral(0.0), 0.0);
    }

    #[test]
    fn finds_the_extremum_and_crossings_of_a_sine() {
        let w = 2.0;
        let (t0, h) = (0.5, 0.5);
        let jet = |t: f64| [(w * t).sin(), w * (w * t).cos(), -w * w * (w * t).sin()];
        let q = Quintic::from_jets(jet(t0), jet(t0 + h), h);
        let mut roots = [0.0; 8];
        assert_eq!(q.critical_points(&mut roots), 1);
        let t_max = t0 + roots[0] * h;
        assert!(
            (t_max - std::f64::consts::FRAC_PI_4).abs() < 1e-4,
            "{t_max}"
        );
        let theta = q.first_crossing(0.9, 0.0, 1.0, 8).unwrap();
        assert!((t0 + theta * h - 0.9f64.asin() / w).abs() < 1e-4);
        assert!(q.first_crossing(1.5, 0.0, 1.0, 8).is_none());
    }

    #[test]
    fn newton_refines_to_the_root_in_a_few_evaluations() {
        // A root of x³ − 2 in [1, 2], and of a quintic's slope.
        let calls = std::cell::Cell::new(0);
        let g = |x: f64| {
            calls.set(calls.get() + 1);
            (x * x * x - 2.0, 3.0 * x * x)
        };
        let root = refine_root_newton(&g, 1.0, 2.0, -1.0, 6.0);
        assert!((root - 2f64.cbrt()).abs() < 4e-16, "{root}");
        assert!(calls.get() <= 7, "{} evaluations", calls.get());
        // Ends at b when g(b) is 0, and stays inside the bracket when the
        // derivative vanishes at the start.
        assert_eq!(
            refine_root_newton(&g, 1.0, 2f64.cbrt(), -1.0, 0.0),
            2f64.cbrt()
        );
        let flat = |x: f64| ((x - 0.5).powi(3), 3.0 * (x - 0.5).powi(2));
        let root = refine_root_newton(&flat, 0.0, 1.0, -0.125, 0.125);
        assert!((root - 0.5).abs() < 1e-5, "{root}");
        let q = Quintic {
            c: [0.3, -2.0, 5.0, 1.0, -7.0, 2.5],
        };
        for theta in [0.0, 0.3, 1.0] {
            let (s, ds) = q.slope_and_curvature(theta);
            let (p, dp) = q.value_and_slope(theta);
            assert!((s - q.slope(theta)).abs() < 1e-13 && (dp - s).abs() < 1e-13);
            assert!((p - q.eval(theta)).abs() < 1e-13);
            let h = 1e-6;
            let fd = (q.slope(theta + h) - q.slope(theta - h)) / (2.0 * h);
            assert!((ds - fd).abs() < 1e-6, "{ds} {fd}");
        }
    }

    #[test]
    fn critical_points_are_the_roots_of_a_known_slope() {
        // Quintics whose slope is (θ − r₁)(θ − r₂)…: one root (the Bernstein
        // shortcut), two in different quarters, three.
        let cases: [&[f64]; 3] = [&[0.4], &[0.3, 0.7], &[0.2, 0.5, 0.85]];
        for roots in cases {
            // The slope's monomial coefficients, then p's (c_{k+1} = s_k/(k+1)).
            let mut slope = vec![1.0];
            for &r in roots {
                let mut next = vec![0.0; slope.len() + 1];
                for (k, &s) in slope.iter().enumerate() {
                    next[k] -= r * s;
                    next[k + 1] += s;
                }
                slope = next;
            }
            let mut c = [0.0; 6];
            for (k, &s) in slope.iter().enumerate() {
                c[k + 1] = s / (k + 1) as f64;
            }
            let mut found = [0.0; 8];
            let n = Quintic { c }.critical_points(&mut found);
            assert_eq!(n, roots.len(), "{roots:?}");
            for (got, want) in found[..n].iter().zip(roots) {
                assert!((got - want).abs() < 1e-13, "{roots:?}: {got}");
            }
        }
    }

    #[test]
    fn critical_points_match_a_fine_scan() {
        // Slopes with one root (the Bernstein shortcut), two and none.
        let cases = [
            [0.0, 1.0, -2.0, 0.1, 0.0, 0.0],
            [0.0, -0.3, 2.0, -1.0, 0.05, 0.0],
            [0.0, 1.0, -6.0, 8.0, 0.0, 0.0],
            [0.0, 1.0, 0.5, 0.1, 0.0, 0.0],
        ];
        for c in cases {
            let q = Quintic { c };
            let mut roots = [0.0; 8];
            let n = q.critical_points(&mut roots);
            let fine: Vec<f64> = (0..10_000)
                .filter(|&i| {
                    let (a, b) = (i as f64 / 1e4, (i + 1) as f64 / 1e4);
                    (q.slope(a) < 0.0) != (q.slope(b) < 0.0)
                })
                .map(|i| (i as f64 + 0.5) / 1e4)
                .collect();
            assert_eq!(n, fine.len(), "{c:?}");
            for (root, approx) in roots[..n].iter().zip(&fine) {
                assert!((root - approx).abs() < 1e-4, "{c:?}: {root} {approx}");
                assert!(q.slope(*root).abs() < 1e-12, "{c:?}: {root}");
            }
        }
    }

    /// The Bernstein coefficients straight from the jets are those of the
    /// monomial form to rounding, and the slope's signs agree wherever the
    /// slope's coefficients are clear of zero.
    #[test]
    fn jet_bernstein_is_the_monomial_form_converted() {
        let mut seed = 0x2545_f491_4f6c_dd1du64;
        let mut uniform = || {
            seed ^= seed << 13;
            seed ^= seed >> 7;
            seed ^= seed << 17;
            (seed >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
        };
        for _ in 0..2000 {
            let h = 10f64.powf(-4.0 + 4.0 * (uniform() + 1.0) / 2.0);
            let jet = |u: &mut dyn FnMut() -> f64| [u() * 3.0, u() * 50.0, u() * 4000.0];
            let (j0, j1) = (jet(&mut uniform), jet(&mut uniform));
            let c = coefficients(j0, j1, h);
            let from_monomials = monomial_bernstein(&c);
            let scale = JetScale::new(h);
            let b = scale.bernstein(j0, j1);
            let size = from_monomials.iter().fold(0.0f64, |m, x| m.max(x.abs()));
            for (x, y) in b.iter().zip(&from_monomials) {
                assert!((x - y).abs() <= 1e-13 * size, "{b:?} {from_monomials:?}");
            }
            let slope = slope_bernstein(&c);
            let slope_size = slope.iter().fold(0.0f64, |m, x| m.max(x.abs()));
            for (x, y) in scale.slope_signs(j0, j1, &b).iter().zip(&slope) {
                if y.abs() > 1e-9 * slope_size {
                    assert_eq!(*x > 0.0, *y > 0.0, "{h} {j0:?} {j1:?}");
                }
            }
            // And the bounds hold the polynomial.
            let ((lo, hi), monotone) = jet_screen(&scale, j0, j1);
            let q = Quintic { c };
            let mut turns = false;
            for i in 0..=200 {
                let theta = i as f64 / 200.0;
                let p = q.eval(theta);
                let tol = 1e-12 * size;
                assert!(lo - tol <= p && p <= hi + tol, "{lo} {p} {hi}");
                turns |= i > 0 && (q.slope(theta) > 0.0) != (q.slope(0.0) > 0.0);
            }
            assert!(!(monotone && turns), "{j0:?} {j1:?} {h}");
        }
    }

    #[test]
    fn bounds_enclose_the_polynomial() {
        let q = Quintic {
            c: [0.3, -2.0, 5.0, 1.0, -7.0, 2.5],
        };
        let (lo, hi) = q.bounds();
        let (mut min, mut max) = (f64::INFINITY, f64::NEG_INFINITY);
        for i in 0..=1000 {
            let p = q.eval(i as f64 / 1000.0);
            min = min.min(p);
            max = max.max(p);
        }
        assert!(lo <= min && max <= hi, "{lo} {min} {max} {hi}");
        // The ends are Bernstein coefficients, so the bounds touch them.
        assert!(hi - max < 2.0 && min - lo < 2.0);
    }
}
