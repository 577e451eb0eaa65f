//! The clutch's limited viscous band (MODEL.md, "Clutch friction").
//!
//! The friction torque is linear in the slip speed inside a band of
//! half-width a and saturates at ±R outside. The integrator keeps the band
//! region fixed during a step and stops exactly where the slip speed crosses
//! ±a, so that every step sees a smooth right-hand side.

/// Friction torque Tf(Δω), N·m, for slip speed `slip_rad_s` = ωm − ωs.
pub fn friction_torque_nm(slip_rad_s: f64, friction_nm: f64, band_rad_s: f64) -> f64 {
    if slip_rad_s.abs() <= band_rad_s {
        friction_nm * slip_rad_s / band_rad_s
    } else {
        friction_nm.copysign(slip_rad_s)
    }
}

/// Which part of the friction curve the clutch is on.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum BandRegion {
    /// Δω < −a: friction saturated at −R.
    SlipBackward,
    /// |Δω| ≤ a: friction R·Δω/a.
    Band,
    /// Δω > a: friction saturated at +R.
    SlipForward,
}

impl BandRegion {
    /// The region of a slip speed.
    pub fn of(slip_rad_s: f64, band_rad_s: f64) -> Self {
        if slip_rad_s > band_rad_s {
            BandRegion::SlipForward
        } else if slip_rad_s < -band_rad_s {
            BandRegion::SlipBackward
        } else {
            BandRegion::Band
        }
    }

    /// Friction torque in this region as `slope·Δω + offset`: (slope, offset).
    pub fn affine(self, friction_nm: f64, band_rad_s: f64) -> (f64, f64) {
        match self {
            BandRegion::Band => (friction_nm / band_rad_s, 0.0),
            BandRegion::SlipForward => (0.0, friction_nm),
            BandRegion::SlipBackward => (0.0, -friction_nm),
        }
    }

    /// Whether the clutch slips outside its band (counts toward
    /// `clutch_slip_time_s`).
    pub fn is_slipping(self) -> bool {
        self != BandRegion::Band
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn friction_is_continuous_at_the_band_edges() {
        let (r, a) = (200.0, 3.0);
        for edge in [a, -a] {
            let inside = friction_torque_nm(edge * (1.0 - 1e-12), r, a);
            let outside = friction_torque_nm(edge * (1.0 + 1e-12), r, a);
            assert!((inside - outside).abs() < 1e-9, "{inside} {outside}");
        }
        assert_eq!(friction_torque_nm(1.5, r, a), 100.0);
        assert_eq!(friction_torque_nm(-30.0, r, a), -200.0);
        for region in [
            BandRegion::Band,
            BandRegion::SlipForward,
            BandRegion::SlipBackward,
        ] {
            let (slope, offset) = region.affine(r, a);
            let dw = match region {
                BandRegion::Band => 1.0,
                BandRegion::SlipForward => 5.0,
                BandRegion::SlipBackward => -5.0,
            };
            assert_eq!(BandRegion::of(dw, a), region);
            assert_eq!(slope * dw + offset, friction_torque_nm(dw, r, a));
        }
    }
}
