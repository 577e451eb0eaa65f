//! Throughput benchmarks of the hot path (criterion).
//!
//! `cargo bench --bench throughput` runs them all; `cargo bench --bench
//! throughput -- ci` runs the CI-sized group in seconds. Whole-process
//! rates against the peers come from `benches/peers.sh`.

use std::hint::black_box;
use std::path::Path;

use criterion::{BatchSize, Criterion, Throughput, criterion_group, criterion_main};
use drivesweep::lanes::{F64x8, Lanes};
use drivesweep::model::frf_peak::axle_gain_peaks;
use drivesweep::model::linear::LinearModel;
use drivesweep::model::state::LEN;
use drivesweep::model::{Coeffs, Driveline, Mode};
use drivesweep::params::Params;
use drivesweep::simulation::{RunSpec, empty_outcome, simulate, simulate_many};
use drivesweep::solver::SolverOptions;
use drivesweep::sweep::file::SweepSpec;
use drivesweep::sweep::plan::Plan;

/// The runs of a shipped sweep file.
fn sweep_specs(file: &str) -> Vec<RunSpec> {
    let path = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("sweeps")
        .join(file);
    let spec = SweepSpec::load(&path).expect("shipped sweep file loads");
    let plan = Plan::new(&spec).expect("shipped sweep file plans");
    (0..plan.len()).map(|id| plan.run(id).spec).collect()
}

fn stiff_band() -> RunSpec {
    let mut spec = RunSpec::paper_default();
    spec.params
        .set_text("clutch_band_rad_s", "0.05")
        .expect("valid band");
    spec
}

fn rhs(c: &mut Criterion) {
    let d = Driveline::new(&Params::default());
    let mut y = [0.0; LEN];
    y[1] = 50.0;
    y[3] = 49.0;
    y[6] = 3.0;
    let scalar = Coeffs::<f64>::new(&d, Mode::START);
    let lanes = Coeffs::<F64x8>::new(&d, Mode::START);
    let y8 = y.map(F64x8::splat);
    let mut group = c.benchmark_group("rhs");
    group.bench_function("scalar", |b| {
        let mut dy = [0.0; LEN];
        b.iter(|| {
            scalar.rhs(black_box(&y), &mut dy);
            black_box(dy)
        })
    });
    group.throughput(Throughput::Elements(8));
    group.bench_function("lanes_x8", |b| {
        let mut dy = [F64x8::default(); LEN];
        b.iter(|| {
            lanes.rhs(black_box(&y8), &mut dy);
            black_box(dy)
        })
    });
    group.finish();
}

/// The closed-form figures of one run: the linearised model's modes
/// (eigenvalues) and its axle-deflection FRF peak.
fn linear_model(c: &mut Criterion) {
    let mut group = c.benchmark_group("linear_model");
    for (name, spec) in [("paper", RunSpec::paper_default()), ("stiff", stiff_band())] {
        let model = LinearModel::new(&Driveline::new(&spec.params));
        group.bench_function(format!("main_mode_{name}"), |b| {
            b.iter(|| black_box(&model).main_mode())
        });
        group.bench_function(format!("frf_peak_{name}"), |b| {
            b.iter(|| black_box(&model).axle_gain_peak())
        });
    }
    // As a sweep asks for them: W1's and W2's models, eight to a batch.
    for (name, file) in [("w1", "bench-w1.toml"), ("w2", "bench-w2.toml")] {
        let models: Vec<LinearModel> = sweep_specs(file)
            .iter()
            .map(|spec| LinearModel::new(&Driveline::new(&spec.params)))
            .collect();
        group.throughput(Throughput::Elements(models.len() as u64));
        group.bench_function(format!("frf_peaks_{name}"), |b| {
            b.iter(|| {
                for batch in black_box(&models).chunks(F64x8::WIDTH) {
                    black_box(axle_gain_peaks::<F64x8>(batch));
                }
            })
        });
        group.bench_function(format!("main_modes_{name}"), |b| {
            b.iter(|| {
                for model in black_box(&models) {
                    black_box(model.main_mode());
                }
            })
        });
    }
    group.finish();
}

fn single_run(c: &mut Criterion) {
    let options = SolverOptions::default();
    let mut group = c.benchmark_group("single_run");
    for (name, spec) in [
        ("paper_default", RunSpec::paper_default()),
        ("stiff_band_0p05", stiff_band()),
    ] {
        group.bench_function(name, |b| b.iter(|| simulate(black_box(&spec), &options)));
    }
    group.finish();
}

/// The runs of W1 and W2 on one thread, eight lanes at a time: the
/// compute part of `drivesweep run` (no Parquet, no process start).
fn sweep_1000(c: &mut Criterion) {
    let options = SolverOptions::default();
    let mut group = c.benchmark_group("sweep_1000");
    group.sample_size(10);
    for (name, file) in [("w1", "bench-w1.toml"), ("w2", "bench-w2.toml")] {
        let specs = sweep_specs(file);
        group.throughput(Throughput::Elements(specs.len() as u64));
        group.bench_function(name, |b| {
            b.iter_batched_ref(
                || vec![empty_outcome(); specs.len()],
                |out| simulate_many(&specs, &options, out),
                BatchSize::LargeInput,
            )
        });
    }
    group.finish();
}

/// A CI-sized group: the same paths on 64 runs, in seconds.
fn ci(c: &mut Criterion) {
    let options = SolverOptions::default();
    let specs: Vec<RunSpec> = sweep_specs("bench-w2.toml")
        .into_iter()
        .step_by(16)
        .collect();
    let mut group = c.benchmark_group("ci");
    group.sample_size(10);
    group.warm_up_time(std::time::Duration::from_millis(300));
    group.measurement_time(std::time::Duration::from_secs(1));
    group.throughput(Throughput::Elements(specs.len() as u64));
    group.bench_function("sweep_64_stiff", |b| {
        b.iter_batched_ref(
            || vec![empty_outcome(); specs.len()],
            |out| simulate_many(&specs, &options, out),
            BatchSize::LargeInput,
        )
    });
    group.bench_function("single_run", |b| {
        b.iter(|| simulate(black_box(&specs[0]), &options))
    });
    group.finish();
}

criterion_group!(benches, rhs, linear_model, single_run, sweep_1000, ci);
criterion_main!(benches);
