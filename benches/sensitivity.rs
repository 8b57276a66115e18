//! Sensitivity benches: one comfort-index evaluation (30 s at 500 Hz, M151 rig model), the
//! same with its gradient (forward sensitivities of 10 parameters), and the target:
//! a Sobol study of 10 parameters with N = 1024, i.e. 12 288 model runs (aim: < 10 s on
//! 2 cores). Run with `cargo bench --bench sensitivity` (about 10 × one study: a few
//! minutes). Measured 2026-12-12 on the shared 2-core machine under load average ≈ 11 (seven
//! concurrent builds): one evaluation 2.0–3.2 ms, gradient of 10 parameters 24 ms, the Sobol
//! study 39 s; the CPU time of the same 12 288 runs (20 s records) was 6.8 s, i.e. about
//! 5–7 s of wall time on two idle cores for 30 s records.
//!
//! `road_test`: one evaluation of the terrain-path index (`sensitivity --profile`): the M151
//! driven over the 100 m Belgian block at 10 m/s (10.2 s, RK4 at the default 0.25 ms
//! sub-step), then the body simulated on its spindle motion at 200 Hz. Measured 2026-12-17
//! on an AVX2-only AMD EPYC, one core: 14 ms best, up to 25 ms as the shared host's load
//! varies, so the default road-test study of the M151 fixture (10 parameters, 3579
//! evaluations) takes about 30 s on two cores.

use std::f64::consts::PI;
use std::path::Path;
use std::time::Duration;

use criterion::{criterion_group, criterion_main, Criterion};
use roadsim::sensitivity::problem::{Index, IndexWithGradient};
use roadsim::sensitivity::sobol::{sobol_indices, SobolSettings};
use roadsim::sensitivity::vehicle::{ComfortIndex, Excitation, TerrainDesign};
use roadsim::sensitivity::NoProgress;
use roadsim::vehicle::terrain::{Profile, TerrainSettings};
use roadsim::vehicle::Vehicle;

/// The M151 fixture and its 10 `[fit].free` parameters.
fn m151_and_free() -> (Vehicle, Vec<roadsim::vehicle::params::ParamId>) {
    let path = Path::new("fixtures/m151.toml");
    let vehicle = Vehicle::from_toml(include_str!("../fixtures/m151.toml"), path).unwrap();
    let free: Vec<_> = vehicle
        .fit()
        .unwrap()
        .free
        .iter()
        .flat_map(|p| vehicle.expand(p, "bench").unwrap())
        .collect();
    assert_eq!(free.len(), 10);
    (vehicle, free)
}

fn setup() -> ComfortIndex {
    let (vehicle, free) = m151_and_free();
    let fs = 500.0;
    let n = 30 * 500;
    let track = |t: f64, side: f64| -> f64 {
        [
            (1.1, 0.012),
            (2.3, 0.006),
            (4.7, 0.003),
            (9.0, 0.0012),
            (17.0, 0.0005),
        ]
        .iter()
        .enumerate()
        .map(|(i, (f, a))| a * (2.0 * PI * f * t + side * (1.0 + i as f64)).sin())
        .sum()
    };
    let lag = 2.159 / 10.0;
    let col = |side: f64, lag: f64| -> Vec<f64> {
        (0..n).map(|k| track(k as f64 / fs - lag, side)).collect()
    };
    let exc = Excitation {
        dt: 1.0 / fs,
        u: vec![col(0.0, 0.0), col(0.7, 0.0), col(0.0, lag), col(0.7, lag)],
    };
    ComfortIndex::new(&vehicle, &free, "seat", &exc).unwrap()
}

fn benches(c: &mut Criterion) {
    let index = setup();
    let p0 = index.nominal();
    let ranges = index.ranges().unwrap();
    let mut g = c.benchmark_group("comfort_index");
    g.sample_size(20).measurement_time(Duration::from_secs(3));
    g.bench_function("evaluate_30s_500hz", |b| {
        b.iter(|| index.evaluate(&p0).unwrap())
    });
    g.bench_function("gradient_10_params_30s_500hz", |b| {
        b.iter(|| index.evaluate_with_gradient(&p0).unwrap())
    });
    g.finish();
    let mut g = c.benchmark_group("sobol");
    g.sample_size(10)
        .warm_up_time(Duration::from_millis(1))
        .measurement_time(Duration::from_secs(1));
    let settings = SobolSettings {
        samples: 1024,
        bootstrap: 200,
        seed: 1,
    };
    g.bench_function("10_params_n1024_12288_runs", |b| {
        b.iter(|| sobol_indices(&index, &ranges, &settings, &NoProgress).unwrap())
    });
    g.finish();
    // The road test: one evaluation drives the vehicle over the Belgian block (the
    // `sensitivity --profile` default rate, 200 Hz) and simulates the body on its spindles.
    let road = road_test();
    let p0 = road.comfort_index().nominal();
    let mut g = c.benchmark_group("road_test");
    g.sample_size(20).measurement_time(Duration::from_secs(3));
    g.bench_function("evaluate_belgian_block_10m_s_200hz", |b| {
        b.iter(|| road.evaluate(&p0).unwrap())
    });
    g.finish();
}

fn road_test() -> TerrainDesign {
    let (vehicle, free) = m151_and_free();
    let profile_path = Path::new(env!("CARGO_MANIFEST_DIR")).join("fixtures/belgian_block.csv");
    let table = roadsim::io::read_table_with(&profile_path, &["x"], Profile::COLUMNS).unwrap();
    let profile = Profile::from_table(&table).unwrap();
    let settings = TerrainSettings::new(10.0, 200.0).unwrap();
    TerrainDesign::new(&vehicle, &free, "seat", &profile, &settings).unwrap()
}

criterion_group!(sensitivity, benches);
criterion_main!(sensitivity);
