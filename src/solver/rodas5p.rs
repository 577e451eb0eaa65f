//! Rodas5P (Steinebach 2023): an 8-stage, order-5(4), L-stable and stiffly
//! accurate Rosenbrock method, the default stiff solver of
//! DifferentialEquations.jl. Being linearly implicit it needs one factored
//! matrix per step and no Newton iteration; being L-stable its steps follow
//! accuracy, not the clutch band's eigenvalue (−1.4·10⁵ s⁻¹ at a = 0.02).
//!
//! Stage i solves (I/(hγ) − J)·kᵢ = f(y + Σⱼ aᵢⱼ·kⱼ) + Σⱼ (cᵢⱼ/h)·kⱼ, and
//! y₁ = y + k₁…₈ through the stiffly accurate last stages; k₈ is the
//! embedded error estimate. The model is autonomous, so the time-derivative
//! terms (dᵢ) vanish.

use crate::lanes::{Lanes, keep_loop_scalar};

use super::RosenbrockSystem;

/// γ, the diagonal of the method.
pub const GAMMA: f64 = 0.21193756319429014;
/// Order of the embedded error estimate plus one (step-size exponent 1/5).
pub const ERROR_ORDER: f64 = 5.0;

const A21: f64 = 3.0;
const A31: f64 = 2.849394379747939;
const A32: f64 = 0.45842242204463923;
const A41: f64 = -6.954028509809101;
const A42: f64 = 2.489845061869568;
const A43: f64 = -10.358996098473584;
const A51: f64 = 2.8029986275628964;
const A52: f64 = 0.5072464736228206;
const A53: f64 = -0.3988312541770524;
const A54: f64 = -0.04721187230404641;
const A61: f64 = -7.502846399306121;
const A62: f64 = 2.561846144803919;
const A63: f64 = -11.627539656261098;
const A64: f64 = -0.18268767659942256;
const A65: f64 = 0.030198172008377946;

const C21: f64 = -14.155112264123755;
const C31: f64 = -17.97296035885952;
const C32: f64 = -2.859693295451294;
const C41: f64 = 147.12150275711716;
const C42: f64 = -1.41221402718213;
const C43: f64 = 71.68940251302358;
const C51: f64 = 165.43517024871676;
const C52: f64 = -0.4592823456491126;
const C53: f64 = 42.90938336958603;
const C54: f64 = -5.961986721573306;
const C61: f64 = 24.854864614690072;
const C62: f64 = -3.0009227002832186;
const C63: f64 = 47.4931110020768;
const C64: f64 = 5.5814197821558125;
const C65: f64 = -0.6610691825249471;
const C71: f64 = 30.91273214028599;
const C72: f64 = -3.1208243349937974;
const C73: f64 = 77.79954646070892;
const C74: f64 = 34.28646028294783;
const C75: f64 = -19.097331116725623;
const C76: f64 = -28.087943162872662;
const C81: f64 = 37.80277123390563;
const C82: f64 = -3.2571969029072276;
const C83: f64 = 112.26918849496327;
const C84: f64 = 66.9347231244047;
const C85: f64 = -40.06618937091002;
const C86: f64 = -54.66780262877968;
const C87: f64 = -9.48861652309627;

/// `out = base + Σ coef·k` component-wise.
#[inline(always)]
fn combine<L: Lanes, const N: usize, const M: usize>(
    base: &[L; N],
    terms: [(L, &[L; N]); M],
    out: &mut [L; N],
) {
    for i in 0..N {
        let mut acc = base[i];
        for (coef, k) in &terms {
            acc = coef.mul_add(k[i], acc);
        }
        out[i] = acc;
        keep_loop_scalar();
    }
}

/// One Rodas5P step of size `h` from `y` (with `f0` = f(y)). Writes the new
/// state and the error estimate; the caller decides whether to accept.
#[inline(always)]
pub fn step<L: Lanes, S: RosenbrockSystem<L, N>, const N: usize>(
    sys: &S,
    y: &[L; N],
    f0: &[L; N],
    h: L,
    y_new: &mut [L; N],
    err: &mut [L; N],
) {
    let s = |x: f64| L::splat(x);
    let w = sys.factor(y, h * s(GAMMA));
    let inv_h = s(1.0) / h;
    let c = |x: f64| s(x) * inv_h;
    let zero = [L::default(); N];
    let mut k1 = zero;
    let mut k2 = zero;
    let mut k3 = zero;
    let mut k4 = zero;
    let mut k5 = zero;
    let mut k6 = zero;
    let mut k7 = zero;
    let mut u = zero;
    let mut du = zero;
    let mut r = zero;

    sys.solve(&w, f0, &mut k1);

    combine(y, [(s(A21), &k1)], &mut u);
    sys.rhs(&u, &mut du);
    combine(&du, [(c(C21), &k1)], &mut r);
    sys.solve(&w, &r, &mut k2);

    combine(y, [(s(A31), &k1), (s(A32), &k2)], &mut u);
    sys.rhs(&u, &mut du);
    combine(&du, [(c(C31), &k1), (c(C32), &k2)], &mut r);
    sys.solve(&w, &r, &mut k3);

    combine(y, [(s(A41), &k1), (s(A42), &k2), (s(A43), &k3)], &mut u);
    sys.rhs(&u, &mut du);
    combine(&du, [(c(C41), &k1), (c(C42), &k2), (c(C43), &k3)], &mut r);
    sys.solve(&w, &r, &mut k4);

    combine(
        y,
        [(s(A51), &k1), (s(A52), &k2), (s(A53), &k3), (s(A54), &k4)],
        &mut u,
    );
    sys.rhs(&u, &mut du);
    combine(
        &du,
        [(c(C51), &k1), (c(C52), &k2), (c(C53), &k3), (c(C54), &k4)],
        &mut r,
    );
    sys.solve(&w, &r, &mut k5);

    combine(
        y,
        [
            (s(A61), &k1),
            (s(A62), &k2),
            (s(A63), &k3),
            (s(A64), &k4),
            (s(A65), &k5),
        ],
        &mut u,
    );
    sys.rhs(&u, &mut du);
    combine(
        &du,
        [
            (c(C61), &k1),
            (c(C62), &k2),
            (c(C63), &k3),
            (c(C64), &k4),
            (c(C65), &k5),
        ],
        &mut r,
    );
    sys.solve(&w, &r, &mut k6);

    for i in 0..N {
        u[i] = u[i] + k6[i];
    }
    sys.rhs(&u, &mut du);
    combine(
        &du,
        [
            (c(C71), &k1),
            (c(C72), &k2),
            (c(C73), &k3),
            (c(C74), &k4),
            (c(C75), &k5),
            (c(C76), &k6),
        ],
        &mut r,
    );
    sys.solve(&w, &r, &mut k7);

    for i in 0..N {
        u[i] = u[i] + k7[i];
    }
    sys.rhs(&u, &mut du);
    combine(
        &du,
        [
            (c(C81), &k1),
            (c(C82), &k2),
            (c(C83), &k3),
            (c(C84), &k4),
            (c(C85), &k5),
            (c(C86), &k6),
            (c(C87), &k7),
        ],
        &mut r,
    );
    // k8 is the error estimate.
    sys.solve(&w, &r, err);
    for i in 0..N {
        y_new[i] = u[i] + err[i];
    }
}
