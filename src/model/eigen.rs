//! Eigenvalues of a small dense real matrix, for the linearised model's
//! modes: balancing, reduction to Hessenberg form by stabilised elimination,
//! then the Francis double-shift QR iteration (Wilkinson and Reinsch's
//! `balanc`, `elmhes` and `hqr`).
//!
//! nalgebra's `complex_eigenvalues` does the same job in general form and
//! took a tenth of a run's time; on fixed-size arrays, without
//! accumulating transformations, this is about twice as fast (4.3 µs
//! against 9.1 µs a model, balance included). nalgebra stays the fallback
//! for a matrix whose iteration does not converge, and the oracle of the
//! tests.

use nalgebra::{Complex, DMatrix};

/// Iterations per eigenvalue before giving up (exceptional shifts at 10
/// and 20, as in `hqr`).
const MAX_ITERATIONS: u32 = 30;

/// The eigenvalues of `a`, in no particular order; complex ones in
/// conjugate pairs.
pub fn eigenvalues<const N: usize>(a: &[[f64; N]; N]) -> [Complex<f64>; N] {
    let mut h = *a;
    if !magnitude_symmetric(&h) {
        balance(&mut h);
    }
    hessenberg(&mut h);
    match hessenberg_eigenvalues(h) {
        Some(e) => e,
        None => {
            let m = DMatrix::from_fn(N, N, |i, j| a[i][j]);
            let e = m.complex_eigenvalues();
            std::array::from_fn(|i| e[i])
        }
    }
}

/// Diagonal similarity scaling by powers of two (Parlett–Reinsch), so that
/// rows and columns have comparable norms: the model's entries span ten
/// orders of magnitude for narrow clutch bands, and the QR iteration's
/// error scales with the norm. Powers of two keep it exact.
fn balance<const N: usize>(a: &mut [[f64; N]; N]) {
    loop {
        let mut converged = true;
        for i in 0..N {
            let off_diagonal = |(j, x): (usize, &f64)| if j == i { 0.0 } else { x.abs() };
            let r: f64 = a[i].iter().enumerate().map(off_diagonal).sum();
            let c: f64 = a
                .iter()
                .map(|row| &row[i])
                .enumerate()
                .map(off_diagonal)
                .sum();
            if c == 0.0 || r == 0.0 {
                continue;
            }
            let s = c + r;
            let f = balancing_factor(c, r);
            let (cc, rr) = (c * f, r / f);
            if (cc + rr) < 0.95 * s {
                converged = false;
                for x in a[i].iter_mut() {
                    *x /= f;
                }
                for row in a.iter_mut() {
                    row[i] *= f;
                }
            }
        }
        if converged {
            return;
        }
    }
}

/// Whether |a[i][j]| = |a[j][i]| for every i ≠ j, bit for bit. Then every
/// row's off-diagonal norm is its column's, summed over the same terms in
/// the same order, so [`balance`] would find the factor 1 everywhere and
/// change nothing: the linearised model's matrix in energy coordinates is
/// such a matrix, and checking costs a twentieth of balancing it.
fn magnitude_symmetric<const N: usize>(a: &[[f64; N]; N]) -> bool {
    (0..N).all(|i| (0..i).all(|j| a[i][j].abs().to_bits() == a[j][i].abs().to_bits()))
}

/// The power of two f that Parlett and Reinsch's loops find for a row with
/// off-diagonal norm r and column norm c: the smallest k ≥ 0 with
/// c·2^(2k+1) ≥ r gives f = 2^k when the column is the smaller, and the
/// smallest k ≥ 0 with c·2^−(2k+1) < r gives f = 2^−k when it is the
/// larger. Found from the exponents and then made exact, rather than by
/// doubling: for a narrow clutch band the loops ran some thirty times per
/// row.
fn balancing_factor(c: f64, r: f64) -> f64 {
    fn exponent(x: f64) -> i32 {
        ((x.to_bits() >> 52) & 0x7ff) as i32 - 1023
    }
    // 2^k, exact for the exponents that a balanced model's norms reach.
    fn pow2(k: i32) -> f64 {
        f64::from_bits(((1023 + k.clamp(-1022, 1023)) as u64) << 52)
    }
    let spread = exponent(r) - exponent(c);
    if c < r / 2.0 {
        let mut k = ((spread - 1) / 2).max(0);
        while c * pow2(2 * k + 1) < r {
            k += 1;
        }
        while k > 0 && c * pow2(2 * k - 1) >= r {
            k -= 1;
        }
        pow2(k)
    } else if c >= r * 2.0 {
        let mut k = ((-spread - 1) / 2).max(0);
        while c * pow2(-(2 * k + 1)) >= r {
            k += 1;
        }
        while k > 0 && c * pow2(-(2 * k - 1)) < r {
            k -= 1;
        }
        pow2(-k)
    } else {
        1.0
    }
}

/// Reduce `a` to upper Hessenberg form by Gaussian elimination with
/// partial pivoting (a similarity transform), zeroing what lies below the
/// subdiagonal.
fn hessenberg<const N: usize>(a: &mut [[f64; N]; N]) {
    for m in 1..N.saturating_sub(1) {
        let mut pivot = m;
        for j in m + 1..N {
            if a[j][m - 1].abs() > a[pivot][m - 1].abs() {
                pivot = j;
            }
        }
        let x = a[pivot][m - 1];
        if pivot != m {
            a.swap(pivot, m);
            for row in a.iter_mut() {
                row.swap(pivot, m);
            }
        }
        if x == 0.0 {
            continue;
        }
        for i in m + 1..N {
            let y = a[i][m - 1] / x;
            a[i][m - 1] = 0.0;
            if y != 0.0 {
                let (upper, lower) = a.split_at_mut(i);
                for (x, pivot_x) in lower[0][m..].iter_mut().zip(&upper[m][m..]) {
                    *x -= y * pivot_x;
                }
                for row in a.iter_mut() {
                    row[m] += y * row[i];
                }
            }
        }
    }
}

/// The eigenvalues of upper Hessenberg `a` by the Francis double-shift QR
/// iteration with deflation; None if an eigenvalue takes more than
/// [`MAX_ITERATIONS`].
fn hessenberg_eigenvalues<const N: usize>(mut a: [[f64; N]; N]) -> Option<[Complex<f64>; N]> {
    let mut w = [Complex::new(0.0, 0.0); N];
    let mut norm = 0.0;
    for (i, row) in a.iter().enumerate() {
        norm += row[i.saturating_sub(1)..]
            .iter()
            .map(|x| x.abs())
            .sum::<f64>();
    }
    // Signed indices: the active block's end `nn` goes below 0 when done.
    let mut nn = N as isize - 1;
    // Accumulated exceptional shifts.
    let mut shift = 0.0;
    while nn >= 0 {
        let mut iterations = 0;
        loop {
            let n = nn as usize;
            // The start of the unreduced block that ends at n.
            let mut l = n;
            while l > 0 {
                let mut s = a[l - 1][l - 1].abs() + a[l][l].abs();
                if s == 0.0 {
                    s = norm;
                }
                if a[l][l - 1].abs() <= f64::EPSILON * s {
                    a[l][l - 1] = 0.0;
                    break;
                }
                l -= 1;
            }
            let mut x = a[n][n];
            if l == n {
                // One real eigenvalue.
                w[n] = Complex::new(x + shift, 0.0);
                nn -= 1;
                break;
            }
            let mut y = a[n - 1][n - 1];
            let mut ww = a[n][n - 1] * a[n - 1][n];
            if l == n - 1 {
                // A 2×2 block: a real pair or a complex conjugate pair.
                let p = 0.5 * (y - x);
                let q = p * p + ww;
                let z = q.abs().sqrt();
                x += shift;
                if q >= 0.0 {
                    let z = p + z.copysign(p);
                    w[n - 1] = Complex::new(x + z, 0.0);
                    w[n] = Complex::new(if z != 0.0 { x - ww / z } else { x + z }, 0.0);
                } else {
                    w[n] = Complex::new(x + p, -z);
                    w[n - 1] = Complex::new(x + p, z);
                }
                nn -= 2;
                break;
            }
            if iterations == MAX_ITERATIONS {
                return None;
            }
            if iterations == 10 || iterations == 20 {
                // Exceptional shift, to break a cycle.
                shift += x;
                for (i, row) in a.iter_mut().enumerate().take(n + 1) {
                    row[i] -= x;
                }
                let s = a[n][n - 1].abs() + a[n - 1][n - 2].abs();
                x = 0.75 * s;
                y = x;
                ww = -0.4375 * s * s;
            }
            iterations += 1;
            francis_step(&mut a, l, n, (x, y, ww));
        }
    }
    Some(w)
}

/// One double-shift QR sweep over the block `l..=n` of `a`, with the shifts
/// that the trailing 2×2 block's `(x, y, x·y − det)` define.
fn francis_step<const N: usize>(
    a: &mut [[f64; N]; N],
    l: usize,
    n: usize,
    (x, y, w): (f64, f64, f64),
) {
    // Look for two consecutive small subdiagonal elements, to start the
    // sweep below them.
    let mut m = n - 2;
    let (mut p, mut q, mut r);
    loop {
        let z = a[m][m];
        let rr = x - z;
        let s = y - z;
        p = (rr * s - w) / a[m + 1][m] + a[m][m + 1];
        q = a[m + 1][m + 1] - z - rr - s;
        r = a[m + 2][m + 1];
        let s = p.abs() + q.abs() + r.abs();
        p /= s;
        q /= s;
        r /= s;
        if m == l {
            break;
        }
        let u = a[m][m - 1].abs() * (q.abs() + r.abs());
        let v = p.abs() * (a[m - 1][m - 1].abs() + z.abs() + a[m + 1][m + 1].abs());
        if u <= f64::EPSILON * v {
            break;
        }
        m -= 1;
    }
    for i in m..n - 1 {
        a[i + 2][i] = 0.0;
        if i != m {
            a[i + 2][i - 1] = 0.0;
        }
    }
    let mut scale = 0.0;
    for k in m..n {
        if k != m {
            p = a[k][k - 1];
            q = a[k + 1][k - 1];
            r = if k + 1 != n { a[k + 2][k - 1] } else { 0.0 };
            scale = p.abs() + q.abs() + r.abs();
            if scale != 0.0 {
                let inv = 1.0 / scale;
                p *= inv;
                q *= inv;
                r *= inv;
            }
        }
        let s = (p * p + q * q + r * r).sqrt().copysign(p);
        if s == 0.0 {
            continue;
        }
        if k == m {
            if l != m {
                a[k][k - 1] = -a[k][k - 1];
            }
        } else {
            a[k][k - 1] = -s * scale;
        }
        p += s;
        let inv_s = 1.0 / s;
        let (hx, hy, hz) = (p * inv_s, q * inv_s, r * inv_s);
        let inv_p = 1.0 / p;
        q *= inv_p;
        r *= inv_p;
        // Row transformation, over rows k..k+3 (k..k+2 at the block's end).
        let (upper, lower) = a.split_at_mut(k + 1);
        let row_k = &mut upper[k][k..=n];
        let (row_k1, below) = lower.split_first_mut().expect("k < n");
        let row_k1 = &mut row_k1[k..=n];
        if k + 1 != n {
            let row_k2 = &mut below[0][k..=n];
            for ((x0, x1), x2) in row_k.iter_mut().zip(row_k1.iter_mut()).zip(row_k2) {
                let p = *x0 + q * *x1 + r * *x2;
                *x2 -= p * hz;
                *x1 -= p * hy;
                *x0 -= p * hx;
            }
        } else {
            for (x0, x1) in row_k.iter_mut().zip(row_k1.iter_mut()) {
                let p = *x0 + q * *x1;
                *x1 -= p * hy;
                *x0 -= p * hx;
            }
        }
        // Column transformation, over columns k..k+3 (k..k+2 at the end).
        for row in a.iter_mut().take(n.min(k + 3) + 1).skip(l) {
            if k + 1 != n {
                let c = &mut row[k..k + 3];
                let p = hx * c[0] + hy * c[1] + hz * c[2];
                c[2] -= p * r;
                c[1] -= p * q;
                c[0] -= p;
            } else {
                let c = &mut row[k..k + 2];
                let p = hx * c[0] + hy * c[1];
                c[1] -= p * q;
                c[0] -= p;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sorted(mut e: Vec<Complex<f64>>) -> Vec<Complex<f64>> {
        e.sort_by(|x, y| x.re.total_cmp(&y.re).then(x.im.total_cmp(&y.im)));
        e
    }

    fn assert_close<const N: usize>(a: [[f64; N]; N], tol: f64) {
        let got = sorted(eigenvalues(&a).to_vec());
        let m = DMatrix::from_fn(N, N, |i, j| a[i][j]);
        let want = sorted(m.complex_eigenvalues().iter().copied().collect());
        let scale = want.iter().map(|z| z.norm()).fold(1.0, f64::max);
        for (g, w) in got.iter().zip(&want) {
            assert!((g - w).norm() <= tol * scale, "{got:?}\n{want:?}");
        }
    }

    #[test]
    fn balancing_factor_is_the_doubling_loops() {
        fn by_doubling(c: f64, r: f64) -> f64 {
            let (mut cc, mut rr, mut f) = (c, r, 1.0);
            while cc < rr / 2.0 {
                cc *= 2.0;
                rr /= 2.0;
                f *= 2.0;
            }
            while cc >= rr * 2.0 {
                cc /= 2.0;
                rr *= 2.0;
                f /= 2.0;
            }
            f
        }
        for c in [1e-9, 0.3, 0.5, 1.0, 1.5, 2.0, 4.0, 7.9, 8.0, 1e3, 3.3e7] {
            for r in [1e-9, 0.25, 0.5, 1.0, 2.0, 3.99, 4.0, 8.0, 16.0, 1e3, 2.2e10] {
                assert_eq!(balancing_factor(c, r), by_doubling(c, r), "{c} {r}");
            }
        }
    }

    #[test]
    #[allow(clippy::needless_range_loop)] // a[i][j] against a[j][i]
    fn balancing_changes_nothing_in_a_magnitude_symmetric_matrix() {
        let mut uniform = crate::model::test_uniform(0x2545_F491_4F6C_DD1D);
        let mut next = || {
            let u = uniform();
            (u - 0.5) * 10f64.powf(8.0 * u - 4.0)
        };
        for _ in 0..100 {
            let mut a: [[f64; 7]; 7] = std::array::from_fn(|_| std::array::from_fn(|_| next()));
            for i in 0..7 {
                for j in 0..i {
                    // Either sign: the model's stiffness blocks are each
                    // other's negative transpose.
                    a[j][i] = if next() < 0.0 { -a[i][j] } else { a[i][j] };
                }
            }
            assert!(magnitude_symmetric(&a));
            let mut balanced = a;
            balance(&mut balanced);
            assert_eq!(
                balanced.map(|r| r.map(f64::to_bits)),
                a.map(|r| r.map(f64::to_bits))
            );
            assert_close(a, 1e-10);
            a[3][1] *= 2.0;
            assert!(!magnitude_symmetric(&a));
        }
    }

    #[test]
    fn known_spectra() {
        // Rotation-like block (±2i), a real pair (1, 3) and a triangular part.
        let a = [
            [0.0, 2.0, 0.0, 0.0, 5.0],
            [-2.0, 0.0, 1.0, 0.0, 0.0],
            [0.0, 0.0, 2.0, 1.0, 0.0],
            [0.0, 0.0, 1.0, 2.0, 0.0],
            [0.0, 0.0, 0.0, 0.0, -7.0],
        ];
        let e = sorted(eigenvalues(&a).to_vec());
        let want = [
            Complex::new(-7.0, 0.0),
            Complex::new(0.0, -2.0),
            Complex::new(0.0, 2.0),
            Complex::new(1.0, 0.0),
            Complex::new(3.0, 0.0),
        ];
        for (g, w) in e.iter().zip(&want) {
            assert!((g - w).norm() < 1e-13, "{e:?}");
        }
    }

    #[test]
    fn agrees_with_nalgebra_on_pseudo_random_matrices() {
        // A fixed linear congruential sequence: entries spread over several
        // orders of magnitude, as the model's are.
        let mut uniform = crate::model::test_uniform(0x9E37_79B9_7F4A_7C15);
        let mut next = || {
            let u = uniform();
            (u - 0.5) * 10f64.powf(6.0 * u - 3.0)
        };
        for _ in 0..200 {
            let a: [[f64; 7]; 7] = std::array::from_fn(|_| std::array::from_fn(|_| next()));
            assert_close(a, 1e-10);
        }
    }
}
