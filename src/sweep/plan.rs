//! The plan: every run of a sweep, in order, computed lazily from its
//! index. See the [module docs](super) for the order and precedence.

use std::fmt::Write as _;
use std::sync::{Arc, OnceLock};

use super::design::{Design, DesignMethod, DesignPoint, DesignRange, DesignSampler};
use super::file::{AxisValues, Case, DURATION, IMPLICIT_CASE, Location, SweepSpec, sha256_hex};
use crate::error::{InputError, InputErrors};
use crate::params::{self, Domain, GearRatios, PARAM_SPECS, ParamValue, Params};
use crate::simulation::RunSpec;

/// The most runs a plan may have: a guard against a typo that would plan
/// years of work (at ~1 ms a run, 10^9 runs are 11 core-days).
pub const MAX_PLAN_RUNS: u64 = 1_000_000_000;

/// The most cross-parameter errors reported for one file.
const MAX_CROSS_ERRORS: usize = 20;

/// Version of the canonical plan description, part of the plan hash:
/// bump it when the meaning of a description changes (e.g. the design
/// generators), so that old results are not mixed with new ones.
pub const PLAN_FORMAT: &str = "drivesweep-plan-v1";

/// Number of runs: the sum over cases of [`case_run_count`]; None on
/// overflow. (A hand-made spec without cases counts as one case that pins
/// nothing.)
pub fn run_count(spec: &SweepSpec) -> Option<u64> {
    if spec.cases.is_empty() {
        return grid_points(spec, None)?.checked_mul(design_points(spec)?);
    }
    spec.cases.iter().try_fold(0u64, |n, c| {
        n.checked_add(grid_points(spec, Some(c))?.checked_mul(design_points(spec)?)?)
    })
}

/// Number of runs of case `case`: design points × the product of the
/// lengths of the grid axes it does not pin; None on overflow or when there
/// is no such case.
pub fn case_run_count(spec: &SweepSpec, case: usize) -> Option<u64> {
    let c = spec.cases.get(case)?;
    grid_points(spec, Some(c))?.checked_mul(design_points(spec)?)
}

fn design_points(spec: &SweepSpec) -> Option<u64> {
    spec.design.as_ref().map_or(Some(1), |d| d.runs())
}

/// The product of the lengths of the axes `case` does not pin.
fn grid_points(spec: &SweepSpec, case: Option<&Case>) -> Option<u64> {
    spec.axes
        .iter()
        .filter(|a| !case.is_some_and(|c| c.pins(&a.name)))
        .try_fold(1u64, |n, a| n.checked_mul(a.values.len() as u64))
}

fn error(spec: &SweepSpec, loc: Location, key: &str, message: String) -> InputError {
    InputError {
        path: spec.path.clone(),
        line: loc.line,
        column: loc.column,
        key: key.to_string(),
        message,
    }
}

/// Parameters set by two sources that cannot be combined: two grid axes,
/// a grid axis and a design range, two design ranges, or a case value and
/// a design range (a case may pin a grid axis, not a design parameter,
/// which would break the design's structure).
pub(crate) fn check_conflicts(spec: &SweepSpec) -> Vec<InputError> {
    let mut errors = Vec::new();
    for (i, a) in spec.axes.iter().enumerate() {
        if let Some(b) = spec.axes[..i].iter().find(|b| b.name == a.name) {
            errors.push(error(
                spec,
                a.location,
                &format!("grid.{}", a.name),
                format!(
                    "duplicate axis: {} is already a grid axis at line {}",
                    a.name, b.location.line
                ),
            ));
        }
    }
    if let Some(d) = &spec.design {
        for (i, r) in d.ranges.iter().enumerate() {
            let loc = spec
                .sources
                .design_ranges
                .get(i)
                .copied()
                .unwrap_or_default();
            if let Some(b) = d.ranges[..i].iter().find(|b| b.name == r.name) {
                errors.push(error(
                    spec,
                    loc,
                    &format!("design.ranges.{}", r.name),
                    format!("{} is already a design range", b.name),
                ));
            }
            if let Some(a) = spec.axes.iter().find(|a| a.name == r.name) {
                errors.push(error(
                    spec,
                    loc,
                    &format!("design.ranges.{}", r.name),
                    format!(
                        "duplicate axis: {} is both a design range and a grid axis (line {}); \
                         a parameter can vary in one way only",
                        r.name, a.location.line
                    ),
                ));
            }
        }
    }
    // A case pinning a grid axis is intended; pinning a design range is not
    // possible.
    if let Some(d) = &spec.design {
        let structure = match d.method {
            DesignMethod::Sobol => "the Saltelli A/B/AB matrices of the sobol design",
            DesignMethod::Lhs => "the one-sample-per-stratum structure of the lhs design",
            DesignMethod::Morris => "the one-factor-at-a-time trajectories of the morris design",
        };
        for (i, case) in spec.cases.iter().enumerate() {
            for s in &case.overrides {
                let Some(k) = d.ranges.iter().position(|r| r.name == s.name) else {
                    continue;
                };
                let line = spec.sources.design_ranges.get(k).map_or(0, |l| l.line);
                errors.push(error(
                    spec,
                    s.location,
                    &format!("case[{i}].{}", s.name),
                    format!(
                        "case {:?} sets {}, which is a design range (line {line}): a case \
                         cannot pin a design parameter, as that would break {structure} (every \
                         run must take the design's values of every range); remove it from the \
                         case or from [design.ranges] (a case may pin a grid axis instead)",
                        case.name, s.name
                    ),
                ));
            }
        }
    }
    errors
}

/// The parameters of a case: defaults, then `[base]`, then the case.
/// Overrides outside their domain are skipped (reported by the checks).
pub fn case_params(spec: &SweepSpec, case: usize) -> Params {
    let mut p = spec.base;
    for s in &spec.cases[case].overrides {
        let _ = p.set(&s.name, &s.value);
    }
    p
}

/// Where a case gets a parameter from: the case, `[base]` or the default.
fn case_source(spec: &SweepSpec, case: usize, name: &str) -> (String, Location) {
    if let Some(s) = spec.cases[case].overrides.iter().find(|s| s.name == name) {
        return (format!("case[{case}].{name}"), s.location);
    }
    if let Some(s) = spec.base_settings.iter().find(|s| s.name == name) {
        return (format!("base.{name}"), s.location);
    }
    (format!("{name} (default)"), Location::default())
}

/// Checks over the whole plan: its size, and every combination of the
/// parameters that constrain each other. The only such constraint of
/// `Params::validate` is the gear against the number of gear ratios; every
/// other parameter is checked alone against its domain when it is read,
/// and design values stay inside their checked ranges. So the check runs,
/// for each case, over its gears × its gearboxes (the values of the `gear`
/// and `gear_ratios` axes it does not pin, or its own value of each), not
/// over every run.
pub(crate) fn check_runs(spec: &SweepSpec) -> Vec<InputError> {
    let mut errors = Vec::new();
    match run_count(spec) {
        Some(n) if n <= MAX_PLAN_RUNS => {}
        n => {
            let n = n.map_or_else(|| "more than 2^64".to_string(), |n| n.to_string());
            let loc = if spec.axes.is_empty() {
                spec.sources.design_samples
            } else {
                spec.sources.grid
            };
            errors.push(error(
                spec,
                loc,
                if spec.axes.is_empty() {
                    "design"
                } else {
                    "grid"
                },
                format!(
                    "the plan has {n} runs, more than the limit of {MAX_PLAN_RUNS}: split the \
                     sweep into several files"
                ),
            ));
            return errors;
        }
    }
    let mut reported = std::collections::HashSet::new();
    let mut more = 0usize;
    for (c, case) in spec.cases.iter().enumerate() {
        let p = case_params(spec, c);
        // The axes that vary in this case's runs.
        let axis = |name: &str| {
            spec.axes
                .iter()
                .find(|a| a.name == name && !case.pins(&a.name))
        };
        let (gear_axis, ratios_axis) = (axis("gear"), axis("gear_ratios"));
        // Each possible gear with its source, and each possible gearbox.
        let gears: Vec<(u32, String, Location)> = match gear_axis {
            Some(a) => match &a.values {
                AxisValues::Numbers(v) => v
                    .iter()
                    .enumerate()
                    .map(|(i, &g)| (g as u32, format!("grid.gear[{i}]"), a.value_location(i)))
                    .collect(),
                AxisValues::Lists(_) => Vec::new(),
            },
            None => {
                let (key, loc) = case_source(spec, c, "gear");
                vec![(p.gear, key, loc)]
            }
        };
        let boxes: Vec<(usize, String, Location)> = match ratios_axis {
            Some(a) => match &a.values {
                AxisValues::Lists(v) => v
                    .iter()
                    .enumerate()
                    .map(|(i, r)| {
                        (
                            r.len(),
                            format!("grid.gear_ratios[{i}]"),
                            a.value_location(i),
                        )
                    })
                    .collect(),
                AxisValues::Numbers(_) => Vec::new(),
            },
            None => {
                let (key, loc) = case_source(spec, c, "gear_ratios");
                vec![(p.gear_ratios.len(), key, loc)]
            }
        };
        for (g, gkey, gloc) in &gears {
            for (len, rkey, rloc) in &boxes {
                if *g as usize <= *len || !reported.insert((gkey.clone(), rkey.clone())) {
                    continue;
                }
                if errors.len() >= MAX_CROSS_ERRORS {
                    more += 1;
                    continue;
                }
                let (key, loc) = if gloc.line > 0 {
                    (gkey, *gloc)
                } else {
                    (rkey, *rloc)
                };
                let in_case = if spec.cases.len() > 1 || case.name != IMPLICIT_CASE {
                    format!(" in case {:?}", case.name)
                } else {
                    String::new()
                };
                let at = if rloc.line > 0 {
                    format!(" (line {})", rloc.line)
                } else {
                    String::new()
                };
                errors.push(error(
                    spec,
                    loc,
                    key,
                    format!(
                        "gear {g} does not exist{in_case}: {rkey}{at} has {len} gear ratios, so \
                         gear must be an integer from 1 to {len}"
                    ),
                ));
            }
        }
    }
    if more > 0
        && let Some(last) = errors.last_mut()
    {
        last.message
            .push_str(&format!(" (and {more} more gear problems)"));
    }
    errors
}

/// Checks a hand-made spec the way parsing would (values in their
/// domains, names unique, a usable design); a parsed spec passes.
fn check_values(spec: &SweepSpec) -> Vec<InputError> {
    let mut errors = Vec::new();
    let mut bad = |loc: Location, key: String, message: String| {
        errors.push(error(spec, loc, &key, message));
    };
    let mut scratch = Params::default();
    for s in &spec.base_settings {
        if let Err(e) = scratch.set(&s.name, &s.value) {
            bad(s.location, format!("base.{}", s.name), e.to_string());
        }
    }
    if let Err(e) = params::check_duration(spec.duration_s) {
        bad(spec.sources.duration, DURATION.to_string(), e.to_string());
    }
    if spec.cases.is_empty() {
        bad(
            Location::default(),
            "case".into(),
            "a plan needs at least one case".into(),
        );
    }
    for (i, case) in spec.cases.iter().enumerate() {
        if case.name.is_empty() || spec.cases[..i].iter().any(|c| c.name == case.name) {
            bad(
                case.location,
                format!("case[{i}].name"),
                format!("case name {:?} is empty or used twice", case.name),
            );
        }
        for s in &case.overrides {
            if let Err(e) = scratch.set(&s.name, &s.value) {
                bad(s.location, format!("case[{i}].{}", s.name), e.to_string());
            }
        }
        // `base` itself may have been built by hand; the gear is checked
        // against the gearboxes by `check_runs`.
        if let Err(errs) = case_params(spec, i).validate() {
            for e in errs.iter().filter(|e| e.name() != "gear") {
                bad(
                    case.location,
                    format!("case[{i}].{}", e.name()),
                    e.to_string(),
                );
            }
        }
        if let Some(d) = case.duration_s
            && let Err(e) = params::check_duration(d)
        {
            bad(
                case.duration_location,
                format!("case[{i}].{DURATION}"),
                e.to_string(),
            );
        }
    }
    for a in &spec.axes {
        let key = format!("grid.{}", a.name);
        if a.values.is_empty() {
            bad(a.location, key.clone(), "empty axis".into());
        }
        let spec_of = params::spec(&a.name);
        match (&a.values, spec_of) {
            (AxisValues::Numbers(v), _) if a.name == DURATION => {
                for (i, &x) in v.iter().enumerate() {
                    if let Err(e) = params::check_duration(x) {
                        bad(a.value_location(i), format!("{key}[{i}]"), e.to_string());
                    }
                }
            }
            (AxisValues::Numbers(v), Some(p)) if p.domain != Domain::PositiveList => {
                for (i, &x) in v.iter().enumerate() {
                    if let Err(e) = scratch.set(&a.name, &ParamValue::Number(x)) {
                        bad(a.value_location(i), format!("{key}[{i}]"), e.to_string());
                    }
                }
            }
            (AxisValues::Lists(v), Some(p)) if p.domain == Domain::PositiveList => {
                for (i, xs) in v.iter().enumerate() {
                    if let Err(e) = scratch.set(&a.name, &ParamValue::List(xs.clone())) {
                        bad(a.value_location(i), format!("{key}[{i}]"), e.to_string());
                    }
                }
            }
            _ => bad(
                a.location,
                key,
                format!("{} cannot take these values", a.name),
            ),
        }
    }
    if let Some(d) = &spec.design {
        for (field, message) in d.check() {
            bad(spec.sources.design, format!("design.{field}"), message);
        }
        for r in &d.ranges {
            let ok = params::spec(&r.name).is_some_and(|p| {
                !matches!(p.domain, Domain::GearIndex | Domain::PositiveList)
                    && p.domain.admits(r.min)
                    && p.domain.admits(r.max)
            });
            if !ok {
                bad(
                    spec.sources.design,
                    format!("design.ranges.{}", r.name),
                    format!(
                        "{}: not a scalar parameter, or the range leaves its domain",
                        r.name
                    ),
                );
            }
        }
    }
    errors
}

/// The canonical description of the runs a spec plans, whose sha256 is
/// the plan hash: the format version, the grid axes (in order, with every
/// value; an axis that every case pins is left out, as no run uses it),
/// the design (method, samples, seed, levels for morris, ranges), and each
/// case's name, duration and resolved parameters, leaving out the
/// parameters that vary in the case's runs: the design ranges and the grid
/// axes it does not pin (their base or default value is never used). So a
/// case line names a grid axis's parameter exactly when the case pins that
/// axis, with the value it pins it to, and the description determines the
/// runs and their order. Numbers are written in Rust's shortest round-trip
/// form, so equal values give equal text on every platform. Not included:
/// the name, description and `[output]` settings, and where things are
/// written.
pub fn canonical_description(spec: &SweepSpec) -> String {
    let mut out = String::new();
    let in_design = |name: &str| {
        spec.design
            .as_ref()
            .is_some_and(|d| d.ranges.iter().any(|r| r.name == name))
    };
    let varies = |case: &Case, name: &str| {
        in_design(name) || spec.axes.iter().any(|a| a.name == name && !case.pins(name))
    };
    let _ = writeln!(out, "{PLAN_FORMAT}");
    for a in &spec.axes {
        if !spec.cases.is_empty() && spec.cases.iter().all(|c| c.pins(&a.name)) {
            continue;
        }
        let _ = write!(out, "axis {:?} {}:", a.name, a.values.len());
        match &a.values {
            AxisValues::Numbers(v) => v.iter().for_each(|x| {
                let _ = write!(out, " {x:?}");
            }),
            AxisValues::Lists(v) => v.iter().for_each(|x| {
                let _ = write!(out, " {x:?}");
            }),
        }
        out.push('\n');
    }
    if let Some(d) = &spec.design {
        let _ = write!(
            out,
            "design {} samples={} seed={}",
            d.method.name(),
            d.samples,
            d.seed
        );
        if d.method == DesignMethod::Morris {
            let _ = write!(out, " levels={}", d.levels);
        }
        out.push('\n');
        for r in &d.ranges {
            let _ = writeln!(
                out,
                "range {:?} {:?} {:?} {}",
                r.name,
                r.min,
                r.max,
                r.scale.name()
            );
        }
    }
    for (c, case) in spec.cases.iter().enumerate() {
        let p = case_params(spec, c);
        let _ = write!(out, "case {:?}", case.name);
        if !varies(case, DURATION) {
            let _ = write!(
                out,
                " {DURATION}={:?}",
                case.duration_s.unwrap_or(spec.duration_s)
            );
        }
        for s in PARAM_SPECS {
            if varies(case, s.name) {
                continue;
            }
            match s.domain {
                Domain::PositiveList => {
                    let _ = write!(out, " {}={:?}", s.name, p.gear_ratios.as_slice());
                }
                Domain::GearIndex => {
                    let _ = write!(out, " {}={}", s.name, p.gear);
                }
                _ => {
                    let _ = write!(out, " {}={:?}", s.name, p.get(s.name).unwrap_or(f64::NAN));
                }
            }
        }
        out.push('\n');
    }
    out
}

// ---------------------------------------------------------------------------

/// How an axis sets its values into a run.
#[derive(Debug)]
enum AxisSetter {
    Scalar(&'static str, Vec<f64>),
    Gear(Vec<u32>),
    Ratios(Vec<GearRatios>),
    Duration(Vec<f64>),
}

#[derive(Debug)]
struct PlanAxis {
    name: String,
    len: u64,
    setter: AxisSetter,
    first: String,
    last: String,
}

#[derive(Debug)]
struct PlanCase {
    name: String,
    params: Params,
    duration_s: f64,
    /// For each axis of the plan, whether this case pins it.
    pinned: Vec<bool>,
    /// The case's grid points: the product of the axes it does not pin.
    grid_len: u64,
    /// Its first run id and one past its last: cases are contiguous
    /// blocks, in order.
    start: u64,
    end: u64,
}

#[derive(Debug)]
struct PlanDesign {
    design: Design,
    sampler: DesignSampler,
    names: Vec<&'static str>,
}

#[derive(Debug)]
struct Inner {
    cases: Vec<PlanCase>,
    design: Option<PlanDesign>,
    axes: Vec<PlanAxis>,
    design_len: u64,
    len: u64,
    /// What the canonical description is written from.
    spec: SweepSpec,
    /// The canonical description and its sha256, once asked for.
    described: OnceLock<(String, String)>,
}

/// Every run of a sweep, decoded lazily from its run id. Cheap to clone
/// (shared) and `Send + Sync`, so executor threads can each decode runs.
#[derive(Clone, Debug)]
pub struct Plan {
    inner: Arc<Inner>,
}

/// One run of a plan.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PlannedRun<'a> {
    /// Index of the run in the plan's order.
    pub run_id: u64,
    /// The case's name.
    pub case: &'a str,
    /// The case's index in the file (0 for the implicit case).
    pub case_index: usize,
    /// Parameters and duration.
    pub spec: RunSpec,
    /// The run's place in the design, if the plan has one.
    pub design: Option<DesignPoint>,
}

/// What kind of dimension an [`AxisSummary`] describes.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum DimensionKind {
    /// The cases (outermost).
    Cases,
    /// The design as a whole (its points vary together).
    Design,
    /// One parameter of the design: `first`/`last` are its min and max.
    DesignRange,
    /// A grid axis.
    Axis,
}

/// One dimension of a plan, for `drivesweep plan`.
#[derive(Clone, Debug, PartialEq)]
pub struct AxisSummary {
    /// Kind of dimension.
    pub kind: DimensionKind,
    /// "case", "design", or the parameter.
    pub name: String,
    /// Number of values (design points for the design and its ranges).
    pub count: u64,
    /// First value (case name, parameter value, range min).
    pub first: String,
    /// Last value (case name, parameter value, range max).
    pub last: String,
    /// More: the design's method and size, a range's scale.
    pub note: String,
}

impl Plan {
    /// Build the plan of a spec, checking that every run is valid (see
    /// the module docs for how that stays fast).
    pub fn new(spec: &SweepSpec) -> Result<Plan, InputErrors> {
        let mut errors = check_values(spec);
        errors.extend(check_conflicts(spec));
        if errors.is_empty() {
            errors.extend(check_runs(spec));
        }
        let sampler = match &spec.design {
            Some(d) if errors.is_empty() => match DesignSampler::new(d) {
                Ok(s) => Some(s),
                Err(problems) => {
                    for (field, message) in problems {
                        errors.push(error(
                            spec,
                            spec.sources.design,
                            &format!("design.{field}"),
                            message,
                        ));
                    }
                    None
                }
            },
            _ => None,
        };
        if !errors.is_empty() {
            return Err(InputErrors(errors));
        }
        let design_len = sampler.as_ref().map_or(1, DesignSampler::len);
        let mut start = 0u64;
        let cases = spec
            .cases
            .iter()
            .enumerate()
            .map(|(c, case)| {
                let pinned: Vec<bool> = spec.axes.iter().map(|a| case.pins(&a.name)).collect();
                // No overflow: check_runs bounded the total.
                let grid_len = spec
                    .axes
                    .iter()
                    .zip(&pinned)
                    .filter(|&(_, &p)| !p)
                    .map(|(a, _)| a.values.len() as u64)
                    .product::<u64>();
                let end = start + grid_len * design_len;
                let out = PlanCase {
                    name: case.name.clone(),
                    params: case_params(spec, c),
                    duration_s: case.duration_s.unwrap_or(spec.duration_s),
                    pinned,
                    grid_len,
                    start,
                    end,
                };
                start = end;
                out
            })
            .collect();
        let design = match (&spec.design, sampler) {
            (Some(d), Some(sampler)) => Some(PlanDesign {
                names: d.ranges.iter().map(|r| static_name(&r.name)).collect(),
                design: d.clone(),
                sampler,
            }),
            _ => None,
        };
        let axes: Vec<PlanAxis> = spec
            .axes
            .iter()
            .map(|a| {
                let setter = match (&a.values, a.name.as_str()) {
                    (AxisValues::Numbers(v), DURATION) => AxisSetter::Duration(v.clone()),
                    (AxisValues::Numbers(v), "gear") => {
                        AxisSetter::Gear(v.iter().map(|&g| g as u32).collect())
                    }
                    (AxisValues::Numbers(v), name) => {
                        AxisSetter::Scalar(static_name(name), v.clone())
                    }
                    (AxisValues::Lists(v), _) => AxisSetter::Ratios(
                        v.iter()
                            .map(|xs| GearRatios::new(xs).unwrap_or(Params::default().gear_ratios))
                            .collect(),
                    ),
                };
                let n = a.values.len();
                PlanAxis {
                    name: a.name.clone(),
                    len: n as u64,
                    setter,
                    first: a.values.text(0),
                    last: a.values.text(n - 1),
                }
            })
            .collect();
        let len = start;
        debug_assert_eq!(Some(len), run_count(spec));
        Ok(Plan {
            inner: Arc::new(Inner {
                cases,
                design,
                axes,
                design_len,
                len,
                spec: spec.clone(),
                described: OnceLock::new(),
            }),
        })
    }

    /// Number of runs.
    pub fn len(&self) -> u64 {
        self.inner.len
    }

    /// Whether the plan has no runs (never: every dimension has a value).
    pub fn is_empty(&self) -> bool {
        self.inner.len == 0
    }

    /// The sweep's name.
    pub fn name(&self) -> &str {
        &self.inner.spec.name
    }

    /// The plan hash: sha256 hex of [`Plan::canonical_description`].
    pub fn hash(&self) -> &str {
        &self.described().1
    }

    /// The text the plan hash is computed from.
    pub fn canonical_description(&self) -> &str {
        &self.described().0
    }

    /// The description and hash, written on first use: they take some
    /// 0.5 ms for a thousand values of an axis (float formatting and a
    /// software sha256), a fiftieth of a thousand-run sweep.
    fn described(&self) -> &(String, String) {
        self.inner.described.get_or_init(|| {
            let canonical = canonical_description(&self.inner.spec);
            let hash = sha256_hex(canonical.as_bytes());
            (canonical, hash)
        })
    }

    /// Start writing the description and hash on a thread of its own, for
    /// a caller with other work to do first: [`Plan::hash`] then waits for
    /// that thread rather than doing the work again.
    pub fn hash_in_background(&self) {
        let plan = self.clone();
        // Should the thread not start, the hash is written where it is
        // first asked for.
        let _ = std::thread::Builder::new()
            .name("plan-hash".into())
            .spawn(move || {
                plan.hash();
            });
    }

    /// The case names, in order.
    pub fn case_names(&self) -> impl Iterator<Item = &str> {
        self.inner.cases.iter().map(|c| c.name.as_str())
    }

    /// The design, if any.
    pub fn design(&self) -> Option<&Design> {
        self.inner.design.as_ref().map(|d| &d.design)
    }

    /// The design parameters with their ranges, in order (empty without a
    /// design); `DesignBlock::AB(i)` and Morris `param` index this.
    pub fn design_parameters(&self) -> &[DesignRange] {
        self.inner
            .design
            .as_ref()
            .map_or(&[], |d| d.design.ranges.as_slice())
    }

    /// Run `run_id`.
    ///
    /// # Panics
    /// When `run_id >= self.len()`; use [`Plan::get`] to check.
    pub fn run(&self, run_id: u64) -> PlannedRun<'_> {
        match self.get(run_id) {
            Some(r) => r,
            None => panic!("run_id {run_id} is outside the plan of {} runs", self.len()),
        }
    }

    /// Run `run_id`, or None past the end. Finds the case whose block holds
    /// the id (a binary search), decodes the offset in the block as a
    /// mixed-radix number (design point, then the axes the case does not
    /// pin, last fastest) and applies the sources in precedence order;
    /// allocates nothing.
    pub fn get(&self, run_id: u64) -> Option<PlannedRun<'_>> {
        let p = &*self.inner;
        if run_id >= p.len {
            return None;
        }
        let case_index = p.cases.partition_point(|c| c.end <= run_id);
        let case = &p.cases[case_index];
        let offset = run_id - case.start;
        let mut grid = offset % case.grid_len;
        let design_index = offset / case.grid_len;
        let mut params = case.params;
        let mut duration_s = case.duration_s;
        let design = p.design.as_ref().map(|d| {
            for (k, name) in d.names.iter().enumerate() {
                let u = d.sampler.unit(design_index, k);
                let x = d.design.ranges[k].value(u);
                // In range by construction (Design::check, DesignRange::value).
                let _ = params.set(name, &ParamValue::Number(x));
            }
            d.sampler.point(design_index)
        });
        for (a, _) in p
            .axes
            .iter()
            .zip(&case.pinned)
            .rev()
            .filter(|(_, pinned)| !**pinned)
        {
            let i = (grid % a.len) as usize;
            grid /= a.len;
            match &a.setter {
                AxisSetter::Scalar(name, v) => {
                    let _ = params.set(name, &ParamValue::Number(v[i]));
                }
                AxisSetter::Gear(v) => params.gear = v[i],
                AxisSetter::Ratios(v) => params.gear_ratios = v[i],
                AxisSetter::Duration(v) => duration_s = v[i],
            }
        }
        Some(PlannedRun {
            run_id,
            case: &case.name,
            case_index,
            spec: RunSpec { params, duration_s },
            design,
        })
    }

    /// The run ids of the first and last run of a case (inclusive start,
    /// exclusive end): a case's runs are contiguous, in case order, and
    /// cases that pin different axes have blocks of different sizes. An
    /// index past the last case gives the empty range at the end.
    pub fn case_runs(&self, case_index: usize) -> std::ops::Range<u64> {
        self.inner
            .cases
            .get(case_index)
            .map_or(self.len()..self.len(), |c| c.start..c.end)
    }

    /// The grid axes case `case_index` pins (sets itself), in file order;
    /// its runs take its value of each instead of the axis's values.
    pub fn pinned_axes(&self, case_index: usize) -> impl Iterator<Item = &str> {
        let p = &*self.inner;
        let pinned = p.cases.get(case_index).map_or(&[][..], |c| &c.pinned[..]);
        p.axes
            .iter()
            .zip(pinned)
            .filter(|(_, pinned)| **pinned)
            .map(|(a, _)| a.name.as_str())
    }

    /// Every dimension of the plan, outermost first: the cases (the note
    /// gives each case's number of runs), the design (with a row per
    /// range), then each grid axis in file order (the note names the cases
    /// that pin it, if any).
    pub fn describe(&self) -> Vec<AxisSummary> {
        let p = &*self.inner;
        let runs = |c: &PlanCase| c.end - c.start;
        let case_note = if p.cases.iter().all(|c| runs(c) == runs(&p.cases[0])) {
            let n = runs(&p.cases[0]);
            if p.cases.len() == 1 {
                format!("{n} runs")
            } else {
                format!("{n} runs each")
            }
        } else {
            const SHOWN: usize = 8;
            let mut note = "runs per case:".to_string();
            for (i, c) in p.cases.iter().take(SHOWN).enumerate() {
                let sep = if i == 0 { " " } else { ", " };
                let _ = write!(note, "{sep}{:?} {}", c.name, runs(c));
            }
            if p.cases.len() > SHOWN {
                let _ = write!(note, ", … ({} more)", p.cases.len() - SHOWN);
            }
            note
        };
        let mut out = vec![AxisSummary {
            kind: DimensionKind::Cases,
            name: "case".to_string(),
            count: p.cases.len() as u64,
            first: p.cases[0].name.clone(),
            last: p.cases[p.cases.len() - 1].name.clone(),
            note: case_note,
        }];
        if let Some(d) = &p.design {
            let des = &d.design;
            let n = des.ranges.len();
            let note = match des.method {
                DesignMethod::Sobol => format!(
                    "sobol (Saltelli): N = {} base samples × (d + 2), d = {n}, seed {}",
                    des.samples, des.seed
                ),
                DesignMethod::Lhs => {
                    format!("lhs: {} samples, d = {n}, seed {}", des.samples, des.seed)
                }
                DesignMethod::Morris => format!(
                    "morris: r = {} trajectories × (d + 1), d = {n}, {} levels, seed {}",
                    des.samples, des.levels, des.seed
                ),
            };
            out.push(AxisSummary {
                kind: DimensionKind::Design,
                name: "design".to_string(),
                count: p.design_len,
                first: String::new(),
                last: String::new(),
                note,
            });
            for r in &des.ranges {
                out.push(AxisSummary {
                    kind: DimensionKind::DesignRange,
                    name: r.name.clone(),
                    count: p.design_len,
                    first: r.min.to_string(),
                    last: r.max.to_string(),
                    note: r.scale.name().to_string(),
                });
            }
        }
        for (k, a) in p.axes.iter().enumerate() {
            const SHOWN: usize = 5;
            let pinning: Vec<&str> = p
                .cases
                .iter()
                .filter(|c| c.pinned[k])
                .map(|c| c.name.as_str())
                .collect();
            let mut note = String::new();
            if pinning.len() == p.cases.len() {
                note.push_str("pinned by every case (no run takes these values)");
            } else if !pinning.is_empty() {
                let _ = write!(
                    note,
                    "pinned by {} of {} cases (which use their own value):",
                    pinning.len(),
                    p.cases.len()
                );
                for (i, name) in pinning.iter().take(SHOWN).enumerate() {
                    let sep = if i == 0 { " " } else { ", " };
                    let _ = write!(note, "{sep}{name:?}");
                }
                if pinning.len() > SHOWN {
                    let _ = write!(note, ", … ({} more)", pinning.len() - SHOWN);
                }
            }
            out.push(AxisSummary {
                kind: DimensionKind::Axis,
                name: a.name.clone(),
                count: a.len,
                first: a.first.clone(),
                last: a.last.clone(),
                note,
            });
        }
        out
    }

    /// The parameters (and `duration_s`) that take more than one value
    /// across the plan: from grid axes of two or more values that some
    /// case does not pin, design ranges, or cases whose values differ
    /// (a case's value being its own, or that of a one-value axis it does
    /// not pin); in `PARAM_SPECS` order, `duration_s` last.
    pub fn varying_parameters(&self) -> Vec<String> {
        let p = &*self.inner;
        let on_axis = |name: &str| {
            p.axes
                .iter()
                .enumerate()
                .any(|(k, a)| a.name == name && a.len > 1 && p.cases.iter().any(|c| !c.pinned[k]))
        };
        let in_design = |name: &str| {
            p.design
                .as_ref()
                .is_some_and(|d| d.design.ranges.iter().any(|r| r.name == name))
        };
        // Each case's values outside the design and the multi-valued axes.
        let fixed: Vec<(Params, f64)> = p
            .cases
            .iter()
            .map(|c| {
                let (mut params, mut duration_s) = (c.params, c.duration_s);
                for (a, _) in p
                    .axes
                    .iter()
                    .zip(&c.pinned)
                    .filter(|(a, pinned)| !**pinned && a.len == 1)
                {
                    match &a.setter {
                        AxisSetter::Scalar(name, v) => {
                            let _ = params.set(name, &ParamValue::Number(v[0]));
                        }
                        AxisSetter::Gear(v) => params.gear = v[0],
                        AxisSetter::Ratios(v) => params.gear_ratios = v[0],
                        AxisSetter::Duration(v) => duration_s = v[0],
                    }
                }
                (params, duration_s)
            })
            .collect();
        let (first, first_duration) = fixed[0];
        let mut out = Vec::new();
        for s in PARAM_SPECS {
            let across_cases = fixed.iter().any(|(c, _)| match s.domain {
                Domain::PositiveList => c.gear_ratios != first.gear_ratios,
                _ => c.get(s.name).map(f64::to_bits) != first.get(s.name).map(f64::to_bits),
            });
            if on_axis(s.name) || in_design(s.name) || across_cases {
                out.push(s.name.to_string());
            }
        }
        let durations_differ = fixed
            .iter()
            .any(|(_, d)| d.to_bits() != first_duration.to_bits());
        if on_axis(DURATION) || durations_differ {
            out.push(DURATION.to_string());
        }
        out
    }
}

/// The `'static` name of a parameter (from `PARAM_SPECS`).
fn static_name(name: &str) -> &'static str {
    params::spec(name).map_or("", |s| s.name)
}

#[cfg(test)]
mod tests {
    use std::path::Path;
    use std::time::Instant;

    use super::*;
    use crate::sweep::design::DesignBlock;
    use crate::sweep::file::tests::plan_hash;

    fn spec(text: &str) -> SweepSpec {
        match SweepSpec::parse(Path::new("sweeps/t.toml"), text) {
            Ok(s) => s,
            Err(e) => panic!("{e}"),
        }
    }

    fn plan(text: &str) -> Plan {
        Plan::new(&spec(text)).unwrap()
    }

    fn errors(text: &str) -> String {
        match SweepSpec::parse(Path::new("sweeps/t.toml"), text) {
            Ok(_) => panic!("expected errors:\n{text}"),
            Err(e) => e.to_string(),
        }
    }

    #[test]
    fn plan_is_shareable() {
        fn shareable<T: Send + Sync + Clone>() {}
        shareable::<Plan>();
    }

    #[test]
    fn grid_order_is_nested_loops_last_axis_fastest() {
        let p = plan("[grid]\nengine_torque_nm = [10, 20]\nvehicle_mass_kg = [1000, 1100, 1200]\n");
        assert_eq!(p.len(), 6);
        let got: Vec<(u64, f64, f64)> = (0..6)
            .map(|id| {
                let r = p.run(id);
                (
                    r.run_id,
                    r.spec.params.engine_torque_nm,
                    r.spec.params.vehicle_mass_kg,
                )
            })
            .collect();
        assert_eq!(
            got,
            [
                (0, 10.0, 1000.0),
                (1, 10.0, 1100.0),
                (2, 10.0, 1200.0),
                (3, 20.0, 1000.0),
                (4, 20.0, 1100.0),
                (5, 20.0, 1200.0),
            ]
        );
        assert!(p.get(6).is_none());
        assert_eq!(p.run(0).case, "base");
        assert!(p.run(0).design.is_none());
    }

    #[test]
    fn cases_are_outermost_then_design_then_grid() {
        let p = plan(
            "[grid]\ngear = [1, 2]\n[[case]]\nname = \"a\"\n[[case]]\nname = \"b\"\n\
             [design]\nmethod = \"lhs\"\nsamples = 3\n[design.ranges]\nclutch_friction_nm = { min = 100, max = 300 }\n",
        );
        assert_eq!(p.len(), 2 * 3 * 2);
        for id in 0..p.len() {
            let r = p.run(id);
            assert_eq!(r.case_index as u64, id / 6);
            assert_eq!(r.case, ["a", "b"][r.case_index]);
            assert_eq!(r.design.unwrap().index, (id / 2) % 3);
            assert_eq!(r.spec.params.gear as u64, id % 2 + 1);
        }
        // The same design point gives the same values in both cases.
        assert_eq!(
            p.run(2).spec.params.clutch_friction_nm,
            p.run(8).spec.params.clutch_friction_nm
        );
        assert_eq!(p.case_runs(1), 6..12);
    }

    #[test]
    fn precedence_is_defaults_base_case_design_grid() {
        let p = plan(
            "duration_s = 12\n[base]\nvehicle_mass_kg = 1500\nwheel_radius_m = 0.3\nclutch_friction_nm = 250\n\
             [[case]]\nname = \"a\"\nwheel_radius_m = 0.31\nduration_s = 7\n[[case]]\nname = \"b\"\n\
             [design]\nmethod = \"lhs\"\nsamples = 2\n[design.ranges]\nengine_torque_nm = { min = 10, max = 20 }\n\
             [grid]\ngear = [2]\n",
        );
        let a = p.run(0).spec;
        assert_eq!(a.params.vehicle_mass_kg, 1500.0); // base
        assert_eq!(a.params.wheel_radius_m, 0.31); // case over base
        assert_eq!(a.params.clutch_friction_nm, 250.0);
        assert!((10.0..=20.0).contains(&a.params.engine_torque_nm)); // design
        assert_eq!(a.params.gear, 2); // grid
        assert_eq!(a.params.rolling_resistance, 0.015); // default
        assert_eq!(a.duration_s, 7.0); // case duration
        let b = p.run(2).spec;
        assert_eq!(b.params.wheel_radius_m, 0.3);
        assert_eq!(b.duration_s, 12.0); // top-level duration
        let p = plan("[grid]\nduration_s = [1, 2]\n");
        assert_eq!(p.run(1).spec.duration_s, 2.0);
        assert_eq!(plan("").run(0).spec.duration_s, params::DEFAULT_DURATION_S);
    }

    #[test]
    fn two_varying_sources_are_refused() {
        let e = errors(
            "[grid]\nclutch_band_rad_s = [1, 2]\n[design]\nmethod = \"lhs\"\nsamples = 2\n\
             [design.ranges]\nclutch_band_rad_s = { min = 1, max = 2 }\n",
        );
        assert!(
            e.contains("t.toml:7:1: design.ranges.clutch_band_rad_s: duplicate axis"),
            "{e}"
        );
        // A case may pin a grid axis, but not a design range.
        for (method, structure) in [
            ("lhs", "lhs design"),
            ("sobol", "Saltelli A/B/AB matrices"),
            ("morris", "trajectories of the morris design"),
        ] {
            let e = errors(&format!(
                "[design]\nmethod = \"{method}\"\nsamples = 2\n[design.ranges]\nclutch_band_rad_s = {{ min = 1, max = 2 }}\n\
                 [[case]]\nname = \"x\"\nclutch_band_rad_s = 3\n"
            ));
            assert!(
                e.contains(
                    "t.toml:8:21: case[0].clutch_band_rad_s: case \"x\" sets clutch_band_rad_s, \
                     which is a design range (line 5): a case cannot pin a design parameter"
                ) && e.contains(structure),
                "{e}"
            );
            assert!(!e.contains('\n'), "one error: {e}");
        }
        // Hand-made specs are checked too.
        let mut s = spec("[grid]\ngear = [1, 2]\n");
        s.axes.push(s.axes[0].clone());
        let e = Plan::new(&s).unwrap_err().to_string();
        assert!(
            e.contains("duplicate axis: gear is already a grid axis"),
            "{e}"
        );
    }

    /// The run of `p` as (case, torque, gear, duration).
    fn tgd(p: &Plan, id: u64) -> (&str, f64, u32, f64) {
        let r = p.run(id);
        (
            r.case,
            r.spec.params.engine_torque_nm,
            r.spec.params.gear,
            r.spec.duration_s,
        )
    }

    const ISSUE: &str = "[grid]\nengine_torque_nm = { start = 20, stop = 200, step = 20 }\n\
                         gear = [1, 2, 3, 4, 5]\n[[case]]\nname = \"paper-default\"\n\
                         engine_torque_nm = 40\nduration_s = 30\n";

    #[test]
    fn cases_pin_the_axes_they_set() {
        // The issue's example: the case pins the torque, so its runs are
        // the five gears at 40 N·m.
        let s = spec(ISSUE);
        assert!(s.warnings.is_empty(), "{:?}", s.warnings);
        assert_eq!(s.run_count(), Some(5));
        let p = Plan::new(&s).unwrap();
        assert_eq!(p.len(), 5);
        for id in 0..5 {
            assert_eq!(tgd(&p, id), ("paper-default", 40.0, id as u32 + 1, 30.0));
        }
        assert!(p.get(5).is_none());
        assert_eq!(p.case_runs(0), 0..5);
        assert_eq!(p.pinned_axes(0).collect::<Vec<_>>(), ["engine_torque_nm"]);
        assert_eq!(p.varying_parameters(), ["gear"]);

        // Cases that pin different axes (or none) have blocks of different
        // sizes, in case order, each in nested-loop order over its axes.
        let text = format!(
            "{ISSUE}[[case]]\nname = \"sweep\"\n[[case]]\nname = \"second\"\ngear = 2\nduration_s = 7\n\
             [[case]]\nname = \"one\"\ngear = 4\nengine_torque_nm = 55\n"
        );
        let s = spec(&text);
        assert!(s.warnings.is_empty(), "{:?}", s.warnings);
        let p = Plan::new(&s).unwrap();
        assert_eq!(p.len(), 5 + 50 + 10 + 1);
        assert_eq!(s.run_count(), Some(p.len()));
        assert_eq!(
            (0..4)
                .map(|c| case_run_count(&s, c).unwrap())
                .collect::<Vec<_>>(),
            [5, 50, 10, 1]
        );
        assert_eq!(
            (0..5).map(|c| p.case_runs(c)).collect::<Vec<_>>(),
            [0..5, 5..55, 55..65, 65..66, 66..66]
        );
        let mut want = Vec::new();
        for g in 1..=5 {
            want.push(("paper-default", 40.0, g, 30.0));
        }
        for t in 1..=10 {
            for g in 1..=5 {
                want.push(("sweep", 20.0 * t as f64, g, params::DEFAULT_DURATION_S));
            }
        }
        for t in 1..=10 {
            want.push(("second", 20.0 * t as f64, 2, 7.0));
        }
        want.push(("one", 55.0, 4, params::DEFAULT_DURATION_S));
        let got: Vec<_> = (0..p.len()).map(|id| tgd(&p, id)).collect();
        assert_eq!(got, want);
        for id in 0..p.len() {
            let r = p.run(id);
            assert_eq!(r.run_id, id);
            assert!(p.case_runs(r.case_index).contains(&id));
        }
        assert!(p.get(66).is_none());
        assert_eq!(p.pinned_axes(1).count(), 0);
        assert_eq!(p.pinned_axes(2).collect::<Vec<_>>(), ["gear"]);
        assert_eq!(
            p.pinned_axes(3).collect::<Vec<_>>(),
            ["engine_torque_nm", "gear"]
        );
        assert_eq!(p.pinned_axes(9).count(), 0);

        // A pinned duration axis; a case that pins every axis has one run.
        let p = plan(
            "[grid]\nduration_s = [1, 2]\ngear = [1, 2]\n[[case]]\nname = \"a\"\nduration_s = 7\n\
             [[case]]\nname = \"b\"\n[[case]]\nname = \"c\"\nduration_s = 3\ngear = 2\n",
        );
        let got: Vec<_> = (0..p.len()).map(|id| tgd(&p, id)).collect();
        let dflt = Params::default().engine_torque_nm;
        assert_eq!(
            got,
            [
                ("a", dflt, 1, 7.0),
                ("a", dflt, 2, 7.0),
                ("b", dflt, 1, 1.0),
                ("b", dflt, 2, 1.0),
                ("b", dflt, 1, 2.0),
                ("b", dflt, 2, 2.0),
                ("c", dflt, 2, 3.0),
            ]
        );
        assert_eq!(p.varying_parameters(), ["gear", "duration_s"]);
        // Every case pins the torque axis: it no longer varies.
        let p = plan(
            "[grid]\nengine_torque_nm = [1, 2]\ngear = [1, 2]\n[[case]]\nname = \"a\"\nengine_torque_nm = 40\n\
             [[case]]\nname = \"b\"\nengine_torque_nm = 40\n",
        );
        assert_eq!(p.len(), 4);
        assert_eq!(p.varying_parameters(), ["gear"]);
        assert!(p.describe()[1].note.starts_with("pinned by every case"));
    }

    #[test]
    fn pinned_cases_with_a_design() {
        let p = plan(
            "[grid]\nengine_torque_nm = [10, 20]\ngear = [1, 2, 3]\n\
             [[case]]\nname = \"a\"\nengine_torque_nm = 40\n[[case]]\nname = \"b\"\n\
             [design]\nmethod = \"lhs\"\nsamples = 3\n[design.ranges]\nclutch_friction_nm = { min = 100, max = 300 }\n",
        );
        assert_eq!(p.len(), 3 * 3 + 3 * 6);
        assert_eq!(p.case_runs(0), 0..9);
        assert_eq!(p.case_runs(1), 9..27);
        for id in 0..9 {
            let r = p.run(id);
            assert_eq!((r.case_index, r.design.unwrap().index), (0, id / 3));
            assert_eq!(r.spec.params.engine_torque_nm, 40.0);
            assert_eq!(r.spec.params.gear as u64, id % 3 + 1);
        }
        for id in 9..27 {
            let r = p.run(id);
            let k = id - 9;
            assert_eq!((r.case_index, r.design.unwrap().index), (1, k / 6));
            assert_eq!(
                r.spec.params.engine_torque_nm,
                [10.0, 20.0][(k / 3 % 2) as usize]
            );
            assert_eq!(r.spec.params.gear as u64, k % 3 + 1);
        }
        // The same design point gives the same values in both cases.
        assert_eq!(
            p.run(3).spec.params.clutch_friction_nm,
            p.run(9 + 6).spec.params.clutch_friction_nm
        );
    }

    #[test]
    fn pins_change_the_plan_hash() {
        let pinned = spec(ISSUE);
        let unpinned = spec(&ISSUE.replace("engine_torque_nm = 40\n", ""));
        assert_eq!(unpinned.run_count(), Some(50));
        assert_ne!(plan_hash(&pinned), plan_hash(&unpinned));
        let other = spec(&ISSUE.replace("engine_torque_nm = 40\n", "engine_torque_nm = 60\n"));
        assert_ne!(plan_hash(&pinned), plan_hash(&other));
        let gear = spec(&ISSUE.replace("engine_torque_nm = 40\n", "gear = 2\n"));
        assert_ne!(plan_hash(&pinned), plan_hash(&gear));
        // Which of two cases pins the axis matters too.
        let two = "[grid]\ngear = [1, 2]\n[[case]]\nname = \"a\"\n[[case]]\nname = \"b\"\n";
        let a = spec(&two.replace("name = \"a\"\n", "name = \"a\"\ngear = 2\n"));
        let b = spec(&two.replace("name = \"b\"\n", "name = \"b\"\ngear = 2\n"));
        assert_ne!(plan_hash(&a), plan_hash(&b));
        assert_ne!(plan_hash(&a), plan_hash(&spec(two)));
        // A pinned duration axis.
        let d = "[grid]\nduration_s = [1, 2]\n[[case]]\nname = \"a\"\n";
        assert_ne!(
            plan_hash(&spec(d)),
            plan_hash(&spec(&format!("{d}duration_s = 2\n")))
        );
        // An axis every case pins plans the same runs as no axis.
        assert_eq!(
            plan_hash(&pinned),
            plan_hash(&spec(&ISSUE.replace(
                "engine_torque_nm = { start = 20, stop = 200, step = 20 }\n",
                ""
            )))
        );
        // A plan without pins keeps the hash it had before pins existed:
        // its description has no trace of them.
        let c = canonical_description(&unpinned);
        assert!(
            c.lines()
                .any(|l| l.starts_with("axis \"engine_torque_nm\" 10:"))
        );
        assert!(
            !c.lines().last().unwrap().contains("engine_torque_nm"),
            "{c}"
        );
        assert!(
            canonical_description(&pinned)
                .lines()
                .last()
                .unwrap()
                .contains(" engine_torque_nm=40.0 ")
        );
    }

    #[test]
    fn describe_shows_the_pins() {
        let p = plan(&format!(
            "{ISSUE}[[case]]\nname = \"sweep\"\n[[case]]\nname = \"second\"\ngear = 2\n"
        ));
        let d = p.describe();
        assert_eq!(d[0].kind, DimensionKind::Cases);
        assert_eq!(d[0].count, 3);
        assert_eq!(
            d[0].note,
            "runs per case: \"paper-default\" 5, \"sweep\" 50, \"second\" 10"
        );
        assert_eq!(d[1].name, "engine_torque_nm");
        assert_eq!(
            d[1].note,
            "pinned by 1 of 3 cases (which use their own value): \"paper-default\""
        );
        assert_eq!(d[2].name, "gear");
        assert!(d[2].note.ends_with(": \"second\""), "{}", d[2].note);
        // Without pins the cases have equal blocks and the axes no note.
        let p = plan("[grid]\ngear = [1, 2]\n[[case]]\nname = \"a\"\n[[case]]\nname = \"b\"\n");
        let d = p.describe();
        assert_eq!(d[0].note, "2 runs each");
        assert_eq!(d[1].note, "");
        assert_eq!(plan("").describe()[0].note, "1 runs");
    }

    #[test]
    fn gears_are_checked_against_every_gearbox() {
        let e = errors("[base]\ngear_ratios = [3, 2]\ngear = 3\n");
        assert!(e.contains("t.toml:3:8: base.gear: gear 3 does not exist: base.gear_ratios (line 2) has 2 gear ratios"), "{e}");
        let e = errors("[grid]\ngear = [1, 2, 3]\ngear_ratios = [[3, 2, 1], [3, 2]]\n");
        assert!(
            e.contains("grid.gear[2]: gear 3 does not exist: grid.gear_ratios[1] (line 3) has 2"),
            "{e}"
        );
        assert_eq!(e.matches("does not exist").count(), 1, "{e}");
        let e = errors(
            "[grid]\ngear = [4, 5]\n[[case]]\nname = \"a\"\n[[case]]\nname = \"b\"\ngear_ratios = [1, 1, 1, 1]\n",
        );
        assert!(
            e.contains("grid.gear[1]: gear 5 does not exist in case \"b\": case[1].gear_ratios"),
            "{e}"
        );
        assert_eq!(e.matches("does not exist").count(), 1, "{e}");
        // A gear from [base] against a grid of gearboxes.
        let e = errors("[grid]\ngear_ratios = [[3], [3, 2]]\n[base]\ngear = 2\n");
        assert!(
            e.contains(
                "t.toml:4:8: base.gear: gear 2 does not exist: grid.gear_ratios[0] (line 2) has 1"
            ),
            "{e}"
        );
        let mut bad_base = spec("");
        bad_base.base.vehicle_mass_kg = -1.0;
        let e = Plan::new(&bad_base).unwrap_err().to_string();
        assert!(
            e.contains("vehicle_mass_kg: expected a number > 0 kg, got -1"),
            "{e}"
        );
        let s = spec("[grid]\ngear = [1, 5]\n");
        let mut s2 = s.clone();
        s2.base.gear_ratios = GearRatios::new(&[3.0, 2.0]).unwrap();
        let e = Plan::new(&s2).unwrap_err().to_string();
        assert!(e.contains("gear 5 does not exist"), "{e}");
        // Over the combinations each case runs: a case that pins the gear
        // is checked with its gear only, one that pins the gearbox with its
        // gearbox only.
        let ok = "[grid]\ngear = [1, 2, 3]\n[[case]]\nname = \"small\"\ngear_ratios = [3, 2]\ngear = 2\n\
                  [[case]]\nname = \"big\"\n";
        assert_eq!(plan(ok).len(), 1 + 3);
        let e = errors(&ok.replace("gear = 2\n", ""));
        assert!(
            e.contains(
                "grid.gear[2]: gear 3 does not exist in case \"small\": case[0].gear_ratios"
            ),
            "{e}"
        );
        let e = errors(&ok.replace("gear = 2\n", "gear = 3\n"));
        assert!(
            e.contains("t.toml:6:8: case[0].gear: gear 3 does not exist in case \"small\""),
            "{e}"
        );
        let boxes = "[grid]\ngear = [1, 2, 3]\ngear_ratios = [[3, 2, 1], [3, 2]]\n\
                     [[case]]\nname = \"three\"\ngear_ratios = [3, 2, 1]\n";
        assert_eq!(plan(boxes).len(), 3);
        let e = errors(&format!("{boxes}[[case]]\nname = \"both\"\n"));
        assert!(
            e.contains("grid.gear[2]: gear 3 does not exist in case \"both\": grid.gear_ratios[1]"),
            "{e}"
        );
        assert_eq!(e.matches("does not exist").count(), 1, "{e}");
        // Many problems are capped.
        let e = errors(
            "[grid]\ngear = [1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12]\ngear_ratios = [[1], [1], [1]]\n",
        );
        assert!(e.contains("more gear problems"), "{e}");
    }

    #[test]
    fn huge_plans_are_refused() {
        let e = errors(
            "[grid]\nengine_torque_nm = { start = 1, stop = 1000, count = 1000 }\n\
             vehicle_mass_kg = { start = 1, stop = 1000, count = 1000 }\n\
             wheel_radius_m = { start = 1, stop = 1000, count = 1000 }\n\
             gear = { start = 1, stop = 2, step = 1 }\n",
        );
        assert!(
            e.contains("t.toml:1:1: grid: the plan has 2000000000 runs, more than the limit"),
            "{e}"
        );
        let e = errors(
            "[grid]\nengine_torque_nm = { start = 1, stop = 1000000, count = 1000000 }\n\
             vehicle_mass_kg = { start = 1, stop = 1000000, count = 1000000 }\n\
             wheel_radius_m = { start = 1, stop = 1000000, count = 1000000 }\n\
             frontal_area_m2 = { start = 1, stop = 1000000, count = 1000000 }\n",
        );
        assert!(e.contains("more than 2^64"), "{e}");
    }

    #[test]
    fn a_million_runs_plan_fast() {
        let text = "[base]\ngear_ratios = [3.0, 1.9, 1.3, 1.0, 0.8]\n[[case]]\nname = \"flat\"\n\
                    [[case]]\nname = \"hill\"\nroad_grade_pct = 5\n\
                    [grid]\nengine_torque_nm = { start = 1, stop = 200, count = 200 }\n\
                    gear = [1, 2, 3, 4, 5]\nclutch_band_rad_s = { start = 0.01, stop = 30, count = 500, scale = \"log\" }\n\
                    vehicle_mass_kg = [1200, 1400]\n";
        let t0 = Instant::now();
        let s = spec(text);
        let parsed = t0.elapsed();
        let t1 = Instant::now();
        let p = Plan::new(&s).unwrap();
        let built = t1.elapsed();
        assert_eq!(p.len(), 2_000_000);
        let t2 = Instant::now();
        let mut checksum = 0.0;
        for id in 0..p.len() {
            let r = p.run(id);
            checksum += r.spec.params.clutch_band_rad_s;
        }
        let decoded = t2.elapsed();
        let t3 = Instant::now();
        let mut invalid = 0;
        for id in 0..p.len() {
            invalid += usize::from(p.run(id).spec.params.validate().is_err());
        }
        let validated = t3.elapsed();
        assert_eq!(invalid, 0);
        assert!(checksum > 0.0);
        println!(
            "2e6-run plan: parse {parsed:?}, Plan::new (with checks) {built:?}, decode every run {decoded:?}, \
             decode + Params::validate every run {validated:?}"
        );
        assert!(built.as_secs_f64() < 1.0);
        assert!(decoded.as_secs_f64() < 5.0);

        // A design of ~10^6 runs: Saltelli with N = 2^15, d = 3, × 6 grid points.
        let text = "[grid]\ngear = [1, 2, 3]\nvehicle_mass_kg = [1200, 1400]\n\
                    [design]\nmethod = \"sobol\"\nsamples = 32768\nseed = 1\n[design.ranges]\n\
                    clutch_friction_nm = { min = 100, max = 300 }\n\
                    clutch_band_rad_s = { min = 0.05, max = 10, scale = \"log\" }\n\
                    engine_torque_nm = { min = 20, max = 200 }\n";
        let t1 = Instant::now();
        let p = plan(text);
        let built = t1.elapsed();
        assert_eq!(p.len(), 32768 * 5 * 6);
        let t2 = Instant::now();
        let mut checksum = 0.0;
        for id in 0..p.len() {
            checksum += p.run(id).spec.params.clutch_band_rad_s;
        }
        let decoded = t2.elapsed();
        assert!(checksum > 0.0);
        println!(
            "{}-run sobol plan: Plan::new {built:?}, decode every run {decoded:?}",
            p.len()
        );
        assert!(decoded.as_secs_f64() < 5.0);
    }

    #[test]
    fn design_runs_carry_their_metadata() {
        let p = plan(
            "[design]\nmethod = \"sobol\"\nsamples = 8\nseed = 3\n[design.ranges]\n\
             clutch_friction_nm = { min = 100, max = 300 }\nclutch_band_rad_s = { min = 0.05, max = 10, scale = \"log\" }\n",
        );
        assert_eq!(p.len(), 8 * 4);
        assert_eq!(p.design_parameters().len(), 2);
        for j in 0..8 {
            let base = j * 4;
            let a = p.run(base);
            let ab0 = p.run(base + 1);
            let ab1 = p.run(base + 2);
            let b = p.run(base + 3);
            assert_eq!(a.design.unwrap().block, DesignBlock::A);
            assert_eq!(ab0.design.unwrap().block, DesignBlock::AB(0));
            assert_eq!(ab1.design.unwrap().block, DesignBlock::AB(1));
            assert_eq!(b.design.unwrap().block, DesignBlock::B);
            assert!(
                [a, ab0, ab1, b]
                    .iter()
                    .all(|r| r.design.unwrap().sample == j)
            );
            let f = |r: &PlannedRun<'_>| {
                (
                    r.spec.params.clutch_friction_nm,
                    r.spec.params.clutch_band_rad_s,
                )
            };
            assert_eq!(f(&ab0), (f(&b).0, f(&a).1));
            assert_eq!(f(&ab1), (f(&a).0, f(&b).1));
            for r in [a, ab0, ab1, b] {
                let (x, y) = f(&r);
                assert!((100.0..=300.0).contains(&x) && (0.05..=10.0).contains(&y));
            }
        }
        // Deterministic: planning the same file again gives the same bits.
        let text = "[design]\nmethod = \"sobol\"\nsamples = 8\nseed = 3\n[design.ranges]\n\
             clutch_friction_nm = { min = 100, max = 300 }\nclutch_band_rad_s = { min = 0.05, max = 10, scale = \"log\" }\n";
        let q = plan(text);
        assert!((0..p.len()).all(|id| p.run(id) == q.run(id)));
        let r = plan(&text.replace("seed = 3", "seed = 4"));
        assert!((0..p.len()).any(|id| p.run(id).spec != r.run(id).spec));
    }

    #[test]
    fn describe_and_varying_parameters() {
        let p = plan(
            "[grid]\nengine_torque_nm = { start = 20, stop = 200, step = 20 }\nfrontal_area_m2 = [2]\n\
             [[case]]\nname = \"flat\"\n[[case]]\nname = \"hill\"\nroad_grade_pct = 4\nduration_s = 9\n\
             [design]\nmethod = \"morris\"\nsamples = 3\n[design.ranges]\nclutch_friction_nm = { min = 100, max = 300 }\n",
        );
        let d = p.describe();
        let names: Vec<&str> = d.iter().map(|a| a.name.as_str()).collect();
        assert_eq!(
            names,
            [
                "case",
                "design",
                "clutch_friction_nm",
                "engine_torque_nm",
                "frontal_area_m2"
            ]
        );
        assert_eq!(
            (d[0].count, d[0].first.as_str(), d[0].last.as_str()),
            (2, "flat", "hill")
        );
        assert_eq!(d[1].count, 6);
        assert!(d[1].note.contains("morris"), "{}", d[1].note);
        assert_eq!((d[2].first.as_str(), d[2].last.as_str()), ("100", "300"));
        assert_eq!(
            (d[3].count, d[3].first.as_str(), d[3].last.as_str()),
            (10, "20", "200")
        );
        assert_eq!(
            p.varying_parameters(),
            [
                "engine_torque_nm",
                "clutch_friction_nm",
                "road_grade_pct",
                "duration_s"
            ]
        );
        assert_eq!(p.len(), 2 * 6 * 10);
        assert_eq!(p.hash().len(), 64);
        assert!(p.canonical_description().starts_with(PLAN_FORMAT));
    }

    #[test]
    fn the_plan_hash_is_that_of_its_canonical_description() {
        let s = spec("[grid]\ngear = [1, 2]\n");
        let p = Plan::new(&s).unwrap();
        assert_eq!(p.canonical_description(), canonical_description(&s));
        // sha256 of "abc", FIPS 180-2's first example.
        assert_eq!(
            crate::sweep::file::sha256_hex(b"abc"),
            "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad"
        );
        // The hash stop 13's build recorded for `sweeps/bench-w1.toml`: a
        // folder written by an earlier build resumes only while it stays.
        let w1 = SweepSpec::load(Path::new("sweeps/bench-w1.toml")).unwrap();
        assert_eq!(
            Plan::new(&w1).unwrap().hash(),
            "d15764833651ce6e8d014d414ce41495c4d04c1f2922033a67b71db36ef95a80"
        );
    }
}
