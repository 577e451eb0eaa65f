//! Model parameters: one table (`PARAM_SPECS`) drives validation, `--set`,
//! sweep-file keys, `drivesweep params` and the Parquet column names.
//!
//! Names, units and defaults are those of MODEL.md ("Parameters and
//! defaults"); the allowed ranges are this project's.

use std::fmt;

use crate::error::ParamError;

/// The most gears a gearbox may have (`gear_ratios` is stored inline so that
/// `Params` is `Copy` and a sweep never allocates per run).
pub const MAX_GEARS: usize = 12;

/// Gearbox ratios Ns, first gear first.
#[derive(Clone, Copy, PartialEq)]
pub struct GearRatios {
    ratios: [f64; MAX_GEARS],
    len: usize,
}

impl GearRatios {
    /// Ratios from a slice; `None` when it is empty or longer than [`MAX_GEARS`].
    pub fn new(ratios: &[f64]) -> Option<Self> {
        if ratios.is_empty() || ratios.len() > MAX_GEARS {
            return None;
        }
        let mut out = [0.0; MAX_GEARS];
        out[..ratios.len()].copy_from_slice(ratios);
        Some(Self {
            ratios: out,
            len: ratios.len(),
        })
    }

    /// The ratios as a slice.
    pub fn as_slice(&self) -> &[f64] {
        &self.ratios[..self.len]
    }

    /// Number of gears.
    pub fn len(&self) -> usize {
        self.len
    }

    /// Always false: a gearbox has at least one gear.
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }
}

impl fmt::Debug for GearRatios {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_list().entries(self.as_slice()).finish()
    }
}

impl fmt::Display for GearRatios {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        for (i, r) in self.as_slice().iter().enumerate() {
            if i > 0 {
                f.write_str(",")?;
            }
            write!(f, "{r}")?;
        }
        Ok(())
    }
}

/// The values a parameter may take.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Domain {
    /// Finite and > 0.
    Positive,
    /// Finite and >= 0.
    NonNegative,
    /// Finite and within `[lo, hi]`.
    Between(f64, f64),
    /// An integer from 1 to the number of `gear_ratios`.
    GearIndex,
    /// A comma-separated list of positive numbers, 1 to [`MAX_GEARS`] long.
    PositiveList,
}

impl Domain {
    /// What the domain expects, in words, with the unit.
    pub fn describe(&self, unit: &str) -> String {
        let u = if unit.is_empty() {
            String::new()
        } else {
            format!(" {unit}")
        };
        match *self {
            Domain::Positive => format!("a number > 0{u}"),
            Domain::NonNegative => format!("a number >= 0{u}"),
            Domain::Between(lo, hi) => format!("a number from {lo} to {hi}{u}"),
            Domain::GearIndex => "an integer from 1 to the number of gear_ratios".to_string(),
            Domain::PositiveList => {
                format!("a comma-separated list of 1 to {MAX_GEARS} numbers > 0")
            }
        }
    }

    /// The range column of `drivesweep params`.
    pub fn range_text(&self) -> String {
        match *self {
            Domain::Positive => "> 0".to_string(),
            Domain::NonNegative => ">= 0".to_string(),
            Domain::Between(lo, hi) => format!("[{lo}, {hi}]"),
            Domain::GearIndex => "1..=len(gear_ratios)".to_string(),
            Domain::PositiveList => format!("1-{MAX_GEARS} values > 0"),
        }
    }

    /// Whether a scalar value lies in the domain (gear index bounds are
    /// checked against the ratios in [`Params::validate`]).
    pub fn admits(&self, x: f64) -> bool {
        if !x.is_finite() {
            return false;
        }
        match *self {
            Domain::Positive => x > 0.0,
            Domain::NonNegative => x >= 0.0,
            Domain::Between(lo, hi) => (lo..=hi).contains(&x),
            Domain::GearIndex => x >= 1.0 && x.fract() == 0.0 && x <= MAX_GEARS as f64,
            Domain::PositiveList => x > 0.0,
        }
    }
}

/// One row of the parameter table.
#[derive(Clone, Copy, Debug)]
pub struct ParamSpec {
    /// The project-wide name (Rust field, sweep key, `--set` key, column).
    pub name: &'static str,
    /// The paper's symbol.
    pub symbol: &'static str,
    /// SI unit, empty for ratios and coefficients.
    pub unit: &'static str,
    /// Allowed values.
    pub domain: Domain,
    /// One-line meaning.
    pub meaning: &'static str,
}

macro_rules! params_table {
    (
        scalars { $( $field:ident : $sym:literal, $unit:literal, $default:expr, $domain:expr, $doc:literal; )* }
    ) => {
        /// Every parameter of MODEL.md. `Default` is the paper's appendix plus the
        /// documented assumptions of MODEL.md.
        #[derive(Clone, Copy, Debug, PartialEq)]
        pub struct Params {
            $( #[doc = $doc] pub $field: f64, )*
            /// Engaged gear, 1-based index into `gear_ratios`.
            pub gear: u32,
            /// Gearbox ratios Ns.
            pub gear_ratios: GearRatios,
        }

        impl Default for Params {
            fn default() -> Self {
                Self {
                    $( $field: $default, )*
                    gear: 1,
                    gear_ratios: GearRatios::new(&DEFAULT_GEAR_RATIOS).expect("default ratios"),
                }
            }
        }

        /// Scalar parameters (all but `gear` and `gear_ratios`): the first
        /// entries of [`PARAM_SPECS`].
        pub const SCALAR_PARAMS: usize = [ $( stringify!($field), )* ].len();

        /// The parameter table, in MODEL.md order of the scalar parameters,
        /// then `gear` and `gear_ratios`.
        pub const PARAM_SPECS: &[ParamSpec] = &[
            $( ParamSpec { name: stringify!($field), symbol: $sym, unit: $unit, domain: $domain, meaning: $doc }, )*
            ParamSpec { name: "gear", symbol: "", unit: "", domain: Domain::GearIndex,
                        meaning: "Engaged gear, 1-based index into gear_ratios" },
            ParamSpec { name: "gear_ratios", symbol: "Ns", unit: "", domain: Domain::PositiveList,
                        meaning: "Gearbox ratios, first gear first" },
        ];

        impl Params {
            /// The value of a scalar parameter (including `gear`) by name.
            pub fn get(&self, name: &str) -> Option<f64> {
                match name {
                    $( stringify!($field) => Some(self.$field), )*
                    "gear" => Some(f64::from(self.gear)),
                    _ => None,
                }
            }

            /// Every scalar parameter but `gear`, in [`PARAM_SPECS`] order:
            /// for code that reads them all per run, without a lookup by name.
            pub fn scalar_values(&self) -> [f64; SCALAR_PARAMS] {
                [ $( self.$field, )* ]
            }

            fn set_scalar_unchecked(&mut self, name: &str, value: f64) -> bool {
                match name {
                    $( stringify!($field) => { self.$field = value; true } )*
                    _ => false,
                }
            }
        }
    };
}

const DEFAULT_GEAR_RATIOS: [f64; 5] = [3.0, 1.9, 1.3, 1.0, 0.8];

params_table! {
    scalars {
        engine_torque_nm: "Tm", "N·m", 40.0, Domain::NonNegative,
            "Engine torque Tm, a step at t = 0, N·m";
        engine_inertia_kgm2: "Im", "kg·m²", 0.136, Domain::Positive,
            "Engine (flywheel) inertia Im, kg·m²";
        engine_damping_nms_rad: "Bm", "N·m·s/rad", 0.271, Domain::NonNegative,
            "Engine viscous friction Bm, N·m·s/rad";
        clutch_stiffness_nm_rad: "kk", "N·m/rad", 680.0, Domain::Positive,
            "Clutch damper spring stiffness kk, N·m/rad";
        clutch_friction_nm: "R", "N·m", 200.0, Domain::Positive,
            "Clutch friction torque limit R, N·m";
        clutch_band_rad_s: "a", "rad/s", 3.0, Domain::Positive,
            "Half-width a of the clutch friction's viscous band, rad/s";
        transmission_inertia_kgm2: "Is", "kg·m²", 0.147, Domain::Positive,
            "Transmission inertia Is, kg·m²";
        differential_inertia_kgm2: "Id", "kg·m²", 0.137, Domain::Positive,
            "Differential inertia Id, kg·m²";
        final_drive_ratio: "Nd", "", 4.0, Domain::Positive,
            "Differential (final drive) ratio Nd";
        wheel_inertia_kgm2: "It1, It2", "kg·m²", 0.5433, Domain::Positive,
            "Inertia of each of the two driven wheels, kg·m²";
        tyre_damping_nms_rad: "Bt1, Bt2", "N·m·s/rad", 678.5, Domain::NonNegative,
            "Damping of each wheel's tyre, N·m·s/rad";
        tyre_stiffness_nm_rad: "kt1, kt2", "N·m/rad", 679.0, Domain::Positive,
            "Stiffness of each wheel's tyre, N·m/rad";
        axle_stiffness_nm_rad: "ka1, ka2", "N·m/rad", 4072.0, Domain::Positive,
            "Stiffness of each of the two axles, N·m/rad";
        vehicle_mass_kg: "M", "kg", 1400.0, Domain::Positive,
            "Vehicle mass M, kg";
        wheel_radius_m: "r", "m", 0.2745, Domain::Positive,
            "Wheel radius r, m";
        rolling_resistance: "fr", "", 0.015, Domain::NonNegative,
            "Rolling resistance coefficient fr";
        drag_coefficient: "Cd", "", 0.35, Domain::NonNegative,
            "Aerodynamic drag coefficient Cd";
        frontal_area_m2: "Af", "m²", 2.0, Domain::NonNegative,
            "Frontal area Af, m²";
        air_density_kg_m3: "ρ", "kg/m³", 1.225, Domain::NonNegative,
            "Air density ρ, kg/m³";
        road_grade_pct: "θ", "%", 0.0, Domain::Between(-100.0, 100.0),
            "Road grade in percent, θ = atan(grade/100); positive is uphill";
        gravity_m_s2: "g", "m/s²", 9.81, Domain::Positive,
            "Gravitational acceleration g, m/s²";
        engine_max_speed_rpm: "ω_max", "rpm", 6000.0, Domain::Positive,
            "Engine speed limit, used only for rev_limited_speed_mps, rpm";
    }
}

/// A value given for a parameter before it is checked.
#[derive(Clone, Debug, PartialEq)]
pub enum ParamValue {
    /// A number (every parameter but `gear_ratios`).
    Number(f64),
    /// A list of numbers (`gear_ratios`).
    List(Vec<f64>),
}

impl fmt::Display for ParamValue {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            ParamValue::Number(x) => write!(f, "{x}"),
            ParamValue::List(xs) => {
                let parts: Vec<String> = xs.iter().map(|x| x.to_string()).collect();
                write!(f, "{}", parts.join(","))
            }
        }
    }
}

/// The spec of a parameter by name.
pub fn spec(name: &str) -> Option<&'static ParamSpec> {
    PARAM_SPECS.iter().find(|s| s.name == name)
}

/// The known name closest to `name`, when it is close enough to be a typo.
pub fn closest_name<'a>(name: &str, known: impl IntoIterator<Item = &'a str>) -> Option<&'a str> {
    let mut best: Option<(usize, &str)> = None;
    for k in known {
        let d = edit_distance(name, k);
        if best.is_none_or(|(bd, _)| d < bd) {
            best = Some((d, k));
        }
    }
    // A typo changes a few characters; a shared prefix also counts as close.
    best.filter(|&(d, k)| d <= 3.max(name.len() / 4) || k.starts_with(name) || name.starts_with(k))
        .map(|(_, k)| k)
}

fn edit_distance(a: &str, b: &str) -> usize {
    let b: Vec<char> = b.chars().collect();
    let mut prev: Vec<usize> = (0..=b.len()).collect();
    let mut cur = vec![0; b.len() + 1];
    for (i, ca) in a.chars().enumerate() {
        cur[0] = i + 1;
        for (j, &cb) in b.iter().enumerate() {
            let sub = prev[j] + usize::from(ca != cb);
            cur[j + 1] = sub.min(prev[j + 1] + 1).min(cur[j] + 1);
        }
        std::mem::swap(&mut prev, &mut cur);
    }
    prev[b.len()]
}

fn unknown(name: &str) -> ParamError {
    let known = PARAM_SPECS.iter().map(|s| s.name);
    ParamError::Unknown {
        name: name.to_string(),
        suggestion: closest_name(name, known).map(str::to_string),
    }
}

impl Params {
    /// Set one parameter by name, checking the value against its domain.
    /// `gear` is checked against the ratios only by [`Params::validate`],
    /// since the two may be set in either order.
    pub fn set(&mut self, name: &str, value: &ParamValue) -> Result<(), ParamError> {
        let spec = spec(name).ok_or_else(|| unknown(name))?;
        let bad = |found: String| ParamError::Invalid {
            name: name.to_string(),
            found,
            expected: spec.domain.describe(spec.unit),
        };
        match (spec.domain, value) {
            (Domain::PositiveList, ParamValue::List(xs)) => {
                if xs.iter().any(|&x| !Domain::PositiveList.admits(x)) {
                    return Err(bad(value.to_string()));
                }
                self.gear_ratios = GearRatios::new(xs).ok_or_else(|| bad(value.to_string()))?;
            }
            (Domain::PositiveList, ParamValue::Number(x)) if Domain::PositiveList.admits(*x) => {
                self.gear_ratios = GearRatios::new(&[*x]).expect("one ratio");
            }
            (_, ParamValue::List(_)) | (Domain::PositiveList, ParamValue::Number(_)) => {
                return Err(bad(value.to_string()));
            }
            (Domain::GearIndex, ParamValue::Number(x)) => {
                if !spec.domain.admits(*x) {
                    return Err(bad(value.to_string()));
                }
                self.gear = *x as u32;
            }
            (domain, ParamValue::Number(x)) => {
                if !domain.admits(*x) {
                    return Err(bad(value.to_string()));
                }
                self.set_scalar_unchecked(name, *x);
            }
        }
        Ok(())
    }

    /// Parse `text` for parameter `name` (a number, or for `gear_ratios` a
    /// comma-separated list) and set it.
    pub fn set_text(&mut self, name: &str, text: &str) -> Result<(), ParamError> {
        let value = parse_value(name, text)?;
        self.set(name, &value)
    }

    /// Check every value against its domain and the gear against the ratios.
    /// Returns every problem found, not only the first.
    pub fn validate(&self) -> Result<(), Vec<ParamError>> {
        let mut errors = Vec::new();
        for spec in PARAM_SPECS {
            let ok = match spec.domain {
                Domain::PositiveList => self
                    .gear_ratios
                    .as_slice()
                    .iter()
                    .all(|&x| Domain::PositiveList.admits(x)),
                Domain::GearIndex => {
                    self.gear >= 1 && (self.gear as usize) <= self.gear_ratios.len()
                }
                d => d.admits(self.get(spec.name).expect("scalar")),
            };
            if !ok {
                let found = match spec.domain {
                    Domain::PositiveList => self.gear_ratios.to_string(),
                    Domain::GearIndex => {
                        format!("{} with {} gear ratios", self.gear, self.gear_ratios.len())
                    }
                    _ => self.get(spec.name).expect("scalar").to_string(),
                };
                let expected = match spec.domain {
                    Domain::GearIndex => format!(
                        "an integer from 1 to {} (the number of gear_ratios)",
                        self.gear_ratios.len()
                    ),
                    d => d.describe(spec.unit),
                };
                errors.push(ParamError::Invalid {
                    name: spec.name.to_string(),
                    found,
                    expected,
                });
            }
        }
        if errors.is_empty() {
            Ok(())
        } else {
            Err(errors)
        }
    }

    /// The engaged gearbox ratio Ns (the gear must be valid).
    pub fn gear_ratio(&self) -> f64 {
        self.gear_ratios.as_slice()[self.gear as usize - 1]
    }
}

/// Parse the text of a value for parameter `name`.
pub fn parse_value(name: &str, text: &str) -> Result<ParamValue, ParamError> {
    let spec = spec(name).ok_or_else(|| unknown(name))?;
    let not_a_number = || ParamError::Invalid {
        name: name.to_string(),
        found: format!("'{text}'"),
        expected: spec.domain.describe(spec.unit),
    };
    let parse = |s: &str| s.trim().parse::<f64>().map_err(|_| not_a_number());
    if spec.domain == Domain::PositiveList {
        let xs = text
            .split(',')
            .map(parse)
            .collect::<Result<Vec<f64>, _>>()?;
        Ok(ParamValue::List(xs))
    } else {
        Ok(ParamValue::Number(parse(text)?))
    }
}

/// Parameters from `NAME=VALUE` assignments (the `--set` flag) over the
/// defaults, checked. Every problem is returned, each naming the
/// assignment.
pub fn from_assignments<S: AsRef<str>>(assignments: &[S]) -> Result<Params, Vec<String>> {
    let mut p = Params::default();
    let mut errors = Vec::new();
    for a in assignments {
        let a = a.as_ref();
        match a.split_once('=') {
            None => errors.push(format!("--set {a}: expected NAME=VALUE")),
            Some((name, value)) => {
                if let Err(e) = p.set_text(name.trim(), value.trim()) {
                    errors.push(format!("--set {a}: {e}"));
                }
            }
        }
    }
    // Cross-checks (gear within gear_ratios) see every assignment that
    // was accepted; a rejected one left its default, which is valid.
    if let Err(errs) = p.validate() {
        errors.extend(errs.iter().map(|e| format!("--set: {e}")));
    }
    if errors.is_empty() {
        Ok(p)
    } else {
        Err(errors)
    }
}

/// The default value of a parameter, as text.
pub fn default_text(name: &str) -> String {
    let p = Params::default();
    match name {
        "gear_ratios" => p.gear_ratios.to_string(),
        _ => p.get(name).map(|x| x.to_string()).unwrap_or_default(),
    }
}

/// Duration of a run when none is given, s (MODEL.md).
pub const DEFAULT_DURATION_S: f64 = 30.0;
/// The longest run accepted, s: a guard against typos, far beyond any
/// pull-away study.
pub const MAX_DURATION_S: f64 = 100_000.0;

/// Check a run duration.
pub fn check_duration(duration_s: f64) -> Result<(), ParamError> {
    if duration_s.is_finite() && duration_s > 0.0 && duration_s <= MAX_DURATION_S {
        Ok(())
    } else {
        Err(ParamError::Invalid {
            name: "duration_s".to_string(),
            found: duration_s.to_string(),
            expected: format!("a number > 0 and <= {MAX_DURATION_S} s"),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn scalar_values_follow_the_parameter_table() {
        let mut p = Params::default();
        // Distinct values, so that a swapped pair shows.
        for (k, s) in PARAM_SPECS[..SCALAR_PARAMS].iter().enumerate() {
            assert!(p.set_scalar_unchecked(s.name, k as f64 + 0.5));
        }
        let values = p.scalar_values();
        for (k, s) in PARAM_SPECS[..SCALAR_PARAMS].iter().enumerate() {
            assert_eq!(p.get(s.name), Some(values[k]), "{}", s.name);
        }
        assert_eq!(PARAM_SPECS[SCALAR_PARAMS].name, "gear");
    }

    #[test]
    fn defaults_are_models() {
        let p = Params::default();
        assert_eq!(p.engine_torque_nm, 40.0);
        assert_eq!(p.clutch_band_rad_s, 3.0);
        assert_eq!(p.gear, 1);
        assert_eq!(p.gear_ratio(), 3.0);
        assert_eq!(p.gear_ratios.as_slice(), &[3.0, 1.9, 1.3, 1.0, 0.8]);
        assert!(p.validate().is_ok());
        assert_eq!(PARAM_SPECS.len(), 24);
        for s in PARAM_SPECS {
            if s.name != "gear_ratios" {
                assert!(p.get(s.name).is_some(), "{}", s.name);
            }
        }
    }

    #[test]
    fn every_spec_rejects_a_bad_value_and_takes_its_default() {
        for s in PARAM_SPECS {
            let mut p = Params::default();
            let default = default_text(s.name);
            p.set_text(s.name, &default).unwrap();
            assert_eq!(p, Params::default(), "{}", s.name);
            let err = p.set_text(s.name, "-1e9").unwrap_err();
            assert!(err.to_string().contains(s.name), "{err}");
            let err = p.set_text(s.name, "heavy").unwrap_err();
            assert!(err.to_string().contains("'heavy'"), "{err}");
        }
    }

    #[test]
    fn unknown_names_suggest_the_closest() {
        let mut p = Params::default();
        let err = p.set_text("engine_torqe_nm", "3").unwrap_err();
        assert!(
            err.to_string().contains("did you mean 'engine_torque_nm'"),
            "{err}"
        );
        let err = p.set_text("zzz", "3").unwrap_err();
        assert!(err.to_string().contains("known parameters"), "{err}");
    }

    #[test]
    fn gear_must_be_within_ratios() {
        let mut p = Params::default();
        p.set_text("gear", "5").unwrap();
        assert!(p.validate().is_ok());
        p.set_text("gear_ratios", "3.5,2").unwrap();
        let errs = p.validate().unwrap_err();
        assert_eq!(errs.len(), 1);
        assert!(errs[0].to_string().contains("gear"), "{}", errs[0]);
        assert!(p.set_text("gear", "1.5").is_err());
        assert!(p.set_text("gear", "9").is_ok()); // checked by validate
        assert!(p.validate().is_err());
        assert!(p.set_text("road_grade_pct", "101").is_err());
        assert!(p.set_text("road_grade_pct", "-100").is_ok());
        assert!(p.set_text("vehicle_mass_kg", "nan").is_err());
        assert!(p.set_text("vehicle_mass_kg", "inf").is_err());
    }
}
