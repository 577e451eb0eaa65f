//! Reading a sweep file: TOML to a checked [`SweepSpec`], every problem
//! reported with its file, line, column and dotted key. The format and its
//! semantics are described in the [module docs](super).

use std::borrow::Cow;
use std::fmt;
use std::ops::Range;
use std::path::{Path, PathBuf};

use sha2::{Digest, Sha256};
use toml::Spanned;
use toml::de::{DeTable, DeValue};

use super::design::{self, Design, DesignMethod, DesignRange, Scale};
use super::plan;
use crate::error::{InputError, InputErrors};
use crate::params::{
    self, DEFAULT_DURATION_S, Domain, MAX_DURATION_S, MAX_GEARS, PARAM_SPECS, ParamSpec,
    ParamValue, Params, closest_name,
};

/// The run-duration setting's name (top level, per case, or a grid axis).
pub const DURATION: &str = "duration_s";
/// The most values one grid axis may have.
pub const MAX_AXIS_VALUES: usize = 1_000_000;
/// Default trace sampling interval, s.
pub const DEFAULT_TRACE_DT_S: f64 = 0.01;
/// Default rows per Parquet part.
pub const DEFAULT_CHUNK_RUNS: u64 = 1024;
/// The most rows per Parquet part.
pub const MAX_CHUNK_RUNS: u64 = 1 << 20;
/// The largest sweep file read, bytes: a guard against reading a wrong file.
pub const MAX_FILE_BYTES: usize = 16 << 20;
/// Relative tolerance for `(stop − start)/step` to count as an integer.
pub const STEP_TOLERANCE: f64 = 1e-9;
/// The name of the implicit case of a file without `[[case]]`.
pub const IMPLICIT_CASE: &str = "base";

/// A position in the sweep file: 1-based line and column (in characters);
/// 0 when unknown (the value was not written in the file).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub struct Location {
    /// 1-based line, 0 when unknown.
    pub line: usize,
    /// 1-based column, 0 when unknown.
    pub column: usize,
}

impl fmt::Display for Location {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}:{}", self.line, self.column)
    }
}

/// One parameter value written in the file (`[base]` or a `[[case]]`).
#[derive(Clone, Debug, PartialEq)]
pub struct Setting {
    /// The parameter.
    pub name: String,
    /// Its (domain-checked) value.
    pub value: ParamValue,
    /// Where the value is written.
    pub location: Location,
}

/// The values of one grid axis, in order.
#[derive(Clone, Debug, PartialEq)]
pub enum AxisValues {
    /// Numbers: every parameter but `gear_ratios`, and `duration_s`.
    Numbers(Vec<f64>),
    /// Lists of ratios (`gear_ratios`).
    Lists(Vec<Vec<f64>>),
}

impl AxisValues {
    /// Number of values.
    pub fn len(&self) -> usize {
        match self {
            AxisValues::Numbers(v) => v.len(),
            AxisValues::Lists(v) => v.len(),
        }
    }

    /// Whether there are none (never, for a checked axis).
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Value `i` as text: a number, or ratios joined by commas.
    pub fn text(&self, i: usize) -> String {
        match self {
            AxisValues::Numbers(v) => v[i].to_string(),
            AxisValues::Lists(v) => ParamValue::List(v[i].clone()).to_string(),
        }
    }
}

/// A grid axis.
#[derive(Clone, Debug, PartialEq)]
pub struct Axis {
    /// The parameter, or `duration_s`.
    pub name: String,
    /// Its values (each checked against the parameter's domain).
    pub values: AxisValues,
    /// Where the axis key is written.
    pub location: Location,
    /// Where each value is written, for list axes; empty for range tables.
    pub value_locations: Vec<Location>,
}

impl Axis {
    /// Where value `i` is written (the axis key for range tables).
    pub fn value_location(&self, i: usize) -> Location {
        self.value_locations
            .get(i)
            .copied()
            .unwrap_or(self.location)
    }
}

/// A named case: overrides of `[base]` shared by the runs of the case. A
/// grid axis the case sets is pinned for its runs (see [`Case::pins`]).
#[derive(Clone, Debug, PartialEq)]
pub struct Case {
    /// Unique name.
    pub name: String,
    /// Parameters the case sets, in file order.
    pub overrides: Vec<Setting>,
    /// The case's own duration, s.
    pub duration_s: Option<f64>,
    /// Where the case starts (its `[[case]]` header).
    pub location: Location,
    /// Where its `duration_s` is written.
    pub duration_location: Location,
}

impl Case {
    /// Whether the case pins the grid axis `axis` (a parameter or
    /// `duration_s`): it sets that parameter (or its own duration), so the
    /// axis is dropped from its runs and the case's value is used instead.
    pub fn pins(&self, axis: &str) -> bool {
        if axis == DURATION {
            self.duration_s.is_some()
        } else {
            self.overrides.iter().any(|s| s.name == axis)
        }
    }
}

/// Which runs keep their time series.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum TraceSelection {
    /// No traces (default).
    None,
    /// Every run.
    All,
    /// The runs of some cases, and some runs by id.
    Some {
        /// Case names.
        cases: Vec<String>,
        /// Run ids.
        run_ids: Vec<u64>,
    },
}

impl TraceSelection {
    /// Parse the `--traces` flag: `none`, `all`, or a comma-separated list
    /// of case names and run ids.
    pub fn parse_list(text: &str) -> Result<Self, String> {
        match text.trim() {
            "none" => return Ok(TraceSelection::None),
            "all" => return Ok(TraceSelection::All),
            "" => return Err("expected none, all, or case names and run ids".to_string()),
            _ => {}
        }
        let mut cases = Vec::new();
        let mut run_ids = Vec::new();
        for item in text.split(',').map(str::trim) {
            if item.is_empty() {
                return Err("empty item in the list".to_string());
            }
            match item.parse::<u64>() {
                Ok(id) => run_ids.push(id),
                Err(_) => cases.push(item.to_string()),
            }
        }
        Ok(TraceSelection::Some { cases, run_ids })
    }

    /// Whether the run `run_id` of case `case` is traced.
    pub fn selects(&self, case: &str, run_id: u64) -> bool {
        match self {
            TraceSelection::None => false,
            TraceSelection::All => true,
            TraceSelection::Some { cases, run_ids } => {
                cases.iter().any(|c| c == case) || run_ids.contains(&run_id)
            }
        }
    }
}

/// The `[output]` table: how results are written (not what is run).
#[derive(Clone, Debug, PartialEq)]
pub struct OutputSettings {
    /// Runs whose time series are kept.
    pub traces: TraceSelection,
    /// Trace sampling interval, s.
    pub trace_dt_s: f64,
    /// Grouping of the aggregated speed-limit table: parameter names,
    /// `duration_s` or `case`.
    pub group_by: Vec<String>,
    /// Rows per Parquet part, a multiple of 8.
    pub chunk_runs: u64,
}

impl Default for OutputSettings {
    fn default() -> Self {
        OutputSettings {
            traces: TraceSelection::None,
            trace_dt_s: DEFAULT_TRACE_DT_S,
            group_by: vec!["gear".to_string(), "engine_torque_nm".to_string()],
            chunk_runs: DEFAULT_CHUNK_RUNS,
        }
    }
}

/// Where the settings that are not parameters are written.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct SourceMap {
    /// The top-level `duration_s`.
    pub duration: Location,
    /// The `[grid]` table.
    pub grid: Location,
    /// The `[design]` table.
    pub design: Location,
    /// `design.samples`.
    pub design_samples: Location,
    /// `design.levels`.
    pub design_levels: Location,
    /// Each `[design.ranges]` entry, in order.
    pub design_ranges: Vec<Location>,
    /// `output.traces`.
    pub traces: Location,
}

/// A checked sweep file.
#[derive(Clone, Debug, PartialEq)]
pub struct SweepSpec {
    /// The file it was read from.
    pub path: PathBuf,
    /// Name of the sweep (results go to `results/<name>/`).
    pub name: String,
    /// Free text.
    pub description: String,
    /// Default run duration, s.
    pub duration_s: f64,
    /// MODEL.md defaults with the `[base]` overrides.
    pub base: Params,
    /// The `[base]` overrides as written.
    pub base_settings: Vec<Setting>,
    /// Grid axes in file order (the last varies fastest).
    pub axes: Vec<Axis>,
    /// Cases in file order; one implicit case named "base" when the file
    /// has no `[[case]]`, so never empty.
    pub cases: Vec<Case>,
    /// The random design, if any.
    pub design: Option<Design>,
    /// Output settings.
    pub output: OutputSettings,
    /// Where settings are written.
    pub sources: SourceMap,
    /// Problems that do not stop the sweep (values that have no effect).
    pub warnings: Vec<InputError>,
    /// The file's text.
    pub text: String,
    /// sha256 of the text, hex.
    pub file_hash: String,
}

impl SweepSpec {
    /// Read, parse and check a sweep file, including the checks across
    /// parameters that [`plan::Plan::new`] makes.
    pub fn load(path: &Path) -> Result<SweepSpec, InputErrors> {
        let whole_file = |message: String| {
            InputErrors(vec![InputError {
                path: path.to_path_buf(),
                line: 0,
                column: 0,
                key: String::new(),
                message,
            }])
        };
        let bytes = std::fs::read(path)
            .map_err(|e| whole_file(format!("cannot read the sweep file: {e}")))?;
        if bytes.len() > MAX_FILE_BYTES {
            return Err(whole_file(format!(
                "the file has {} bytes, more than the {MAX_FILE_BYTES} a sweep file may have",
                bytes.len()
            )));
        }
        let text = String::from_utf8(bytes)
            .map_err(|e| whole_file(format!("the file is not UTF-8 text: {e}")))?;
        SweepSpec::parse(path, &text)
    }

    /// Parse and check the text of a sweep file; `path` names it in errors.
    pub fn parse(path: &Path, text: &str) -> Result<SweepSpec, InputErrors> {
        let mut cx = Cx::new(path, text);
        if text.len() > MAX_FILE_BYTES {
            cx.err(
                0..0,
                "",
                format!("the text has more than {MAX_FILE_BYTES} bytes"),
            );
            return Err(InputErrors(cx.errors));
        }
        let (doc, syntax) = DeTable::parse_recoverable(text);
        if !syntax.is_empty() {
            for e in syntax {
                let span = e.span().unwrap_or(0..0);
                let key = syntax_key(text, &span, e.message());
                cx.err(span, &key, format!("TOML syntax: {}", e.message()));
            }
            return Err(InputErrors(cx.errors));
        }
        let spec = cx.document(doc.get_ref());
        match spec {
            Some(spec) if cx.errors.is_empty() => Ok(spec),
            _ => Err(InputErrors(cx.errors)),
        }
    }

    /// Number of runs the file plans: the sum over cases of design points ×
    /// the grid points of the axes the case does not pin; None when it
    /// overflows u64.
    pub fn run_count(&self) -> Option<u64> {
        plan::run_count(self)
    }

    /// The case with this name.
    pub fn case(&self, name: &str) -> Option<&Case> {
        self.cases.iter().find(|c| c.name == name)
    }
}

/// Hex sha256 of bytes.
pub fn sha256_hex(bytes: &[u8]) -> String {
    let digest = Sha256::digest(bytes);
    let mut out = String::with_capacity(64);
    for b in digest.iter() {
        out.push(char::from_digit(u32::from(b >> 4), 16).unwrap_or('0'));
        out.push(char::from_digit(u32::from(b & 15), 16).unwrap_or('0'));
    }
    out
}

// ---------------------------------------------------------------------------

const TOP_KEYS: &[&str] = &[
    "name",
    "description",
    DURATION,
    "base",
    "grid",
    "case",
    "design",
    "output",
];
const RANGE_KEYS: &[&str] = &["start", "stop", "step", "count", "scale"];
const DESIGN_KEYS: &[&str] = &["method", "samples", "seed", "levels", "ranges"];
const DESIGN_RANGE_KEYS: &[&str] = &["min", "max", "scale"];
const OUTPUT_KEYS: &[&str] = &["traces", "trace_dt_s", "group_by", "chunk_runs"];
const METHODS: &[&str] = &["sobol", "lhs", "morris"];
const SCALES: &[&str] = &["linear", "log"];

/// Where a key belongs, for keys written in the wrong table.
fn home_of(key: &str) -> Option<&'static str> {
    if params::spec(key).is_some() {
        return Some("parameters go in [base], a [grid] axis, a [[case]] or [design.ranges]");
    }
    Some(match key {
        "name" => "'name' is set at the top level or in a [[case]]",
        "description" => "'description' is set at the top level",
        DURATION => "'duration_s' is set at the top level, in a [[case]] or as a [grid] axis",
        "base" | "grid" | "case" | "design" | "output" => "it is a top-level table",
        "method" | "samples" | "seed" | "levels" | "ranges" => "it belongs in [design]",
        "traces" | "trace_dt_s" | "group_by" | "chunk_runs" => "it belongs in [output]",
        "start" | "stop" | "step" | "count" => "it belongs in a grid axis table",
        "min" | "max" => "it belongs in a [design.ranges] entry",
        _ => return None,
    })
}

type Entry<'t, 'i> = (&'t Spanned<Cow<'i, str>>, &'t Spanned<DeValue<'i>>);

/// A table's entries in file order (the map itself may be sorted by key).
fn entries<'t, 'i>(t: &'t DeTable<'i>) -> Vec<Entry<'t, 'i>> {
    let mut v: Vec<Entry<'t, 'i>> = t.iter().collect();
    v.sort_by_key(|(k, _)| (k.span().start, k.span().end));
    v
}

/// A number (TOML integer or float).
fn number(v: &DeValue<'_>) -> Option<f64> {
    match v {
        DeValue::Integer(i) => i64::from_str_radix(i.as_str(), i.radix())
            .ok()
            .map(|x| x as f64),
        DeValue::Float(f) => f.as_str().parse::<f64>().ok(),
        _ => None,
    }
}

/// A TOML integer that fits i64.
fn integer(v: &DeValue<'_>) -> Option<i64> {
    match v {
        DeValue::Integer(i) => i64::from_str_radix(i.as_str(), i.radix()).ok(),
        _ => None,
    }
}

/// What a parameter takes, in sweep-file terms.
fn expected_text(spec: &ParamSpec) -> String {
    match spec.domain {
        Domain::PositiveList => format!("an array of 1 to {MAX_GEARS} numbers > 0"),
        Domain::GearIndex => {
            format!("an integer from 1 to the number of gear_ratios (at most {MAX_GEARS})")
        }
        d => d.describe(spec.unit),
    }
}

fn duration_expected() -> String {
    format!("a number > 0 and <= {MAX_DURATION_S} s")
}

/// A parameter (or `duration_s`) that may take a grid axis.
#[derive(Clone, Copy)]
enum Target {
    Param(&'static ParamSpec),
    Duration,
}

/// A range table's number (start or stop) and where it is written.
type Bound = (f64, Range<usize>);

/// A range table's count and where it is written.
type Count = (usize, Range<usize>);

/// Parsing context: the file, a line index, and the problems found.
struct Cx<'a> {
    path: &'a Path,
    text: &'a str,
    line_starts: Vec<usize>,
    errors: Vec<InputError>,
    warnings: Vec<InputError>,
}

impl<'a> Cx<'a> {
    fn new(path: &'a Path, text: &'a str) -> Self {
        let mut line_starts = vec![0];
        line_starts.extend(text.match_indices('\n').map(|(i, _)| i + 1));
        Cx {
            path,
            text,
            line_starts,
            errors: Vec::new(),
            warnings: Vec::new(),
        }
    }

    fn location(&self, offset: usize) -> Location {
        let offset = offset.min(self.text.len());
        let line = self.line_starts.partition_point(|&s| s <= offset).max(1);
        let start = self.line_starts[line - 1];
        let column = self
            .text
            .get(start..offset)
            .map_or(offset - start, |s| s.chars().count())
            + 1;
        Location { line, column }
    }

    fn make(&self, span: &Range<usize>, key: &str, message: String) -> InputError {
        let loc = self.location(span.start);
        InputError {
            path: self.path.to_path_buf(),
            line: loc.line,
            column: loc.column,
            key: key.to_string(),
            message,
        }
    }

    fn err(&mut self, span: Range<usize>, key: &str, message: String) {
        let e = self.make(&span, key, message);
        self.errors.push(e);
    }

    fn warn(&mut self, span: Range<usize>, key: &str, message: String) {
        let e = self.make(&span, key, message);
        self.warnings.push(e);
    }

    /// What the user wrote, for "got …" in messages.
    fn found(&self, v: &Spanned<DeValue<'_>>) -> String {
        let source = || {
            let s = self.text.get(v.span()).unwrap_or("").trim();
            let mut out: String = s.chars().take(40).collect();
            if s.chars().count() > 40 {
                out.push('…');
            }
            out
        };
        match v.get_ref() {
            DeValue::String(s) => {
                let short: String = s.chars().take(40).collect();
                format!("the string {short:?}")
            }
            DeValue::Integer(_) => source(),
            DeValue::Float(_) => format!("{} (a float)", source()),
            DeValue::Boolean(b) => format!("the boolean {b}"),
            DeValue::Datetime(_) => format!("the date-time {}", source()),
            DeValue::Array(_) => "an array".to_string(),
            DeValue::Table(_) => "a table".to_string(),
        }
    }

    /// A number as written for a scalar: integers and floats both read as
    /// numbers, so "got" shows floats without the "(a float)" note.
    fn found_number(&self, v: &Spanned<DeValue<'_>>) -> String {
        match v.get_ref() {
            DeValue::Float(_) => self.text.get(v.span()).unwrap_or("").trim().to_string(),
            _ => self.found(v),
        }
    }

    fn unknown_key(&mut self, key: &Spanned<Cow<'_, str>>, section: &str, known: &[&str]) {
        let k: &str = key.get_ref();
        let dotted = join(section, k);
        // A key that is known elsewhere is misplaced, not misspelt.
        let message = if let Some(home) = home_of(k) {
            let here = if section.is_empty() {
                "at the top level".to_string()
            } else {
                format!("in [{section}]")
            };
            format!("'{k}' does not belong {here}: {home}")
        } else if let Some(s) = closest_name(k, known.iter().copied()) {
            format!("unknown key '{k}' (did you mean '{s}'?)")
        } else {
            format!("unknown key '{k}'; expected one of: {}", known.join(", "))
        };
        self.err(key.span(), &dotted, message);
    }

    /// An unknown key where parameter names are expected.
    fn unknown_param(
        &mut self,
        key: &Spanned<Cow<'_, str>>,
        section: &str,
        extra: &[&str],
        scalars_only: bool,
    ) {
        let k: &str = key.get_ref();
        let dotted = join(section, k);
        let names = PARAM_SPECS
            .iter()
            .filter(|s| !scalars_only || s.domain != Domain::PositiveList)
            .map(|s| s.name)
            .chain(extra.iter().copied());
        let message = if let Some(home) = home_of(k) {
            format!("'{k}' does not belong in [{section}]: {home}")
        } else if let Some(s) = closest_name(k, names) {
            format!("unknown key '{k}' (did you mean '{s}'?)")
        } else {
            format!("unknown key '{k}': not a parameter (`drivesweep params` lists them)")
        };
        self.err(key.span(), &dotted, message);
    }

    fn string(&mut self, v: &Spanned<DeValue<'_>>, key: &str) -> Option<String> {
        match v.get_ref() {
            DeValue::String(s) => Some(s.to_string()),
            _ => {
                let found = self.found(v);
                self.err(v.span(), key, format!("expected a string, got {found}"));
                None
            }
        }
    }

    fn table<'t, 'i>(&mut self, v: &'t Spanned<DeValue<'i>>, key: &str) -> Option<&'t DeTable<'i>> {
        match v.get_ref() {
            DeValue::Table(t) => Some(t),
            _ => {
                let found = self.found(v);
                self.err(v.span(), key, format!("expected a table, got {found}"));
                None
            }
        }
    }

    /// A run duration, s.
    fn duration(&mut self, v: &Spanned<DeValue<'_>>, key: &str) -> Option<f64> {
        match number(v.get_ref()) {
            Some(x) if params::check_duration(x).is_ok() => Some(x),
            _ => {
                let found = self.found_number(v);
                let expected = duration_expected();
                self.err(v.span(), key, format!("expected {expected}, got {found}"));
                None
            }
        }
    }

    /// The value of a parameter, checked against its domain (the gear
    /// against the ratios later, across the plan).
    fn param_value(
        &mut self,
        spec: &ParamSpec,
        v: &Spanned<DeValue<'_>>,
        key: &str,
    ) -> Option<ParamValue> {
        let expected = expected_text(spec);
        match spec.domain {
            Domain::PositiveList => {
                let DeValue::Array(items) = v.get_ref() else {
                    let found = self.found(v);
                    self.err(v.span(), key, format!("expected {expected}, got {found}"));
                    return None;
                };
                if items.is_empty() || items.len() > MAX_GEARS {
                    self.err(
                        v.span(),
                        key,
                        format!(
                            "expected {expected}, got an array of {} numbers",
                            items.len()
                        ),
                    );
                    return None;
                }
                let mut xs = Vec::with_capacity(items.len());
                let mut ok = true;
                for (i, item) in items.iter().enumerate() {
                    match number(item.get_ref()) {
                        Some(x) if Domain::PositiveList.admits(x) => xs.push(x),
                        _ => {
                            let found = self.found_number(item);
                            self.err(
                                item.span(),
                                &format!("{key}[{i}]"),
                                format!("expected a gear ratio, a number > 0, got {found}"),
                            );
                            ok = false;
                        }
                    }
                }
                ok.then_some(ParamValue::List(xs))
            }
            Domain::GearIndex => match integer(v.get_ref()) {
                Some(g) if (1..=MAX_GEARS as i64).contains(&g) => {
                    Some(ParamValue::Number(g as f64))
                }
                _ => {
                    let found = self.found(v);
                    self.err(v.span(), key, format!("expected {expected}, got {found}"));
                    None
                }
            },
            d => match number(v.get_ref()) {
                Some(x) if d.admits(x) => Some(ParamValue::Number(x)),
                _ => {
                    let found = self.found_number(v);
                    self.err(v.span(), key, format!("expected {expected}, got {found}"));
                    None
                }
            },
        }
    }

    fn target_value(
        &mut self,
        target: Target,
        v: &Spanned<DeValue<'_>>,
        key: &str,
    ) -> Option<ParamValue> {
        match target {
            Target::Param(spec) => self.param_value(spec, v, key),
            Target::Duration => self.duration(v, key).map(ParamValue::Number),
        }
    }

    // -- the document -------------------------------------------------------

    fn document(&mut self, doc: &DeTable<'_>) -> Option<SweepSpec> {
        let mut name = None;
        let mut description = String::new();
        let mut duration_s = DEFAULT_DURATION_S;
        let mut sources = SourceMap::default();
        let (mut base_v, mut grid_v, mut case_v, mut design_v, mut output_v) =
            (None, None, None, None, None);
        for (k, v) in entries(doc) {
            let key: &str = k.get_ref();
            match key {
                "name" => {
                    if let Some(s) = self.string(v, "name") {
                        if valid_name(&s) {
                            name = Some(s);
                        } else {
                            self.err(
                                v.span(),
                                "name",
                                format!(
                                    "expected a name of 1 to 100 letters, digits, '_', '-' or \
                                     '.' not starting with '.' or '-' (it names the results \
                                     directory), got {s:?}"
                                ),
                            );
                        }
                    }
                }
                "description" => {
                    if let Some(s) = self.string(v, "description") {
                        description = s;
                    }
                }
                DURATION => {
                    sources.duration = self.location(v.span().start);
                    if let Some(x) = self.duration(v, DURATION) {
                        duration_s = x;
                    }
                }
                "base" => base_v = Some(v),
                "grid" => grid_v = Some(v),
                "case" => case_v = Some(v),
                "design" => design_v = Some(v),
                "output" => output_v = Some(v),
                _ if params::spec(key).is_some() => {
                    self.err(
                        k.span(),
                        key,
                        format!(
                            "'{key}' is a parameter, not a top-level setting: set it in [base] \
                             (every run), as a [grid] axis, in a [[case]] or in [design.ranges]"
                        ),
                    );
                }
                _ => self.unknown_key(k, "", &absent(doc, TOP_KEYS)),
            }
        }
        if name.is_none() && !doc.iter().any(|(k, _)| k.get_ref() == "name") {
            let stem = self
                .path
                .file_stem()
                .map(|s| s.to_string_lossy().into_owned())
                .unwrap_or_default();
            if valid_name(&stem) {
                name = Some(stem);
            } else {
                self.err(
                    0..0,
                    "name",
                    "missing 'name' (the file name cannot stand in for it)".to_string(),
                );
            }
        }

        let (base, base_settings) = match base_v {
            Some(v) => self.base(v),
            None => (Params::default(), Vec::new()),
        };
        let axes = match grid_v {
            Some(v) => {
                sources.grid = self.location(v.span().start);
                self.grid(v)
            }
            None => Vec::new(),
        };
        let design = match design_v {
            Some(v) => {
                sources.design = self.location(v.span().start);
                self.design(v, &mut sources)
            }
            None => None,
        };
        let cases = match case_v {
            Some(v) => self.cases(v),
            None => vec![Case {
                name: IMPLICIT_CASE.to_string(),
                overrides: Vec::new(),
                duration_s: None,
                location: Location::default(),
                duration_location: Location::default(),
            }],
        };
        let (output, raw_traces) = match output_v {
            Some(v) => self.output(v),
            None => (OutputSettings::default(), None),
        };

        let mut spec = SweepSpec {
            path: self.path.to_path_buf(),
            name: name.unwrap_or_default(),
            description,
            duration_s,
            base,
            base_settings,
            axes,
            cases,
            design: design.flatten(),
            output,
            sources,
            warnings: Vec::new(),
            text: self.text.to_string(),
            file_hash: sha256_hex(self.text.as_bytes()),
        };
        // Which source wins is a matter of the plan; it reports conflicts
        // by name, which are meaningful even when some values were bad.
        let conflicts = plan::check_conflicts(&spec);
        let clean = self.errors.is_empty() && conflicts.is_empty();
        self.errors.extend(conflicts);
        if clean {
            let errors = plan::check_runs(&spec);
            self.errors.extend(errors);
        }
        if self.errors.is_empty() {
            self.traces(&mut spec, raw_traces);
            self.unused_settings(&spec);
        }
        if !self.errors.is_empty() {
            return None;
        }
        spec.warnings = std::mem::take(&mut self.warnings);
        Some(spec)
    }

    fn base(&mut self, v: &Spanned<DeValue<'_>>) -> (Params, Vec<Setting>) {
        let mut params = Params::default();
        let mut settings = Vec::new();
        let Some(table) = self.table(v, "base") else {
            return (params, settings);
        };
        for (k, val) in entries(table) {
            let name: &str = k.get_ref();
            let key = join("base", name);
            let Some(spec) = params::spec(name) else {
                self.unknown_param(k, "base", &[], false);
                continue;
            };
            if let Some(value) = self.param_value(spec, val, &key) {
                // Checked above; `set` only fails outside the domain.
                if params.set(name, &value).is_ok() {
                    settings.push(Setting {
                        name: spec.name.to_string(),
                        value,
                        location: self.location(val.span().start),
                    });
                }
            }
        }
        (params, settings)
    }

    // -- the grid -----------------------------------------------------------

    fn grid(&mut self, v: &Spanned<DeValue<'_>>) -> Vec<Axis> {
        let mut axes = Vec::new();
        let Some(table) = self.table(v, "grid") else {
            return axes;
        };
        for (k, val) in entries(table) {
            let name: &str = k.get_ref();
            let target = match params::spec(name) {
                Some(spec) => Target::Param(spec),
                None if name == DURATION => Target::Duration,
                None => {
                    self.unknown_param(k, "grid", &[DURATION], false);
                    continue;
                }
            };
            let key = join("grid", name);
            let values = match val.get_ref() {
                DeValue::Array(items) => self.list_axis(target, items, val.span(), &key),
                DeValue::Table(t) => self
                    .range_axis(target, t, val.span(), &key)
                    .map(|v| (v, Vec::new())),
                _ => {
                    let found = self.found(val);
                    self.err(
                        val.span(),
                        &key,
                        format!(
                            "a grid axis is a list of values or a range table \
                             {{ start, stop, step }} or {{ start, stop, count }}, got {found} \
                             (to set one value for every run, put it in [base])"
                        ),
                    );
                    None
                }
            };
            if let Some((values, value_locations)) = values {
                axes.push(Axis {
                    name: name.to_string(),
                    values,
                    location: self.location(k.span().start),
                    value_locations,
                });
            }
        }
        axes
    }

    fn list_axis(
        &mut self,
        target: Target,
        items: &[Spanned<DeValue<'_>>],
        span: Range<usize>,
        key: &str,
    ) -> Option<(AxisValues, Vec<Location>)> {
        if items.is_empty() {
            self.err(
                span,
                key,
                "empty axis: a grid axis needs at least one value".to_string(),
            );
            return None;
        }
        if items.len() > MAX_AXIS_VALUES {
            self.err(
                items[0].span(),
                key,
                format!(
                    "an axis has at most {MAX_AXIS_VALUES} values, got {}",
                    items.len()
                ),
            );
            return None;
        }
        let lists = matches!(target, Target::Param(s) if s.domain == Domain::PositiveList);
        if lists
            && items
                .iter()
                .all(|i| !matches!(i.get_ref(), DeValue::Array(_)))
        {
            self.err(
                span,
                key,
                "a gear_ratios axis is a list of lists, e.g. [[3.0, 1.9], [3.5, 2.0]], got a \
                 list of numbers (one gearbox for every run goes in [base])"
                    .to_string(),
            );
            return None;
        }
        let mut numbers = Vec::new();
        let mut ratio_lists = Vec::new();
        let mut locations = Vec::with_capacity(items.len());
        let mut ok = true;
        for (i, item) in items.iter().enumerate() {
            let item_key = format!("{key}[{i}]");
            if lists && !matches!(item.get_ref(), DeValue::Array(_)) {
                let found = self.found(item);
                self.err(
                    item.span(),
                    &item_key,
                    format!(
                        "expected an array of gear ratios, got {found}: a gear_ratios axis is \
                         a list of lists, e.g. [[3.0, 1.9], [3.5, 2.0]] (one gearbox for \
                         every run goes in [base])"
                    ),
                );
                ok = false;
                continue;
            }
            match self.target_value(target, item, &item_key) {
                Some(ParamValue::Number(x)) => numbers.push(x),
                Some(ParamValue::List(xs)) => ratio_lists.push(xs),
                None => ok = false,
            }
            locations.push(self.location(item.span().start));
        }
        if !ok {
            return None;
        }
        let values = if lists {
            AxisValues::Lists(ratio_lists)
        } else {
            AxisValues::Numbers(numbers)
        };
        if let Some((i, j)) = first_duplicate(&values) {
            self.warn(
                items[j].span(),
                &format!("{key}[{j}]"),
                format!(
                    "value {} is listed twice (also at [{i}]): its runs repeat",
                    values.text(j)
                ),
            );
        }
        Some((values, locations))
    }

    fn range_axis(
        &mut self,
        target: Target,
        t: &DeTable<'_>,
        span: Range<usize>,
        key: &str,
    ) -> Option<AxisValues> {
        let is_gear = matches!(target, Target::Param(s) if s.domain == Domain::GearIndex);
        if matches!(target, Target::Param(s) if s.domain == Domain::PositiveList) {
            self.err(
                span,
                key,
                "gear_ratios takes a list of lists, e.g. [[3.0, 1.9], [3.5, 2.0]], not a range"
                    .to_string(),
            );
            return None;
        }
        let (mut start, mut stop, mut step, mut count) = (None, None, None, None);
        let mut scale: Option<(Scale, Range<usize>)> = None;
        let mut ok = true;
        for (k, val) in entries(t) {
            let field: &str = k.get_ref();
            let field_key = format!("{key}.{field}");
            match field {
                "start" | "stop" => match self.target_value(target, val, &field_key) {
                    Some(ParamValue::Number(x)) => {
                        let bound = Some((x, val.span()));
                        if field == "start" {
                            start = bound;
                        } else {
                            stop = bound;
                        }
                    }
                    _ => ok = false,
                },
                "step" => {
                    let x = if is_gear {
                        integer(val.get_ref()).map(|i| i as f64)
                    } else {
                        number(val.get_ref())
                    };
                    match x {
                        Some(x) if x.is_finite() && x > 0.0 => step = Some((x, val.span())),
                        _ => {
                            let found = self.found_number(val);
                            let what = if is_gear { "an integer" } else { "a number" };
                            self.err(
                                val.span(),
                                &field_key,
                                format!("expected {what} > 0, got {found}"),
                            );
                            ok = false;
                        }
                    }
                }
                "count" => match integer(val.get_ref()) {
                    Some(c) if c >= 1 && c <= MAX_AXIS_VALUES as i64 => {
                        count = Some((c as usize, val.span()));
                    }
                    _ => {
                        let found = self.found(val);
                        self.err(
                            val.span(),
                            &field_key,
                            format!("expected an integer from 1 to {MAX_AXIS_VALUES}, got {found}"),
                        );
                        ok = false;
                    }
                },
                "scale" => match val.get_ref().as_str() {
                    Some("linear") => scale = Some((Scale::Linear, val.span())),
                    Some("log") => scale = Some((Scale::Log, val.span())),
                    other => {
                        let found = self.found(val);
                        let hint = other
                            .and_then(|s| closest_name(s, SCALES.iter().copied()))
                            .map(|s| format!(" (did you mean \"{s}\"?)"))
                            .unwrap_or_default();
                        self.err(
                            val.span(),
                            &field_key,
                            format!("expected \"linear\" or \"log\", got {found}{hint}"),
                        );
                        ok = false;
                    }
                },
                _ => {
                    self.unknown_key(k, key, &absent(t, RANGE_KEYS));
                    ok = false;
                }
            }
        }
        if !ok {
            return None;
        }
        let (Some(start), Some(stop)) = (start.clone(), stop.clone()) else {
            let missing = match (start.is_some(), stop.is_some()) {
                (false, false) => "'start' and 'stop'",
                (false, true) => "'start'",
                _ => "'stop'",
            };
            self.err(span, key, format!("a range table needs {missing}"));
            return None;
        };
        if start.0 > stop.0 {
            self.err(
                span,
                key,
                format!(
                    "empty range: start {} > stop {} (ranges go upwards; list the values to go \
                     down)",
                    start.0, stop.0
                ),
            );
            return None;
        }
        let values = match (step, count) {
            (Some(_), Some((_, count_span))) => {
                self.err(
                    count_span,
                    &format!("{key}.count"),
                    "give either 'step' or 'count', not both".to_string(),
                );
                return None;
            }
            (None, None) => {
                self.err(
                    span,
                    key,
                    "a range table needs 'step' or 'count'".to_string(),
                );
                return None;
            }
            (Some(step), None) => {
                if let Some((Scale::Log, scale_span)) = scale {
                    self.err(
                        scale_span,
                        &format!("{key}.scale"),
                        "a log range takes 'count', not 'step'".to_string(),
                    );
                    return None;
                }
                self.stepped(&start, &stop, &step, key)?
            }
            (None, Some(count)) => {
                if is_gear {
                    self.err(
                        count.1,
                        &format!("{key}.count"),
                        "gear takes whole steps: use { start, stop, step } or a list".to_string(),
                    );
                    return None;
                }
                let scale = scale.map_or(Scale::Linear, |s| s.0);
                self.counted(&start, &stop, &count, scale, key)?
            }
        };
        // Interpolation cannot leave an interval domain, but check anyway:
        // the run must be valid whatever the arithmetic did.
        for (i, &x) in values.iter().enumerate() {
            let bad = match target {
                Target::Param(s) => !s.domain.admits(x),
                Target::Duration => params::check_duration(x).is_err(),
            };
            if bad {
                self.err(
                    span.clone(),
                    key,
                    format!("value {i} of the range, {x}, is outside the parameter's domain"),
                );
                return None;
            }
        }
        if let Some(w) = values.windows(2).position(|w| w[0] >= w[1]) {
            self.err(
                span,
                key,
                format!(
                    "range too fine: values {w} and {} are equal in floating point ({})",
                    w + 1,
                    values[w]
                ),
            );
            return None;
        }
        Some(AxisValues::Numbers(values))
    }

    /// `{ start, stop, step }`: k = (stop − start)/step intervals.
    fn stepped(
        &mut self,
        start: &Bound,
        stop: &Bound,
        step: &Bound,
        key: &str,
    ) -> Option<Vec<f64>> {
        let (a, b, h) = (start.0, stop.0, step.0);
        let n = (b - a) / h;
        let k = n.round();
        if !n.is_finite() || (n - k).abs() > STEP_TOLERANCE * n.abs().max(1.0) {
            let mut msg = format!(
                "step does not divide the range: ({b} - {a}) / {h} = {n} is not a whole number"
            );
            if n.is_finite() {
                let near = k.max(1.0);
                let other = if k > n { n.floor() } else { n.ceil() }.max(1.0);
                msg.push_str(&format!(
                    "; the nearest steps that do are {} (count = {}) and {} (count = {}), or \
                     keep the step and set stop = {}",
                    (b - a) / near,
                    near + 1.0,
                    (b - a) / other,
                    other + 1.0,
                    a + n.floor() * h
                ));
            }
            self.err(step.1.clone(), &format!("{key}.step"), msg);
            return None;
        }
        if k + 1.0 > MAX_AXIS_VALUES as f64 {
            self.err(
                step.1.clone(),
                &format!("{key}.step"),
                format!(
                    "the range has {} values, more than {MAX_AXIS_VALUES}",
                    k + 1.0
                ),
            );
            return None;
        }
        Some(linear_values(a, b, k as usize))
    }

    /// `{ start, stop, count, scale }`.
    fn counted(
        &mut self,
        start: &Bound,
        stop: &Bound,
        count: &Count,
        scale: Scale,
        key: &str,
    ) -> Option<Vec<f64>> {
        let (a, b, n) = (start.0, stop.0, count.0);
        if n == 1 {
            if a != b {
                self.err(
                    count.1.clone(),
                    &format!("{key}.count"),
                    format!(
                        "count = 1 gives the single value start, so start and stop must be \
                         equal, got start {a} and stop {b}; use count >= 2"
                    ),
                );
                return None;
            }
            return Some(vec![a]);
        }
        match scale {
            Scale::Linear => Some(linear_values(a, b, n - 1)),
            Scale::Log => {
                if a <= 0.0 {
                    self.err(
                        start.1.clone(),
                        &format!("{key}.start"),
                        format!("a log range needs start > 0, got {a}"),
                    );
                    return None;
                }
                Some(log_values(a, b, n - 1))
            }
        }
    }

    // -- cases --------------------------------------------------------------

    fn cases(&mut self, v: &Spanned<DeValue<'_>>) -> Vec<Case> {
        let mut cases: Vec<Case> = Vec::new();
        let DeValue::Array(items) = v.get_ref() else {
            self.err(
                v.span(),
                "case",
                "cases are an array of tables: write [[case]], not [case]".to_string(),
            );
            return cases;
        };
        if items.is_empty() {
            self.err(v.span(), "case", "an empty list of cases".to_string());
        }
        for (i, item) in items.iter().enumerate() {
            let section = format!("case[{i}]");
            let Some(table) = self.table(item, &section) else {
                continue;
            };
            let mut name = None;
            let mut overrides = Vec::new();
            let mut duration_s = None;
            let mut duration_location = Location::default();
            let mut seen_name = false;
            for (k, val) in entries(table) {
                let field: &str = k.get_ref();
                let key = join(&section, field);
                match field {
                    "name" => {
                        seen_name = true;
                        if let Some(s) = self.string(val, &key) {
                            if s.trim().is_empty()
                                || s.chars().count() > 100
                                || s.chars().any(char::is_control)
                            {
                                self.err(
                                    val.span(),
                                    &key,
                                    format!(
                                        "expected a case name of 1 to 100 printable characters, \
                                         got {s:?}"
                                    ),
                                );
                            } else if let Some(j) = cases.iter().position(|c| c.name == s) {
                                self.err(
                                    val.span(),
                                    &key,
                                    format!("case name {s:?} is already used by case[{j}]"),
                                );
                            } else {
                                name = Some(s);
                            }
                        }
                    }
                    DURATION => {
                        duration_location = self.location(val.span().start);
                        duration_s = self.duration(val, &key);
                    }
                    _ => {
                        let Some(spec) = params::spec(field) else {
                            self.unknown_param(k, &section, &["name", DURATION], false);
                            continue;
                        };
                        if let Some(value) = self.param_value(spec, val, &key) {
                            overrides.push(Setting {
                                name: spec.name.to_string(),
                                value,
                                location: self.location(val.span().start),
                            });
                        }
                    }
                }
            }
            if !seen_name {
                self.err(item.span(), &section, "a case needs a 'name'".to_string());
            }
            if let Some(name) = name {
                cases.push(Case {
                    name,
                    overrides,
                    duration_s,
                    location: self.location(item.span().start),
                    duration_location,
                });
            }
        }
        cases
    }

    // -- design -------------------------------------------------------------

    /// `Some(None)` when the table is there but unusable.
    fn design(
        &mut self,
        v: &Spanned<DeValue<'_>>,
        sources: &mut SourceMap,
    ) -> Option<Option<Design>> {
        let table = self.table(v, "design")?;
        let mut method = None;
        let mut samples = None;
        let mut seed = 0u64;
        let mut levels = None;
        let mut ranges = None;
        let mut ok = true;
        let mut samples_span = v.span();
        let mut levels_span = v.span();
        let mut ranges_span = v.span();
        for (k, val) in entries(table) {
            let field: &str = k.get_ref();
            let key = join("design", field);
            match field {
                "method" => match val.get_ref().as_str() {
                    Some("sobol") => method = Some(DesignMethod::Sobol),
                    Some("lhs") => method = Some(DesignMethod::Lhs),
                    Some("morris") => method = Some(DesignMethod::Morris),
                    other => {
                        let found = self.found(val);
                        let hint = other
                            .and_then(|s| closest_name(s, METHODS.iter().copied()))
                            .map(|s| format!(" (did you mean \"{s}\"?)"))
                            .unwrap_or_default();
                        self.err(
                            val.span(),
                            &key,
                            format!("expected \"sobol\", \"lhs\" or \"morris\", got {found}{hint}"),
                        );
                        ok = false;
                    }
                },
                "samples" => {
                    samples_span = val.span();
                    match integer(val.get_ref()) {
                        Some(n) if n >= 1 && n as u64 <= design::MAX_DESIGN_SAMPLES => {
                            samples = Some(n as u64);
                        }
                        _ => {
                            let found = self.found(val);
                            self.err(
                                val.span(),
                                &key,
                                format!(
                                    "expected an integer from 1 to {}, got {found}",
                                    design::MAX_DESIGN_SAMPLES
                                ),
                            );
                            ok = false;
                        }
                    }
                }
                "seed" => match integer(val.get_ref()) {
                    Some(s) if s >= 0 => seed = s as u64,
                    _ => {
                        let found = self.found(val);
                        self.err(
                            val.span(),
                            &key,
                            format!("expected an integer >= 0, got {found}"),
                        );
                        ok = false;
                    }
                },
                "levels" => {
                    levels_span = val.span();
                    match integer(val.get_ref()) {
                        Some(p) if (2..=i64::from(design::MAX_MORRIS_LEVELS)).contains(&p) => {
                            levels = Some(p as u32);
                        }
                        _ => {
                            let found = self.found(val);
                            self.err(
                                val.span(),
                                &key,
                                format!(
                                    "expected an even integer from 2 to {}, got {found}",
                                    design::MAX_MORRIS_LEVELS
                                ),
                            );
                            ok = false;
                        }
                    }
                }
                "ranges" => {
                    ranges_span = val.span();
                    ranges = self.design_ranges(val, sources);
                    ok &= ranges.is_some();
                }
                _ => {
                    self.unknown_key(k, "design", &absent(table, DESIGN_KEYS));
                    ok = false;
                }
            }
        }
        sources.design_samples = self.location(samples_span.start);
        sources.design_levels = self.location(levels_span.start);
        let missing: Vec<&str> = [
            ("method", method.is_none() && ok),
            ("samples", samples.is_none() && ok),
            ("ranges", ranges.is_none() && ok),
        ]
        .iter()
        .filter(|(_, m)| *m)
        .map(|(k, _)| *k)
        .collect();
        if !missing.is_empty() {
            self.err(
                v.span(),
                "design",
                format!("a design needs {}", missing.join(", ")),
            );
            return Some(None);
        }
        let (Some(method), Some(samples), Some(ranges)) = (method, samples, ranges) else {
            return Some(None);
        };
        if levels.is_some() && method != DesignMethod::Morris {
            self.warn(
                levels_span.clone(),
                "design.levels",
                format!(
                    "unused: levels is only used by method = \"morris\", not \"{}\"",
                    method.name()
                ),
            );
        }
        let design = Design {
            method,
            samples,
            seed,
            levels: levels.unwrap_or(4),
            ranges,
        };
        let problems = design.check();
        for (field, message) in &problems {
            let span = match *field {
                "samples" => samples_span.clone(),
                "levels" => levels_span.clone(),
                _ => ranges_span.clone(),
            };
            self.err(span, &join("design", field), message.clone());
        }
        Some(problems.is_empty().then_some(design))
    }

    fn design_ranges(
        &mut self,
        v: &Spanned<DeValue<'_>>,
        sources: &mut SourceMap,
    ) -> Option<Vec<DesignRange>> {
        let table = self.table(v, "design.ranges")?;
        let mut out = Vec::new();
        let mut ok = true;
        for (k, val) in entries(table) {
            let name: &str = k.get_ref();
            let key = join("design.ranges", name);
            let spec = match params::spec(name) {
                Some(s) if matches!(s.domain, Domain::GearIndex | Domain::PositiveList) => {
                    self.err(
                        k.span(),
                        &key,
                        format!(
                            "{name} cannot be a design range (design ranges are continuous): \
                             make it a [grid] axis"
                        ),
                    );
                    ok = false;
                    continue;
                }
                Some(s) => s,
                None if name == DURATION => {
                    self.err(
                        k.span(),
                        &key,
                        "duration_s cannot be a design range: make it a [grid] axis".to_string(),
                    );
                    ok = false;
                    continue;
                }
                None => {
                    self.unknown_param(k, "design.ranges", &[], true);
                    ok = false;
                    continue;
                }
            };
            let Some(t) = self.table(val, &key) else {
                ok = false;
                continue;
            };
            let (mut min, mut max, mut scale) = (None, None, Scale::Linear);
            let mut min_span = val.span();
            let mut good = true;
            for (fk, fv) in entries(t) {
                let field: &str = fk.get_ref();
                let field_key = format!("{key}.{field}");
                match field {
                    "min" | "max" => match self.param_value(spec, fv, &field_key) {
                        Some(ParamValue::Number(x)) if field == "min" => {
                            min = Some(x);
                            min_span = fv.span();
                        }
                        Some(ParamValue::Number(x)) => max = Some(x),
                        _ => good = false,
                    },
                    "scale" => match fv.get_ref().as_str() {
                        Some("linear") => scale = Scale::Linear,
                        Some("log") => scale = Scale::Log,
                        other => {
                            let found = self.found(fv);
                            let hint = other
                                .and_then(|s| closest_name(s, SCALES.iter().copied()))
                                .map(|s| format!(" (did you mean \"{s}\"?)"))
                                .unwrap_or_default();
                            self.err(
                                fv.span(),
                                &field_key,
                                format!("expected \"linear\" or \"log\", got {found}{hint}"),
                            );
                            good = false;
                        }
                    },
                    _ => {
                        self.unknown_key(fk, &key, &absent(t, DESIGN_RANGE_KEYS));
                        good = false;
                    }
                }
            }
            if !good {
                ok = false;
                continue;
            }
            let (Some(min), Some(max)) = (min, max) else {
                self.err(
                    val.span(),
                    &key,
                    "a design range needs 'min' and 'max'".to_string(),
                );
                ok = false;
                continue;
            };
            if min >= max {
                let rel = if min == max { "=" } else { ">" };
                self.err(
                    val.span(),
                    &key,
                    format!(
                        "empty range: min {min} {rel} max {max} (a design range needs min < max)"
                    ),
                );
                ok = false;
                continue;
            }
            if scale == Scale::Log && min <= 0.0 {
                self.err(
                    min_span,
                    &format!("{key}.min"),
                    format!("a log range needs min > 0, got {min}"),
                );
                ok = false;
                continue;
            }
            sources.design_ranges.push(self.location(k.span().start));
            out.push(DesignRange {
                name: spec.name.to_string(),
                min,
                max,
                scale,
            });
        }
        if out.is_empty() && ok {
            self.err(
                v.span(),
                "design.ranges",
                "a design needs at least one range".to_string(),
            );
            ok = false;
        }
        ok.then_some(out)
    }

    // -- output -------------------------------------------------------------

    fn output<'t, 'i>(
        &mut self,
        v: &'t Spanned<DeValue<'i>>,
    ) -> (OutputSettings, Option<&'t Spanned<DeValue<'i>>>) {
        let mut out = OutputSettings::default();
        let mut traces = None;
        let Some(table) = self.table(v, "output") else {
            return (out, None);
        };
        for (k, val) in entries(table) {
            let field: &str = k.get_ref();
            let key = join("output", field);
            match field {
                "traces" => traces = Some(val),
                "trace_dt_s" => match number(val.get_ref()) {
                    Some(x) if x.is_finite() && x > 0.0 && x <= MAX_DURATION_S => {
                        out.trace_dt_s = x;
                    }
                    _ => {
                        let found = self.found_number(val);
                        self.err(
                            val.span(),
                            &key,
                            format!("expected a number > 0 and <= {MAX_DURATION_S} s, got {found}"),
                        );
                    }
                },
                "group_by" => {
                    let DeValue::Array(items) = val.get_ref() else {
                        let found = self.found(val);
                        self.err(
                            val.span(),
                            &key,
                            format!("expected an array of parameter names, got {found}"),
                        );
                        continue;
                    };
                    let mut names: Vec<String> = Vec::new();
                    for (i, item) in items.iter().enumerate() {
                        let item_key = format!("{key}[{i}]");
                        let Some(s) = self.string(item, &item_key) else {
                            continue;
                        };
                        let known = PARAM_SPECS.iter().map(|p| p.name).chain([DURATION, "case"]);
                        if params::spec(&s).is_none() && s != DURATION && s != "case" {
                            let hint = closest_name(&s, known)
                                .map(|k| format!(" (did you mean '{k}'?)"))
                                .unwrap_or_default();
                            self.err(
                                item.span(),
                                &item_key,
                                format!(
                                    "expected a parameter name, 'duration_s' or 'case', got \
                                     {s:?}{hint}"
                                ),
                            );
                        } else if names.contains(&s) {
                            self.err(item.span(), &item_key, format!("{s:?} is listed twice"));
                        } else {
                            names.push(s);
                        }
                    }
                    out.group_by = names;
                }
                "chunk_runs" => match integer(val.get_ref()) {
                    Some(n) if n >= 8 && n % 8 == 0 && n as u64 <= MAX_CHUNK_RUNS => {
                        out.chunk_runs = n as u64;
                    }
                    _ => {
                        let found = self.found(val);
                        self.err(
                            val.span(),
                            &key,
                            format!(
                                "expected a multiple of 8 from 8 to {MAX_CHUNK_RUNS} (runs go \
                                 to SIMD batches of up to eight), got {found}"
                            ),
                        );
                    }
                },
                _ => self.unknown_key(k, "output", &absent(table, OUTPUT_KEYS)),
            }
        }
        (out, traces)
    }

    /// `output.traces`, which names cases and run ids of the plan.
    fn traces(&mut self, spec: &mut SweepSpec, raw: Option<&Spanned<DeValue<'_>>>) {
        let Some(v) = raw else {
            return;
        };
        spec.sources.traces = self.location(v.span().start);
        let key = "output.traces";
        let expected = "\"none\", \"all\", or an array of case names and run ids";
        match v.get_ref() {
            DeValue::String(s) if s == "none" => spec.output.traces = TraceSelection::None,
            DeValue::String(s) if s == "all" => spec.output.traces = TraceSelection::All,
            DeValue::Array(items) => {
                let runs = spec.run_count().unwrap_or(u64::MAX);
                let (mut cases, mut run_ids) = (Vec::new(), Vec::new());
                for (i, item) in items.iter().enumerate() {
                    let item_key = format!("{key}[{i}]");
                    match item.get_ref() {
                        DeValue::String(s) => {
                            if spec.case(s).is_some() {
                                if !cases.iter().any(|c: &String| c == s.as_ref()) {
                                    cases.push(s.to_string());
                                }
                            } else {
                                let hint =
                                    closest_name(s, spec.cases.iter().map(|c| c.name.as_str()))
                                        .map(|c| format!(" (did you mean {c:?}?)"))
                                        .unwrap_or_default();
                                self.err(
                                    item.span(),
                                    &item_key,
                                    format!("no case is named {s:?}{hint}"),
                                );
                            }
                        }
                        DeValue::Integer(_) => match integer(item.get_ref()) {
                            Some(id) if id >= 0 && (id as u64) < runs => {
                                if !run_ids.contains(&(id as u64)) {
                                    run_ids.push(id as u64);
                                }
                            }
                            _ => {
                                let found = self.found(item);
                                self.err(
                                    item.span(),
                                    &item_key,
                                    format!(
                                        "expected a run id from 0 to {} (the plan has {runs} \
                                         runs), got {found}",
                                        runs.saturating_sub(1)
                                    ),
                                );
                            }
                        },
                        _ => {
                            let found = self.found(item);
                            self.err(
                                item.span(),
                                &item_key,
                                format!("expected a case name or a run id, got {found}"),
                            );
                        }
                    }
                }
                spec.output.traces = TraceSelection::Some { cases, run_ids };
            }
            _ => {
                let found = self.found(v);
                self.err(v.span(), key, format!("expected {expected}, got {found}"));
            }
        }
    }

    /// Warn about values that no run uses because a varying source sets the
    /// same parameter in every run.
    fn unused_settings(&mut self, spec: &SweepSpec) {
        let varying = |name: &str| -> Option<&'static str> {
            if spec.axes.iter().any(|a| a.name == name) {
                Some("a grid axis")
            } else if spec
                .design
                .as_ref()
                .is_some_and(|d| d.ranges.iter().any(|r| r.name == name))
            {
                Some("a design range")
            } else {
                None
            }
        };
        // Cases that pin the axis use their own value, so the base value
        // is unused all the same.
        let except = |name: &str| {
            if spec.cases.iter().any(|c| c.pins(name)) {
                " (or the case's own value, in the cases that set it)"
            } else {
                ""
            }
        };
        let mut warnings = Vec::new();
        for s in &spec.base_settings {
            if let Some(what) = varying(&s.name) {
                warnings.push(self.located(
                    s.location,
                    &join("base", &s.name),
                    format!(
                        "unused: {} is {what}, which sets it in every run{}",
                        s.name,
                        except(&s.name)
                    ),
                ));
            }
        }
        if spec.sources.duration.line > 0 && varying(DURATION).is_some() {
            warnings.push(self.located(
                spec.sources.duration,
                DURATION,
                format!(
                    "unused: duration_s is a grid axis, which sets it in every run{}",
                    except(DURATION)
                ),
            ));
        }
        self.warnings.extend(warnings);
    }

    fn located(&self, loc: Location, key: &str, message: String) -> InputError {
        InputError {
            path: self.path.to_path_buf(),
            line: loc.line,
            column: loc.column,
            key: key.to_string(),
            message,
        }
    }
}

/// The known keys a table does not have yet: a typo is rather of those.
fn absent<'k>(t: &DeTable<'_>, known: &[&'k str]) -> Vec<&'k str> {
    known
        .iter()
        .copied()
        .filter(|k| !t.iter().any(|(key, _)| key.get_ref() == k))
        .collect()
}

fn join(section: &str, key: &str) -> String {
    if section.is_empty() {
        key.to_string()
    } else {
        format!("{section}.{key}")
    }
}

/// A results-directory-safe name.
fn valid_name(s: &str) -> bool {
    !s.is_empty()
        && s.len() <= 100
        && !s.starts_with(['.', '-'])
        && s.chars()
            .all(|c| c.is_ascii_alphanumeric() || matches!(c, '_' | '-' | '.'))
}

/// `k` intervals from `a` to `b`: value i is `(a·(k−i) + b·i)/k`, which is
/// exact for whole numbers and gives the nearest double of i/10 and the
/// like; the endpoints are exactly `a` and `b`.
pub fn linear_values(a: f64, b: f64, k: usize) -> Vec<f64> {
    if k == 0 {
        return vec![a];
    }
    let kf = k as f64;
    (0..=k)
        .map(|i| match i {
            0 => a,
            i if i == k => b,
            i => (a * (k - i) as f64 + b * i as f64) / kf,
        })
        .collect()
}

/// `k` intervals from `a` to `b` (both > 0) evenly spaced in logarithm:
/// value i is `exp((ln a·(k−i) + ln b·i)/k)` with the deterministic
/// [`design::exp`]/[`design::ln`]; the endpoints are exactly `a` and `b`.
pub fn log_values(a: f64, b: f64, k: usize) -> Vec<f64> {
    if k == 0 {
        return vec![a];
    }
    let (la, lb) = (design::ln(a), design::ln(b));
    let kf = k as f64;
    (0..=k)
        .map(|i| match i {
            0 => a,
            i if i == k => b,
            i => design::exp((la * (k - i) as f64 + lb * i as f64) / kf),
        })
        .collect()
}

fn first_duplicate(values: &AxisValues) -> Option<(usize, usize)> {
    let mut seen = std::collections::HashMap::new();
    for i in 0..values.len() {
        let bits: Vec<u64> = match values {
            AxisValues::Numbers(v) => vec![v[i].to_bits()],
            AxisValues::Lists(v) => v[i].iter().map(|x| x.to_bits()).collect(),
        };
        if let Some(&j) = seen.get(&bits) {
            return Some((j, i));
        }
        seen.insert(bits, i);
    }
    None
}

/// The dotted key of a TOML syntax error where it can be told: the table
/// header above it and, for duplicate keys, the key itself.
fn syntax_key(text: &str, span: &Range<usize>, message: &str) -> String {
    let start = span.start.min(text.len());
    let before = text.get(..start).unwrap_or("");
    let header = before
        .lines()
        .rev()
        .map(str::trim)
        .find(|l| l.starts_with('['))
        .map(|l| {
            l.trim_start_matches('[')
                .split(']')
                .next()
                .unwrap_or("")
                .trim()
                .to_string()
        })
        .unwrap_or_default();
    let key = if message.contains("duplicate key") {
        text.get(span.clone()).unwrap_or("").trim().to_string()
    } else {
        String::new()
    };
    // A duplicated table header is found as its own header: name it once.
    if key.is_empty() || key == header {
        if header.is_empty() {
            // Above any table header: name the key the line sets, if it
            // has one, or else say where the line is.
            let line_start = before.rfind('\n').map_or(0, |i| i + 1);
            let line = text[line_start..].lines().next().unwrap_or("");
            let own = line.split('=').next().unwrap_or("").trim();
            if line.contains('=') && !own.is_empty() {
                own.to_string()
            } else {
                "(top level)".to_string()
            }
        } else {
            header
        }
    } else {
        join(&header, &key)
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;

    /// The hash a plan of `spec` records in its manifests.
    pub(crate) fn plan_hash(spec: &SweepSpec) -> String {
        plan::Plan::new(spec)
            .expect("a valid plan")
            .hash()
            .to_string()
    }

    pub(crate) const FIGURE6: &str = r#"
name = "figure6"
description = "Speed performance in each gear at different engine torques"
duration_s = 30

[base]
road_grade_pct = 0
gear_ratios = [3.0, 1.9, 1.3, 1.0, 0.8]

[grid]
engine_torque_nm = { start = 20, stop = 200, step = 20 }
gear = [1, 2, 3, 4, 5]
clutch_band_rad_s = { start = 0.1, stop = 30, count = 7, scale = "log" }

[[case]]
name = "paper-default"
vehicle_mass_kg = 1400
duration_s = 25

[[case]]
name = "heavy"
vehicle_mass_kg = 2000

[design]
method = "sobol"
samples = 4
seed = 42
[design.ranges]
clutch_friction_nm = { min = 100, max = 300 }
tyre_stiffness_nm_rad = { min = 300, max = 1000, scale = "log" }

[output]
traces = ["heavy", 3]
trace_dt_s = 0.02
group_by = ["gear", "engine_torque_nm", "case"]
chunk_runs = 256
"#;

    pub(crate) fn parse(text: &str) -> Result<SweepSpec, InputErrors> {
        SweepSpec::parse(Path::new("sweeps/test.toml"), text)
    }

    fn err(text: &str) -> InputErrors {
        match parse(text) {
            Ok(_) => panic!("expected an error for:\n{text}"),
            Err(e) => e,
        }
    }

    fn numbers(a: &Axis) -> &[f64] {
        match &a.values {
            AxisValues::Numbers(v) => v,
            AxisValues::Lists(_) => panic!("lists"),
        }
    }

    #[test]
    fn the_example_parses() {
        let s = parse(FIGURE6).unwrap();
        assert_eq!(s.name, "figure6");
        assert_eq!(s.duration_s, 30.0);
        assert_eq!(s.axes.len(), 3);
        assert_eq!(s.axes[0].name, "engine_torque_nm");
        assert_eq!(s.axes[1].name, "gear");
        assert_eq!(s.axes[2].name, "clutch_band_rad_s");
        let torque = numbers(&s.axes[0]);
        assert_eq!(torque.len(), 10);
        assert_eq!(torque[0], 20.0);
        assert_eq!(torque[9], 200.0);
        let band = numbers(&s.axes[2]);
        assert_eq!(band.len(), 7);
        assert_eq!(band[0], 0.1);
        assert_eq!(band[6], 30.0);
        assert!(band.windows(2).all(|w| w[0] < w[1]));
        assert_eq!(s.cases.len(), 2);
        assert_eq!(s.cases[0].duration_s, Some(25.0));
        assert_eq!(s.cases[1].overrides[0].name, "vehicle_mass_kg");
        let d = s.design.as_ref().unwrap();
        assert_eq!(d.method, DesignMethod::Sobol);
        assert_eq!(
            d.parameter_names(),
            ["clutch_friction_nm", "tyre_stiffness_nm_rad"]
        );
        assert_eq!(d.ranges[1].scale, Scale::Log);
        assert_eq!(
            s.output.traces,
            TraceSelection::Some {
                cases: vec!["heavy".into()],
                run_ids: vec![3]
            }
        );
        assert_eq!(s.output.trace_dt_s, 0.02);
        assert_eq!(s.output.chunk_runs, 256);
        assert_eq!(s.output.group_by, ["gear", "engine_torque_nm", "case"]);
        assert_eq!(s.run_count(), Some(2 * 4 * 4 * 10 * 5 * 7));
        assert_eq!(s.file_hash, sha256_hex(FIGURE6.as_bytes()));
        assert_eq!(s.file_hash.len(), 64);
        assert_eq!(plan_hash(&s).len(), 64);
        assert!(s.warnings.is_empty(), "{:?}", s.warnings);
        assert_eq!(s.text, FIGURE6);
    }

    #[test]
    fn a_minimal_file_takes_the_defaults() {
        let s = SweepSpec::parse(Path::new("dir/quick-look.toml"), "").unwrap();
        assert_eq!(s.name, "quick-look");
        assert_eq!(s.duration_s, DEFAULT_DURATION_S);
        assert_eq!(s.base, Params::default());
        assert_eq!(s.cases.len(), 1);
        assert_eq!(s.cases[0].name, IMPLICIT_CASE);
        assert_eq!(s.output, OutputSettings::default());
        assert_eq!(s.run_count(), Some(1));
        // A stem that is no valid name needs an explicit one.
        let e = SweepSpec::parse(Path::new("dir/my sweep.toml"), "").unwrap_err();
        assert!(e.to_string().contains("missing 'name'"), "{e}");
    }

    #[test]
    fn inclusive_ranges_end_exactly_at_stop() {
        let s =
            parse("[grid]\nengine_torque_nm = { start = 10, stop = 200, step = 10 }\n").unwrap();
        let v = numbers(&s.axes[0]);
        assert_eq!(v.len(), 20);
        assert_eq!(v[19], 200.0);
        assert!(
            v.iter()
                .enumerate()
                .all(|(i, &x)| x == 10.0 * (i + 1) as f64)
        );

        let s = parse(
            "[grid]\nclutch_band_rad_s = { start = 0.1, stop = 30, count = 7, scale = \"log\" }\n",
        )
        .unwrap();
        let v = numbers(&s.axes[0]);
        assert_eq!((v.len(), v[0], v[6]), (7, 0.1, 30.0));
        for (i, &x) in v.iter().enumerate() {
            let want = 0.1 * 300f64.powf(i as f64 / 6.0);
            assert!((x - want).abs() <= 1e-12 * want, "{i}: {x} vs {want}");
        }

        // Decimal steps land on the nearest doubles, the last on stop.
        let s = parse("[grid]\nengine_torque_nm = { start = 0, stop = 1, step = 0.1 }\n").unwrap();
        let v = numbers(&s.axes[0]);
        assert_eq!(v.len(), 11);
        assert_eq!(v[3], 0.3);
        assert_eq!(v[7], 0.7);
        assert_eq!(v[10], 1.0);
        // (0.3 - 0.1)/0.1 is 1.9999999999999998: a whole number within 1e-9.
        let s =
            parse("[grid]\nclutch_band_rad_s = { start = 0.1, stop = 0.3, step = 0.1 }\n").unwrap();
        assert_eq!(numbers(&s.axes[0]), [0.1, 0.2, 0.3]);
        let s = parse("[grid]\nengine_torque_nm = { start = 0, stop = 100, count = 5 }\n").unwrap();
        assert_eq!(numbers(&s.axes[0]), [0.0, 25.0, 50.0, 75.0, 100.0]);
        let s = parse("[grid]\nengine_torque_nm = { start = 40, stop = 40, count = 1 }\n").unwrap();
        assert_eq!(numbers(&s.axes[0]), [40.0]);
        let s = parse("[grid]\nengine_torque_nm = { start = 40, stop = 40, step = 5 }\n").unwrap();
        assert_eq!(numbers(&s.axes[0]), [40.0]);
        let s = parse("[grid]\ngear = { start = 1, stop = 5, step = 2 }\n").unwrap();
        assert_eq!(numbers(&s.axes[0]), [1.0, 3.0, 5.0]);
        let s = parse("[grid]\nduration_s = [10, 20.5]\n").unwrap();
        assert_eq!(s.axes[0].name, DURATION);
        let s = parse("[grid]\ngear_ratios = [[3.0, 2], [4]]\ngear = [1]\n").unwrap();
        assert_eq!(
            s.axes[0].values,
            AxisValues::Lists(vec![vec![3.0, 2.0], vec![4.0]])
        );
    }

    #[test]
    fn bad_steps_say_what_would_divide() {
        let e = err("[grid]\nengine_torque_nm = { start = 0, stop = 1, step = 0.3 }\n");
        let msg = e.to_string();
        assert!(msg.contains("step does not divide the range"), "{msg}");
        assert!(msg.contains("0.3333333333333333 (count = 4)"), "{msg}");
        assert!(msg.contains("0.25 (count = 5)"), "{msg}");
        assert!(
            msg.contains("stop = 0.8999999999999999") || msg.contains("stop = 0.9"),
            "{msg}"
        );
        assert_eq!(e.0[0].key, "grid.engine_torque_nm.step");
        assert_eq!((e.0[0].line, e.0[0].column), (2, 50));
    }

    #[test]
    fn errors_locate_the_value() {
        let text = "name = \"x\"\n\n[base]\nvehicle_mass_kg = -1400\nwheel_radius_m = 0\n";
        let e = err(text);
        assert_eq!(e.0.len(), 2, "{e}");
        assert_eq!((e.0[0].line, e.0[0].column), (4, 19));
        assert_eq!(e.0[0].key, "base.vehicle_mass_kg");
        assert_eq!(e.0[0].message, "expected a number > 0 kg, got -1400");
        assert_eq!(
            e.0[0].to_string(),
            "sweeps/test.toml:4:19: base.vehicle_mass_kg: expected a number > 0 kg, got -1400"
        );
        assert_eq!(e.0[1].key, "base.wheel_radius_m");
        // Columns count characters, not bytes.
        let e = err("description = \"ü\"; [base]\n");
        assert!(e.0[0].line == 1);
        let e = err("description = \"ü\"\n[base]\ngear = 0\n");
        assert_eq!((e.0[0].line, e.0[0].column), (3, 8));
    }

    #[test]
    fn wrong_types_are_errors() {
        for (text, key, needle) in [
            (
                "[base]\nvehicle_mass_kg = \"heavy\"\n",
                "base.vehicle_mass_kg",
                "got the string \"heavy\"",
            ),
            ("[base]\ngear = 2.0\n", "base.gear", "got 2.0 (a float)"),
            ("[base]\ngear = 13\n", "base.gear", "at most 12"),
            (
                "[base]\ngear_ratios = 3.0\n",
                "base.gear_ratios",
                "expected an array",
            ),
            (
                "[base]\ngear_ratios = [3.0, \"x\"]\n",
                "base.gear_ratios[1]",
                "gear ratio",
            ),
            (
                "[base]\ngear_ratios = []\n",
                "base.gear_ratios",
                "an array of 0 numbers",
            ),
            (
                "[base]\nvehicle_mass_kg = true\n",
                "base.vehicle_mass_kg",
                "the boolean true",
            ),
            (
                "[base]\nvehicle_mass_kg = nan\n",
                "base.vehicle_mass_kg",
                "got nan",
            ),
            (
                "[base]\nvehicle_mass_kg = inf\n",
                "base.vehicle_mass_kg",
                "got inf",
            ),
            (
                "[base]\nvehicle_mass_kg = [1]\n",
                "base.vehicle_mass_kg",
                "an array",
            ),
            ("base = 3\n", "base", "expected a table"),
            ("name = 3\n", "name", "expected a string"),
            (
                "duration_s = \"long\"\n",
                "duration_s",
                "> 0 and <= 100000 s",
            ),
            ("[grid]\ngear = [1, 2.5]\n", "grid.gear[1]", "an integer"),
            (
                "[grid]\nengine_torque_nm = [20, \"x\"]\n",
                "grid.engine_torque_nm[1]",
                "N·m",
            ),
            (
                "[grid]\ngear = { start = 1, stop = 3, step = 1.5 }\n",
                "grid.gear.step",
                "an integer > 0",
            ),
            (
                "[grid]\ngear = { start = 1, stop = 5, count = 3 }\n",
                "grid.gear.count",
                "whole steps",
            ),
            (
                "[grid]\nengine_torque_nm = { start = 1, stop = 5, count = 2.0 }\n",
                "grid.engine_torque_nm.count",
                "integer",
            ),
            (
                "[grid]\nengine_torque_nm = { start = 1, stop = 5, step = -1 }\n",
                "grid.engine_torque_nm.step",
                "> 0",
            ),
            (
                "[grid]\nengine_torque_nm = { start = 1, stop = 5, count = 3, scale = \"logg\" }\n",
                "grid.engine_torque_nm.scale",
                "did you mean \"log\"",
            ),
            (
                "[grid]\nengine_torque_nm = { start = 1, stop = 5, step = 1, scale = \"log\" }\n",
                "grid.engine_torque_nm.scale",
                "takes 'count'",
            ),
            (
                "[grid]\nengine_torque_nm = { start = 1, step = 1 }\n",
                "grid.engine_torque_nm",
                "needs 'stop'",
            ),
            (
                "[grid]\nengine_torque_nm = { start = 1, stop = 2 }\n",
                "grid.engine_torque_nm",
                "'step' or 'count'",
            ),
            (
                "[grid]\ngear_ratios = { start = 1, stop = 2, step = 1 }\n",
                "grid.gear_ratios",
                "list of lists",
            ),
            (
                "[grid]\nengine_torque_nm = { start = 1, stop = 1e300, count = 2000000 }\n",
                "grid.engine_torque_nm.count",
                "1000000",
            ),
            (
                "[grid]\nengine_torque_nm = { start = 0, stop = 1e300, step = 1 }\n",
                "grid.engine_torque_nm.step",
                "more than",
            ),
            (
                "[grid]\nengine_torque_nm = { start = 1, stop = 1.0000000000000002, count = 5 }\n",
                "grid.engine_torque_nm",
                "too fine",
            ),
            ("case = 3\n", "case", "[[case]]"),
            ("[case]\nname = \"a\"\n", "case", "[[case]]"),
            ("[[case]]\nname = \"\"\n", "case[0].name", "case name"),
            (
                "[[case]]\nname = \"a\"\nduration_s = 0\n",
                "case[0].duration_s",
                "> 0",
            ),
            (
                "[design]\nmethod = \"lhs\"\nsamples = 0\n[design.ranges]\nclutch_friction_nm = { min = 1, max = 2 }\n",
                "design.samples",
                "from 1",
            ),
            (
                "[design]\nmethod = \"lhs\"\nsamples = 4\nseed = -1\n[design.ranges]\nclutch_friction_nm = { min = 1, max = 2 }\n",
                "design.seed",
                ">= 0",
            ),
            (
                "[design]\nmethod = \"lhs\"\nsamples = 4\n",
                "design",
                "a design needs ranges",
            ),
            (
                "[design]\nsamples = 4\n[design.ranges]\nclutch_friction_nm = { min = 1, max = 2 }\n",
                "design",
                "needs method",
            ),
            (
                "[design]\nmethod = \"lhs\"\nsamples = 4\n[design.ranges]\n",
                "design.ranges",
                "at least one range",
            ),
            (
                "[design]\nmethod = \"lhs\"\nsamples = 4\n[design.ranges]\nclutch_friction_nm = { min = 1 }\n",
                "design.ranges.clutch_friction_nm",
                "'min' and 'max'",
            ),
            (
                "[design]\nmethod = \"lhs\"\nsamples = 4\n[design.ranges]\nclutch_friction_nm = { min = -1, max = 2 }\n",
                "design.ranges.clutch_friction_nm.min",
                "> 0 N·m",
            ),
            (
                "[design]\nmethod = \"lhs\"\nsamples = 4\n[design.ranges]\nclutch_friction_nm = { min = 3, max = 2 }\n",
                "design.ranges.clutch_friction_nm",
                "min 3 > max 2",
            ),
            (
                "[design]\nmethod = \"lhs\"\nsamples = 4\n[design.ranges]\nengine_torque_nm = { min = 0, max = 2, scale = \"log\" }\n",
                "design.ranges.engine_torque_nm.min",
                "log range needs min > 0",
            ),
            (
                "[design]\nmethod = \"lhs\"\nsamples = 4\n[design.ranges]\nduration_s = { min = 1, max = 2 }\n",
                "design.ranges.duration_s",
                "grid",
            ),
            (
                "[design]\nmethod = \"lhs\"\nsamples = 4\n[design.ranges]\nclutch_friction = { min = 1, max = 2 }\n",
                "design.ranges.clutch_friction",
                "did you mean 'clutch_friction_nm'",
            ),
            ("[output]\ntrace_dt_s = 0\n", "output.trace_dt_s", "> 0"),
            (
                "[output]\ngroup_by = \"gear\"\n",
                "output.group_by",
                "an array",
            ),
            (
                "[output]\ngroup_by = [\"gera\"]\n",
                "output.group_by[0]",
                "did you mean 'gear'",
            ),
            (
                "[output]\ngroup_by = [\"gear\", \"gear\"]\n",
                "output.group_by[1]",
                "twice",
            ),
            (
                "[output]\ntraces = \"some\"\n",
                "output.traces",
                "\"none\", \"all\"",
            ),
            (
                "[output]\ntraces = [true]\n",
                "output.traces[0]",
                "a case name or a run id",
            ),
            (
                "[output]\ntraces = [1]\n",
                "output.traces[0]",
                "from 0 to 0",
            ),
        ] {
            let e = err(text);
            assert!(
                e.0.iter()
                    .any(|x| x.key == key && x.to_string().contains(needle)),
                "{text}\n--> {e}\n(wanted key {key} and {needle:?})"
            );
        }
    }

    #[test]
    fn unknown_keys_everywhere_get_a_suggestion() {
        for (text, key, suggestion) in [
            ("nme = \"x\"\n", "nme", "'name'"),
            ("[bsae]\n", "bsae", "'base'"),
            (
                "[base]\nengine_torqe_nm = 3\n",
                "base.engine_torqe_nm",
                "'engine_torque_nm'",
            ),
            (
                "[grid]\nengine_torqe_nm = [3]\n",
                "grid.engine_torqe_nm",
                "'engine_torque_nm'",
            ),
            ("[grid]\nduration = [3]\n", "grid.duration", "'duration_s'"),
            (
                "[grid]\nengine_torque_nm = { strat = 1, stop = 2, step = 1 }\n",
                "grid.engine_torque_nm.strat",
                "'start'",
            ),
            (
                "[[case]]\nname = \"a\"\nnmae = 3\n",
                "case[0].nmae",
                "'name'",
            ),
            ("[design]\nmethd = \"lhs\"\n", "design.methd", "'method'"),
            (
                "[design]\nmethod = \"lhs\"\nsamples = 4\n[design.ranges]\nclutch_friction_nm = { mn = 1, max = 2 }\n",
                "design.ranges.clutch_friction_nm.mn",
                "'min'",
            ),
            (
                "[output]\nchunk_run = 8\n",
                "output.chunk_run",
                "'chunk_runs'",
            ),
        ] {
            let e = err(text);
            let msg = e.to_string();
            assert!(
                e.0.iter().any(|x| x.key == key)
                    && msg.contains(&format!("did you mean {suggestion}")),
                "{text}\n--> {msg}"
            );
        }
        // Keys in the wrong table say where they belong.
        for (text, key, needle) in [
            ("[grid]\nname = \"x\"\n", "grid.name", "top level"),
            ("[base]\nduration_s = 3\n", "base.duration_s", "top level"),
            ("[base]\nsamples = 3\n", "base.samples", "[design]"),
            ("traces = \"all\"\n", "traces", "[output]"),
            ("engine_torque_nm = 3\n", "engine_torque_nm", "[base]"),
            ("[output]\nseed = 3\n", "output.seed", "[design]"),
        ] {
            let e = err(text);
            assert!(
                e.0.iter()
                    .any(|x| x.key == key && x.message.contains(needle)),
                "{text}\n--> {e}"
            );
        }
    }

    #[test]
    fn syntax_errors_have_a_position() {
        let e = err("name = \"x\"\n[base]\nvehicle_mass_kg =\n");
        assert_eq!(e.0.len(), 1);
        assert_eq!(e.0[0].line, 3);
        assert!(e.0[0].message.starts_with("TOML syntax"), "{e}");
        assert_eq!(e.0[0].key, "base");
        let e = err("[grid]\ngear = [1]\ngear = [2]\n");
        assert_eq!((e.0[0].line, e.0[0].key.as_str()), (3, "grid.gear"));
        assert!(e.to_string().contains("duplicate key"), "{e}");
    }

    #[test]
    fn all_errors_are_collected() {
        let e = err(
            "nme = 1\n[base]\nvehicle_mass_kg = -1\ngear = 1.5\n[grid]\nengine_torque_nm = { start = 2, stop = 1, step = 1 }\n[output]\nchunk_runs = 7\n",
        );
        let keys: Vec<&str> = e.0.iter().map(|x| x.key.as_str()).collect();
        assert_eq!(
            keys,
            [
                "nme",
                "base.vehicle_mass_kg",
                "base.gear",
                "grid.engine_torque_nm",
                "output.chunk_runs"
            ],
            "{e}"
        );
        assert_eq!(e.to_string().matches("\nerror: ").count(), 4);
    }

    #[test]
    fn unused_base_values_are_warnings() {
        let s = parse("duration_s = 10\n[base]\nengine_torque_nm = 50\n[grid]\nengine_torque_nm = [1, 2]\nduration_s = [5]\n").unwrap();
        assert_eq!(s.warnings.len(), 2, "{:?}", s.warnings);
        assert_eq!(s.warnings[0].key, "base.engine_torque_nm");
        assert!(s.warnings[0].message.contains("unused"));
        assert_eq!(s.warnings[1].key, DURATION);
        let s = parse("[design]\nmethod = \"lhs\"\nsamples = 2\nlevels = 6\n[design.ranges]\nclutch_friction_nm = { min = 1, max = 2 }\n").unwrap();
        assert_eq!(s.warnings[0].key, "design.levels");
        assert_eq!(s.warnings[0].line, 4);
        let s = parse("[grid]\ngear = [1, 2, 1]\n").unwrap();
        assert_eq!(s.warnings[0].key, "grid.gear[2]");
        // A base value is unused also when some cases pin the axis; the
        // pin itself draws no warning.
        let s = parse("duration_s = 10\n[base]\nengine_torque_nm = 50\n[grid]\nengine_torque_nm = [1, 2]\nduration_s = [5]\n[[case]]\nname = \"a\"\nengine_torque_nm = 40\nduration_s = 3\n[[case]]\nname = \"b\"\n").unwrap();
        assert_eq!(s.warnings.len(), 2, "{:?}", s.warnings);
        assert!(
            s.warnings[0].message.contains("cases that set it"),
            "{:?}",
            s.warnings
        );
        assert!(
            s.warnings[1].message.contains("cases that set it"),
            "{:?}",
            s.warnings
        );
        let s = parse(
            "[grid]\nengine_torque_nm = [1, 2]\n[[case]]\nname = \"a\"\nengine_torque_nm = 40\n",
        )
        .unwrap();
        assert!(s.warnings.is_empty(), "{:?}", s.warnings);
    }

    #[test]
    fn traces_select_cases_and_runs() {
        let s = parse("[grid]\ngear = [1, 2]\n[output]\ntraces = \"all\"\n").unwrap();
        assert!(s.output.traces.selects("base", 1));
        let s = parse("[grid]\ngear = [1, 2]\n[output]\ntraces = [\"base\", 1, 1]\n").unwrap();
        assert_eq!(
            s.output.traces,
            TraceSelection::Some {
                cases: vec!["base".into()],
                run_ids: vec![1]
            }
        );
        let s = parse("[grid]\ngear = [1, 2]\n").unwrap();
        assert!(!s.output.traces.selects("base", 0));
        let e = err("[[case]]\nname = \"uphill\"\n[output]\ntraces = [\"uphil\"]\n");
        assert!(e.to_string().contains("did you mean \"uphill\""), "{e}");
    }

    #[test]
    fn plan_hash_covers_the_runs_only() {
        let a = parse(FIGURE6).unwrap();
        // Description, output settings, comments and key order do not matter.
        let text = FIGURE6
            .replace(
                "description = \"Speed performance in each gear at different engine torques\"",
                "description = \"other\" # comment",
            )
            .replace("trace_dt_s = 0.02", "trace_dt_s = 0.05")
            .replace(
                "road_grade_pct = 0\ngear_ratios = [3.0, 1.9, 1.3, 1.0, 0.8]",
                "gear_ratios = [3, 1.9, 1.3, 1, 0.8]\nroad_grade_pct = 0.0",
            )
            .replace("name = \"figure6\"", "name = \"figure6b\"");
        let b = parse(&text).unwrap();
        assert_ne!(a.file_hash, b.file_hash);
        assert_eq!(plan_hash(&a), plan_hash(&b));
        // Writing a default value, or a base value a grid axis replaces,
        // plans the same runs.
        let c = parse(&FIGURE6.replace(
            "road_grade_pct = 0\n",
            "road_grade_pct = 0\ngravity_m_s2 = 9.81\nengine_torque_nm = 77\n",
        ))
        .unwrap();
        assert_eq!(plan_hash(&a), plan_hash(&c));
        // The same grid written as a list.
        let d = parse(&FIGURE6.replace(
            "{ start = 20, stop = 200, step = 20 }",
            "[20, 40, 60, 80, 100, 120, 140, 160, 180, 200]",
        ))
        .unwrap();
        assert_eq!(plan_hash(&a), plan_hash(&d));
        // Any change to the runs changes it.
        for (from, to) in [
            ("stop = 200, step = 20", "stop = 180, step = 20"),
            ("gear = [1, 2, 3, 4, 5]", "gear = [1, 2, 3, 5, 4]"),
            ("seed = 42", "seed = 43"),
            ("samples = 4", "samples = 8"),
            ("vehicle_mass_kg = 2000", "vehicle_mass_kg = 2001"),
            ("duration_s = 25", "duration_s = 26"),
            ("name = \"heavy\"", "name = \"heavier\""),
            // A case that pins an axis, or pins it to another value.
            ("vehicle_mass_kg = 2000", "vehicle_mass_kg = 2000\ngear = 3"),
            ("duration_s = 25", "duration_s = 25\nengine_torque_nm = 40"),
            ("max = 300 }", "max = 300, scale = \"log\" }"),
            ("road_grade_pct = 0\n", "road_grade_pct = 1e-12\n"),
        ] {
            assert!(FIGURE6.contains(from), "{from}");
            let text = FIGURE6
                .replace(from, to)
                .replace("traces = [\"heavy\", 3]", "traces = [3]");
            let e = parse(&text).unwrap();
            assert_ne!(plan_hash(&a), plan_hash(&e), "{from} -> {to}");
        }
    }

    #[test]
    fn every_fixture_names_file_line_and_key() {
        let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/sweeps");
        // (file, key, part of the message)
        let expected: &[(&str, &str, &str)] = &[
            (
                "backwards_range.toml",
                "grid.engine_torque_nm",
                "empty range: start 200 > stop 20",
            ),
            ("bad_chunk_runs.toml", "output.chunk_runs", "multiple of 8"),
            ("bad_name.toml", "name", "results directory"),
            (
                "bad_step.toml",
                "grid.clutch_band_rad_s.step",
                "step does not divide the range",
            ),
            (
                "bad_trace_run_id.toml",
                "output.traces[1]",
                "the plan has 3 runs",
            ),
            (
                "case_sets_design_range.toml",
                "case[0].clutch_friction_nm",
                "which is a design range (line 11): a case cannot pin a design parameter, as \
                 that would break the one-sample-per-stratum structure of the lhs design",
            ),
            ("count_one.toml", "grid.engine_torque_nm.count", "count = 1"),
            (
                "duplicate_axis.toml",
                "design.ranges.clutch_band_rad_s",
                "duplicate axis",
            ),
            (
                "duplicate_case_name.toml",
                "case[1].name",
                "already used by case[0]",
            ),
            ("duplicate_key.toml", "grid.gear", "duplicate key"),
            ("empty_axis.toml", "grid.gear", "empty axis"),
            (
                "empty_range.toml",
                "design.ranges.clutch_friction_nm",
                "empty range: min 100 = max 100",
            ),
            (
                "flat_gear_ratios_axis.toml",
                "grid.gear_ratios",
                "list of lists",
            ),
            ("float_gear.toml", "base.gear", "got 2.0 (a float)"),
            (
                "gear_out_of_range.toml",
                "grid.gear[5]",
                "gear 6 does not exist",
            ),
            (
                "gear_ratio_in_design.toml",
                "design.ranges.gear",
                "cannot be a design range",
            ),
            (
                "grade_out_of_range.toml",
                "grid.road_grade_pct[2]",
                "from -100 to 100 %, got 150",
            ),
            (
                "log_nonpositive.toml",
                "grid.engine_torque_nm.start",
                "log range needs start > 0",
            ),
            ("missing_case_name.toml", "case[0]", "needs a 'name'"),
            (
                "negative_duration.toml",
                "duration_s",
                "expected a number > 0 and <= 100000 s, got -5",
            ),
            (
                "negative_mass.toml",
                "base.vehicle_mass_kg",
                "expected a number > 0 kg, got -1400",
            ),
            ("odd_morris_levels.toml", "design.levels", "even"),
            ("scalar_axis.toml", "grid.gear", "put it in [base]"),
            (
                "setting_in_grid.toml",
                "grid.name",
                "'name' does not belong in [grid]",
            ),
            (
                "sobol_not_power_of_two.toml",
                "design.samples",
                "power of two",
            ),
            (
                "step_and_count.toml",
                "grid.engine_torque_nm.count",
                "not both",
            ),
            ("syntax_error.toml", "base", "TOML syntax"),
            ("too_many_runs.toml", "grid", "more than the limit"),
            (
                "top_level_parameter.toml",
                "engine_torque_nm",
                "is a parameter",
            ),
            (
                "typo_in_case.toml",
                "case[1].clutch_frcition_nm",
                "did you mean 'clutch_friction_nm'",
            ),
            (
                "unknown_key.toml",
                "base.engine_torqe_nm",
                "unknown key 'engine_torqe_nm' (did you mean 'engine_torque_nm'?)",
            ),
            (
                "unknown_method.toml",
                "design.method",
                "did you mean \"sobol\"",
            ),
            (
                "unknown_output_key.toml",
                "output.trace",
                "did you mean 'traces'",
            ),
            (
                "unknown_range_key.toml",
                "grid.engine_torque_nm.stpe",
                "did you mean 'step'",
            ),
            (
                "unknown_trace_case.toml",
                "output.traces[0]",
                "did you mean \"paper-default\"",
            ),
            (
                "wrong_type.toml",
                "base.vehicle_mass_kg",
                "got the string \"heavy\"",
            ),
        ];
        let mut files: Vec<String> = std::fs::read_dir(&dir)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .filter(|n| n.ends_with(".toml"))
            .collect();
        files.sort();
        let listed: Vec<&str> = expected.iter().map(|e| e.0).collect();
        assert_eq!(files, listed, "every fixture has an expectation");
        for &(file, key, needle) in expected {
            let path = dir.join(file);
            let e = SweepSpec::load(&path).expect_err(file);
            assert_eq!(e.0.len(), 1, "{file} has one problem: {e}");
            let x = &e.0[0];
            let shown = x.to_string();
            assert!(x.line > 0 && x.column > 0, "{file}: {shown}");
            assert!(shown.contains(file), "{shown}");
            assert!(
                shown.contains(&format!(":{}:{}: ", x.line, x.column)),
                "{shown}"
            );
            assert_eq!(x.key, key, "{file}: {shown}");
            assert!(shown.contains(key), "{shown}");
            assert!(
                x.message.contains(needle),
                "{file}: {shown}\n(wanted {needle:?})"
            );
        }
    }

    #[test]
    fn load_reports_unreadable_files() {
        let e = SweepSpec::load(Path::new("/nonexistent/x.toml")).unwrap_err();
        assert!(
            e.to_string()
                .starts_with("/nonexistent/x.toml: cannot read"),
            "{e}"
        );
    }

    /// Parse every mutation of a good file; nothing may panic, and whatever
    /// parses must plan.
    #[test]
    fn mutated_files_never_panic() {
        let check = |text: &str| {
            if let Ok(spec) = parse(text) {
                let plan = super::super::Plan::new(&spec).expect("a parsed spec plans");
                let n = plan.len();
                for id in [0, n / 2, n - 1] {
                    let run = plan.run(id);
                    assert!(run.spec.params.validate().is_ok(), "{text}");
                }
            }
        };
        // With a case that pins two axes, so that cases differ in size.
        let text = FIGURE6.replace("samples = 4", "samples = 2").replace(
            "vehicle_mass_kg = 2000",
            "vehicle_mass_kg = 2000\ngear = 3\nclutch_band_rad_s = 2",
        );
        for cut in 0..=text.len() {
            if text.is_char_boundary(cut) {
                check(&text[..cut]);
            }
        }
        // Replace each value with others of every kind.
        let replacements = [
            "\"x\"",
            "-1",
            "0",
            "1e308",
            "-1e308",
            "nan",
            "inf",
            "[]",
            "[[1]]",
            "{}",
            "{ start = 1 }",
            "true",
            "1979-05-27",
            "2.5",
            "13",
            "-0.0",
            "[1, \"a\"]",
            "{ min = 1, max = 0 }",
            "9223372036854775807",
            "0x10",
        ];
        let lines: Vec<&str> = text.lines().collect();
        for (i, line) in lines.iter().enumerate() {
            let Some(eq) = line.find(" = ") else { continue };
            for r in replacements {
                let mut out = lines.clone();
                let new = format!("{}{r}", &line[..eq + 3]);
                out[i] = &new;
                check(&out.join("\n"));
            }
            // And drop the line.
            let mut out = lines.clone();
            out.remove(i);
            check(&out.join("\n"));
        }
        // Bytes replaced one at a time by a few troublesome characters.
        let bytes = text.as_bytes();
        for i in (0..bytes.len()).step_by(3) {
            for b in [b'"', b'[', b'=', b'\n', b'.', b'-', b'9'] {
                let mut v = bytes.to_vec();
                v[i] = b;
                if let Ok(s) = String::from_utf8(v) {
                    check(&s);
                }
            }
        }
    }
}
