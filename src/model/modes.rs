//! The main (shuffle) mode of many linear models at once, from the roots of
//! their characteristic polynomials, a lane group's width of models in SIMD
//! lanes.
//!
//! The driveline is a chain: four inertias, joined by three links (clutch,
//! axle, tyre: a spring with a damper beside it) and held to the ground by
//! dampers only (engine friction, linearised drag). In coordinates where
//! the gear ratios are folded into the elements, det(λ²M + λC + K) is a sum
//! over the chain's rooted spanning forests of products of link impedances
//! λb + k and ground admittances λ²J + λc (the matrix-tree theorem). Every
//! term is a product of polynomials with coefficients ≥ 0, so the
//! coefficients come out to a few roundings each, with no cancellation,
//! however stiff the clutch damper of a narrow band; and every term has a
//! factor λ, the vehicle's free position, which divides out exactly. What
//! is left has degree seven, and its roots are the eigenvalues of the state
//! matrix over deflections and speeds ([`super::linear`]).
//!
//! The roots are found by the Ehrlich–Aberth iteration from starting points
//! on the circles of the coefficients' Newton polygon, all seven at once and
//! in every lane at once. A root is left alone once its residual is within
//! the rounding of Horner's rule, so it is a root of coefficients perturbed
//! by a few roundings. A lane whose roots do not all get there, or come out
//! closer together than a root of a well-posed model can be, takes the QR
//! iteration of [`super::eigen`] instead. Each lane does exactly the scalar
//! arithmetic, so a model's mode is the same bits alone or in a batch.

use std::sync::OnceLock;

use nalgebra::Complex;

use super::linear::{LinearModel, ModeInfo, main_mode_of};
use crate::lanes::Lanes;

/// The degree of the characteristic polynomial without its root at 0.
pub const DEGREE: usize = 7;

/// The widest lane group ([`crate::lanes::F64x8`]).
const MAX_WIDTH: usize = 8;

/// Aberth iterations before a lane is given to the QR iteration. From the
/// Newton polygon's circles the model's roots take 5 to 12.
const MAX_ITERATIONS: usize = 40;

/// A root is taken as found when Horner's residual is within this many
/// roundings of Σ aₖ·|z|ᵏ, the bound of its own rounding error (2·7 for
/// degree seven, doubled).
const RESIDUAL_ROUNDINGS: f64 = 28.0;

/// Two roots this close, relative to their size, mean a (near) double root,
/// or two approximations of one root: the QR iteration decides.
const MIN_SEPARATION: f64 = 1e-6;

/// The chain's elements in coordinates with the ratios folded in (θm, θs,
/// N·θt, N·x/r): inertias, ground dampers, and each link's spring and
/// damper.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Chain {
    /// Inertias, kg·m².
    pub inertia: [f64; 4],
    /// Dampers to the ground, N·m·s/rad.
    pub ground_damper: [f64; 4],
    /// Link springs, N·m/rad.
    pub link_spring: [f64; 3],
    /// Link dampers, N·m·s/rad.
    pub link_damper: [f64; 3],
}

impl Chain {
    /// The coefficients a₀…a₇ of det(λ²M + λC + K)/λ, lowest first.
    ///
    /// Over the first k+1 inertias, with the last one's component of the
    /// forest still open, Bₖ sums the forests' weights without that
    /// component's admittance and Aₖ with it (its hᵢ = λJᵢ + cᵢ summed).
    /// Cutting link k closes the component (a factor λ·Aₖ); keeping it
    /// multiplies by its impedance zₖ = λbₖ + kₖ. So B₀ = 1, A₀ = h₀,
    /// Bₖ₊₁ = λ·Aₖ + zₖ·Bₖ, Aₖ₊₁ = hₖ₊₁·Bₖ₊₁ + zₖ·Aₖ, and the determinant
    /// is λ·A₃: only sums of products of non-negative numbers.
    ///
    /// Inlined, so that in [`main_modes`] its fused multiply-adds are
    /// instructions rather than calls.
    #[inline(always)]
    pub fn characteristic_polynomial(&self) -> [f64; DEGREE + 1] {
        type Poly = [f64; DEGREE + 1];
        // p·(λ·s + c), p of degree < 7 so that nothing falls off the end.
        #[inline(always)]
        fn times_linear(p: &Poly, s: f64, c: f64) -> Poly {
            let mut out = [0.0; DEGREE + 1];
            for k in 0..=DEGREE {
                let shifted = if k > 0 { p[k - 1] * s } else { 0.0 };
                out[k] = p[k].mul_add(c, shifted);
            }
            out
        }
        #[inline(always)]
        fn add(p: &Poly, q: &Poly) -> Poly {
            std::array::from_fn(|k| p[k] + q[k])
        }
        let h = |i: usize| (self.inertia[i], self.ground_damper[i]);
        let z = |k: usize| (self.link_damper[k], self.link_spring[k]);
        let mut b: Poly = [0.0; DEGREE + 1];
        b[0] = 1.0;
        let mut a = times_linear(&b, h(0).0, h(0).1);
        for k in 0..3 {
            let (zs, zc) = z(k);
            let b_next = add(&times_linear(&a, 1.0, 0.0), &times_linear(&b, zs, zc));
            let (hs, hc) = h(k + 1);
            a = add(&times_linear(&b_next, hs, hc), &times_linear(&a, zs, zc));
            b = b_next;
        }
        a
    }
}

/// Complex numbers of lanes.
#[derive(Clone, Copy, Default)]
struct Cx<L> {
    re: L,
    im: L,
}

impl<L: Lanes> Cx<L> {
    #[inline(always)]
    fn mul(self, o: Self) -> Self {
        Self {
            re: self.re.mul_add(o.re, -(self.im * o.im)),
            im: self.re.mul_add(o.im, self.im * o.re),
        }
    }

    #[inline(always)]
    fn add(self, o: Self) -> Self {
        Self {
            re: self.re + o.re,
            im: self.im + o.im,
        }
    }

    #[inline(always)]
    fn sub(self, o: Self) -> Self {
        Self {
            re: self.re - o.re,
            im: self.im - o.im,
        }
    }

    #[inline(always)]
    fn norm_sq(self) -> L {
        self.re.mul_add(self.re, self.im * self.im)
    }

    /// self / o, as self·ō/|o|².
    #[inline(always)]
    fn div(self, o: Self) -> Self {
        let inv = L::splat(1.0) / o.norm_sq();
        Self {
            re: self.re.mul_add(o.re, self.im * o.im) * inv,
            im: self.im.mul_add(o.re, -(self.re * o.im)) * inv,
        }
    }

    #[inline(always)]
    fn select_lt(x: L, y: L, if_less: Self, otherwise: Self) -> Self {
        Self {
            re: x.select_lt(y, if_less.re, otherwise.re),
            im: x.select_lt(y, if_less.im, otherwise.im),
        }
    }
}

/// `[k][m][j]`: see [`start_directions`].
type Directions = [[[(f64, f64); DEGREE]; DEGREE + 1]; DEGREE];

/// Unit vectors e^{iθ} for the starting points: `m` points on a circle of
/// the Newton polygon whose segment starts at exponent `k`, at angles
/// 2πj/m + 2πk/7 + 0.4 (Bini's choice, which keeps them off the real axis
/// and off each other's circles' angles). Indexed `[k][m][j]`.
fn start_directions() -> &'static Directions {
    static DIRECTIONS: OnceLock<Directions> = OnceLock::new();
    DIRECTIONS.get_or_init(|| {
        let two_pi = 2.0 * std::f64::consts::PI;
        std::array::from_fn(|k| {
            std::array::from_fn(|m| {
                std::array::from_fn(|j| {
                    let angle = two_pi * j as f64 / m.max(1) as f64
                        + two_pi * k as f64 / DEGREE as f64
                        + 0.4;
                    (angle.cos(), angle.sin())
                })
            })
        })
    })
}

/// Starting points for the roots of `a` (all coefficients > 0): for each
/// segment of the upper convex hull of (k, log₂ aₖ), as many points as the
/// segment is long on the circle of radius (a_start/a_end)^(1/length),
/// which is where that many roots' moduli lie when they are far apart.
/// The logarithms and powers are read off the bits, to some 10 %: the
/// circles only start the iteration.
#[inline(always)]
fn starting_points(a: &[f64; DEGREE + 1]) -> [(f64, f64); DEGREE] {
    let log: [f64; DEGREE + 1] = a.map(rough_log2);
    // The hull's vertices, from k = 0 to k = 7.
    let mut hull = [0usize; DEGREE + 1];
    let mut len = 0;
    for k in 0..=DEGREE {
        while len >= 2 {
            let (i, j) = (hull[len - 2], hull[len - 1]);
            // j is under the chord from i to k: not a vertex.
            let cross = (log[j] - log[i]) * (k - i) as f64 - (log[k] - log[i]) * (j - i) as f64;
            if cross <= 0.0 {
                len -= 1;
            } else {
                break;
            }
        }
        hull[len] = k;
        len += 1;
    }
    let directions = start_directions();
    let mut points = [(0.0, 0.0); DEGREE];
    let mut n = 0;
    for w in hull[..len].windows(2) {
        let (k0, k1) = (w[0], w[1]);
        let m = k1 - k0;
        let radius = rough_exp2((log[k0] - log[k1]) / m as f64);
        for &(c, s) in &directions[k0][m][..m] {
            points[n] = (radius * c, radius * s);
            n += 1;
        }
    }
    points
}

/// log₂ x for a positive normal x, to within 0.09: the exponent plus the
/// mantissa's fraction.
#[inline(always)]
fn rough_log2(x: f64) -> f64 {
    let bits = x.to_bits();
    let exponent = ((bits >> 52) & 0x7ff) as f64 - 1023.0;
    let fraction = f64::from_bits((bits & ((1u64 << 52) - 1)) | 1023u64 << 52) - 1.0;
    exponent + fraction
}

/// 2ʸ to within 6 % above: 2^⌊y⌋·(1 + the fraction), the inverse of
/// [`rough_log2`]. y is within ±2000 here (coefficients' exponents).
#[inline(always)]
fn rough_exp2(y: f64) -> f64 {
    let whole = y.floor().clamp(-1022.0, 1023.0);
    f64::from_bits(((whole as i64 + 1023) as u64) << 52) * (1.0 + (y - y.floor()))
}

/// p(z), p'(z) and Σ aₖ·|z|ᵏ by Horner's rule, for the polynomials with
/// coefficients `a` (lowest first), one per lane.
#[inline(always)]
fn horner<L: Lanes>(a: &[L; DEGREE + 1], z: Cx<L>) -> (Cx<L>, Cx<L>, L) {
    let zero = L::splat(0.0);
    let modulus = z.norm_sq().sqrt();
    let mut p = Cx {
        re: a[DEGREE],
        im: zero,
    };
    let mut d = Cx { re: zero, im: zero };
    let mut bound = a[DEGREE];
    for k in (0..DEGREE).rev() {
        d = d.mul(z).add(p);
        let pz = p.mul(z);
        p = Cx {
            re: pz.re + a[k],
            im: pz.im,
        };
        bound = bound.mul_add(modulus, a[k]);
    }
    (p, d, bound)
}

/// The main mode of every model, `L::WIDTH` at a time (see the module's
/// description); the same bits as [`LinearModel::main_mode`] gives alone.
pub fn main_modes<L: Lanes>(models: &[LinearModel]) -> Vec<Option<ModeInfo>> {
    #[cfg(target_arch = "x86_64")]
    {
        if std::arch::is_x86_feature_detected!("avx512f") {
            // SAFETY: the CPU has AVX-512F, checked just above.
            return unsafe { modes_avx512::<L>(models) };
        }
        if std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma")
        {
            // SAFETY: the CPU has AVX2 and FMA, checked just above.
            return unsafe { modes_avx2::<L>(models) };
        }
    }
    modes::<L>(models)
}

// Compiled for the wider registers the lanes need; the same IEEE
// operations, so the same bits on every path.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f")]
fn modes_avx512<L: Lanes>(models: &[LinearModel]) -> Vec<Option<ModeInfo>> {
    modes::<L>(models)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
fn modes_avx2<L: Lanes>(models: &[LinearModel]) -> Vec<Option<ModeInfo>> {
    modes::<L>(models)
}

#[inline(always)]
fn modes<L: Lanes>(models: &[LinearModel]) -> Vec<Option<ModeInfo>> {
    let width = L::WIDTH;
    assert!(width <= MAX_WIDTH);
    let mut out = Vec::with_capacity(models.len());
    for chunk in models.chunks(width) {
        // Plain loops, not closures: a closure is compiled outside the
        // caller's target features, where each fused multiply-add of the
        // polynomial is a call.
        let mut polys = [[0.0; DEGREE + 1]; MAX_WIDTH];
        // Lanes whose polynomial the iteration can take: every coefficient
        // positive and finite (a₀ is 0 when nothing holds the chain to the
        // ground, a second root at 0). Unused lanes repeat the first.
        let mut usable = [false; MAX_WIDTH];
        for (i, model) in chunk.iter().enumerate() {
            polys[i] = model.chain.characteristic_polynomial();
            usable[i] = polys[i].iter().all(|&x| x > 0.0 && x.is_finite());
        }
        let mut lanes = [L::splat(1.0); DEGREE + 1];
        let mut z = [Cx::<L>::default(); DEGREE];
        for i in 0..width {
            let model = if i < chunk.len() && usable[i] {
                i
            } else {
                usable.iter().position(|&u| u).unwrap_or(0)
            };
            let a = &polys[model];
            let start = if usable[model] {
                starting_points(a)
            } else {
                // Nothing in this chunk is usable: any finite numbers do.
                std::array::from_fn(|j| (1.0 + j as f64, 1.0))
            };
            for (lane, &coefficient) in lanes.iter_mut().zip(a) {
                lane.set_lane(i, coefficient);
            }
            for (zj, &(re, im)) in z.iter_mut().zip(&start) {
                zj.re.set_lane(i, re);
                zj.im.set_lane(i, im);
            }
        }
        let (found, _) = aberth(&lanes, &mut z);
        for (i, model) in chunk.iter().enumerate() {
            let roots: [Complex<f64>; DEGREE] =
                std::array::from_fn(|j| Complex::new(z[j].re.lane(i), z[j].im.lane(i)));
            out.push(
                if usable[i] && (found >> i) & 1 == 1 && well_separated(&roots) {
                    main_mode_of(&roots)
                } else {
                    model.main_mode_by_qr()
                },
            );
        }
    }
    out
}

/// Iterate every lane's roots until each is found or the iterations run
/// out: bit i set where lane i found all its roots, and the iterations.
#[inline(always)]
fn aberth<L: Lanes>(poly: &[L; DEGREE + 1], z: &mut [Cx<L>; DEGREE]) -> (u32, usize) {
    let (zero, one, half) = (L::splat(0.0), L::splat(1.0), L::splat(0.5));
    let all = (1u32 << L::WIDTH) - 1;
    let tolerance = L::splat(RESIDUAL_ROUNDINGS * f64::EPSILON);
    // 1 where a root is found, 0 where it is still moving.
    let mut found = [zero; DEGREE];
    let mut iterations = 0;
    while iterations < MAX_ITERATIONS {
        let mut newton = [Cx::<L>::default(); DEGREE];
        for j in 0..DEGREE {
            let (p, d, bound) = horner(poly, z[j]);
            let limit = tolerance * bound;
            // Found once the residual is within rounding (NaN never is).
            let small = p.norm_sq().le(limit * limit);
            found[j] = L::select(small, one, found[j]);
            newton[j] = p.div(d);
        }
        if found_lanes(&found) == all {
            break;
        }
        iterations += 1;
        // Σ 1/(zⱼ − zₖ) over k ≠ j, each pair's reciprocal once.
        let mut repulsion = [Cx::<L>::default(); DEGREE];
        for j in 0..DEGREE {
            for k in j + 1..DEGREE {
                let r = Cx { re: one, im: zero }.div(z[j].sub(z[k]));
                repulsion[j] = repulsion[j].add(r);
                repulsion[k] = repulsion[k].sub(r);
            }
        }
        for j in 0..DEGREE {
            // w = N / (1 − N·S); the roots already found stay.
            let ns = newton[j].mul(repulsion[j]);
            let w = newton[j].div(Cx {
                re: one - ns.re,
                im: -ns.im,
            });
            z[j] = Cx::select_lt(found[j], half, z[j].sub(w), z[j]);
        }
    }
    (found_lanes(&found), iterations)
}

/// Bit i set where every root of lane i is found.
#[inline(always)]
fn found_lanes<L: Lanes>(found: &[L; DEGREE]) -> u32 {
    let half = L::splat(0.5);
    let mut lanes = (1u32 << L::WIDTH) - 1;
    for f in found {
        lanes &= L::bits(half.lt(*f));
    }
    lanes
}

/// Whether no two roots are closer than [`MIN_SEPARATION`] of the larger.
fn well_separated(roots: &[Complex<f64>; DEGREE]) -> bool {
    (0..DEGREE).all(|j| {
        (j + 1..DEGREE).all(|k| {
            let gap = (roots[j] - roots[k]).norm_sqr();
            let size = roots[j].norm_sqr().max(roots[k].norm_sqr());
            // Written so that NaN fails.
            gap > MIN_SEPARATION * MIN_SEPARATION * size
        })
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::lanes::{F64x4, F64x8};
    use crate::model::Driveline;
    use crate::model::test_random_models as random_models;
    use crate::params::{ParamValue, Params};

    #[test]
    fn rough_powers_are_within_their_bounds() {
        for x in [
            1e-300, 3e-9, 0.1, 0.75, 1.0, 1.5, 2.0, 7.3, 1e5, 6.02e23, 1e300,
        ] {
            assert!((rough_log2(x) - x.log2()).abs() <= 0.09, "{x}");
        }
        for y in [-700.3, -3.5, -1.0, -0.2, 0.0, 0.5, 0.999, 1.0, 17.25, 900.8] {
            let ratio = rough_exp2(y) / y.exp2();
            assert!((1.0..=1.062).contains(&ratio), "{y}: {ratio}");
        }
    }

    #[test]
    fn polynomial_is_the_determinant_of_the_dynamic_stiffness() {
        for m in random_models(50) {
            let a = m.chain.characteristic_polynomial();
            for s in [
                Complex::new(-3.0, 15.0),
                Complex::new(0.7, -2.0),
                Complex::new(-400.0, 90.0),
            ] {
                let diag: [Complex<f64>; 4] = std::array::from_fn(|i| {
                    s * s * m.mass[i] + s * m.damping.diag[i] + m.stiffness.diag[i]
                });
                let off: [Complex<f64>; 3] =
                    std::array::from_fn(|i| s * m.damping.off[i] + m.stiffness.off[i]);
                let p3 = diag[3];
                let p2 = diag[2] * p3 - off[2] * off[2];
                let p1 = diag[1] * p2 - off[1] * off[1] * p3;
                let det = diag[0] * p1 - off[0] * off[0] * p2;
                // The coordinates θm, θs, N·θt, N·x/r scale it by (r/N²)².
                let scale = (m.r / (m.n * m.n)).powi(2);
                let poly = a
                    .iter()
                    .rev()
                    .fold(Complex::new(0.0, 0.0), |acc, &c| acc * s + c);
                let want = det / s * scale;
                assert!(
                    (poly - want).norm() <= 1e-9 * want.norm(),
                    "{poly} against {want} at {s}"
                );
            }
        }
    }

    #[test]
    fn roots_are_the_eigenvalues_of_the_qr_iteration() {
        for m in random_models(300) {
            let a = m.chain.characteristic_polynomial();
            assert!(a.iter().all(|&x| x > 0.0), "{a:?}");
            let start = starting_points(&a);
            let mut z = start.map(|(re, im)| Cx { re, im });
            assert_eq!(aberth(&a, &mut z).0, 1, "{a:?}");
            let roots = z.map(|c| Complex::new(c.re, c.im));
            assert!(well_separated(&roots), "{roots:?}");
            let qr = m.eigenvalues();
            let scale = qr.iter().map(|l| l.norm()).fold(0.0, f64::max);
            // Every eigenvalue but the position's 0 is a root, and the
            // other way round.
            for l in qr.iter().filter(|l| l.norm() > 0.0) {
                let nearest = roots
                    .iter()
                    .map(|r| (r - l).norm())
                    .fold(f64::INFINITY, f64::min);
                assert!(nearest <= 1e-10 * scale.max(1.0), "{l} in {roots:?}");
            }
            for r in &roots {
                let nearest = qr
                    .iter()
                    .map(|l| (r - l).norm())
                    .fold(f64::INFINITY, f64::min);
                assert!(nearest <= 1e-10 * scale.max(1.0), "{r} in {qr:?}");
            }
        }
    }

    /// The QR iteration's own error grows with the norm of the matrix, which
    /// a narrow band makes 10⁵ times the slow modes: the two agree to some
    /// 10⁻¹¹ there, and to rounding on a wide band.
    #[test]
    fn main_mode_agrees_with_the_qr_iteration() {
        let models = random_models(2000);
        let mut with_mode = 0;
        let mut worst: f64 = 0.0;
        for m in &models {
            let (fast, qr) = (m.main_mode(), m.main_mode_by_qr());
            match (fast, qr) {
                (Some(f), Some(q)) => {
                    with_mode += 1;
                    for (x, y) in [
                        (f.damped_hz, q.damped_hz),
                        (f.natural_hz, q.natural_hz),
                        (f.zeta, q.zeta),
                    ] {
                        let gap = (x - y).abs() / y.abs();
                        worst = worst.max(gap);
                        assert!(gap <= 1e-10, "{f:?} against {q:?}");
                    }
                }
                (None, None) => {}
                _ => panic!("{fast:?} against {qr:?}"),
            }
        }
        assert!(with_mode > 1000, "{with_mode} of 2000 have a main mode");
        eprintln!("worst relative gap to the QR iteration: {worst:e}");
    }

    #[test]
    fn roots_take_few_iterations() {
        let w1: Vec<LinearModel> = (0..100)
            .map(|i| {
                let p = Params {
                    engine_torque_nm: 20.0 + 1.8 * i as f64,
                    ..Params::default()
                };
                LinearModel::new(&Driveline::new(&p))
            })
            .collect();
        for (name, models) in [("paper band", w1), ("random", random_models(500))] {
            let counts: Vec<usize> = models
                .iter()
                .map(|m| {
                    let a = m.chain.characteristic_polynomial();
                    let mut z = starting_points(&a).map(|(re, im)| Cx { re, im });
                    aberth(&a, &mut z).1
                })
                .collect();
            let mean = counts.iter().sum::<usize>() as f64 / counts.len() as f64;
            let max = counts.iter().max().copied().unwrap_or(0);
            eprintln!("{name}: {mean:.1} iterations on average, {max} at most");
            assert!(max < MAX_ITERATIONS, "{name}");
        }
    }

    #[test]
    fn lanes_give_the_scalar_bits() {
        let models = random_models(203);
        let scalar: Vec<_> = models.iter().map(LinearModel::main_mode).collect();
        let bits = |m: &Option<ModeInfo>| {
            m.map(|m| {
                [
                    m.damped_hz,
                    m.natural_hz,
                    m.zeta,
                    m.eigenvalue.re,
                    m.eigenvalue.im,
                ]
                .map(f64::to_bits)
            })
        };
        for batch in [main_modes::<F64x4>(&models), main_modes::<F64x8>(&models)] {
            for (s, b) in scalar.iter().zip(&batch) {
                assert_eq!(bits(s), bits(b));
            }
        }
    }

    #[test]
    fn a_chain_free_of_the_ground_goes_to_the_qr_iteration() {
        // No engine damping and no drive (so no drag at the speed limit):
        // a₀ = 0, a second eigenvalue at 0.
        let mut p = Params::default();
        p.set("engine_damping_nms_rad", &ParamValue::Number(0.0))
            .unwrap();
        p.set("engine_torque_nm", &ParamValue::Number(0.0)).unwrap();
        let m = LinearModel::new(&Driveline::new(&p));
        assert_eq!(m.chain.characteristic_polynomial()[0], 0.0);
        let bits = |m: Option<ModeInfo>| m.map(|m| (m.damped_hz.to_bits(), m.zeta.to_bits()));
        assert_eq!(bits(m.main_mode()), bits(m.main_mode_by_qr()));
        assert!(m.main_mode().is_some());
    }
}
