//! The steady state the car approaches with the torque held (MODEL.md,
//! "The speed limit").

use super::Driveline;

/// Speed limit, m/s: the positive root of Tm − Bm·N·v/r = F_res(v)·r/N
/// (every acceleration and the slip zero), 0 where there is none.
pub fn speed_limit_mps(d: &Driveline) -> f64 {
    let a = d.drag_n_s2_m2 * d.r / d.n;
    let b = d.bm * d.n / d.r;
    let c = (d.roll_n + d.grade_n) * d.r / d.n - d.tm;
    if c >= 0.0 {
        return 0.0;
    }
    // The form without cancellation: drag is small, so 4ac ≪ b².
    2.0 * -c / (b + (b * b - 4.0 * a * c).sqrt())
}

/// The speed limit capped by the engine's speed limit ω_max·r/N, m/s.
pub fn rev_limited_speed_mps(d: &Driveline) -> f64 {
    speed_limit_mps(d).min(d.engine_max_speed_rad_s * d.r / d.n)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::params::Params;

    #[test]
    fn paper_default_speed_limit() {
        let d = Driveline::new(&Params::default());
        let v = speed_limit_mps(&d);
        assert!((v - 2.971296495696956).abs() < 1e-12, "{v}");
        // The balance holds at the root.
        let lhs = d.tm - d.bm * d.n * v / d.r;
        let rhs = d.resistance_n(v) * d.r / d.n;
        assert!((lhs - rhs).abs() < 1e-10);
        assert_eq!(rev_limited_speed_mps(&d), v);
    }

    #[test]
    fn no_root_means_zero() {
        let mut p = Params {
            road_grade_pct: 20.0,
            ..Params::default()
        };
        assert_eq!(speed_limit_mps(&Driveline::new(&p)), 0.0);
        p.engine_torque_nm = 250.0;
        p.road_grade_pct = 0.0;
        let d = Driveline::new(&p);
        assert!(rev_limited_speed_mps(&d) < speed_limit_mps(&d));
    }
}
