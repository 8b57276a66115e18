//! Fit benchmarks: the M151 (10 free parameters, 30 s at 500 Hz, 4 channels) and the M656
//! (18 free parameters, 60 s at 500 Hz, 3 channels), each from a start 30 % off the truth.
//! Records are made by the crate's simulator from multisine spindle inputs plus 1 % noise.
//! Also the M151 fit with the noise weighting and with two profile-likelihood intervals.
//!
//! Measured with `RAYON_NUM_THREADS=1 cargo bench --bench ident -- --quick` on an AVX2-only
//! AMD EPYC: M151 25–28 ms, noise weighting 34–36 ms, two profiles 101–106 ms, M656 0.095 s
//! (the aims are 40 ms and 150 ms; the host's speed varies by up to ±25 % between runs). Before the normal-equation dot products were chunked into arrays
//! (they had compiled to scalar code) and the one-thread case stopped handing every block to
//! the rayon pool: 58 ms and 0.22 s.

use criterion::{criterion_group, criterion_main, Criterion};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};

use roadsim::ident::study::{fit_vehicle, FitRequest};
use roadsim::ident::vehicle_fit::{Experiment, Weighting};
use roadsim::vehicle::model::{simulate, Channel};
use roadsim::vehicle::params::FreeSet;
use roadsim::vehicle::Vehicle;

fn setup(truth_file: &str, seconds: f64, channels: &[Channel]) -> (Vehicle, Experiment) {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/data")
        .join(truth_file);
    let text = std::fs::read_to_string(&path).expect("truth vehicle");
    let truth = Vehicle::from_toml(&text, &path).expect("valid vehicle");
    let fs = 500.0;
    let n = (seconds * fs) as usize + 1;
    let dt = 1.0 / fs;
    let mut rng = ChaCha8Rng::seed_from_u64(42);
    let phase = rand_distr::Uniform::new(0.0, std::f64::consts::TAU).expect("range");
    let u: Vec<Vec<f64>> = (0..truth.corners().len())
        .map(|_| {
            let comps: Vec<(f64, f64, f64)> = (0..36)
                .map(|i| {
                    let f = 0.3 * (50.0f64).powf(i as f64 / 35.0);
                    (f, 0.002 / f, phase.sample(&mut rng))
                })
                .collect();
            (0..n)
                .map(|k| {
                    let t = k as f64 * dt;
                    let w = if t < 0.5 {
                        (std::f64::consts::PI * t).sin().powi(2)
                    } else {
                        1.0
                    };
                    w * comps
                        .iter()
                        .map(|(f, a, p)| a * (std::f64::consts::TAU * f * t + p).sin())
                        .sum::<f64>()
                })
                .collect()
        })
        .collect();
    let refs: Vec<&[f64]> = u.iter().map(Vec::as_slice).collect();
    let clean = simulate(&truth, dt, &refs, channels).expect("simulation");
    let measured = clean
        .into_iter()
        .map(|y| {
            let rms = (y.iter().map(|v| v * v).sum::<f64>() / y.len() as f64).sqrt();
            let noise = Normal::new(0.0, 0.01 * rms).expect("noise");
            y.iter().map(|v| v + noise.sample(&mut rng)).collect()
        })
        .collect();
    let free = FreeSet::resolve(&truth, None).expect("free set");
    let mut start = truth.clone();
    let values: Vec<f64> = free
        .values(&truth)
        .iter()
        .enumerate()
        .map(|(i, v)| v * if i % 2 == 0 { 1.3 } else { 0.7 })
        .collect();
    free.apply(&mut start, &values).expect("start");
    let exp = Experiment {
        label: truth_file.into(),
        dt,
        u,
        channels: channels.to_vec(),
        measured,
    };
    (start, exp)
}

fn bench(c: &mut Criterion) {
    let mut g = c.benchmark_group("fit");
    g.sample_size(10);
    let (v151, e151) = setup(
        "ident_m151_acc_truth.toml",
        30.0,
        &[
            Channel::BounceAcc,
            Channel::PitchAcc,
            Channel::RollAcc,
            Channel::SensorAz(0),
        ],
    );
    let req = FitRequest::default();
    g.bench_function("m151_10_free_30s_4ch", |b| {
        b.iter(|| fit_vehicle(&v151, vec![e151.clone()], &req).expect("fit"))
    });
    // the same fit with the (iterated) noise weighting, and with profile-likelihood
    // intervals for two parameters
    let noise = FitRequest {
        weighting: Weighting::Noise,
        ..FitRequest::default()
    };
    g.bench_function("m151_10_free_30s_4ch_noise_weighting", |b| {
        b.iter(|| fit_vehicle(&v151, vec![e151.clone()], &noise).expect("fit"))
    });
    let profile = FitRequest {
        profile: vec!["body.iyy".into(), "corner.fl.spring".into()],
        ..FitRequest::default()
    };
    g.bench_function("m151_10_free_30s_4ch_profile_2", |b| {
        b.iter(|| fit_vehicle(&v151, vec![e151.clone()], &profile).expect("fit"))
    });
    let (v656, e656) = setup(
        "ident_m656_acc_truth.toml",
        60.0,
        &[Channel::BounceAcc, Channel::PitchAcc, Channel::RollAcc],
    );
    g.bench_function("m656_18_free_60s_3ch", |b| {
        b.iter(|| fit_vehicle(&v656, vec![e656.clone()], &req).expect("fit"))
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
