//! The paper's figures, drawn with plotters as PNG or SVG.
//!
//! * `speed-performance` (Fig. 6): vehicle speed against time, one curve per
//!   engine torque, a panel per gear (from the traces); and the speed limit
//!   against torque, one line per gear (from the runs table).
//! * `time-response` (Fig. 4): clutch deflection, axle deflection and engine
//!   speed against time, for one run.
//! * `frequency-response` (Fig. 5): gain and phase of clutch deflection,
//!   axle deflection and vehicle speed per N·m of engine torque, log
//!   frequency axis, the main (shuffle) mode marked.
//! * `oscillation-map`: a heat map of an oscillation figure over two swept
//!   parameters, each cell the mean over the runs in it.
//!
//! Text is drawn with the DejaVu Sans font embedded in the binary
//! (`assets/`), so a machine without fonts or a display draws the same
//! PNG; SVG files carry the text as `<text>` elements in "sans-serif".

use std::path::{Path, PathBuf};
use std::sync::Once;

use plotters::coord::Shift;
use plotters::prelude::*;

use super::{ReportError, Results};
use crate::metrics::{FIGURE_COLUMNS, FIGURE_UNITS};
use crate::model::Driveline;
use crate::model::linear::{FRF_MAX_HZ, FRF_MIN_HZ, LinearModel};
use crate::output::OutputError;
use crate::output::parquet::log_frequencies;
use crate::output::read::{FileKind, Table, file_kind, read_table, read_traces, traced_run_ids};
use crate::params::Params;

/// The embedded font: DejaVu Sans (Bitstream Vera licence, see
/// `assets/DejaVuSans-LICENSE.txt`).
static FONT: &[u8] = include_bytes!("../../assets/DejaVuSans.ttf");
/// The font family every text uses.
const FAMILY: &str = "sans-serif";
/// Frequencies of a drawn frequency response.
pub const FRF_POINTS: usize = 600;
/// The most torque curves in one speed-performance panel.
pub const MAX_CURVES: usize = 24;
/// The time window of `time-response` without --t-max-s, s.
pub const RESPONSE_WINDOW_S: f64 = 5.0;
/// Distinct values of a map axis above which it is binned.
pub const MAX_MAP_LEVELS: usize = 40;
/// Bins of a binned map axis.
pub const MAP_BINS: usize = 16;

/// A figure drawn by `drivesweep plot`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum FigureName {
    /// Speed against time per torque and gear; speed limit against torque.
    SpeedPerformance,
    /// Deflections and engine speed against time for one run.
    TimeResponse,
    /// Gain and phase of the linearised model.
    FrequencyResponse,
    /// Heat map of an oscillation figure over two parameters.
    OscillationMap,
}

impl FigureName {
    /// Every figure, in the order they are drawn.
    pub const ALL: [FigureName; 4] = [
        FigureName::SpeedPerformance,
        FigureName::TimeResponse,
        FigureName::FrequencyResponse,
        FigureName::OscillationMap,
    ];

    /// The name on the command line and of the file.
    pub fn name(self) -> &'static str {
        match self {
            FigureName::SpeedPerformance => "speed-performance",
            FigureName::TimeResponse => "time-response",
            FigureName::FrequencyResponse => "frequency-response",
            FigureName::OscillationMap => "oscillation-map",
        }
    }

    /// A caption for reports.
    pub fn caption(self) -> &'static str {
        match self {
            FigureName::SpeedPerformance => {
                "Speed performance: vehicle speed against time per engine torque, and the \
                 speed limit against torque per gear (the paper's Fig. 6)"
            }
            FigureName::TimeResponse => {
                "Time response of one run: clutch deflection, axle deflection, engine speed \
                 (the paper's Fig. 4)"
            }
            FigureName::FrequencyResponse => {
                "Frequency response of the linearised model per N·m of engine torque, main \
                 mode marked (the paper's Fig. 5)"
            }
            FigureName::OscillationMap => "Oscillation map over two swept parameters",
        }
    }
}

/// An image format.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ImageFormat {
    /// PNG (bitmap).
    Png,
    /// SVG (vector).
    Svg,
}

impl ImageFormat {
    /// The file extension.
    pub fn extension(self) -> &'static str {
        match self {
            ImageFormat::Png => "png",
            ImageFormat::Svg => "svg",
        }
    }
}

/// What to draw and how.
#[derive(Clone, Debug)]
pub struct PlotOptions {
    /// Where the image files go.
    pub out_dir: PathBuf,
    /// Image format.
    pub format: ImageFormat,
    /// Figures to draw; empty: every figure the input allows.
    pub figures: Vec<FigureName>,
    /// The run of `time-response` and `frequency-response`.
    pub run_id: Option<u64>,
    /// Or the first run of this case.
    pub case: Option<String>,
    /// Oscillation map: the parameter on the x axis.
    pub map_x: Option<String>,
    /// Oscillation map: the parameter on the y axis.
    pub map_y: Option<String>,
    /// Oscillation map: the figure shown.
    pub map_figure: Option<String>,
    /// Time axis end of the time figures, s (default: [`RESPONSE_WINDOW_S`]
    /// for `time-response`, the whole run for a trace's speed).
    pub t_max_s: Option<f64>,
}

impl PlotOptions {
    /// Every figure the input allows, as PNG, into `out_dir`.
    pub fn new(out_dir: PathBuf) -> Self {
        PlotOptions {
            out_dir,
            format: ImageFormat::Png,
            figures: Vec::new(),
            run_id: None,
            case: None,
            map_x: None,
            map_y: None,
            map_figure: None,
            t_max_s: None,
        }
    }
}

/// What `plot` wrote, and what it could not draw.
#[derive(Clone, Debug, Default)]
pub struct PlotOutcome {
    /// The files written, with their figure.
    pub written: Vec<(FigureName, PathBuf)>,
    /// Figures that could not be drawn from this input, and why (only when
    /// no figure was asked for by name: a named one is an error).
    pub skipped: Vec<(FigureName, String)>,
}

/// The input of `drivesweep plot`: a results folder, a trace file or an
/// FRF file.
pub enum Source {
    /// A results folder.
    Results(Box<Results>),
    /// One run's trace (`drivesweep simulate --trace`).
    Trace(PathBuf, Table),
    /// A frequency-response table (`drivesweep frf`).
    Frf(PathBuf, Table),
}

impl Source {
    /// Open a results folder or a Parquet file, telling which it is.
    pub fn open(path: &Path) -> Result<Source, ReportError> {
        if path.is_dir() {
            return Ok(Source::Results(Box::new(Results::load(path)?)));
        }
        if !path.is_file() {
            return Err(ReportError::invalid(format!(
                "{}: no such file or folder",
                path.display()
            )));
        }
        match file_kind(path)? {
            FileKind::Trace => Ok(Source::Trace(path.to_path_buf(), read_table(path, None)?)),
            FileKind::Frf => Ok(Source::Frf(path.to_path_buf(), read_table(path, None)?)),
            FileKind::Other => Err(ReportError::invalid(format!(
                "{}: neither a results folder, a trace (`drivesweep simulate --trace`) nor a \
                 frequency response (`drivesweep frf`)",
                path.display()
            ))),
        }
    }
}

/// Draw the figures asked for from `input` (a results folder or a file).
pub fn plot(input: &Path, options: &PlotOptions) -> Result<PlotOutcome, ReportError> {
    let source = Source::open(input)?;
    plot_source(&source, options)
}

/// Draw the figures asked for from an opened source.
pub fn plot_source(source: &Source, options: &PlotOptions) -> Result<PlotOutcome, ReportError> {
    draw_each(options, |figure| build(source, figure, options))
}

/// Draw the figures asked for from a loaded results folder.
pub fn plot_results(results: &Results, options: &PlotOptions) -> Result<PlotOutcome, ReportError> {
    draw_each(options, |figure| {
        build_from_results(results, figure, options)
    })
}

fn draw_each(
    options: &PlotOptions,
    build: impl Fn(FigureName) -> Result<Chart, ReportError>,
) -> Result<PlotOutcome, ReportError> {
    if let Some(t) = options.t_max_s.filter(|t| !(t.is_finite() && *t > 0.0)) {
        return Err(ReportError::invalid(format!(
            "--t-max-s: expected a time > 0 s, got {t}"
        )));
    }
    let named = !options.figures.is_empty();
    let figures: &[FigureName] = if named {
        &options.figures
    } else {
        &FigureName::ALL
    };
    std::fs::create_dir_all(&options.out_dir).map_err(|e| OutputError::io(&options.out_dir, e))?;
    let mut outcome = PlotOutcome::default();
    for &figure in figures {
        match build(figure) {
            Ok(chart) => {
                let path = options.out_dir.join(format!(
                    "{}.{}",
                    figure.name(),
                    options.format.extension()
                ));
                render(&chart, &path, options.format)?;
                outcome.written.push((figure, path));
            }
            Err(e) if !named => outcome.skipped.push((figure, e.to_string())),
            Err(e) => return Err(e),
        }
    }
    Ok(outcome)
}

// ---------------------------------------------------------------------------
// What a figure shows, independent of the backend

/// One curve.
#[derive(Clone, Debug)]
struct Series {
    label: Option<String>,
    color: RGBColor,
    points: Vec<(f64, f64)>,
    /// Dots rather than a line (scattered design points).
    scatter: bool,
}

/// A vertical line with a label (the main mode).
#[derive(Clone, Debug)]
struct Marker {
    x: f64,
    label: String,
}

/// One chart of line series.
#[derive(Clone, Debug)]
struct Panel {
    title: String,
    x_label: String,
    y_label: String,
    x_log: bool,
    y_log: bool,
    series: Vec<Series>,
    markers: Vec<Marker>,
    legend: Option<SeriesLabelPosition>,
    x_range: Option<(f64, f64)>,
}

/// A heat map.
#[derive(Clone, Debug)]
struct HeatMap {
    x_label: String,
    y_label: String,
    z_label: String,
    x_log: bool,
    y_log: bool,
    /// The values of a categorical x axis (few levels): then the edges are
    /// in cell-index coordinates, cell i centred on i.
    x_levels: Option<Vec<f64>>,
    /// The same for y.
    y_levels: Option<Vec<f64>>,
    x_edges: Vec<f64>,
    y_edges: Vec<f64>,
    /// values[i][j]: x cell i, y cell j; NaN for an empty cell.
    values: Vec<Vec<f64>>,
}

/// A whole figure.
#[derive(Clone, Debug)]
enum Chart {
    Lines {
        title: String,
        size: (u32, u32),
        columns: usize,
        panels: Vec<Panel>,
        /// A legend beside the panels: its title and entries.
        side_legend: Option<(String, Vec<(String, RGBColor)>)>,
    },
    Map {
        title: String,
        size: (u32, u32),
        map: HeatMap,
    },
}

fn build(source: &Source, figure: FigureName, options: &PlotOptions) -> Result<Chart, ReportError> {
    match (figure, source) {
        (_, Source::Results(r)) => build_from_results(r, figure, options),
        (FigureName::TimeResponse, Source::Trace(path, trace)) => {
            Ok(time_response(trace, &file_title(path), options.t_max_s))
        }
        (FigureName::SpeedPerformance, Source::Trace(path, trace)) => {
            Ok(single_speed(trace, &file_title(path), options.t_max_s))
        }
        (FigureName::FrequencyResponse, Source::Frf(path, table)) => {
            frequency_response_table(table, &file_title(path))
        }
        (FigureName::FrequencyResponse, Source::Trace(path, _)) => {
            Err(ReportError::invalid(format!(
                "{}: a trace holds no parameters to linearise; write the frequency response \
                 with `drivesweep frf --set ... --out FILE` and plot that file",
                path.display()
            )))
        }
        (f, Source::Trace(path, _)) | (f, Source::Frf(path, _)) => {
            Err(ReportError::invalid(format!(
                "{}: {} needs a results folder of a sweep",
                path.display(),
                f.name()
            )))
        }
    }
}

fn build_from_results(
    r: &Results,
    figure: FigureName,
    options: &PlotOptions,
) -> Result<Chart, ReportError> {
    match figure {
        FigureName::SpeedPerformance => speed_performance(r),
        FigureName::TimeResponse => {
            let (id, trace) = chosen_trace(r, options)?;
            Ok(time_response(&trace, &run_title(r, id), options.t_max_s))
        }
        FigureName::FrequencyResponse => {
            let id = r
                .choose_run(options.run_id, options.case.as_deref())?
                .unwrap_or_else(|| r.runs.run_ids().first().copied().unwrap_or(0));
            let params = r
                .plan
                .get(id)
                .map(|run| run.spec.params)
                .ok_or_else(|| ReportError::invalid(format!("no run {id} in the plan")))?;
            Ok(frequency_response_model(&params, &run_title(r, id)))
        }
        FigureName::OscillationMap => oscillation_map(r, options),
    }
}

fn file_title(path: &Path) -> String {
    path.file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default()
}

/// "run 17 (case base): T_m = 40 N·m, gear 1 (ratio 3)".
fn run_title(r: &Results, id: u64) -> String {
    let Some(run) = r.plan.get(id) else {
        return format!("run {id}");
    };
    let p = &run.spec.params;
    format!(
        "run {id} (case {}): Tm = {} N·m, gear {} (ratio {})",
        run.case,
        fmt_value(p.engine_torque_nm),
        p.gear,
        fmt_value(p.gear_ratio())
    )
}

fn chosen_trace(r: &Results, options: &PlotOptions) -> Result<(u64, Table), ReportError> {
    let traced = traced_run_ids(&r.dir)?;
    let no_traces = || {
        ReportError::invalid(format!(
            "{}: no traces; rerun the sweep with --traces all (or --traces RUN_ID), or draw \
             one run with `drivesweep simulate --trace FILE` and plot FILE",
            r.dir.display()
        ))
    };
    let id = match r.choose_run(options.run_id, options.case.as_deref())? {
        Some(id) => id,
        None => *traced.first().ok_or_else(no_traces)?,
    };
    if !traced.contains(&id) {
        if traced.is_empty() {
            return Err(no_traces());
        }
        return Err(ReportError::invalid(format!(
            "{}: run {id} has no trace; traced runs: {}",
            r.dir.display(),
            list_ids(&traced)
        )));
    }
    let mut traces = read_traces(&r.dir, &[id])?;
    let (_, table) = traces.pop().ok_or_else(no_traces)?;
    Ok((id, table))
}

fn list_ids(ids: &[u64]) -> String {
    let shown: Vec<String> = ids.iter().take(10).map(u64::to_string).collect();
    if ids.len() > 10 {
        format!("{} … ({} in all)", shown.join(", "), ids.len())
    } else {
        shown.join(", ")
    }
}

fn trace_column<'a>(trace: &'a Table, name: &str) -> Result<&'a [f64], ReportError> {
    trace
        .number(name)
        .ok_or_else(|| ReportError::invalid(format!("the trace has no column {name}")))
}

fn clip(t: &[f64], y: &[f64], t_max_s: Option<f64>) -> Vec<(f64, f64)> {
    t.iter()
        .zip(y)
        .filter(|(t, y)| t_max_s.is_none_or(|m| **t <= m) && t.is_finite() && y.is_finite())
        .map(|(&t, &y)| (t, y))
        .collect()
}

const DARK: [RGBColor; 6] = [
    RGBColor(31, 119, 180),
    RGBColor(214, 39, 40),
    RGBColor(44, 160, 44),
    RGBColor(148, 103, 189),
    RGBColor(255, 127, 14),
    RGBColor(23, 190, 207),
];

fn time_response(trace: &Table, title: &str, t_max_s: Option<f64>) -> Chart {
    let t = trace.number("t").unwrap_or_default();
    // The shuffle is over within a few seconds of a 30 s run: show those
    // unless told otherwise, and say so.
    let t_end = t.iter().copied().fold(0.0, f64::max);
    let window = t_max_s.unwrap_or(RESPONSE_WINDOW_S);
    let (t_max_s, title) = if window < t_end {
        (
            Some(window),
            format!(
                "{title}, first {} s of {}",
                fmt_value(window),
                fmt_value(t_end)
            ),
        )
    } else {
        (None, title.to_string())
    };
    let rows = [
        ("clutch_defl", "clutch deflection θm − θs (rad)", DARK[0]),
        ("axle_defl", "axle deflection θs/N − θt (rad)", DARK[1]),
        ("omega_m", "engine speed ωm (rad/s)", DARK[2]),
    ];
    let panels = rows
        .iter()
        .map(|&(col, label, color)| Panel {
            title: String::new(),
            x_label: "time t (s)".to_string(),
            y_label: label.to_string(),
            x_log: false,
            y_log: false,
            series: vec![Series {
                label: None,
                color,
                points: clip(t, trace.number(col).unwrap_or_default(), t_max_s),
                scatter: false,
            }],
            markers: Vec::new(),
            legend: None,
            x_range: None,
        })
        .collect();
    Chart::Lines {
        title: format!("Time response, {title}"),
        size: (1200, 1200),
        columns: 1,
        panels,
        side_legend: None,
    }
}

fn single_speed(trace: &Table, title: &str, t_max_s: Option<f64>) -> Chart {
    let t = trace.number("t").unwrap_or_default();
    Chart::Lines {
        title: format!("Speed performance, {title}"),
        size: (1200, 700),
        columns: 1,
        panels: vec![Panel {
            title: String::new(),
            x_label: "time t (s)".to_string(),
            y_label: "vehicle speed v (m/s)".to_string(),
            x_log: false,
            y_log: false,
            series: vec![Series {
                label: None,
                color: DARK[0],
                points: clip(t, trace.number("v").unwrap_or_default(), t_max_s),
                scatter: false,
            }],
            markers: Vec::new(),
            legend: None,
            x_range: None,
        }],
        side_legend: None,
    }
}

/// Distinct values, ascending (NaN left out).
fn distinct(values: impl Iterator<Item = f64>) -> Vec<f64> {
    let mut v: Vec<f64> = values.filter(|x| x.is_finite()).collect();
    v.sort_by(f64::total_cmp);
    v.dedup();
    v
}

fn median(mut v: Vec<f64>) -> f64 {
    v.retain(|x| x.is_finite());
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(f64::total_cmp);
    let n = v.len();
    if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    }
}

/// A colour for torque `x` of `[lo, hi]`: viridis without its palest end.
fn torque_color(x: f64, lo: f64, hi: f64) -> RGBColor {
    let h = if hi > lo { (x - lo) / (hi - lo) } else { 0.0 };
    ViridisRGB::get_color(0.85 * h as f32)
}

fn speed_performance(r: &Results) -> Result<Chart, ReportError> {
    let torque = r.column("engine_torque_nm")?;
    let gear = r.column("gear")?;
    let ratio = r.column("gear_ratio")?;
    let limit = r.column("speed_limit_mps")?;
    let torques = distinct(torque.iter().copied());
    let gears = distinct(gear.iter().copied());
    let (t_lo, t_hi) = (
        torques.first().copied().unwrap_or(0.0),
        torques.last().copied().unwrap_or(0.0),
    );
    let mut panels = Vec::new();
    let mut legend_torques: Vec<f64> = Vec::new();
    let traced = traced_run_ids(&r.dir)?;
    if !traced.is_empty() {
        // Per gear, the first traced run of each torque.
        let mut chosen: Vec<(f64, Vec<(f64, u64)>)> = Vec::new();
        for &g in &gears {
            let mut per_torque: Vec<(f64, u64)> = Vec::new();
            for &id in &traced {
                let Some(row) = r.row(id) else { continue };
                if gear[row] == g && !per_torque.iter().any(|(t, _)| *t == torque[row]) {
                    per_torque.push((torque[row], id));
                }
            }
            per_torque.sort_by(|a, b| a.0.total_cmp(&b.0));
            if per_torque.len() > MAX_CURVES {
                // Evenly spaced torques, both ends kept.
                let n = per_torque.len();
                per_torque = (0..MAX_CURVES)
                    .map(|k| per_torque[k * (n - 1) / (MAX_CURVES - 1)])
                    .collect();
            }
            if !per_torque.is_empty() {
                chosen.push((g, per_torque));
            }
        }
        let ids: Vec<u64> = chosen
            .iter()
            .flat_map(|(_, v)| v.iter().map(|(_, id)| *id))
            .collect();
        let traces = read_traces(&r.dir, &ids)?;
        for (g, per_torque) in &chosen {
            let mut series = Vec::new();
            let mut gear_ratio = f64::NAN;
            for &(t, id) in per_torque {
                let Some((_, trace)) = traces.iter().find(|(i, _)| *i == id) else {
                    continue;
                };
                if let Some(row) = r.row(id) {
                    gear_ratio = ratio[row];
                }
                series.push(Series {
                    label: Some(format!("{} N·m", fmt_value(t))),
                    color: torque_color(t, t_lo, t_hi),
                    points: clip(trace_column(trace, "t")?, trace_column(trace, "v")?, None),
                    scatter: false,
                });
                if !legend_torques.contains(&t) {
                    legend_torques.push(t);
                }
            }
            panels.push(Panel {
                title: format!("gear {} (ratio {})", *g as u32, fmt_value(gear_ratio)),
                x_label: "time t (s)".to_string(),
                y_label: "vehicle speed v (m/s)".to_string(),
                x_log: false,
                y_log: false,
                series,
                markers: Vec::new(),
                legend: None,
                x_range: None,
            });
        }
    }
    if torques.len() >= 2 {
        // A design gives every run its own torque: show the runs as dots.
        // A grid gives few torques: a line through the median of each.
        let scatter = torques.len() > MAX_MAP_LEVELS;
        let mut series = Vec::new();
        for (k, &g) in gears.iter().enumerate() {
            let points: Vec<(f64, f64)> = if scatter {
                (0..r.runs.rows)
                    .filter(|&i| gear[i] == g && limit[i].is_finite())
                    .map(|i| (torque[i], limit[i]))
                    .collect()
            } else {
                torques
                    .iter()
                    .map(|&t| {
                        let at: Vec<f64> = (0..r.runs.rows)
                            .filter(|&i| gear[i] == g && torque[i] == t)
                            .map(|i| limit[i])
                            .collect();
                        (t, median(at))
                    })
                    .filter(|p| p.1.is_finite())
                    .collect()
            };
            series.push(Series {
                label: Some(format!("gear {}", g as u32)),
                color: DARK[k % DARK.len()],
                points,
                scatter,
            });
        }
        let per_point = r.runs.rows / (torques.len() * gears.len().max(1));
        panels.push(Panel {
            title: if scatter {
                "speed limit of each run".to_string()
            } else if per_point > 1 {
                "speed limit (median over the other parameters)".to_string()
            } else {
                "speed limit".to_string()
            },
            x_label: "engine torque Tm (N·m)".to_string(),
            y_label: "speed limit (m/s)".to_string(),
            x_log: false,
            y_log: false,
            series,
            markers: Vec::new(),
            legend: Some(SeriesLabelPosition::UpperLeft),
            x_range: None,
        });
    }
    if panels.is_empty() {
        return Err(ReportError::invalid(format!(
            "{}: neither traces nor two or more engine torques: nothing to draw a speed \
             performance from",
            r.dir.display()
        )));
    }
    legend_torques.sort_by(f64::total_cmp);
    let side_legend = (!legend_torques.is_empty()).then(|| {
        (
            "engine torque".to_string(),
            legend_torques
                .iter()
                .map(|&t| (format!("{} N·m", fmt_value(t)), torque_color(t, t_lo, t_hi)))
                .collect(),
        )
    });
    let columns = if panels.len() <= 1 {
        1
    } else if panels.len() <= 4 {
        2
    } else {
        3
    };
    let rows = panels.len().div_ceil(columns) as u32;
    let legend_width = if side_legend.is_some() { 200 } else { 0 };
    Ok(Chart::Lines {
        title: format!("Speed performance, sweep {}", r.spec.name),
        size: (columns as u32 * 560 + legend_width, rows * 440 + 60),
        columns,
        panels,
        side_legend,
    })
}

/// Phase in degrees, unwrapped so the curve has no 360° jumps.
fn unwrap_deg(phase: &[f64]) -> Vec<f64> {
    let mut out = Vec::with_capacity(phase.len());
    let mut offset = 0.0;
    for (k, &p) in phase.iter().enumerate() {
        if k > 0 {
            let prev = phase[k - 1];
            if p - prev > 180.0 {
                offset -= 360.0;
            } else if p - prev < -180.0 {
                offset += 360.0;
            }
        }
        out.push(p + offset);
    }
    out
}

/// The three outputs: label, gain column, phase column.
const FRF_OUTPUTS: [(&str, &str, &str); 3] = [
    (
        "clutch deflection, rad/(N·m)",
        "clutch_defl_gain_rad_per_nm",
        "clutch_defl_phase_deg",
    ),
    (
        "axle deflection, rad/(N·m)",
        "axle_defl_gain_rad_per_nm",
        "axle_defl_phase_deg",
    ),
    (
        "vehicle speed, (m/s)/(N·m)",
        "vehicle_speed_gain_mps_per_nm",
        "vehicle_speed_phase_deg",
    ),
];

fn frf_chart(
    freqs: &[f64],
    gains: [Vec<f64>; 3],
    phases: [Vec<f64>; 3],
    marker: Option<Marker>,
    title: &str,
) -> Chart {
    let markers: Vec<Marker> = marker.into_iter().collect();
    let series = |values: &[Vec<f64>; 3], positive: bool| -> Vec<Series> {
        FRF_OUTPUTS
            .iter()
            .zip(values)
            .enumerate()
            .map(|(k, ((label, _, _), v))| Series {
                label: Some(label.to_string()),
                color: DARK[k],
                points: freqs
                    .iter()
                    .zip(v)
                    .filter(|(f, y)| y.is_finite() && (!positive || **y > 0.0) && **f > 0.0)
                    .map(|(&f, &y)| (f, y))
                    .collect(),
                scatter: false,
            })
            .collect()
    };
    let x_range = match (freqs.first(), freqs.last()) {
        (Some(&a), Some(&b)) if a > 0.0 && b > a => Some((a, b)),
        _ => None,
    };
    let gain = Panel {
        title: "gain".to_string(),
        x_label: "frequency f (Hz)".to_string(),
        y_label: "gain per N·m of engine torque".to_string(),
        x_log: true,
        y_log: true,
        series: series(&gains, true),
        markers: markers.clone(),
        legend: Some(SeriesLabelPosition::LowerLeft),
        x_range,
    };
    let phase = Panel {
        title: "phase".to_string(),
        x_label: "frequency f (Hz)".to_string(),
        y_label: "phase (deg)".to_string(),
        x_log: true,
        y_log: false,
        series: series(&phases, false),
        markers,
        legend: Some(SeriesLabelPosition::LowerLeft),
        x_range,
    };
    Chart::Lines {
        title: format!("Frequency response, {title}"),
        size: (1200, 1100),
        columns: 1,
        panels: vec![gain, phase],
        side_legend: None,
    }
}

fn frequency_response_model(params: &Params, title: &str) -> Chart {
    let model = LinearModel::new(&Driveline::new(params));
    let freqs = log_frequencies(FRF_MIN_HZ, FRF_MAX_HZ, FRF_POINTS);
    let responses: Vec<_> = freqs.iter().map(|&f| model.response(f)).collect();
    let gains = [
        responses.iter().map(|r| r.clutch_defl.norm()).collect(),
        responses.iter().map(|r| r.axle_defl.norm()).collect(),
        responses.iter().map(|r| r.vehicle_speed.norm()).collect(),
    ];
    let phase = |f: &dyn Fn(&crate::model::linear::Response) -> f64| {
        unwrap_deg(&responses.iter().map(f).collect::<Vec<f64>>())
    };
    let phases = [
        phase(&|r| r.clutch_defl.arg().to_degrees()),
        phase(&|r| r.axle_defl.arg().to_degrees()),
        phase(&|r| r.vehicle_speed.arg().to_degrees()),
    ];
    let marker = model.main_mode().map(|m| Marker {
        x: m.damped_hz,
        label: format!(
            "main mode {} Hz (ζ = {})",
            fmt_sig(m.damped_hz, 3),
            fmt_sig(m.zeta, 2)
        ),
    });
    frf_chart(&freqs, gains, phases, marker, title)
}

fn frequency_response_table(table: &Table, title: &str) -> Result<Chart, ReportError> {
    let freqs = trace_column(table, "frequency_hz")?.to_vec();
    let mut gains: [Vec<f64>; 3] = Default::default();
    let mut phases: [Vec<f64>; 3] = Default::default();
    for (k, (_, g, p)) in FRF_OUTPUTS.iter().enumerate() {
        gains[k] = trace_column(table, g)?.to_vec();
        phases[k] = unwrap_deg(trace_column(table, p)?);
    }
    // The file holds no eigenvalues: mark the axle-deflection resonance,
    // which is where the main mode shows (METRICS.md's frf_peak_hz).
    let marker = gains[1]
        .iter()
        .enumerate()
        .filter(|(_, g)| g.is_finite())
        .max_by(|a, b| a.1.total_cmp(b.1))
        .map(|(i, _)| Marker {
            x: freqs[i],
            label: format!("axle deflection peak {} Hz", fmt_sig(freqs[i], 3)),
        });
    Ok(frf_chart(&freqs, gains, phases, marker, title))
}

/// The unit of a parameter or figure, for axis labels.
fn unit_of(name: &str) -> String {
    if let Some(k) = FIGURE_COLUMNS.iter().position(|f| *f == name) {
        return FIGURE_UNITS[k].to_string();
    }
    if name == crate::sweep::file::DURATION {
        return "s".to_string();
    }
    crate::params::spec(name).map_or_else(String::new, |s| s.unit.to_string())
}

fn labelled(name: &str) -> String {
    match unit_of(name).as_str() {
        "" => name.to_string(),
        u => format!("{name} ({u})"),
    }
}

/// Cell edges for the values `v` of an axis: the distinct values when few
/// (edges half-way between them), else [`MAP_BINS`] equal bins; in log
/// space when `log`. Returns the edges and each value's cell.
fn cells(v: &[f64], log: bool, categorical: bool) -> (Vec<f64>, Vec<Option<usize>>) {
    let tr = |x: f64| if log { x.ln() } else { x };
    let un = |x: f64| if log { x.exp() } else { x };
    let levels = distinct(v.iter().copied());
    if levels.is_empty() {
        return (vec![0.0, 1.0], vec![None; v.len()]);
    }
    if categorical {
        let edges = (0..=levels.len()).map(|k| k as f64 - 0.5).collect();
        let index = v
            .iter()
            .map(|x| levels.iter().position(|l| l == x))
            .collect();
        return (edges, index);
    }
    if levels.len() <= MAX_MAP_LEVELS {
        let t: Vec<f64> = levels.iter().map(|&x| tr(x)).collect();
        let half = if t.len() > 1 {
            (t[1] - t[0]) / 2.0
        } else {
            0.5 * t[0].abs().max(1.0)
        };
        let mut edges = vec![un(t[0] - half)];
        for k in 1..t.len() {
            edges.push(un(0.5 * (t[k - 1] + t[k])));
        }
        let last_half = if t.len() > 1 {
            (t[t.len() - 1] - t[t.len() - 2]) / 2.0
        } else {
            half
        };
        edges.push(un(t[t.len() - 1] + last_half));
        let index = v
            .iter()
            .map(|x| levels.iter().position(|l| l == x))
            .collect();
        return (edges, index);
    }
    let (lo, hi) = (tr(levels[0]), tr(levels[levels.len() - 1]));
    let edges: Vec<f64> = (0..=MAP_BINS)
        .map(|k| un(lo + (hi - lo) * k as f64 / MAP_BINS as f64))
        .collect();
    let index = v
        .iter()
        .map(|&x| {
            x.is_finite()
                .then(|| (((tr(x) - lo) / (hi - lo) * MAP_BINS as f64) as usize).min(MAP_BINS - 1))
        })
        .collect();
    (edges, index)
}

/// Axes of at most this many values are drawn as categories, one labelled
/// cell per value.
pub const MAX_CATEGORIES: usize = 12;

/// The distinct values of an axis when few enough to label each.
fn categories(v: &[f64]) -> Option<Vec<f64>> {
    let levels = distinct(v.iter().copied());
    (!levels.is_empty() && levels.len() <= MAX_CATEGORIES).then_some(levels)
}

/// Whether a parameter is swept on a log scale: a log design range, or a
/// grid axis of three or more values in geometric progression.
fn log_scaled(r: &Results, name: &str, values: &[f64]) -> bool {
    if let Some(range) = r.plan.design_parameters().iter().find(|d| d.name == name) {
        return range.scale == crate::sweep::design::Scale::Log;
    }
    let levels = distinct(values.iter().copied());
    if levels.len() < 3 || levels[0] <= 0.0 {
        return false;
    }
    let steps = |f: &dyn Fn(f64) -> f64| -> Vec<f64> {
        levels.windows(2).map(|w| f(w[1]) - f(w[0])).collect()
    };
    let even = |d: &[f64]| {
        let (lo, hi) = (
            d.iter().copied().fold(f64::INFINITY, f64::min),
            d.iter().copied().fold(f64::NEG_INFINITY, f64::max),
        );
        hi - lo <= 1e-6 * hi.abs()
    };
    even(&steps(&|x| x.ln())) && !even(&steps(&|x| x))
}

fn oscillation_map(r: &Results, options: &PlotOptions) -> Result<Chart, ReportError> {
    let varying = r.plan.varying_parameters();
    let pick = |asked: &Option<String>, preferred: &str, not: Option<&str>| -> Option<String> {
        if let Some(a) = asked {
            return Some(a.clone());
        }
        if varying.iter().any(|v| v == preferred) && Some(preferred) != not {
            return Some(preferred.to_string());
        }
        varying
            .iter()
            .find(|v| Some(v.as_str()) != not && v.as_str() != "gear_ratios")
            .cloned()
    };
    let x = pick(&options.map_x, "clutch_band_rad_s", None);
    let y = pick(&options.map_y, "clutch_stiffness_nm_rad", x.as_deref());
    let (Some(x), Some(y)) = (x, y) else {
        return Err(ReportError::invalid(format!(
            "{}: an oscillation map needs two swept parameters; this sweep varies {}",
            r.dir.display(),
            if varying.is_empty() {
                "none".to_string()
            } else {
                varying.join(", ")
            }
        )));
    };
    if x == y {
        return Err(ReportError::invalid(format!(
            "--map-x and --map-y are both {x}: a map needs two parameters"
        )));
    }
    let z = options
        .map_figure
        .clone()
        .unwrap_or_else(|| "clutch_defl_swing".to_string());
    if !FIGURE_COLUMNS.contains(&z.as_str()) {
        return Err(ReportError::invalid(format!(
            "--map-figure {z}: not a figure of METRICS.md; e.g. clutch_defl_swing, \
             axle_defl_swing, engine_osc_swing, accel_swing"
        )));
    }
    for name in [&x, &y] {
        if !varying.contains(name) {
            return Err(ReportError::invalid(format!(
                "{name} does not vary in sweep {} (it varies {})",
                r.spec.name,
                varying.join(", ")
            )));
        }
    }
    let xs = r.column(&x)?;
    let ys = r.column(&y)?;
    let zs = r.column(&z)?;
    let (x_log, y_log) = (log_scaled(r, &x, xs), log_scaled(r, &y, ys));
    let (x_levels, y_levels) = (categories(xs), categories(ys));
    let (x_edges, xi) = cells(xs, x_log, x_levels.is_some());
    let (y_edges, yi) = cells(ys, y_log, y_levels.is_some());
    let (nx, ny) = (x_edges.len() - 1, y_edges.len() - 1);
    let mut sum = vec![vec![0.0; ny]; nx];
    let mut count = vec![vec![0usize; ny]; nx];
    for k in 0..r.runs.rows {
        if let (Some(i), Some(j), true) = (xi[k], yi[k], zs[k].is_finite()) {
            sum[i][j] += zs[k];
            count[i][j] += 1;
        }
    }
    let values: Vec<Vec<f64>> = (0..nx)
        .map(|i| {
            (0..ny)
                .map(|j| {
                    if count[i][j] > 0 {
                        sum[i][j] / count[i][j] as f64
                    } else {
                        f64::NAN
                    }
                })
                .collect()
        })
        .collect();
    let filled: Vec<usize> = count.iter().flatten().copied().filter(|&c| c > 0).collect();
    let per_cell = if filled.iter().all(|&c| c == 1) {
        "one run per cell".to_string()
    } else {
        format!(
            "mean over {}–{} runs per cell",
            filled.iter().min().unwrap_or(&0),
            filled.iter().max().unwrap_or(&0)
        )
    };
    Ok(Chart::Map {
        title: format!("{z} over {x} and {y}, sweep {} ({per_cell})", r.spec.name),
        size: (1200, 900),
        map: HeatMap {
            x_label: labelled(&x),
            y_label: labelled(&y),
            z_label: labelled(&z),
            x_log: x_log && x_levels.is_none(),
            y_log: y_log && y_levels.is_none(),
            x_levels,
            y_levels,
            x_edges,
            y_edges,
            values,
        },
    })
}

// ---------------------------------------------------------------------------
// Drawing

fn register_font() {
    static ONCE: Once = Once::new();
    ONCE.call_once(|| {
        // The bytes are a valid TTF (a unit test checks); if not, text
        // would be missing, which the test would also show.
        let _ = plotters::style::register_font(FAMILY, FontStyle::Normal, FONT);
    });
}

fn render(chart: &Chart, path: &Path, format: ImageFormat) -> Result<(), ReportError> {
    register_font();
    let size = match chart {
        Chart::Lines { size, .. } | Chart::Map { size, .. } => *size,
    };
    let failed = |e: Box<dyn std::error::Error>| {
        ReportError::invalid(format!("{}: cannot draw: {e}", path.display()))
    };
    match format {
        ImageFormat::Png => {
            let root = BitMapBackend::new(path, size).into_drawing_area();
            draw(&root, chart).map_err(failed)?;
        }
        ImageFormat::Svg => {
            let root = SVGBackend::new(path, size).into_drawing_area();
            draw(&root, chart).map_err(failed)?;
        }
    }
    Ok(())
}

type DrawResult = Result<(), Box<dyn std::error::Error>>;

fn draw<DB: DrawingBackend>(root: &DrawingArea<DB, Shift>, chart: &Chart) -> DrawResult
where
    DB::ErrorType: 'static,
{
    root.fill(&WHITE)?;
    match chart {
        Chart::Lines {
            title,
            columns,
            panels,
            side_legend,
            ..
        } => {
            let body = root.titled(title, (FAMILY, 28))?;
            let (grid, legend_area) = match side_legend {
                Some(_) => {
                    let (w, _) = body.dim_in_pixel();
                    let (a, b) = body.split_horizontally(w.saturating_sub(200));
                    (a, Some(b))
                }
                None => (body.clone(), None),
            };
            let rows = panels.len().div_ceil(*columns);
            let areas = grid.split_evenly((rows, *columns));
            for (panel, area) in panels.iter().zip(&areas) {
                draw_panel(area, panel)?;
            }
            if let (Some((heading, entries)), Some(area)) = (side_legend, legend_area) {
                draw_side_legend(&area, heading, entries)?;
            }
        }
        Chart::Map { title, map, .. } => {
            let body = root.titled(title, (FAMILY, 24))?;
            draw_map(&body, map)?;
        }
    }
    root.present()?;
    Ok(())
}

/// Padded data bounds of a panel: (x range, y range).
fn bounds(panel: &Panel) -> ((f64, f64), (f64, f64)) {
    let pts = panel.series.iter().flat_map(|s| s.points.iter());
    let (mut x0, mut x1, mut y0, mut y1) = (f64::MAX, f64::MIN, f64::MAX, f64::MIN);
    for &(x, y) in pts {
        x0 = x0.min(x);
        x1 = x1.max(x);
        y0 = y0.min(y);
        y1 = y1.max(y);
    }
    if x0 > x1 {
        (x0, x1, y0, y1) = (0.0, 1.0, 0.0, 1.0);
    }
    if let Some(r) = panel.x_range {
        (x0, x1) = r;
    }
    let pad = |lo: f64, hi: f64, log: bool| -> (f64, f64) {
        if log {
            let (lo, hi) = (lo.max(f64::MIN_POSITIVE), hi.max(f64::MIN_POSITIVE));
            if hi <= lo {
                return (lo / 2.0, lo * 2.0);
            }
            let f = (hi / lo).powf(0.05);
            (lo / f, hi * f)
        } else {
            let span = hi - lo;
            if span <= 0.0 {
                let d = if lo == 0.0 { 1.0 } else { lo.abs() * 0.1 };
                return (lo - d, hi + d);
            }
            (lo - 0.04 * span, hi + 0.06 * span)
        }
    };
    let x = if panel.x_log {
        pad(x0, x1, true)
    } else {
        (x0, x1)
    };
    (x, pad(y0, y1, panel.y_log))
}

/// Tick labels: few digits, scientific for very large or small values.
fn fmt_tick(v: f64) -> String {
    let a = v.abs();
    // Tick positions are sums of steps: a zero may come out as 1e-19.
    if a < 1e-15 {
        "0".to_string()
    } else if !(1e-3..1e5).contains(&a) {
        let s = format!("{v:.1e}");
        s.replace(".0e", "e")
    } else {
        let s = format!("{v:.4}");
        let s = s.trim_end_matches('0').trim_end_matches('.');
        if s == "-0" {
            "0".to_string()
        } else {
            s.to_string()
        }
    }
}

/// A value in titles and legends: up to 4 significant digits.
pub fn fmt_value(v: f64) -> String {
    fmt_sig(v, 4)
}

/// `v` with `digits` significant digits, trailing zeros dropped.
pub fn fmt_sig(v: f64, digits: usize) -> String {
    if !v.is_finite() {
        return format!("{v}");
    }
    if v == 0.0 {
        return "0".to_string();
    }
    let magnitude = v.abs().log10().floor() as i32;
    if !(-4..6).contains(&magnitude) {
        return format!("{:.*e}", digits.saturating_sub(1), v);
    }
    let decimals = (digits as i32 - 1 - magnitude).max(0) as usize;
    let s = format!("{v:.decimals$}");
    if s.contains('.') {
        s.trim_end_matches('0').trim_end_matches('.').to_string()
    } else {
        s
    }
}

/// Expand the same drawing code for linear or log axes, whose coordinate
/// types differ in plotters.
macro_rules! with_axes {
    ($x_log:expr, $y_log:expr, $xr:expr, $yr:expr, |$xs:ident, $ys:ident| $body:expr) => {
        match ($x_log, $y_log) {
            (false, false) => {
                let ($xs, $ys) = ($xr.0..$xr.1, $yr.0..$yr.1);
                $body
            }
            (true, false) => {
                let ($xs, $ys) = (($xr.0..$xr.1).log_scale(), $yr.0..$yr.1);
                $body
            }
            (false, true) => {
                let ($xs, $ys) = ($xr.0..$xr.1, ($yr.0..$yr.1).log_scale());
                $body
            }
            (true, true) => {
                let ($xs, $ys) = (($xr.0..$xr.1).log_scale(), ($yr.0..$yr.1).log_scale());
                $body
            }
        }
    };
}

fn draw_panel<DB: DrawingBackend>(area: &DrawingArea<DB, Shift>, panel: &Panel) -> DrawResult
where
    DB::ErrorType: 'static,
{
    let (xr, yr) = bounds(panel);
    with_axes!(panel.x_log, panel.y_log, xr, yr, |xs, ys| {
        let mut builder = ChartBuilder::on(area);
        builder
            .margin(12)
            .margin_right(28)
            .x_label_area_size(62)
            .y_label_area_size(104);
        if !panel.title.is_empty() {
            builder.caption(&panel.title, (FAMILY, 22));
        }
        let mut chart = builder.build_cartesian_2d(xs, ys)?;
        chart
            .configure_mesh()
            .x_desc(panel.x_label.as_str())
            .y_desc(panel.y_label.as_str())
            .label_style((FAMILY, 16))
            .axis_desc_style((FAMILY, 19))
            .x_label_formatter(&|v| fmt_tick(*v))
            .y_label_formatter(&|v| fmt_tick(*v))
            .light_line_style(RGBColor(238, 238, 238))
            .max_light_lines(4)
            .x_labels(8)
            .y_labels(7)
            .draw()?;
        for m in &panel.markers {
            let color = RGBColor(120, 120, 120);
            chart.draw_series(DashedLineSeries::new(
                vec![(m.x, yr.0), (m.x, yr.1)],
                6,
                4,
                color.stroke_width(1),
            ))?;
        }
        for s in &panel.series {
            let color = s.color;
            let drawn = if s.scatter {
                chart.draw_series(
                    s.points
                        .iter()
                        .map(|&p| Circle::new(p, 2, color.mix(0.6).filled())),
                )?
            } else {
                chart.draw_series(LineSeries::new(
                    s.points.iter().copied(),
                    color.stroke_width(2),
                ))?
            };
            if let (Some(label), true) = (&s.label, panel.legend.is_some()) {
                drawn.label(label).legend(move |(x, y)| {
                    PathElement::new(vec![(x, y), (x + 24, y)], color.stroke_width(3))
                });
            }
        }
        if !panel.markers.is_empty() {
            // Marker labels go in the legend too, so they never collide
            // with the curves or the plot edge.
            for m in &panel.markers {
                chart
                    .draw_series(std::iter::empty::<PathElement<(f64, f64)>>())?
                    .label(m.label.as_str())
                    .legend(|(x, y)| {
                        PathElement::new(
                            vec![(x, y), (x + 24, y)],
                            RGBColor(120, 120, 120).stroke_width(1),
                        )
                    });
            }
        }
        if let Some(position) = &panel.legend {
            chart
                .configure_series_labels()
                .position(position.clone())
                .margin(12)
                .label_font((FAMILY, 16))
                .background_style(WHITE.mix(0.9))
                .border_style(RGBColor(160, 160, 160))
                .draw()?;
        }
        Ok(())
    })
}

fn draw_side_legend<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    heading: &str,
    entries: &[(String, RGBColor)],
) -> DrawResult
where
    DB::ErrorType: 'static,
{
    let (_, h) = area.dim_in_pixel();
    let line = 22i32;
    let top = 40i32;
    // Fit the entries into the height: shrink the spacing if needed.
    let step = line.min(((h as i32 - top - 20) / entries.len().max(1) as i32).max(10));
    area.draw(&Text::new(heading, (10, top - 28), (FAMILY, 18)))?;
    for (k, (label, color)) in entries.iter().enumerate() {
        let y = top + k as i32 * step;
        area.draw(&PathElement::new(
            vec![(10, y + 8), (40, y + 8)],
            color.stroke_width(3),
        ))?;
        area.draw(&Text::new(label.as_str(), (48, y), (FAMILY, 16)))?;
    }
    Ok(())
}

fn draw_map<DB: DrawingBackend>(area: &DrawingArea<DB, Shift>, map: &HeatMap) -> DrawResult
where
    DB::ErrorType: 'static,
{
    let (w, _) = area.dim_in_pixel();
    let (plot_area, bar_area) = area.split_horizontally(w.saturating_sub(190));
    let finite: Vec<f64> = map
        .values
        .iter()
        .flatten()
        .copied()
        .filter(|v| v.is_finite())
        .collect();
    let zmin = finite.iter().copied().fold(f64::INFINITY, f64::min);
    let zmax = finite.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    let (zmin, zmax) = if finite.is_empty() {
        (0.0, 1.0)
    } else if zmax > zmin {
        (zmin, zmax)
    } else {
        (
            zmin - 0.5 * zmin.abs().max(1e-12),
            zmax + 0.5 * zmax.abs().max(1e-12),
        )
    };
    let color = |z: f64| {
        if z.is_finite() {
            ViridisRGB::get_color(((z - zmin) / (zmax - zmin)) as f32)
        } else {
            RGBColor(225, 225, 225)
        }
    };
    let xr = (map.x_edges[0], map.x_edges[map.x_edges.len() - 1]);
    let yr = (map.y_edges[0], map.y_edges[map.y_edges.len() - 1]);
    // A categorical axis labels each cell centre (an integer coordinate)
    // with its value, and nothing in between.
    let level_tick = |levels: &Option<Vec<f64>>, v: f64| -> String {
        match levels {
            None => fmt_tick(v),
            Some(l) => {
                let i = v.round();
                if (v - i).abs() < 1e-9 && i >= 0.0 && (i as usize) < l.len() {
                    fmt_value(l[i as usize])
                } else {
                    String::new()
                }
            }
        }
    };
    let x_fmt = |v: &f64| level_tick(&map.x_levels, *v);
    let y_fmt = |v: &f64| level_tick(&map.y_levels, *v);
    let x_count = map.x_levels.as_ref().map_or(8, |l| l.len());
    let y_count = map.y_levels.as_ref().map_or(8, |l| l.len());
    with_axes!(map.x_log, map.y_log, xr, yr, |xs, ys| {
        let mut chart = ChartBuilder::on(&plot_area)
            .margin(16)
            .x_label_area_size(64)
            .y_label_area_size(110)
            .build_cartesian_2d(xs, ys)?;
        chart
            .configure_mesh()
            .disable_mesh()
            .x_desc(map.x_label.as_str())
            .y_desc(map.y_label.as_str())
            .label_style((FAMILY, 16))
            .axis_desc_style((FAMILY, 19))
            .x_label_formatter(&x_fmt)
            .y_label_formatter(&y_fmt)
            .x_labels(x_count)
            .y_labels(y_count)
            .draw()?;
        let mut rects = Vec::new();
        for (i, column) in map.values.iter().enumerate() {
            for (j, &z) in column.iter().enumerate() {
                rects.push(Rectangle::new(
                    [
                        (map.x_edges[i], map.y_edges[j]),
                        (map.x_edges[i + 1], map.y_edges[j + 1]),
                    ],
                    color(z).filled(),
                ));
            }
        }
        chart.draw_series(rects)?;
        Ok::<(), Box<dyn std::error::Error>>(())
    })?;
    // The colour bar: a column of the colour map against z.
    let mut bar = ChartBuilder::on(&bar_area)
        .margin_top(16)
        .margin_bottom(80)
        .margin_left(10)
        .margin_right(6)
        .y_label_area_size(0)
        .right_y_label_area_size(120)
        .build_cartesian_2d(0.0..1.0, zmin..zmax)?;
    bar.configure_mesh()
        .disable_mesh()
        .disable_x_axis()
        .y_desc(map.z_label.as_str())
        .label_style((FAMILY, 15))
        .axis_desc_style((FAMILY, 17))
        .y_label_formatter(&|v| fmt_tick(*v))
        .y_labels(6)
        .draw()?;
    const STEPS: usize = 128;
    bar.draw_series((0..STEPS).map(|k| {
        let a = zmin + (zmax - zmin) * k as f64 / STEPS as f64;
        let b = zmin + (zmax - zmin) * (k + 1) as f64 / STEPS as f64;
        Rectangle::new([(0.0, a), (1.0, b)], color(0.5 * (a + b)).filled())
    }))?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_embedded_font_parses() {
        assert!(plotters::style::register_font(FAMILY, FontStyle::Normal, FONT).is_ok());
    }

    #[test]
    fn ticks_and_values_are_short() {
        assert_eq!(fmt_tick(0.5), "0.5");
        assert_eq!(fmt_tick(2.0), "2");
        assert_eq!(fmt_tick(0.0001), "1e-4");
        assert_eq!(fmt_value(2.53021), "2.53");
        assert_eq!(fmt_value(40.0), "40");
        assert_eq!(fmt_sig(0.2138, 2), "0.21");
    }

    #[test]
    fn unwrapped_phase_has_no_jumps() {
        let p = unwrap_deg(&[170.0, 179.0, -179.0, -170.0]);
        assert_eq!(p, vec![170.0, 179.0, 181.0, 190.0]);
    }

    #[test]
    fn map_cells_of_few_values_are_the_values() {
        let (edges, index) = cells(&[1.0, 2.0, 3.0, 2.0], false, false);
        assert_eq!(edges, vec![0.5, 1.5, 2.5, 3.5]);
        assert_eq!(index, vec![Some(0), Some(1), Some(2), Some(1)]);
    }
}
