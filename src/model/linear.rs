//! The linearised model (MODEL.md, "The linearised model"; the paper's
//! Fig. 5): clutch inside its band (a damper R/a), rolling resistance and
//! grade constant, drag linearised at the speed limit v*.
//!
//! The driveline is a chain of four inertias, so the model is
//! M·q̈ + C·q̇ + K·q = e₁·Tm with tridiagonal M, C, K over
//! q = (θm, θs, θt, x). [`LinearModel::a`] is the 8×8 state matrix of
//! MODEL.md built from them; the frequency responses solve the 4×4
//! tridiagonal dynamic stiffness directly.

use nalgebra::{Complex, SMatrix, SVector};

use super::Driveline;
use super::modes::Chain;
use super::steady::speed_limit_mps;

/// Lowest frequency of the FRF peak search and of `drivesweep frf`, Hz.
pub const FRF_MIN_HZ: f64 = 0.1;
/// Highest frequency of the FRF peak search and of `drivesweep frf`, Hz.
pub const FRF_MAX_HZ: f64 = 50.0;
/// Modes with a damping ratio at or above this are not the shuffle mode
/// (METRICS.md, `mode1_freq_hz`).
pub const MAIN_MODE_MAX_ZETA: f64 = 0.7;

/// A symmetric tridiagonal 4×4 matrix: diagonal and first off-diagonal.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Tridiagonal {
    /// Diagonal.
    pub diag: [f64; 4],
    /// Off-diagonal, `off[i]` at (i, i+1) and (i+1, i).
    pub off: [f64; 3],
}

/// The second-order linearised model M·q̈ + C·q̇ + K·q = e₁·Tm.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LinearModel {
    /// Inertias and mass (diagonal).
    pub mass: [f64; 4],
    /// Damping, including the band's R/a and linearised drag.
    pub damping: Tridiagonal,
    /// Stiffness.
    pub stiffness: Tridiagonal,
    /// Overall ratio N, for the axle deflection θs/N − θt.
    pub n: f64,
    /// Wheel radius r, m, for the tyre deflection θt − x/r.
    pub r: f64,
    /// The clutch, axle and tyre springs kc, ka, kt, N·m/rad, of which
    /// `stiffness` is Dᵀ·diag(kc, ka, kt)·D.
    pub springs_nm_rad: [f64; 3],
    /// The speed the drag is linearised at, m/s.
    pub v_star_mps: f64,
    /// The same model as a chain of elements, for its characteristic
    /// polynomial ([`super::modes`]).
    pub chain: Chain,
}

impl LinearModel {
    /// Linearise about the pull-away state of `d`.
    pub fn new(d: &Driveline) -> Self {
        let v_star = speed_limit_mps(d);
        // d(½ρCdAf·v|v|)/dv = ρ·Cd·Af·v*.
        let drag_slope = 2.0 * d.drag_n_s2_m2 * v_star;
        let b = d.friction_nm / d.band_rad_s;
        let r = d.r;
        Self {
            mass: [d.im, d.js, d.it, d.m],
            damping: Tridiagonal {
                diag: [d.bm + b, b, d.bt, d.bt / (r * r) + drag_slope],
                off: [-b, 0.0, -d.bt / r],
            },
            stiffness: Tridiagonal {
                diag: [d.kk, d.kk + d.ka / (d.n * d.n), d.ka + d.kt, d.kt / (r * r)],
                off: [-d.kk, -d.ka / d.n, -d.kt / r],
            },
            n: d.n,
            r,
            springs_nm_rad: [d.kk, d.ka, d.kt],
            v_star_mps: v_star,
            chain: {
                // Coordinates θm, θs, N·θt, N·x/r: the axle and tyre links
                // then join neighbours one to one.
                let n2 = d.n * d.n;
                Chain {
                    inertia: [d.im, d.js, d.it / n2, d.m * r * r / n2],
                    ground_damper: [d.bm, 0.0, 0.0, drag_slope * r * r / n2],
                    link_spring: [d.kk, d.ka / n2, d.kt / n2],
                    link_damper: [b, 0.0, d.bt / n2],
                }
            },
        }
    }

    /// The state matrix A over MODEL.md's `[θm, ωm, θs, ωs, θt, ωt, x, v]`.
    pub fn a(&self) -> SMatrix<f64, 8, 8> {
        let mut a = SMatrix::<f64, 8, 8>::zeros();
        for i in 0..4 {
            a[(2 * i, 2 * i + 1)] = 1.0;
            for j in 0..4 {
                let (k, c) = (entry(&self.stiffness, i, j), entry(&self.damping, i, j));
                a[(2 * i + 1, 2 * j)] = -k / self.mass[i];
                a[(2 * i + 1, 2 * j + 1)] = -c / self.mass[i];
            }
        }
        a
    }

    /// The input vector B (engine torque enters the engine's equation).
    pub fn b(&self) -> SVector<f64, 8> {
        let mut b = SVector::<f64, 8>::zeros();
        b[1] = 1.0 / self.mass[0];
        b
    }

    /// Eigenvalues of A. One is 0, exactly: the vehicle's position feeds
    /// nothing back. The other seven are those of the state matrix over
    /// the deflections and speeds, `[θm − θs, θs/N − θt, θt − x/r, ωm, ωs,
    /// ωt, v]`, which A is similar to once x is split off.
    pub fn eigenvalues(&self) -> [Complex<f64>; 8] {
        let mut all = [Complex::new(0.0, 0.0); 8];
        all[..7].copy_from_slice(&super::eigen::eigenvalues(&self.deflection_a()));
        all
    }

    /// The state matrix over the deflections d = D·q and the speeds q̇:
    /// ḋ = D·q̇ and M·q̈ = −Dᵀ·diag(kc, ka, kt)·d − C·q̇, in energy
    /// coordinates: each deflection scaled by the square root of its
    /// spring, each speed by that of its inertia (a similarity transform,
    /// so the same eigenvalues). There the stiffness blocks are each
    /// other's negative transpose and the damping block is symmetric, so
    /// every row has its column's norm and balancing ([`super::eigen`])
    /// finds nothing to scale in its first pass.
    fn deflection_a(&self) -> [[f64; 7]; 7] {
        // D maps (θm, θs, θt, x) to the three deflections.
        let links = [
            [1.0, -1.0, 0.0, 0.0],
            [0.0, 1.0 / self.n, -1.0, 0.0],
            [0.0, 0.0, 1.0, -1.0 / self.r],
        ];
        let root_spring = self.springs_nm_rad.map(f64::sqrt);
        let root_mass = self.mass.map(f64::sqrt);
        let mut a = [[0.0; 7]; 7];
        for (k, link) in links.iter().enumerate() {
            for i in (0..4).filter(|&i| link[i] != 0.0) {
                let coupling = root_spring[k] * link[i] / root_mass[i];
                a[k][3 + i] = coupling;
                a[3 + i][k] = -coupling;
            }
        }
        for i in 0..4 {
            for j in 0..4 {
                a[3 + i][3 + j] = -entry(&self.damping, i, j) / (root_mass[i] * root_mass[j]);
            }
        }
        a
    }

    /// Every mode of A: each real eigenvalue and each complex pair once
    /// (the member with positive imaginary part), slowest first.
    pub fn modes(&self) -> Vec<ModeInfo> {
        let mut modes: Vec<ModeInfo> = self
            .eigenvalues()
            .iter()
            .filter(|l| l.im >= 0.0 || !is_oscillatory(l))
            .map(|&l| ModeInfo::new(l))
            .collect();
        modes.sort_by(|x, y| x.natural_hz.total_cmp(&y.natural_hz));
        modes
    }

    /// The main (shuffle) mode: among the complex pairs with damping ratio
    /// below 0.7, the lowest damped frequency (METRICS.md).
    pub fn main_mode(&self) -> Option<ModeInfo> {
        super::modes::main_modes::<f64>(std::slice::from_ref(self))[0]
    }

    /// [`LinearModel::main_mode`] from the QR iteration's eigenvalues, for
    /// the models whose characteristic polynomial [`super::modes`] leaves.
    pub fn main_mode_by_qr(&self) -> Option<ModeInfo> {
        main_mode_of(&self.eigenvalues())
    }

    /// Responses per N·m of engine torque at `freq_hz`.
    pub fn response(&self, freq_hz: f64) -> Response {
        let w = 2.0 * std::f64::consts::PI * freq_hz;
        let s = Complex::new(0.0, w);
        // Dynamic stiffness D(s) = s²M + sC + K, tridiagonal and complex.
        let diag: [Complex<f64>; 4] = std::array::from_fn(|i| {
            s * s * self.mass[i] + s * self.damping.diag[i] + self.stiffness.diag[i]
        });
        let off: [Complex<f64>; 3] =
            std::array::from_fn(|i| s * self.damping.off[i] + self.stiffness.off[i]);
        let q = solve_tridiagonal(
            diag,
            off,
            [Complex::new(1.0, 0.0), 0.0.into(), 0.0.into(), 0.0.into()],
        );
        Response {
            clutch_defl: q[0] - q[1],
            axle_defl: q[1] / self.n - q[2],
            vehicle_speed: s * q[3],
        }
    }

    /// Frequency and gain of the peak of |axle deflection / Tm| between
    /// [`FRF_MIN_HZ`] and [`FRF_MAX_HZ`] (see [`super::frf_peak`], which
    /// does many models at once).
    pub fn axle_gain_peak(&self) -> (f64, f64) {
        super::frf_peak::axle_gain_peaks::<f64>(std::slice::from_ref(self))[0]
    }
}

fn entry(m: &Tridiagonal, i: usize, j: usize) -> f64 {
    match (i, j) {
        _ if i == j => m.diag[i],
        _ if j == i + 1 => m.off[i],
        _ if i == j + 1 => m.off[j],
        _ => 0.0,
    }
}

fn is_oscillatory(l: &Complex<f64>) -> bool {
    l.im.abs() > 1e-9 * l.norm().max(1.0)
}

/// The main mode among a set of eigenvalues (see [`LinearModel::main_mode`]).
pub fn main_mode_of(eigenvalues: &[Complex<f64>]) -> Option<ModeInfo> {
    eigenvalues
        .iter()
        .filter(|l| l.im > 0.0 && is_oscillatory(l))
        .map(|&l| ModeInfo::new(l))
        .filter(|m| m.zeta < MAIN_MODE_MAX_ZETA)
        .min_by(|x, y| x.damped_hz.total_cmp(&y.damped_hz))
}

/// One mode of the linearised model.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ModeInfo {
    /// The eigenvalue λ, 1/s.
    pub eigenvalue: Complex<f64>,
    /// Damped frequency Im(λ)/2π, Hz (0 for a real eigenvalue).
    pub damped_hz: f64,
    /// Natural frequency |λ|/2π, Hz.
    pub natural_hz: f64,
    /// Damping ratio −Re(λ)/|λ|.
    pub zeta: f64,
}

impl ModeInfo {
    fn new(l: Complex<f64>) -> Self {
        let two_pi = 2.0 * std::f64::consts::PI;
        let norm = l.norm();
        Self {
            eigenvalue: l,
            damped_hz: if is_oscillatory(&l) {
                l.im.abs() / two_pi
            } else {
                0.0
            },
            natural_hz: norm / two_pi,
            zeta: if norm > 0.0 { -l.re / norm } else { 1.0 },
        }
    }
}

/// Responses per N·m of engine torque at one frequency.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Response {
    /// Clutch deflection, rad/(N·m).
    pub clutch_defl: Complex<f64>,
    /// Axle deflection, rad/(N·m).
    pub axle_defl: Complex<f64>,
    /// Vehicle speed, (m/s)/(N·m).
    pub vehicle_speed: Complex<f64>,
}

fn solve_tridiagonal(
    mut diag: [Complex<f64>; 4],
    off: [Complex<f64>; 3],
    mut rhs: [Complex<f64>; 4],
) -> [Complex<f64>; 4] {
    // Thomas algorithm: D is complex symmetric with a positive definite
    // real part's worth of damping along the chain, so its leading minors
    // stay away from zero on the imaginary axis.
    for i in 1..4 {
        let m = off[i - 1] / diag[i - 1];
        diag[i] -= m * off[i - 1];
        rhs[i] -= m * rhs[i - 1];
    }
    let mut x = [Complex::new(0.0, 0.0); 4];
    x[3] = rhs[3] / diag[3];
    for i in (0..3).rev() {
        x[i] = (rhs[i] - off[i] * x[i + 1]) / diag[i];
    }
    x
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::params::Params;

    #[test]
    fn paper_main_mode_is_2_53_hz() {
        let lm = LinearModel::new(&Driveline::new(&Params::default()));
        let m = lm.main_mode().expect("shuffle mode");
        assert!(
            (m.damped_hz - 2.5299486796101123).abs() < 1e-9 * 2.53,
            "{m:?}"
        );
        assert!(
            (m.natural_hz - 2.585436218751288).abs() < 1e-9 * 2.59,
            "{m:?}"
        );
        assert!((m.zeta - 0.20606444430715593).abs() < 1e-9 * 0.21, "{m:?}");
        // The fast real modes MODEL.md names: tyre damping and clutch band.
        let reals: Vec<f64> = lm
            .eigenvalues()
            .iter()
            .filter(|l| l.im == 0.0)
            .map(|l| l.re)
            .collect();
        assert!(reals.iter().any(|&x| (x + 1255.0).abs() < 5.0), "{reals:?}");
        assert!(reals.iter().any(|&x| (x + 892.0).abs() < 5.0), "{reals:?}");
    }

    /// Energy coordinates leave balancing nothing to do: every row's
    /// off-diagonal entries have the magnitudes of its column's, bit for
    /// bit, however narrow the clutch band, so [`super::super::eigen`]
    /// skips it.
    #[test]
    #[allow(clippy::needless_range_loop)] // a[i][j] against a[j][i]
    fn deflection_matrix_is_balanced_as_built() {
        for (band, torque, kk, kt) in [
            (3.0, 20.0, 500.0, 10_000.0),
            (0.05, 200.0, 120.0, 35_000.0),
            (0.01, 90.0, 2000.0, 3_000.0),
            (10.0, 57.3, 777.7, 12_345.6),
        ] {
            let p = Params {
                clutch_band_rad_s: band,
                engine_torque_nm: torque,
                clutch_stiffness_nm_rad: kk,
                tyre_stiffness_nm_rad: kt,
                ..Params::default()
            };
            let a = LinearModel::new(&Driveline::new(&p)).deflection_a();
            for i in 0..7 {
                for j in 0..7 {
                    let (x, y) = (a[i][j].abs(), a[j][i].abs());
                    assert_eq!(x.to_bits(), y.to_bits(), "band {band}: ({i}, {j})");
                }
            }
        }
    }

    #[test]
    fn modes_match_nalgebra_on_the_full_state_matrix() {
        for (band, torque, kk) in [
            (3.0, 20.0, 500.0),
            (0.5, 200.0, 120.0),
            (10.0, 90.0, 2000.0),
        ] {
            let p = Params {
                clutch_band_rad_s: band,
                engine_torque_nm: torque,
                clutch_stiffness_nm_rad: kk,
                ..Default::default()
            };
            let lm = LinearModel::new(&Driveline::new(&p));
            let want: Vec<Complex<f64>> = lm.a().complex_eigenvalues().iter().copied().collect();
            let got = lm.eigenvalues();
            // nalgebra's zero root is off by some 1e-12, as rounding at
            // the spectrum's scale allows.
            let radius = want.iter().map(|w| w.norm()).fold(0.0, f64::max);
            for w in &want {
                let nearest = got
                    .iter()
                    .map(|g| (g - w).norm())
                    .fold(f64::INFINITY, f64::min);
                assert!(
                    nearest <= 1e-9 * w.norm() + 1e-14 * radius,
                    "{got:?}\n{want:?}"
                );
            }
            let (m, n) = (lm.main_mode().unwrap(), main_mode_of(&want).unwrap());
            assert!(
                (m.damped_hz - n.damped_hz).abs() <= 1e-11 * n.damped_hz,
                "{m:?} {n:?}"
            );
            assert!((m.zeta - n.zeta).abs() <= 1e-10 * n.zeta, "{m:?} {n:?}");
        }
    }

    #[test]
    fn tridiagonal_response_matches_the_state_space_form() {
        let lm = LinearModel::new(&Driveline::new(&Params::default()));
        let a = lm.a().map(|x| Complex::new(x, 0.0));
        let b = lm.b().map(|x| Complex::new(x, 0.0));
        for f in [0.1, 2.47, 13.0, 50.0] {
            let s = Complex::new(0.0, 2.0 * std::f64::consts::PI * f);
            let m = SMatrix::<Complex<f64>, 8, 8>::identity() * s - a;
            let x = m.lu().solve(&b).expect("regular");
            let r = lm.response(f);
            let clutch = x[0] - x[2];
            let axle = x[2] / lm.n - x[4];
            let speed = x[7];
            for (got, want) in [
                (r.clutch_defl, clutch),
                (r.axle_defl, axle),
                (r.vehicle_speed, speed),
            ] {
                assert!(
                    (got - want).norm() < 1e-10 * want.norm(),
                    "{f} {got} {want}"
                );
            }
        }
        let (hz, gain) = lm.axle_gain_peak();
        assert!((hz - 2.473963871504082).abs() < 1e-6 * 2.47, "{hz}");
        assert!(
            (gain - 0.002653156782165565).abs() < 1e-6 * 0.00265,
            "{gain}"
        );
    }
}
