//! How each figure of METRICS.md responds to each swept parameter.
//!
//! The method follows from the plan (never from a flag), so every number
//! says how it was made:
//!
//! * **Grid** (no design): one-at-a-time *normalised elasticities* at the
//!   base point, `E = (∂f/∂x)·x₀/f₀`, the slope from a central difference of
//!   the two neighbours along the axis (one-sided at an end of the axis),
//!   the other axes held at the base point; and the *range* of the figure
//!   along that axis (min, max over the axis' runs through the base
//!   point). The base point is, on each axis, the value nearest the one the
//!   case would use without the grid (MODEL.md's default, `[base]`, the
//!   case). For the `gear` axis the elasticity is with respect to the
//!   engaged gear ratio (a gear index has no scale); a `gear_ratios` axis
//!   gets a range only.
//! * **Sobol'** (Saltelli's design): first-order indices by Saltelli et al.
//!   (2010), `S_i = mean((f_B − f̄)·(f_ABi − f_A)) / V` (f_B centred, as SALib does), and total indices by
//!   Jansen (1999), `ST_i = mean((f_A − f_ABi)²) / (2V)`, V the variance of
//!   f over A and B together; 95 % confidence intervals are bootstrap
//!   percentiles over [`BOOTSTRAP_RESAMPLES`] resamples of the base samples.
//! * **Morris**: elementary effects `(f_k − f_{k−1})/Δ` per trajectory, in
//!   the figure's unit per full range of the parameter (Δ in unit
//!   coordinates); μ* (mean |EE|, Campolongo et al. 2007) with a bootstrap
//!   95 % interval, μ and σ (sample standard deviation).
//! * **Latin hypercube**: standardised regression coefficients (SRC) of a
//!   linear least-squares fit of the figure on the parameters (on ln x for
//!   log-scale ranges), with the fit's R² (SRC² sum to about R² for
//!   independent inputs; a low R² means the response is not linear and the
//!   SRC should not be read as shares), and Spearman rank correlation
//!   coefficients (any monotonic response).
//!
//! Runs with a non-finite figure are left out of that figure's numbers
//! (and, for Sobol' and Morris, the whole base sample or trajectory step
//! they belong to); each number carries the count it used. A sweep with
//! several cases, or a design crossed with a grid, is analysed per group:
//! one case and one grid point.

use std::collections::BTreeMap;

use nalgebra::{DMatrix, DVector};
use serde::Serialize;

use super::{ReportError, Results};
use crate::metrics::{FIGURE_COLUMNS, FIGURE_UNITS};
use crate::sweep::design::{DesignBlock, DesignMethod, Scale};
use crate::sweep::file::AxisValues;
use crate::sweep::plan::case_params;

/// Bootstrap resamples behind each confidence interval.
pub const BOOTSTRAP_RESAMPLES: usize = 500;
/// Seed of the bootstrap: fixed, so a report is a pure function of its
/// tables (the nightly comparison must not move by chance).
pub const BOOTSTRAP_SEED: u64 = 0x5eed_d21e_5ee9;
/// The most groups (case × grid point) analysed for a design crossed with
/// a grid; the report says when it stops there.
pub const MAX_GROUPS: usize = 64;

/// An estimate with its 95 % confidence interval.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Estimate {
    /// The estimate (None where undefined, e.g. a constant figure).
    pub value: Option<f64>,
    /// Lower end of the 95 % bootstrap percentile interval.
    pub low: Option<f64>,
    /// Upper end.
    pub high: Option<f64>,
}

/// The numbers for one figure and one parameter.
#[derive(Clone, Debug, PartialEq, Serialize)]
#[serde(tag = "method", rename_all = "snake_case")]
pub enum Cell {
    /// Grid: one-at-a-time elasticity and range.
    OneAtATime {
        /// Normalised elasticity (∂f/∂x)·x₀/f₀ at the base point.
        elasticity: Option<f64>,
        /// "central", "forward" or "backward" difference.
        scheme: &'static str,
        /// Runs behind the elasticity (2 or 3).
        elasticity_runs: usize,
        /// Smallest value of the figure along the axis.
        min: Option<f64>,
        /// Largest value.
        max: Option<f64>,
        /// (max − min)/|f₀|.
        relative_range: Option<f64>,
        /// Runs along the axis with a finite figure.
        range_runs: usize,
    },
    /// Sobol' indices.
    Sobol {
        /// First-order index.
        first_order: Estimate,
        /// Total index.
        total: Estimate,
        /// Base samples used (each is d + 2 runs).
        samples: usize,
    },
    /// Morris elementary effects.
    Morris {
        /// Mean absolute elementary effect, figure unit per full range.
        mu_star: Estimate,
        /// Mean elementary effect.
        mu: Option<f64>,
        /// Standard deviation of the elementary effects.
        sigma: Option<f64>,
        /// Trajectories used.
        trajectories: usize,
    },
    /// Latin hypercube: regression and rank correlation.
    Lhs {
        /// Standardised regression coefficient.
        src: Option<f64>,
        /// Spearman rank correlation coefficient.
        spearman: Option<f64>,
        /// Points used.
        samples: usize,
    },
}

/// One figure's numbers against every parameter of a group.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct FigureRow {
    /// The figure's column.
    pub figure: String,
    /// Its unit.
    pub unit: String,
    /// The figure at the base point (grid), or its mean (designs).
    pub reference: Option<f64>,
    /// R² of the linear fit (Latin hypercube only).
    pub r_squared: Option<f64>,
    /// One cell per parameter of the group, in order.
    pub cells: Vec<Cell>,
}

/// The analysis of one group of runs (a case, and a grid point when a
/// design is crossed with a grid).
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Group {
    /// "case base", "case heavy, gear = 2", ...
    pub label: String,
    /// Runs in the group.
    pub runs: usize,
    /// The swept parameters, in order (columns of the tables).
    pub parameters: Vec<String>,
    /// Grid only: the base point, one value per parameter.
    pub base_point: Vec<f64>,
    /// One row per figure of METRICS.md.
    pub rows: Vec<FigureRow>,
}

/// The sensitivity part of the report.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Sensitivity {
    /// "one_at_a_time", "sobol", "morris", "lhs", or "none".
    pub method: String,
    /// How the numbers are made, in a sentence or two.
    pub description: String,
    /// The groups analysed.
    pub groups: Vec<Group>,
    /// Groups left out beyond [`MAX_GROUPS`].
    pub groups_skipped: usize,
}

/// Analyse a results folder with the method its plan allows.
pub fn analyse(results: &Results) -> Result<Sensitivity, ReportError> {
    match results.plan.design().map(|d| d.method) {
        None => Ok(one_at_a_time(results)),
        Some(method) => design_indices(results, method),
    }
}

// ---------------------------------------------------------------------------
// Grid: one-at-a-time elasticities

/// The values of one grid axis as numbers (None for `gear_ratios` lists).
fn axis_numbers(values: &AxisValues) -> Option<&[f64]> {
    match values {
        AxisValues::Numbers(v) => Some(v),
        AxisValues::Lists(_) => None,
    }
}

fn one_at_a_time(results: &Results) -> Sensitivity {
    let spec = &results.spec;
    let plan = &results.plan;
    let mut groups = Vec::new();
    for (c, case) in spec.cases.iter().enumerate() {
        let runs = plan.case_runs(c);
        if runs.is_empty() {
            continue;
        }
        let pinned: Vec<&str> = plan.pinned_axes(c).collect();
        let axes: Vec<_> = spec
            .axes
            .iter()
            .filter(|a| !pinned.contains(&a.name.as_str()))
            .collect();
        // Mixed-radix strides: the last axis varies fastest.
        let mut strides = vec![1u64; axes.len()];
        for k in (0..axes.len().saturating_sub(1)).rev() {
            strides[k] = strides[k + 1] * axes[k + 1].values.len() as u64;
        }
        let params = case_params(spec, c);
        let base: Vec<usize> = axes
            .iter()
            .map(|a| {
                let own = match a.name.as_str() {
                    "gear" => f64::from(params.gear),
                    crate::sweep::file::DURATION => case.duration_s.unwrap_or(spec.duration_s),
                    name => params.get(name).unwrap_or(f64::NAN),
                };
                axis_numbers(&a.values).map_or(0, |v| nearest(v, own))
            })
            .collect();
        let run_at = |idx: &[usize]| -> Option<usize> {
            let offset: u64 = idx.iter().zip(&strides).map(|(&i, &s)| i as u64 * s).sum();
            results.row(runs.start + offset)
        };
        let varying: Vec<usize> = (0..axes.len())
            .filter(|&k| axes[k].values.len() > 1)
            .collect();
        let gear_ratio = results.runs.number("gear_ratio");
        // For each varying axis: the rows along it through the base point
        // and the abscissa of each.
        let lines: Vec<(Vec<Option<usize>>, Vec<f64>)> = varying
            .iter()
            .map(|&k| {
                let rows: Vec<Option<usize>> = (0..axes[k].values.len())
                    .map(|i| {
                        let mut idx = base.clone();
                        idx[k] = i;
                        run_at(&idx)
                    })
                    .collect();
                let x: Vec<f64> = match (axes[k].name.as_str(), axis_numbers(&axes[k].values)) {
                    ("gear", _) => rows
                        .iter()
                        .map(|r| r.and_then(|r| gear_ratio.map(|g| g[r])).unwrap_or(f64::NAN))
                        .collect(),
                    (_, Some(v)) => v.to_vec(),
                    (_, None) => vec![f64::NAN; rows.len()],
                };
                (rows, x)
            })
            .collect();
        let base_row = run_at(&base);
        let rows = FIGURE_COLUMNS
            .iter()
            .zip(FIGURE_UNITS)
            .map(|(figure, unit)| {
                let y = results.runs.number(figure).unwrap_or_default();
                let f0 = base_row.map_or(f64::NAN, |r| y[r]);
                let cells = varying
                    .iter()
                    .zip(&lines)
                    .map(|(&k, (rows, x))| oat_cell(y, rows, x, base[k], f0))
                    .collect();
                FigureRow {
                    figure: figure.to_string(),
                    unit: unit.to_string(),
                    reference: finite(f0),
                    r_squared: None,
                    cells,
                }
            })
            .collect();
        let count = (runs.end - runs.start) as usize;
        groups.push(Group {
            label: format!("case {}", case.name),
            runs: count,
            parameters: varying.iter().map(|&k| axes[k].name.clone()).collect(),
            base_point: varying
                .iter()
                .zip(&lines)
                .map(|(&k, (_, x))| x[base[k]])
                .collect(),
            rows,
        });
    }
    Sensitivity {
        method: "one_at_a_time".to_string(),
        description: "grid sweep: normalised one-at-a-time elasticities E = (∂f/∂x)·x₀/f₀ at the \
                      base point (central differences of the neighbouring grid values, one-sided \
                      at an axis end; 3 runs, 2 at an end), and the range (min, max) of each \
                      figure along each axis through the base point. For gear the elasticity is \
                      with respect to the engaged gear ratio."
            .to_string(),
        groups,
        groups_skipped: 0,
    }
}

/// Index of the value nearest `x` (the first of equals; 0 for NaN).
fn nearest(values: &[f64], x: f64) -> usize {
    let mut best = 0;
    for (i, v) in values.iter().enumerate() {
        if (v - x).abs() < (values[best] - x).abs() {
            best = i;
        }
    }
    best
}

fn finite(x: f64) -> Option<f64> {
    x.is_finite().then_some(x)
}

fn oat_cell(y: &[f64], rows: &[Option<usize>], x: &[f64], b: usize, f0: f64) -> Cell {
    let value = |i: usize| rows[i].map_or(f64::NAN, |r| y[r]);
    let n = rows.len();
    let (lo, hi, scheme) = if b == 0 {
        (0, 1, "forward")
    } else if b + 1 == n {
        (n - 2, n - 1, "backward")
    } else {
        (b - 1, b + 1, "central")
    };
    let slope = (value(hi) - value(lo)) / (x[hi] - x[lo]);
    let elasticity = if f0 != 0.0 {
        finite(slope * x[b] / f0)
    } else {
        None
    };
    let along: Vec<f64> = (0..n).map(value).filter(|v| v.is_finite()).collect();
    let min = along.iter().copied().reduce(f64::min);
    let max = along.iter().copied().reduce(f64::max);
    let relative_range = match (min, max) {
        (Some(a), Some(z)) if f0 != 0.0 => finite((z - a) / f0.abs()),
        _ => None,
    };
    Cell::OneAtATime {
        elasticity,
        scheme,
        elasticity_runs: if scheme == "central" { 3 } else { 2 },
        min,
        max,
        relative_range,
        range_runs: along.len(),
    }
}

// ---------------------------------------------------------------------------
// Designs

/// One run of a group: its design point and its row.
struct Member {
    sample: u64,
    block: DesignBlock,
    row: usize,
}

fn design_indices(results: &Results, method: DesignMethod) -> Result<Sensitivity, ReportError> {
    let spec = &results.spec;
    let plan = &results.plan;
    let design = plan
        .design()
        .ok_or_else(|| ReportError::invalid("the plan has no design"))?;
    let d = design.ranges.len();
    let design_len = design.runs().unwrap_or(0).max(1);
    let mut groups = Vec::new();
    let mut skipped = 0;
    for (c, case) in spec.cases.iter().enumerate() {
        let runs = plan.case_runs(c);
        if runs.is_empty() {
            continue;
        }
        let grid_len = (runs.end - runs.start) / design_len;
        for g in 0..grid_len {
            if groups.len() >= MAX_GROUPS {
                skipped += 1;
                continue;
            }
            let mut members = Vec::with_capacity(design_len as usize);
            let mut label = format!("case {}", case.name);
            for p in 0..design_len {
                let run_id = runs.start + p * grid_len + g;
                let planned = plan.run(run_id);
                if p == 0 && grid_len > 1 {
                    label.push_str(&grid_label(results, &planned));
                }
                let (Some(point), Some(row)) = (planned.design, results.row(run_id)) else {
                    continue;
                };
                members.push(Member {
                    sample: point.sample,
                    block: point.block,
                    row,
                });
            }
            let parameters: Vec<String> = design.ranges.iter().map(|r| r.name.clone()).collect();
            let rows = FIGURE_COLUMNS
                .iter()
                .zip(FIGURE_UNITS)
                .map(|(figure, unit)| {
                    let y = results.runs.number(figure).unwrap_or_default();
                    match method {
                        DesignMethod::Sobol => sobol_row(figure, unit, y, &members, d),
                        DesignMethod::Morris => morris_row(figure, unit, y, &members, d),
                        DesignMethod::Lhs => lhs_row(results, figure, unit, y, &members),
                    }
                })
                .collect();
            groups.push(Group {
                label,
                runs: members.len(),
                parameters,
                base_point: Vec::new(),
                rows,
            });
        }
    }
    let description = match method {
        DesignMethod::Sobol => format!(
            "Sobol' indices from Saltelli's design (N = {} base samples, d = {d}, N·(d+2) = {} \
             runs per group): first-order S by Saltelli et al. (2010), total ST by Jansen \
             (1999); [low, high] is the 95 % bootstrap percentile interval over {} resamples \
             of the base samples.",
            design.samples, design_len, BOOTSTRAP_RESAMPLES
        ),
        DesignMethod::Morris => format!(
            "Morris elementary effects (r = {} trajectories of d + 1 = {} runs, {} levels): μ* \
             = mean |EE| with its 95 % bootstrap interval ({} resamples of the trajectories), μ \
             = mean EE, σ = standard deviation of EE; EE in the figure's unit per full range \
             of the parameter.",
            design.samples,
            d + 1,
            design.levels,
            BOOTSTRAP_RESAMPLES
        ),
        DesignMethod::Lhs => format!(
            "Latin hypercube ({} points): standardised regression coefficients (SRC) of a \
             linear least-squares fit on the parameters (ln x for log ranges) with its R², and \
             Spearman rank correlation coefficients. SRC are shares of variance only when R² \
             is near 1.",
            design.samples
        ),
    };
    Ok(Sensitivity {
        method: method.name().to_string(),
        description,
        groups,
        groups_skipped: skipped,
    })
}

/// ", gear = 2, engine_torque_nm = 40": the grid point of a group.
fn grid_label(results: &Results, planned: &crate::sweep::plan::PlannedRun) -> String {
    let pinned: Vec<&str> = results.plan.pinned_axes(planned.case_index).collect();
    let mut out = String::new();
    for a in &results.spec.axes {
        if pinned.contains(&a.name.as_str()) || a.values.len() < 2 {
            continue;
        }
        let v = match a.name.as_str() {
            "gear" => planned.spec.params.gear.to_string(),
            crate::sweep::file::DURATION => planned.spec.duration_s.to_string(),
            "gear_ratios" => format!("{:?}", planned.spec.params.gear_ratios.as_slice()),
            name => planned
                .spec
                .params
                .get(name)
                .unwrap_or(f64::NAN)
                .to_string(),
        };
        out.push_str(&format!(", {} = {v}", a.name));
    }
    out
}

/// splitmix64: a small, fixed, portable generator for the bootstrap.
struct SplitMix(u64);

impl SplitMix {
    fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^ (z >> 31)
    }

    fn below(&mut self, n: usize) -> usize {
        // n is far below 2^32, so the modulo bias is negligible.
        (self.next() % n as u64) as usize
    }
}

/// The 2.5 and 97.5 % percentiles of `stat` over bootstrap resamples of
/// the items 0..n.
fn bootstrap(n: usize, stat: impl Fn(&[usize]) -> f64) -> (Option<f64>, Option<f64>) {
    if n < 2 {
        return (None, None);
    }
    let mut rng = SplitMix(BOOTSTRAP_SEED);
    let mut pick = vec![0usize; n];
    let mut values: Vec<f64> = Vec::with_capacity(BOOTSTRAP_RESAMPLES);
    for _ in 0..BOOTSTRAP_RESAMPLES {
        for p in pick.iter_mut() {
            *p = rng.below(n);
        }
        let v = stat(&pick);
        if v.is_finite() {
            values.push(v);
        }
    }
    if values.is_empty() {
        return (None, None);
    }
    values.sort_by(f64::total_cmp);
    let at =
        |q: f64| values[((q * (values.len() - 1) as f64).round() as usize).min(values.len() - 1)];
    (Some(at(0.025)), Some(at(0.975)))
}

fn mean(xs: impl Iterator<Item = f64>) -> f64 {
    let (mut s, mut n) = (0.0, 0usize);
    for x in xs {
        s += x;
        n += 1;
    }
    if n == 0 { f64::NAN } else { s / n as f64 }
}

fn sobol_row(figure: &str, unit: &str, y: &[f64], members: &[Member], d: usize) -> FigureRow {
    // Per base sample: f(A), f(B), f(AB_i).
    let mut by_sample: BTreeMap<u64, (f64, f64, Vec<f64>)> = BTreeMap::new();
    for m in members {
        let e = by_sample
            .entry(m.sample)
            .or_insert_with(|| (f64::NAN, f64::NAN, vec![f64::NAN; d]));
        match m.block {
            DesignBlock::A => e.0 = y[m.row],
            DesignBlock::B => e.1 = y[m.row],
            DesignBlock::AB(i) if i < d => e.2[i] = y[m.row],
            _ => {}
        }
    }
    let samples: Vec<&(f64, f64, Vec<f64>)> = by_sample
        .values()
        .filter(|(a, b, ab)| a.is_finite() && b.is_finite() && ab.iter().all(|v| v.is_finite()))
        .collect();
    let n = samples.len();
    let indices = |pick: &[usize], i: usize| -> (f64, f64) {
        let m = mean(pick.iter().flat_map(|&j| [samples[j].0, samples[j].1]));
        let var = mean(
            pick.iter()
                .flat_map(|&j| [samples[j].0, samples[j].1])
                .map(|v| (v - m) * (v - m)),
        );
        if var.is_nan() || var <= 0.0 {
            return (f64::NAN, f64::NAN);
        }
        // f_B centred on the mean: the same expectation, as E[f_ABi − f_A]
        // is 0, but without the term m·(f_ABi − f_A), whose variance
        // swamps the estimate of a figure far from zero.
        let s1 = mean(
            pick.iter()
                .map(|&j| (samples[j].1 - m) * (samples[j].2[i] - samples[j].0)),
        ) / var;
        let st = mean(pick.iter().map(|&j| {
            let e = samples[j].0 - samples[j].2[i];
            e * e
        })) / (2.0 * var);
        (s1, st)
    };
    let all: Vec<usize> = (0..n).collect();
    let cells = (0..d)
        .map(|i| {
            let (s1, st) = if n > 0 {
                indices(&all, i)
            } else {
                (f64::NAN, f64::NAN)
            };
            let (s1_lo, s1_hi) = if s1.is_finite() {
                bootstrap(n, |p| indices(p, i).0)
            } else {
                (None, None)
            };
            let (st_lo, st_hi) = if st.is_finite() {
                bootstrap(n, |p| indices(p, i).1)
            } else {
                (None, None)
            };
            Cell::Sobol {
                first_order: Estimate {
                    value: finite(s1),
                    low: s1_lo,
                    high: s1_hi,
                },
                total: Estimate {
                    value: finite(st),
                    low: st_lo,
                    high: st_hi,
                },
                samples: n,
            }
        })
        .collect();
    FigureRow {
        figure: figure.to_string(),
        unit: unit.to_string(),
        reference: finite(mean(samples.iter().flat_map(|s| [s.0, s.1]))),
        r_squared: None,
        cells,
    }
}

fn morris_row(figure: &str, unit: &str, y: &[f64], members: &[Member], d: usize) -> FigureRow {
    // Per trajectory: the value at each step, and which factor each step moved.
    let mut steps: BTreeMap<u64, Vec<(f64, Option<usize>, f64)>> = BTreeMap::new();
    for m in members {
        if let DesignBlock::Morris { step, param, delta } = m.block {
            let t = steps
                .entry(m.sample)
                .or_insert_with(|| vec![(f64::NAN, None, 0.0); d + 1]);
            if step <= d {
                t[step] = (y[m.row], param, delta);
            }
        }
    }
    // Elementary effects of each factor, one per trajectory that has both ends.
    let mut effects: Vec<Vec<f64>> = vec![Vec::new(); d];
    for t in steps.values() {
        for k in 1..t.len() {
            let (yk, param, delta) = t[k];
            let prev = t[k - 1].0;
            if let Some(i) = param.filter(|&i| i < d) {
                let ee = (yk - prev) / delta;
                if ee.is_finite() && delta != 0.0 {
                    effects[i].push(ee);
                }
            }
        }
    }
    let cells = effects
        .iter()
        .map(|ee| {
            let n = ee.len();
            let mu_star = mean(ee.iter().map(|e| e.abs()));
            let mu = mean(ee.iter().copied());
            let sigma = if n > 1 {
                (ee.iter().map(|e| (e - mu) * (e - mu)).sum::<f64>() / (n - 1) as f64).sqrt()
            } else {
                f64::NAN
            };
            let (low, high) = bootstrap(n, |p| mean(p.iter().map(|&j| ee[j].abs())));
            Cell::Morris {
                mu_star: Estimate {
                    value: finite(mu_star),
                    low,
                    high,
                },
                mu: finite(mu),
                sigma: finite(sigma),
                trajectories: n,
            }
        })
        .collect();
    let all: Vec<f64> = members
        .iter()
        .map(|m| y[m.row])
        .filter(|v| v.is_finite())
        .collect();
    FigureRow {
        figure: figure.to_string(),
        unit: unit.to_string(),
        reference: finite(mean(all.into_iter())),
        r_squared: None,
        cells,
    }
}

/// Ranks 1..n, ties sharing their mean rank.
fn ranks(x: &[f64]) -> Vec<f64> {
    let mut order: Vec<usize> = (0..x.len()).collect();
    order.sort_by(|&a, &b| x[a].total_cmp(&x[b]));
    let mut r = vec![0.0; x.len()];
    let mut i = 0;
    while i < order.len() {
        let mut j = i;
        while j + 1 < order.len() && x[order[j + 1]] == x[order[i]] {
            j += 1;
        }
        let rank = (i + j) as f64 / 2.0 + 1.0;
        for &k in &order[i..=j] {
            r[k] = rank;
        }
        i = j + 1;
    }
    r
}

fn pearson(a: &[f64], b: &[f64]) -> f64 {
    let (ma, mb) = (mean(a.iter().copied()), mean(b.iter().copied()));
    let (mut sab, mut saa, mut sbb) = (0.0, 0.0, 0.0);
    for (x, y) in a.iter().zip(b) {
        sab += (x - ma) * (y - mb);
        saa += (x - ma) * (x - ma);
        sbb += (y - mb) * (y - mb);
    }
    sab / (saa * sbb).sqrt()
}

fn standardise(x: &[f64]) -> Option<Vec<f64>> {
    let m = mean(x.iter().copied());
    let sd = (x.iter().map(|v| (v - m) * (v - m)).sum::<f64>() / x.len() as f64).sqrt();
    (sd > 0.0).then(|| x.iter().map(|v| (v - m) / sd).collect())
}

fn lhs_row(
    results: &Results,
    figure: &str,
    unit: &str,
    y: &[f64],
    members: &[Member],
) -> FigureRow {
    let ranges = results.plan.design_parameters();
    let d = ranges.len();
    let keep: Vec<&Member> = members.iter().filter(|m| y[m.row].is_finite()).collect();
    let n = keep.len();
    let ys: Vec<f64> = keep.iter().map(|m| y[m.row]).collect();
    let xs: Vec<Vec<f64>> = ranges
        .iter()
        .map(|r| {
            let col = results.runs.number(&r.name).unwrap_or_default();
            keep.iter()
                .map(|m| {
                    let v = col.get(m.row).copied().unwrap_or(f64::NAN);
                    if r.scale == Scale::Log { v.ln() } else { v }
                })
                .collect()
        })
        .collect();
    let spearman: Vec<Option<f64>> = if n > 2 {
        let ry = ranks(&ys);
        xs.iter().map(|x| finite(pearson(&ranks(x), &ry))).collect()
    } else {
        vec![None; d]
    };
    // Least squares on standardised variables: the coefficients are the SRC.
    let (src, r_squared) = match (standardise(&ys), n > d + 1) {
        (Some(zy), true) => {
            let zx: Vec<Option<Vec<f64>>> = xs.iter().map(|x| standardise(x)).collect();
            let cols: Vec<usize> = (0..d).filter(|&i| zx[i].is_some()).collect();
            let a = DMatrix::from_fn(n, cols.len(), |r, c| {
                zx[cols[c]].as_ref().map_or(0.0, |v| v[r])
            });
            let b = DVector::from_vec(zy.clone());
            let ata = a.transpose() * &a;
            let atb = a.transpose() * &b;
            match ata.lu().solve(&atb) {
                Some(beta) => {
                    let fit = &a * &beta;
                    let ss_res: f64 = (0..n).map(|r| (zy[r] - fit[r]).powi(2)).sum();
                    let ss_tot: f64 = zy.iter().map(|v| v * v).sum();
                    let mut src = vec![None; d];
                    for (c, &i) in cols.iter().enumerate() {
                        src[i] = finite(beta[c]);
                    }
                    (src, finite(1.0 - ss_res / ss_tot))
                }
                None => (vec![None; d], None),
            }
        }
        _ => (vec![None; d], None),
    };
    let cells = (0..d)
        .map(|i| Cell::Lhs {
            src: src[i],
            spearman: spearman[i],
            samples: n,
        })
        .collect();
    FigureRow {
        figure: figure.to_string(),
        unit: unit.to_string(),
        reference: finite(mean(ys.iter().copied())),
        r_squared,
        cells,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ranks_share_ties() {
        assert_eq!(ranks(&[3.0, 1.0, 3.0, 2.0]), vec![3.5, 1.0, 3.5, 2.0]);
    }

    #[test]
    fn nearest_takes_the_first_of_equals() {
        assert_eq!(nearest(&[10.0, 20.0, 30.0], 20.0), 1);
        assert_eq!(nearest(&[10.0, 20.0, 30.0], 15.0), 0);
        assert_eq!(nearest(&[10.0, 20.0, 30.0], 99.0), 2);
    }

    #[test]
    fn bootstrap_brackets_the_mean() {
        let xs: Vec<f64> = (0..200).map(|i| (i % 10) as f64).collect();
        let (lo, hi) = bootstrap(xs.len(), |p| mean(p.iter().map(|&j| xs[j])));
        let (lo, hi) = (lo.unwrap(), hi.unwrap());
        assert!(lo < 4.5 && 4.5 < hi && hi - lo < 1.5, "{lo} {hi}");
    }

    #[test]
    fn oat_cell_central_difference() {
        // f = x², at x0 = 2: elasticity 2.
        let x = [1.0, 2.0, 3.0];
        let y = [1.0, 4.0, 9.0];
        let rows = [Some(0), Some(1), Some(2)];
        let Cell::OneAtATime {
            elasticity,
            scheme,
            min,
            max,
            ..
        } = oat_cell(&y, &rows, &x, 1, 4.0)
        else {
            unreachable!()
        };
        assert_eq!(scheme, "central");
        assert!((elasticity.unwrap() - 2.0).abs() < 1e-12);
        assert_eq!((min, max), (Some(1.0), Some(9.0)));
    }
}
