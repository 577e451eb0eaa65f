//! Physical checks with answers known in closed form.

use drivesweep::model::Driveline;
use drivesweep::model::clutch::friction_torque_nm;
use drivesweep::model::steady::speed_limit_mps;
use drivesweep::params::Params;
use drivesweep::simulation::{RunSpec, simulate, simulate_traced};
use drivesweep::solver::SolverOptions;

#[test]
fn the_car_settles_at_the_analytic_speed_limit() {
    for (gear, torque) in [(1, 40.0), (2, 60.0), (1, 150.0)] {
        let mut spec = RunSpec::paper_default();
        spec.params.gear = gear;
        spec.params.engine_torque_nm = torque;
        // Five minutes: the approach has a time constant of a few seconds.
        spec.duration_s = 300.0;
        let out = simulate(&spec, &SolverOptions::default());
        let limit = speed_limit_mps(&Driveline::new(&spec.params));
        let f = out.figures;
        assert_eq!(f.speed_limit_mps, limit);
        assert!(
            (f.final_speed_mps - limit).abs() < 1e-6 * limit,
            "gear {gear}, {torque} N·m: {} vs {limit}",
            f.final_speed_mps
        );
    }
    let paper = speed_limit_mps(&Driveline::new(&Params::default()));
    assert!((paper - 2.97).abs() < 0.005, "{paper}");
}

#[test]
fn a_car_that_cannot_pull_away_rolls_back() {
    let mut spec = RunSpec::paper_default();
    spec.params.road_grade_pct = 20.0;
    let f = simulate(&spec, &SolverOptions::default()).figures;
    assert_eq!(f.speed_limit_mps, 0.0);
    assert!(f.t90_s.is_nan());
    assert!(f.final_speed_mps < 0.0, "{}", f.final_speed_mps);
}

#[test]
fn the_shuffle_mode_is_at_2_53_hz() {
    let f = simulate(&RunSpec::paper_default(), &SolverOptions::default()).figures;
    assert!(
        (f.mode1_freq_hz - 2.53).abs() < 0.005,
        "{}",
        f.mode1_freq_hz
    );
    assert!((f.mode1_natural_hz - 2.59).abs() < 0.005);
    assert!((f.mode1_zeta - 0.21).abs() < 0.005);
    // The axle-deflection resonance sits just below it.
    assert!((f.frf_peak_hz - 2.47).abs() < 0.01, "{}", f.frf_peak_hz);
}

/// Engine work Tm·θm(T) equals the kinetic and spring energy at T plus what
/// the engine and tyre dampers, the clutch and the ride resistance took:
/// the consistent form of the paper's eq. 8 conserves energy (its literal
/// form does not), and the integrator must too.
fn energy_balance(spec: &RunSpec, dt: f64) {
    let d = Driveline::new(&spec.params);
    let (out, samples) = simulate_traced(spec, &SolverOptions::default(), dt);
    assert!(out.status.is_ok());
    let power = |s: &drivesweep::simulation::TraceSample| -> [f64; 4] {
        let [_, wm, _, ws, _, wt, _, v] = s.state;
        let slip = wm - ws;
        [
            d.bm * wm * wm,
            d.bt * (wt - v / d.r).powi(2),
            friction_torque_nm(slip, d.friction_nm, d.band_rad_s) * slip,
            d.resistance_n(v) * v,
        ]
    };
    // Simpson's rule over the dense samples (an even number of intervals).
    let n = samples.len() - 1;
    let n = n - n % 2;
    let mut dissipated = [0.0; 4];
    for (i, s) in samples[..=n].iter().enumerate() {
        let w = if i == 0 || i == n {
            1.0
        } else if i % 2 == 1 {
            4.0
        } else {
            2.0
        };
        for (acc, p) in dissipated.iter_mut().zip(power(s)) {
            *acc += w * p * dt / 3.0;
        }
    }
    let end = &samples[n];
    let [thm, wm, ths, ws, tht, wt, x, v] = end.state;
    let kinetic = 0.5 * (d.im * wm * wm + d.js * ws * ws + d.it * wt * wt + d.m * v * v);
    let spring = 0.5
        * (d.kk * (thm - ths).powi(2)
            + d.ka * (ths / d.n - tht).powi(2)
            + d.kt * (tht - x / d.r).powi(2));
    let work = d.tm * thm;
    let total = kinetic + spring + dissipated.iter().sum::<f64>();
    assert!(
        (work - total).abs() < 1e-6 * work,
        "work {work} vs {total} ({dissipated:?})"
    );
    // The clutch figure is the same integral, taken over the steps' dense
    // output rather than the samples: they agree to a few times the
    // solver's rtol (1e-6), far inside METRICS.md's 1e-3.
    if spec.duration_s == end.t_s {
        let e = out.figures.clutch_energy_j;
        assert!(
            (e - dissipated[2]).abs() < 1e-5 * e.max(1e-9),
            "{e} vs {}",
            dissipated[2]
        );
    }
}

#[test]
fn energy_balances_at_the_paper_default() {
    let mut spec = RunSpec::paper_default();
    spec.duration_s = 10.0;
    energy_balance(&spec, 1e-4);
}

#[test]
fn energy_balances_when_the_clutch_slips_on_a_grade() {
    let mut spec = RunSpec::paper_default();
    spec.duration_s = 6.0;
    spec.params.clutch_friction_nm = 50.0;
    spec.params.engine_torque_nm = 150.0;
    spec.params.road_grade_pct = 8.0;
    let out = simulate(&spec, &SolverOptions::default());
    assert!(
        out.figures.clutch_slip_time_s > 0.01,
        "{}",
        out.figures.clutch_slip_time_s
    );
    // Finer samples: Simpson's rule over the steep slip transient.
    energy_balance(&spec, 2e-5);
}

/// Traces at the default tolerances against the same runs at 1e-10, over
/// the first two seconds: the creep exit (v = 0.01 m/s, near t = 0.07 s)
/// starts a transient of about a millisecond that the first step after it
/// must resolve. Torques where the landing step before the exit is long
/// (44 N·m: 14 ms) put the traced acceleration 5e-5 of its range off
/// when that step only kept from growing.
#[test]
fn traces_after_the_creep_exit_match_a_tight_run() {
    let tight = SolverOptions {
        rtol: 1e-10,
        atol: 1e-10,
        ..SolverOptions::default()
    };
    for torque in [44.0, 80.0, 152.0, 176.0] {
        let mut spec = RunSpec::paper_default();
        spec.params.engine_torque_nm = torque;
        spec.duration_s = 2.0;
        let (_, ours) = simulate_traced(&spec, &SolverOptions::default(), 0.001);
        let (_, want) = simulate_traced(&spec, &tight, 0.001);
        assert_eq!(ours.len(), want.len());
        let range = want.iter().map(|s| s.accel.abs()).fold(0.0, f64::max);
        let worst = ours
            .iter()
            .zip(&want)
            .map(|(a, b)| (a.accel - b.accel).abs() / range)
            .fold(0.0, f64::max);
        assert!(
            worst < 1e-5,
            "{torque} N·m: accel off by {worst:.1e} of its range"
        );
    }
}
