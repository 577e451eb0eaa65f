//! Sweep files and their plans.
//!
//! A sweep file (TOML) describes a set of runs of the model of MODEL.md;
//! [`SweepSpec::load`] reads and checks one, [`Plan::new`] turns it into a
//! lazily decoded list of runs.
//!
//! ```toml
//! name = "figure6"                  # results go to results/<name>/ (default: the file's stem)
//! description = "Speed performance in each gear at different engine torques"
//! duration_s = 30                   # default 30 s
//!
//! [base]                            # overrides of MODEL.md's defaults, for every run
//! road_grade_pct = 0
//! gear_ratios = [3.0, 1.9, 1.3, 1.0, 0.8]
//!
//! [grid]                            # the cartesian product of every axis
//! engine_torque_nm = { start = 20, stop = 200, step = 20 }
//! gear = [1, 2, 3, 4, 5]
//! clutch_band_rad_s = { start = 0.1, stop = 30, count = 7, scale = "log" }
//!
//! [[case]]                          # named runs; each case runs design × grid
//! name = "paper-default"
//! engine_torque_nm = 40             # pins that axis: this case runs gear × clutch_band_rad_s only
//! duration_s = 30
//!
//! [[case]]
//! name = "heavy"
//! vehicle_mass_kg = 1600            # not an axis: the whole grid at 1600 kg
//!
//! [design]                          # optional random design
//! method = "sobol"                  # "sobol", "lhs" or "morris"
//! samples = 512                     # N (sobol: N·(d+2) runs; lhs: N) or trajectories r (morris: r·(d+1))
//! seed = 42                         # default 0
//! levels = 4                        # morris only, even, default 4
//! [design.ranges]
//! clutch_friction_nm = { min = 100, max = 300 }              # scale = "linear" (default) or "log"
//!
//! [output]                          # how results are written; does not change the runs
//! traces = "none"                   # "none" (default), "all", or case names and run ids: ["paper-default", 17]
//! trace_dt_s = 0.01
//! group_by = ["gear", "engine_torque_nm"]    # parameters, "duration_s" or "case"
//! chunk_runs = 1024                 # a multiple of 8
//! ```
//!
//! # Values
//!
//! Every parameter of `PARAM_SPECS` may be set in `[base]`, a `[[case]]`, as
//! a grid axis, or (scalars other than `gear`) as a design range. Numbers
//! may be written as TOML integers or floats, except `gear`, which must be
//! an integer; `gear_ratios` is an array of numbers (a grid axis over it is
//! an array of arrays). `duration_s` is a setting, at the top level, in a
//! case, or as a grid axis. Each value is checked against its parameter's
//! domain where it is written.
//!
//! # Grid axes
//!
//! * A list: the values in the order written (duplicates are a warning).
//! * `{ start, stop, step }` (step > 0): k = (stop − start)/step must be a
//!   whole number to within 1e-9 relative, else the error says which steps
//!   and counts would divide the range; the axis has k + 1 values.
//! * `{ start, stop, count, scale }`: `count` ≥ 1 values, `scale` `"linear"`
//!   (default) or `"log"` (start > 0). `count = 1` is the single value
//!   `start` and requires start = stop (anything else is an error rather
//!   than a silent choice of one end).
//!
//! Ranges go upwards (start ≤ stop; start > stop is an "empty range"
//! error); write a list to go down. With k intervals, value i is
//! `(start·(k−i) + stop·i)/k` (linear) or `exp((ln start·(k−i) + ln
//! stop·i)/k)` (log, with the deterministic fdlibm `exp`/`ln` of
//! [`design`]); value 0 is exactly `start` and value k exactly `stop`. The
//! linear form is exact for whole numbers and gives the nearest double of
//! decimals such as `{ start = 0, stop = 1, step = 0.1 }` (0.3, not
//! 0.30000000000000004). `gear` ranges take integer start, stop and step,
//! not `count`. An axis has at most [`file::MAX_AXIS_VALUES`] values.
//!
//! # The plan: order and precedence
//!
//! Each case runs design points × grid points, where its grid is the
//! product of the axes it does not pin (see below); a part that is absent
//! counts as one (a file without `[[case]]` has one case named `"base"`).
//! Runs are ordered like nested loops: case outermost, then the design
//! point, then the case's grid axes in file order with the last axis
//! varying fastest. `run_id` is the index in that order, so for
//! `[grid] a = [1, 2]` then `b = [10, 20, 30]` the runs 0..6 are (1,10),
//! (1,20), (1,30), (2,10), (2,20), (2,30). Each case's runs are a
//! contiguous block of run ids ([`Plan::case_runs`]).
//!
//! One run's values come from, lowest precedence first: MODEL.md's
//! defaults < `[base]` < its case < the design point < the grid point. So a
//! grid and a design vary around a case. A grid axis the case sets is
//! pinned rather than outranked (below), and two varying sources for one
//! parameter are refused (see Conflicts), so in practice precedence only
//! decides base vs case (the case wins) and base vs a varying source (which
//! wins, with a warning that the base value is unused). The run's duration
//! is its case's `duration_s`, else the top level's, else 30 s, unless
//! `duration_s` is a grid axis the case does not pin.
//!
//! # Cases pin what they set
//!
//! A case that sets a parameter that is a grid axis, or sets `duration_s`
//! while `duration_s` is an axis, pins that axis: the axis is dropped for
//! that case's runs, which are the product of the remaining axes (in file
//! order, last fastest) with the case's value fixed. So a plan has
//!
//! > Σ over cases of (design points × product of the lengths of the axes
//! > the case does not pin)
//!
//! runs, and its cases' blocks may differ in size. In the example above
//! "paper-default" runs 512·3 × 5 × 7 runs, all at 40 N·m, and "heavy"
//! 512·3 × 10 × 5 × 7. This is no error and draws no warning (it is how a
//! case fixes an axis); [`Plan::describe`] gives each case's number of runs
//! and the cases that pin each axis, and [`Plan::pinned_axes`] lists a
//! case's pins. A case may not set a design range: the design's structure
//! (Saltelli's A/B/AB matrices, LHS strata, Morris trajectories) needs every
//! range to take the design's values in every run.
//!
//! # Conflicts and whole-plan checks
//!
//! Errors: a parameter that is both a grid axis and a design range (or two
//! axes, or two ranges); a case that sets a parameter that is a design
//! range; a plan of more than [`plan::MAX_PLAN_RUNS`] runs; a gear that
//! does not exist in the gearbox of some run. The gear check is the only
//! constraint across parameters, and it is made, for each case, over every
//! combination of its gears and its gear-ratio lists (the values of the
//! `gear` and `gear_ratios` axes it does not pin, or its own value), which
//! covers every run without visiting them all.
//!
//! # Errors
//!
//! Every problem is collected as an [`InputError`](crate::error::InputError)
//! with the file, the 1-based line and column of the offending key or
//! value, the dotted key (`grid.engine_torque_nm.step`,
//! `case[2].vehicle_mass_kg`, `design.ranges.clutch_band_rad_s.min`; cases
//! are numbered from 0 in file order) and a message saying what was
//! expected, with the unit, and what was found. Unknown keys anywhere are
//! errors with a suggestion of the closest known key; known keys in the
//! wrong table say where they belong. TOML syntax errors are reported alone
//! with their position.
//!
//! # Hashes
//!
//! [`SweepSpec::file_hash`] is the sha256 of the file's text;
//! [`Plan::hash`] is the sha256 of [`plan::canonical_description`], which
//! covers exactly what determines the runs: two files that plan the same
//! runs in the same order share it, and any change to a run (including
//! which axes a case pins) changes it. Only the plan computes it (loading a
//! sweep file does not), so a command computes it once.

pub mod design;
pub mod exec;
pub mod file;
pub mod merge;
mod placement;
pub mod plan;
pub mod shard;
pub mod submit;

pub use design::{Design, DesignBlock, DesignMethod, DesignPoint, DesignRange, Scale};
pub use file::{
    Axis, AxisValues, Case, Location, OutputSettings, Setting, SweepSpec, TraceSelection,
};
pub use plan::{AxisSummary, DimensionKind, Plan, PlannedRun};

#[cfg(test)]
mod tests {
    use std::path::Path;

    use super::*;

    /// The example at the top of these docs is a valid sweep file.
    #[test]
    fn the_documented_example_plans() {
        let source = include_str!("mod.rs");
        let start = source.find("//! ```toml\n").expect("example") + "//! ```toml\n".len();
        let end = start + source[start..].find("//! ```\n").expect("end of example");
        let text: String = source[start..end]
            .lines()
            .map(|l| {
                l.strip_prefix("//!")
                    .unwrap_or(l)
                    .strip_prefix(' ')
                    .unwrap_or("")
            })
            .map(|l| format!("{l}\n"))
            .collect();
        let spec = SweepSpec::parse(Path::new("figure6.toml"), &text).unwrap();
        let plan = Plan::new(&spec).unwrap();
        let design = 512 * 3;
        assert_eq!(plan.len(), design * 5 * 7 + design * 10 * 5 * 7);
        assert_eq!(plan.case_runs(0), 0..design * 5 * 7);
        let r = plan.run(0);
        assert_eq!(r.case, "paper-default");
        assert_eq!(r.spec.params.engine_torque_nm, 40.0);
        assert_eq!(r.spec.duration_s, 30.0);
        let r = plan.run(design * 5 * 7);
        assert_eq!(r.case, "heavy");
        assert_eq!(r.spec.params.vehicle_mass_kg, 1600.0);
        assert_eq!(r.spec.params.engine_torque_nm, 20.0);
        // Pinning an axis draws no warning (levels is only for morris).
        let keys: Vec<&str> = spec.warnings.iter().map(|w| w.key.as_str()).collect();
        assert_eq!(keys, ["design.levels"]);
    }
}
