//! The powertrain model of MODEL.md: physics only, no I/O.
//!
//! The integrator works in deflection coordinates rather than the absolute
//! angles of MODEL.md: absolute angles grow to thousands of radians over a
//! run while the deflections that drive the dynamics stay near 0.05 rad, so
//! a relative tolerance on angles would swamp the deflections. The state is
//!
//! | index | symbol | meaning |
//! |---|---|---|
//! | [`state::CLUTCH_DEFL`] | θm − θs | clutch deflection, rad |
//! | [`state::OMEGA_M`] | ωm | engine speed, rad/s |
//! | [`state::AXLE_DEFL`] | θs/N − θt | axle deflection, rad |
//! | [`state::OMEGA_S`] | ωs | transmission input speed, rad/s |
//! | [`state::TYRE_DEFL`] | θt − x/r | tyre deflection, rad |
//! | [`state::OMEGA_T`] | ωt | wheel speed, rad/s |
//! | [`state::V`] | v | vehicle speed, m/s |
//! | [`state::CLUTCH_ENERGY`] | ∫Tf·Δω dt | energy dissipated by clutch friction, J |
//!
//! The vehicle position x is not a state: it feeds nothing back and no
//! figure depends on it, so only a traced run computes it, as the integral
//! of the dense output of v ([`crate::solver::hermite::Quintic::integral`]). As a
//! state it cost every Rodas5P stage a component of each of its sums.
//!
//! Symbols in this module follow the paper (see the table in MODEL.md).

pub mod clutch;
pub mod eigen;
pub mod frf_peak;
pub mod linear;
pub mod modes;
pub mod resistance;
pub mod steady;

use crate::lanes::Lanes;
use crate::params::Params;
use clutch::BandRegion;
use resistance::RollRegion;

/// Indices into the integrator's state vector.
pub mod state {
    /// θm − θs, rad.
    pub const CLUTCH_DEFL: usize = 0;
    /// ωm, rad/s.
    pub const OMEGA_M: usize = 1;
    /// θs/N − θt, rad.
    pub const AXLE_DEFL: usize = 2;
    /// ωs, rad/s.
    pub const OMEGA_S: usize = 3;
    /// θt − x/r, rad.
    pub const TYRE_DEFL: usize = 4;
    /// ωt, rad/s.
    pub const OMEGA_T: usize = 5;
    /// v, m/s.
    pub const V: usize = 6;
    /// Clutch friction energy, J.
    pub const CLUTCH_ENERGY: usize = 7;
    /// Length of the state vector.
    pub const LEN: usize = 8;
}

use state::*;

/// The model's constants for one run, derived from [`Params`] (MODEL.md
/// "Sums used below").
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Driveline {
    /// Engine torque Tm, N·m.
    pub tm: f64,
    /// Engine inertia Im, kg·m².
    pub im: f64,
    /// Engine viscous friction Bm, N·m·s/rad.
    pub bm: f64,
    /// Clutch spring kk, N·m/rad.
    pub kk: f64,
    /// Clutch friction limit R, N·m.
    pub friction_nm: f64,
    /// Clutch band half-width a, rad/s.
    pub band_rad_s: f64,
    /// Reflected transmission inertia Js = Is + Id/Ns², kg·m².
    pub js: f64,
    /// Overall ratio N = Ns·Nd.
    pub n: f64,
    /// Wheel inertia It = It1 + It2, kg·m².
    pub it: f64,
    /// Tyre damping Bt = Bt1 + Bt2, N·m·s/rad.
    pub bt: f64,
    /// Tyre stiffness kt = kt1 + kt2, N·m/rad.
    pub kt: f64,
    /// Axle stiffness ka = ka1 + ka2, N·m/rad.
    pub ka: f64,
    /// Vehicle mass M, kg.
    pub m: f64,
    /// Wheel radius r, m.
    pub r: f64,
    /// Rolling resistance at speed, fr·M·g·cos θ, N.
    pub roll_n: f64,
    /// Grade force M·g·sin θ, N.
    pub grade_n: f64,
    /// Drag factor ½·ρ·Cd·Af, N·s²/m².
    pub drag_n_s2_m2: f64,
    /// Engine speed limit, rad/s.
    pub engine_max_speed_rad_s: f64,
}

impl Driveline {
    /// Derive the model constants. `p` must be valid ([`Params::validate`]).
    pub fn new(p: &Params) -> Self {
        let ns = p.gear_ratio();
        let grade = (p.road_grade_pct / 100.0).atan();
        let weight = p.vehicle_mass_kg * p.gravity_m_s2;
        Self {
            tm: p.engine_torque_nm,
            im: p.engine_inertia_kgm2,
            bm: p.engine_damping_nms_rad,
            kk: p.clutch_stiffness_nm_rad,
            friction_nm: p.clutch_friction_nm,
            band_rad_s: p.clutch_band_rad_s,
            js: p.transmission_inertia_kgm2 + p.differential_inertia_kgm2 / (ns * ns),
            n: ns * p.final_drive_ratio,
            it: 2.0 * p.wheel_inertia_kgm2,
            bt: 2.0 * p.tyre_damping_nms_rad,
            kt: 2.0 * p.tyre_stiffness_nm_rad,
            ka: 2.0 * p.axle_stiffness_nm_rad,
            m: p.vehicle_mass_kg,
            r: p.wheel_radius_m,
            roll_n: p.rolling_resistance * weight * grade.cos(),
            grade_n: weight * grade.sin(),
            drag_n_s2_m2: 0.5 * p.air_density_kg_m3 * p.drag_coefficient * p.frontal_area_m2,
            engine_max_speed_rad_s: p.engine_max_speed_rpm * std::f64::consts::PI / 30.0,
        }
    }

    /// Total ride resistance at speed v, N.
    pub fn resistance_n(&self, v_mps: f64) -> f64 {
        resistance::resistance_n(v_mps, self.roll_n, self.drag_n_s2_m2, self.grade_n)
    }

    /// The right-hand side of MODEL.md's equations in the integrator's
    /// coordinates, with the band and rolling regions taken from the state
    /// itself (not frozen): the reference form for tests and checks.
    pub fn rhs(&self, y: &[f64; LEN]) -> [f64; LEN] {
        let mode = Mode::of_state(self, y);
        let c = Coeffs::<f64>::new(self, mode);
        let mut dy = [0.0; LEN];
        c.rhs(y, &mut dy);
        dy
    }

    /// Convert the integrator's state and the position `x_m` to MODEL.md's
    /// `[θm, ωm, θs, ωs, θt, ωt, x, v]`.
    pub fn model_state(&self, y: &[f64; LEN], x_m: f64) -> [f64; 8] {
        let theta_t = y[TYRE_DEFL] + x_m / self.r;
        let theta_s = self.n * (y[AXLE_DEFL] + theta_t);
        let theta_m = y[CLUTCH_DEFL] + theta_s;
        [
            theta_m, y[OMEGA_M], theta_s, y[OMEGA_S], theta_t, y[OMEGA_T], x_m, y[V],
        ]
    }
}

/// The piecewise regions a step is integrated in: clutch band and rolling
/// resistance. Inside one region the right-hand side is smooth.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct Mode {
    /// Clutch friction region.
    pub band: BandRegion,
    /// Rolling resistance region.
    pub roll: RollRegion,
}

impl Mode {
    /// At rest: no slip, no speed.
    pub const START: Mode = Mode {
        band: BandRegion::Band,
        roll: RollRegion::Creep,
    };

    /// The regions a state lies in.
    pub fn of_state(d: &Driveline, y: &[f64; LEN]) -> Self {
        Mode {
            band: BandRegion::of(y[OMEGA_M] - y[OMEGA_S], d.band_rad_s),
            roll: RollRegion::of(y[V]),
        }
    }
}

/// Constants of the right-hand side in one mode, per lane; reciprocals are
/// precomputed so that the hot path has no division.
#[derive(Clone, Copy, Debug, Default)]
#[allow(missing_docs)]
pub struct Coeffs<L> {
    pub tm: L,
    pub im: L,
    pub inv_im: L,
    pub bm: L,
    pub kk: L,
    pub js: L,
    pub inv_js: L,
    pub inv_n: L,
    pub ka: L,
    pub ka_over_n: L,
    pub ka_over_n2: L,
    pub it: L,
    pub inv_it: L,
    pub bt: L,
    pub kt: L,
    pub ka_plus_kt: L,
    pub inv_r: L,
    pub n_over_r: L,
    pub bt_over_r: L,
    pub bt_over_r2: L,
    pub kt_over_r: L,
    pub kt_over_r2: L,
    pub m: L,
    pub inv_m: L,
    pub drag: L,
    pub grade_n: L,
    /// Friction torque slope in this band region, N·m·s/rad.
    pub band_slope: L,
    /// Friction torque offset in this band region, N·m.
    pub band_offset: L,
    /// Rolling resistance slope in this region, N·s/m.
    pub roll_slope: L,
    /// Rolling resistance offset in this region, N.
    pub roll_offset: L,
}

impl<L: Lanes> Coeffs<L> {
    /// All lanes from one driveline and mode.
    pub fn new(d: &Driveline, mode: Mode) -> Self {
        let mut c = Self::default();
        for i in 0..L::WIDTH {
            c.set_lane(i, d, mode);
        }
        c
    }

    /// Set one lane's constants.
    pub fn set_lane(&mut self, i: usize, d: &Driveline, mode: Mode) {
        let (band_slope, band_offset) = mode.band.affine(d.friction_nm, d.band_rad_s);
        let (roll_slope, roll_offset) = mode.roll.affine(d.roll_n);
        let r2 = d.r * d.r;
        let values = [
            (&mut self.tm, d.tm),
            (&mut self.im, d.im),
            (&mut self.inv_im, 1.0 / d.im),
            (&mut self.bm, d.bm),
            (&mut self.kk, d.kk),
            (&mut self.js, d.js),
            (&mut self.inv_js, 1.0 / d.js),
            (&mut self.inv_n, 1.0 / d.n),
            (&mut self.ka, d.ka),
            (&mut self.ka_over_n, d.ka / d.n),
            (&mut self.ka_over_n2, d.ka / (d.n * d.n)),
            (&mut self.it, d.it),
            (&mut self.inv_it, 1.0 / d.it),
            (&mut self.bt, d.bt),
            (&mut self.kt, d.kt),
            (&mut self.ka_plus_kt, d.ka + d.kt),
            (&mut self.inv_r, 1.0 / d.r),
            (&mut self.n_over_r, d.n / d.r),
            (&mut self.bt_over_r, d.bt / d.r),
            (&mut self.bt_over_r2, d.bt / r2),
            (&mut self.kt_over_r, d.kt / d.r),
            (&mut self.kt_over_r2, d.kt / r2),
            (&mut self.m, d.m),
            (&mut self.inv_m, 1.0 / d.m),
            (&mut self.drag, d.drag_n_s2_m2),
            (&mut self.grade_n, d.grade_n),
            (&mut self.band_slope, band_slope),
            (&mut self.band_offset, band_offset),
            (&mut self.roll_slope, roll_slope),
            (&mut self.roll_offset, roll_offset),
        ];
        for (field, value) in values {
            field.set_lane(i, value);
        }
    }

    /// The right-hand side dy = f(y) of MODEL.md's equations of motion
    /// (with the consistent eq. 8) plus the clutch energy integrand.
    #[inline(always)]
    pub fn rhs(&self, y: &[L; LEN], dy: &mut [L; LEN]) {
        let v = y[V];
        let slip = y[OMEGA_M] - y[OMEGA_S];
        let friction = self.band_slope.mul_add(slip, self.band_offset);
        let spring = self.kk * y[CLUTCH_DEFL];
        let axle = self.ka * y[AXLE_DEFL];
        let tyre_slip = (-v).mul_add(self.inv_r, y[OMEGA_T]);
        let tyre = self.bt.mul_add(tyre_slip, self.kt * y[TYRE_DEFL]);
        let resistance = (self.drag * v)
            .mul_add(v.abs(), self.roll_slope.mul_add(v, self.roll_offset))
            + self.grade_n;
        dy[CLUTCH_DEFL] = slip;
        dy[OMEGA_M] = ((-self.bm).mul_add(y[OMEGA_M], self.tm) - friction - spring) * self.inv_im;
        dy[AXLE_DEFL] = y[OMEGA_S].mul_add(self.inv_n, -y[OMEGA_T]);
        dy[OMEGA_S] = (-axle).mul_add(self.inv_n, friction + spring) * self.inv_js;
        dy[TYRE_DEFL] = tyre_slip;
        dy[OMEGA_T] = (axle - tyre) * self.inv_it;
        dy[V] = tyre.mul_add(self.inv_r, -resistance) * self.inv_m;
        dy[CLUTCH_ENERGY] = friction * slip;
    }

    /// Viscous coefficient of the ride resistance at speed v (rolling slope
    /// plus the derivative of drag), N·s/m.
    #[inline(always)]
    fn resistance_slope(&self, v: L) -> L {
        self.roll_slope + L::splat(2.0) * self.drag * v.abs()
    }

    /// The Jacobian of [`Coeffs::rhs`] at `y`, applied to `u`.
    #[inline(always)]
    pub fn jac_vec(&self, y: &[L; LEN], u: &[L; LEN], out: &mut [L; LEN]) {
        let slip = y[OMEGA_M] - y[OMEGA_S];
        let du_slip = u[OMEGA_M] - u[OMEGA_S];
        let dfriction = self.band_slope * du_slip;
        let dspring = self.kk * u[CLUTCH_DEFL];
        let daxle = self.ka * u[AXLE_DEFL];
        let dtyre_slip = u[OMEGA_T] - u[V] * self.inv_r;
        let dtyre = self.bt * dtyre_slip + self.kt * u[TYRE_DEFL];
        out[CLUTCH_DEFL] = du_slip;
        out[OMEGA_M] = (-(self.bm * u[OMEGA_M]) - dfriction - dspring) * self.inv_im;
        out[AXLE_DEFL] = u[OMEGA_S] * self.inv_n - u[OMEGA_T];
        out[OMEGA_S] = (dfriction + dspring - daxle * self.inv_n) * self.inv_js;
        out[TYRE_DEFL] = dtyre_slip;
        out[OMEGA_T] = (daxle - dtyre) * self.inv_it;
        out[V] = (dtyre * self.inv_r - self.resistance_slope(y[V]) * u[V]) * self.inv_m;
        out[CLUTCH_ENERGY] = (L::splat(2.0) * self.band_slope * slip + self.band_offset) * du_slip;
    }

    /// Factor the Rosenbrock matrix `I/(hγ) − J(y)` for `hg` = hγ.
    ///
    /// The Jacobian has the block form [[0, G], [−M⁻¹GᵀK, −M⁻¹C]] (deflections
    /// d = G·w of the velocities w), so the 8×8 system reduces to the 4×4
    /// velocity system (σM + C + GᵀKG/σ)·k_w = …, σ = 1/(hγ). That matrix is
    /// tridiagonal (the driveline is a chain) and symmetric positive
    /// definite (mass, damping and stiffness all are), so LDLᵀ without
    /// pivoting is stable and costs four reciprocals.
    #[inline(always)]
    pub fn factor(&self, y: &[L; LEN], hg: L) -> WFactor<L> {
        let one = L::splat(1.0);
        let sigma = one / hg;
        let b = self.band_slope;
        let cv = self.resistance_slope(y[V]);
        let s11 = sigma * self.im + self.bm + b + self.kk * hg;
        let s12 = -(b + self.kk * hg);
        let s22 = sigma * self.js + b + (self.kk + self.ka_over_n2) * hg;
        let s23 = -(self.ka_over_n * hg);
        let s33 = sigma * self.it + self.bt + self.ka_plus_kt * hg;
        let s34 = -(self.bt_over_r + self.kt_over_r * hg);
        let s44 = sigma * self.m + self.bt_over_r2 + cv + self.kt_over_r2 * hg;
        let inv_d1 = one / s11;
        let l1 = s12 * inv_d1;
        let inv_d2 = one / (s22 - l1 * s12);
        let l2 = s23 * inv_d2;
        let inv_d3 = one / (s33 - l2 * s23);
        let l3 = s34 * inv_d3;
        let inv_d4 = one / (s44 - l3 * s34);
        let slip = y[OMEGA_M] - y[OMEGA_S];
        WFactor {
            hg,
            l1,
            l2,
            l3,
            inv_d1,
            inv_d2,
            inv_d3,
            inv_d4,
            energy_slope: L::splat(2.0) * b * slip + self.band_offset,
        }
    }

    /// Solve `(I/(hγ) − J)·k = r` with a factor from [`Coeffs::factor`].
    #[inline(always)]
    pub fn solve(&self, w: &WFactor<L>, r: &[L; LEN], k: &mut [L; LEN]) {
        let hg = w.hg;
        let q1 = self
            .im
            .mul_add(r[OMEGA_M], -(self.kk * hg * r[CLUTCH_DEFL]));
        let q2 = self.js.mul_add(
            r[OMEGA_S],
            hg * self
                .kk
                .mul_add(r[CLUTCH_DEFL], -(self.ka_over_n * r[AXLE_DEFL])),
        );
        let q3 = self.it.mul_add(
            r[OMEGA_T],
            hg * self.ka.mul_add(r[AXLE_DEFL], -(self.kt * r[TYRE_DEFL])),
        );
        let q4 = self.m.mul_add(r[V], hg * self.kt_over_r * r[TYRE_DEFL]);
        let z2 = (-w.l1).mul_add(q1, q2);
        let z3 = (-w.l2).mul_add(z2, q3);
        let z4 = (-w.l3).mul_add(z3, q4);
        let kv = z4 * w.inv_d4;
        let kt = z3.mul_add(w.inv_d3, -(w.l3 * kv));
        let ks = z2.mul_add(w.inv_d2, -(w.l2 * kt));
        let km = q1.mul_add(w.inv_d1, -(w.l1 * ks));
        k[OMEGA_M] = km;
        k[OMEGA_S] = ks;
        k[OMEGA_T] = kt;
        k[V] = kv;
        k[CLUTCH_DEFL] = hg * (r[CLUTCH_DEFL] + km - ks);
        k[AXLE_DEFL] = hg * (ks.mul_add(self.inv_n, r[AXLE_DEFL]) - kt);
        k[TYRE_DEFL] = hg * (-kv).mul_add(self.inv_r, r[TYRE_DEFL] + kt);
        k[CLUTCH_ENERGY] = hg * w.energy_slope.mul_add(km - ks, r[CLUTCH_ENERGY]);
    }

    /// Value and first two time derivatives of every signal the figures
    /// need, from the state, its derivative `f` = f(y) and its second
    /// derivative `ypp` = J(y)·f(y).
    #[inline(always)]
    pub fn jets(&self, y: &[L; LEN], f: &[L; LEN], ypp: &[L; LEN]) -> Jets<L> {
        let along =
            |s: usize, t: usize, w: L| [y[s] - w * y[t], f[s] - w * f[t], ypp[s] - w * ypp[t]];
        let zero = L::splat(0.0);
        // accel = v̇; its second derivative is J·ypp in the v row plus the
        // curvature of drag: d²(drag·v|v|)/dt² = 2·drag·(sgn v·v̇² + |v|·v̈).
        let v = y[V];
        let dtyre = self.bt * (ypp[OMEGA_T] - ypp[V] * self.inv_r) + self.kt * ypp[TYRE_DEFL];
        let jerk_rate = (dtyre * self.inv_r - self.resistance_slope(v) * ypp[V]) * self.inv_m
            - L::splat(2.0) * self.drag * self.inv_m * signum(v) * f[V] * f[V];
        Jets {
            clutch_defl: along(CLUTCH_DEFL, CLUTCH_DEFL, zero),
            axle_defl: along(AXLE_DEFL, AXLE_DEFL, zero),
            engine_osc: along(OMEGA_M, V, self.n_over_r),
            accel: [f[V], ypp[V], jerk_rate],
            slip: along(OMEGA_M, OMEGA_S, L::splat(1.0)),
            speed: along(V, V, zero),
        }
    }
}

#[inline(always)]
fn signum<L: Lanes>(v: L) -> L {
    // sgn(v) for v ≠ 0; at v = 0 the term it multiplies vanishes with |v|.
    let tiny = L::splat(f64::MIN_POSITIVE);
    v / v.abs().max(tiny)
}

/// A factored Rosenbrock matrix (see [`Coeffs::factor`]).
#[derive(Clone, Copy, Debug, Default)]
#[allow(missing_docs)]
pub struct WFactor<L> {
    pub hg: L,
    pub l1: L,
    pub l2: L,
    pub l3: L,
    pub inv_d1: L,
    pub inv_d2: L,
    pub inv_d3: L,
    pub inv_d4: L,
    pub energy_slope: L,
}

/// Value, first and second time derivative of each signal at one instant.
#[derive(Clone, Copy, Debug, Default)]
pub struct Jets<L> {
    /// θm − θs, rad.
    pub clutch_defl: [L; 3],
    /// θs/N − θt, rad.
    pub axle_defl: [L; 3],
    /// ωm − N·v/r, rad/s.
    pub engine_osc: [L; 3],
    /// v̇, m/s².
    pub accel: [L; 3],
    /// Slip speed ωm − ωs, rad/s (band crossings).
    pub slip: [L; 3],
    /// Vehicle speed v, m/s (rolling-region crossings, t90).
    pub speed: [L; 3],
}

impl<L: Lanes> Jets<L> {
    /// The six signals, in field order.
    #[inline(always)]
    pub fn signals(&self) -> [&[L; 3]; 6] {
        [
            &self.clutch_defl,
            &self.axle_defl,
            &self.engine_osc,
            &self.accel,
            &self.slip,
            &self.speed,
        ]
    }

    /// The six signals, in field order, to write.
    #[inline(always)]
    fn signals_mut(&mut self) -> [&mut [L; 3]; 6] {
        [
            &mut self.clutch_defl,
            &mut self.axle_defl,
            &mut self.engine_osc,
            &mut self.accel,
            &mut self.slip,
            &mut self.speed,
        ]
    }

    /// Set one lane of every jet.
    pub fn set_lane(&mut self, i: usize, jets: &Jets<f64>) {
        for (j, x) in self.signals_mut().into_iter().zip(jets.signals()) {
            for k in 0..3 {
                j[k].set_lane(i, x[k]);
            }
        }
    }

    /// `*self = *from`, signal by signal: each is copied with inline
    /// moves, where the whole struct (18 registers on AVX2) was a call to
    /// memcpy.
    #[inline(always)]
    pub fn copy_from(&mut self, from: &Jets<L>) {
        for (to, from) in self.signals_mut().into_iter().zip(from.signals()) {
            *to = *from;
        }
    }

    /// Lane-wise `if keep < 0.5 { new } else { self }` for every jet.
    #[inline(always)]
    pub fn blend(&mut self, keep: L, new: &Jets<L>) {
        let half = L::splat(0.5);
        for (j, n) in self.signals_mut().into_iter().zip(new.signals()) {
            for k in 0..3 {
                j[k] = keep.select_lt(half, n[k], j[k]);
            }
        }
    }

    /// One lane of every jet.
    pub fn lane(&self, i: usize) -> Jets<f64> {
        let l = |j: &[L; 3]| [j[0].lane(i), j[1].lane(i), j[2].lane(i)];
        Jets {
            clutch_defl: l(&self.clutch_defl),
            axle_defl: l(&self.axle_defl),
            engine_osc: l(&self.engine_osc),
            accel: l(&self.accel),
            slip: l(&self.slip),
            speed: l(&self.speed),
        }
    }
}

/// A fixed sequence of numbers in [0, 1) for tests: a linear congruential
/// generator (Knuth's MMIX constants), the top 53 bits of its state.
#[cfg(test)]
pub(crate) fn test_uniform(seed: u64) -> impl FnMut() -> f64 {
    let mut state = seed;
    move || {
        state = state
            .wrapping_mul(6_364_136_223_846_793_005)
            .wrapping_add(1_442_695_040_888_963_407);
        (state >> 11) as f64 / (1u64 << 53) as f64
    }
}

/// Linear models spread over the parameter domain, for tests: each of
/// these parameters scaled by a factor from 0.2 to 5, the band from 0.01
/// to 10 rad/s.
#[cfg(test)]
pub(crate) fn test_random_models(count: usize) -> Vec<linear::LinearModel> {
    use crate::params::ParamValue;
    let mut unit = test_uniform(0x853C_49E6_748F_EA9B);
    let scaled = [
        "engine_torque_nm",
        "engine_inertia_kgm2",
        "engine_damping_nms_rad",
        "clutch_stiffness_nm_rad",
        "clutch_friction_nm",
        "transmission_inertia_kgm2",
        "differential_inertia_kgm2",
        "final_drive_ratio",
        "wheel_inertia_kgm2",
        "tyre_damping_nms_rad",
        "tyre_stiffness_nm_rad",
        "axle_stiffness_nm_rad",
        "vehicle_mass_kg",
        "wheel_radius_m",
    ];
    (0..count)
        .map(|_| {
            let mut p = Params::default();
            for name in scaled {
                let base = p.get(name).expect(name);
                let factor = 0.2 * 25f64.powf(unit());
                p.set(name, &ParamValue::Number(base * factor)).unwrap();
            }
            let band = 0.01 * 1000f64.powf(unit());
            p.set("clutch_band_rad_s", &ParamValue::Number(band))
                .unwrap();
            linear::LinearModel::new(&Driveline::new(&p))
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// MODEL.md's equations written out in absolute coordinates, as the
    /// paper and the reference write them.
    fn model_rhs(d: &Driveline, s: &[f64; 8]) -> [f64; 8] {
        let [thm, wm, ths, ws, tht, wt, x, v] = *s;
        let tf = clutch::friction_torque_nm(wm - ws, d.friction_nm, d.band_rad_s);
        let axle = d.ka * (ths / d.n - tht);
        let tyre = d.bt * (wt - v / d.r) + d.kt * (tht - x / d.r);
        [
            wm,
            (d.tm - d.bm * wm - tf - d.kk * (thm - ths)) / d.im,
            ws,
            (tf + d.kk * (thm - ths) - axle / d.n) / d.js,
            wt,
            (axle - tyre) / d.it,
            v,
            (tyre / d.r - d.resistance_n(v)) / d.m,
        ]
    }

    fn sample_state() -> [f64; LEN] {
        [0.04, 60.0, 0.05, 58.5, 0.3, 4.6, 1.2, 0.3]
    }

    #[test]
    fn rhs_matches_the_equations_of_motion() {
        let d = Driveline::new(&Params::default());
        for (y, x_m) in [
            (sample_state(), 7.0),
            ([0.01, 20.0, -0.02, 30.0, 0.1, 1.0, -0.5, 0.0], -2.0),
        ] {
            let dy = d.rhs(&y);
            let s = d.model_state(&y, x_m);
            let ds = model_rhs(&d, &s);
            let want = [
                ds[0] - ds[2],
                ds[1],
                ds[2] / d.n - ds[4],
                ds[3],
                ds[4] - ds[6] / d.r,
                ds[5],
                ds[7],
            ];
            // The clutch energy, last, is not one of MODEL.md's states.
            for i in 0..CLUTCH_ENERGY {
                assert!(
                    (dy[i] - want[i]).abs() < 1e-9 * (1.0 + want[i].abs()),
                    "{i}"
                );
            }
        }
    }

    #[test]
    fn jacobian_matches_finite_differences_and_solve_inverts_w() {
        let d = Driveline::new(&Params::default());
        let y = sample_state();
        let mode = Mode::of_state(&d, &y);
        let c = Coeffs::<f64>::new(&d, mode);
        let mut f0 = [0.0; LEN];
        c.rhs(&y, &mut f0);
        for j in 0..LEN {
            let mut u = [0.0; LEN];
            u[j] = 1.0;
            let mut ju = [0.0; LEN];
            c.jac_vec(&y, &u, &mut ju);
            let eps = 1e-6;
            let mut yp = y;
            yp[j] += eps;
            let mut f1 = [0.0; LEN];
            c.rhs(&yp, &mut f1);
            for i in 0..LEN {
                let fd = (f1[i] - f0[i]) / eps;
                assert!(
                    (fd - ju[i]).abs() < 1e-4 * (1.0 + fd.abs()),
                    "J[{i}][{j}] {fd} {}",
                    ju[i]
                );
            }
        }
        for hg in [1e-7, 1e-3, 0.5, 50.0] {
            let w = c.factor(&y, hg);
            let r = [1.0, -2.0, 0.5, 3.0, -1.0, 0.25, 2.0, -0.5];
            let mut k = [0.0; LEN];
            c.solve(&w, &r, &mut k);
            let mut jk = [0.0; LEN];
            c.jac_vec(&y, &k, &mut jk);
            for i in 0..LEN {
                let back = k[i] / hg - jk[i];
                let size = 1.0 + r[i].abs() + k[i].abs() / hg + jk[i].abs();
                assert!(
                    (back - r[i]).abs() < 1e-9 * size,
                    "{hg} {i}: {back} {}",
                    r[i]
                );
            }
        }
    }
}
