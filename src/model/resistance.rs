//! Ride resistance (MODEL.md, "Ride resistance"): rolling, air and grade.

/// Speed below which rolling resistance is regularised, m/s (MODEL.md v_eps).
pub const ROLL_SPEED_EPS_MPS: f64 = 0.01;

/// Total ride resistance F_res(v), N. `roll_n` is fr·M·g·cos θ, `grade_n`
/// M·g·sin θ, `drag_n_s2_m2` ½·ρ·Cd·Af.
pub fn resistance_n(v_mps: f64, roll_n: f64, drag_n_s2_m2: f64, grade_n: f64) -> f64 {
    let sat = (v_mps / ROLL_SPEED_EPS_MPS).clamp(-1.0, 1.0);
    roll_n * sat + drag_n_s2_m2 * v_mps * v_mps.abs() + grade_n
}

/// Which part of the regularised rolling-resistance curve the car is on.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum RollRegion {
    /// v < −v_eps.
    Backward,
    /// |v| ≤ v_eps: rolling resistance proportional to v.
    Creep,
    /// v > v_eps.
    Forward,
}

impl RollRegion {
    /// The region of a speed.
    pub fn of(v_mps: f64) -> Self {
        if v_mps > ROLL_SPEED_EPS_MPS {
            RollRegion::Forward
        } else if v_mps < -ROLL_SPEED_EPS_MPS {
            RollRegion::Backward
        } else {
            RollRegion::Creep
        }
    }

    /// Rolling resistance in this region as `slope·v + offset`: (slope, offset).
    pub fn affine(self, roll_n: f64) -> (f64, f64) {
        match self {
            RollRegion::Creep => (roll_n / ROLL_SPEED_EPS_MPS, 0.0),
            RollRegion::Forward => (0.0, roll_n),
            RollRegion::Backward => (0.0, -roll_n),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn resistance_opposes_motion_and_regions_agree() {
        let (roll, drag) = (206.0, 0.42875);
        assert_eq!(resistance_n(0.0, roll, drag, 0.0), 0.0);
        assert!(resistance_n(-3.0, roll, drag, 0.0) < 0.0);
        let at_3 = resistance_n(3.0, roll, drag, 10.0);
        assert!((at_3 - (roll + drag * 9.0 + 10.0)).abs() < 1e-12);
        for v in [-1.0, -0.005, 0.0, 0.004, 2.0] {
            let (slope, offset) = RollRegion::of(v).affine(roll);
            let want = resistance_n(v, roll, 0.0, 0.0);
            assert!((slope * v + offset - want).abs() < 1e-12);
        }
    }
}
