//! Criterion benches of the rig-mode simulation: 60 s at 1 kHz (60 000 samples) for the
//! 4-corner M151 and an 8-corner truck, without and with forward sensitivities for 10
//! parameters. Run: `cargo bench --bench vehicle`.
//!
//! Implementation (see `Simulator`'s docs): everything that does not carry a state from
//! sample to sample — the slopes u̇, the interval forcing, the accelerations, the outputs, the
//! sensitivity forcing and output sensitivities — runs time-vectorised (AVX-512 or AVX2 with
//! FMA, chosen at run time) over chunks of 128 samples; only the recursions are serial, the
//! state's and the sensitivities' alike in the body's modal basis (three 2 × 2 blocks).
//! Per sample the 4-corner state pass is about 190 multiply-adds; each sensitivity group
//! about 250 (132 for its exact forcing `[W_p | Φ_p]`).
//!
//! Measured on the shared 2-core build machine with `RAYON_NUM_THREADS=1` (one core; the
//! machine was loaded by other builds, so these are upper bounds; minimum of 20 runs):
//! 60 s @ 1 kHz, M151: 1.2 ms (before this implementation 3.1–3.5 ms); with 10 sensitivities
//! 12 ms streamed block by block ([`Simulator::run_streaming`], what the fit uses) and 16 ms
//! into a full 38 MB Jacobian buffer (its memory traffic alone is about 4 ms), against
//! 29–39 ms before. The issue's aims are 1 ms and 10 ms on one core.
//!
//! On an AVX2-only AMD EPYC (Zen 3, 2.45 GHz, no AVX-512), one core, on a shared host whose
//! speed varies by up to ±25 % between runs (best of several runs): M151 1.37 ms (2.04 ms
//! before the state recursion kept its state in registers); with 10 sensitivities 15.2 ms
//! into the full 38 MB Jacobian buffer and 13.3 ms streamed, the consumer reading every
//! value (20.6 ms and, with a serial-sum consumer, 20.1 ms before the output tiles, the rank
//! split of ∂q̈'s direct part and the two-sample modal recursion: −16 % on the same host,
//! measured A/B); 8 corners 2.28 ms, 20.6 ms and 17.4 ms. The aims (1 ms, 10 ms) are not
//! reached: the sensitivity pass does about 215 multiply-adds per group and sample (132 of
//! them the exact forcing `[W_p | Φ_p]`) at roughly 65 % of this core's FMA peak, and the
//! state recursion keeps the arithmetic every other simulation path shares bit for bit.
//!
//! Later, same host (A/B, one core, best of three runs each): the input slopes and the
//! finiteness check of the inputs run with 256-bit vectors (their arithmetic has no
//! multiply–add, so the result is the same bit for bit): M151 1.39–1.41 ms against 1.46–1.47
//! ms; 10 sensitivities streamed unchanged within the noise (12.2–12.5 ms). Where the M151's
//! time goes (parts switched off one at a time): the serial 6 × 6 state recursion 0.49 ms —
//! its 36 scalar multiply–adds per sample keep both FMA pipes busy (about 18 cycles a sample),
//! so it is throughput-bound, not latency-bound —, the interval forcing 0.33 ms, q̈ 0.24 ms,
//! the output channels 0.21 ms, the slopes 0.12 ms (before vectorising), the rest 0.2 ms. A
//! prototype recursion in the modal basis (three 2 × 2 blocks, then x = T z) was only 8 %
//! faster overall, and would give up the bit-for-bit agreement with the per-sample paths.
//!
//! Later still, same host (A/B, one core, alternating runs): the state pass now runs in the
//! modal basis too, with the recursion written for AVX2 (state in two registers, rows read
//! and written two samples at a time; profiling showed the dense recursion latency-bound at
//! about 19 cycles a sample, not throughput-bound as thought above), and the output
//! channels come straight from (u, u̇, z) in channel tiles instead of through q, q̈ and a
//! selection pass. Two rounds: M151 0.97 and 0.93 ms (1.38 and 1.35 ms before), 8 corners
//! 1.48 and 1.51 ms (1.90 and 1.81 ms); with 10 sensitivities, streamed, 12.3 ms both times
//! (12.6 ms), 8 corners 16.6–16.9 ms (16.4–17.3 ms, unchanged within the noise). The
//! 1 ms aim is met on this host; the 10 ms aim is not: the sensitivity pass is dominated by
//! its exact forcing (132 multiply-adds per group and sample, already at the FMA peak) and
//! its output tiles. The price: the linear and the non-linear integrator (physical basis)
//! now agree to rounding (5e-14 of each channel's peak), no longer bit for bit.
//!
//! Later again, same host (A/B, one core, eight alternating rounds each, minimum; the host
//! was noisier, ±20 %): the direct part of the acceleration sensitivities now comes from
//! physical sources (`Λ q̈` for a mass or inertia, a spring's or damper's ψ from its corner's
//! deflection: four terms instead of fourteen, `GroupData::set`), and the position geometry
//! terms use only the rows of q the CG moves: 10 sensitivities streamed 11.17 ms against
//! 12.86 ms (−13 %; on the quieter host of the round above that is about 10.7 ms), into the
//! full buffer 12.96 ms against 14.34 ms, 8 corners streamed 14.92 ms against 16.30 ms; the
//! state pass alone unchanged (1.03 against 1.05 ms on this slower day). The
//! exact method's multiply–adds now come to about 1900 per sample for the ten groups (132
//! of each group's ~190 the forcing `[W_p | Φ_p]`), so at this core's FMA peak (8 a cycle)
//! the groups alone take 5.8 ms; with the state pass (0.8 ms at peak), the eleven
//! recursions (shuffle- and latency-bound, about 5 cycles a sample each: 1.35 ms), the
//! per-run discretisation (0.4 ms) and the bench's consumer (0.3–0.65 ms) the floor is
//! about 9 ms: the 10 ms aim would need about 90 % of peak throughout.

use std::hint::black_box;
use std::path::Path;

use criterion::{criterion_group, criterion_main, Criterion};
use roadsim::vehicle::file::Corner;
use roadsim::vehicle::model::{Channel, Simulator};
use roadsim::vehicle::params::ParamId;
use roadsim::vehicle::Vehicle;

const RATE: f64 = 1000.0;
const LEN: usize = 60_000;

fn m151() -> Vehicle {
    let p = Path::new(env!("CARGO_MANIFEST_DIR")).join("fixtures/m151.toml");
    let text = std::fs::read_to_string(&p).expect("fixture");
    Vehicle::from_toml(&text, &p).expect("valid fixture")
}

/// An 8-corner truck on four axles (1.35 m apart), made from the M151 corners.
fn eight_corner() -> Vehicle {
    let base = m151();
    let mut f = base.file().clone();
    f.body.mass = 7000.0;
    f.body.ixx = 4000.0;
    f.body.iyy = 30000.0;
    f.body.cg_x = -2.0;
    let proto: Corner = f.corners[0].clone();
    f.corners = (0..8)
        .map(|i| {
            let mut c = proto.clone();
            c.name = format!("a{}{}", i / 2 + 1, if i % 2 == 0 { "l" } else { "r" });
            c.x = -1.35 * (i / 2) as f64;
            c.y = if i % 2 == 0 { 0.95 } else { -0.95 };
            c.spring = 150000.0;
            c.damper = 9000.0;
            c
        })
        .collect();
    f.fit = None;
    Vehicle::new(f, Path::new("eight.toml")).expect("valid")
}

fn inputs(n: usize) -> Vec<Vec<f64>> {
    (0..n)
        .map(|c| {
            (0..LEN)
                .map(|k| {
                    let t = k as f64 / RATE;
                    0.01 * (2.0 * std::f64::consts::PI * (1.3 + 0.7 * c as f64) * t).sin()
                        + 0.002 * (2.0 * std::f64::consts::PI * 11.0 * t + c as f64).sin()
                })
                .collect()
        })
        .collect()
}

fn ten_params(v: &Vehicle) -> Vec<Vec<ParamId>> {
    let mut names: Vec<String> = vec![
        "body.mass".into(),
        "body.iyy".into(),
        "body.ixx".into(),
        "body.cg_x".into(),
    ];
    for c in v.corners().iter().take(3) {
        names.push(format!("corner.{}.spring", c.name));
        names.push(format!("corner.{}.damper", c.name));
    }
    names
        .iter()
        .map(|n| vec![v.param(n).expect("parameter")])
        .collect()
}

fn bench_vehicle(c: &mut Criterion) {
    for (label, v) in [("4 corners", m151()), ("8 corners", eight_corner())] {
        let u = inputs(v.corners().len());
        let u: Vec<&[f64]> = u.iter().map(Vec::as_slice).collect();
        let channels = Channel::all(&v);
        let mut sim = Simulator::new(&v, 1.0 / RATE, LEN, &channels, &[]).expect("simulator");
        let mut out = vec![0.0; sim.outputs_len()];
        c.bench_function(&format!("rig-mode 60 s @ 1 kHz, {label}"), |b| {
            b.iter(|| {
                sim.run(black_box(&v), &u, &mut out, None).expect("run");
                black_box(&out);
            })
        });
        let groups = ten_params(&v);
        let mut sim = Simulator::new(&v, 1.0 / RATE, LEN, &channels, &groups).expect("simulator");
        let mut out = vec![0.0; sim.outputs_len()];
        let mut jac = vec![0.0; sim.jacobian_len()];
        c.bench_function(
            &format!("rig-mode 60 s @ 1 kHz, {label}, 10 sensitivities"),
            |b| {
                b.iter(|| {
                    sim.run(black_box(&v), &u, &mut out, Some(&mut jac))
                        .expect("run");
                    black_box(&jac);
                })
            },
        );
        c.bench_function(
            &format!("rig-mode 60 s @ 1 kHz, {label}, 10 sensitivities streamed"),
            |b| {
                b.iter(|| {
                    let mut sum = 0.0;
                    sim.run_streaming(black_box(&v), &u, &mut out, &mut |blk| {
                        // Read every value, as a consumer accumulating normal equations
                        // would, eight lanes at a time (a serial sum would be latency-bound
                        // and cost a third of the simulation it follows).
                        for g in 0..10 {
                            for ch in 0..channels.len() {
                                let col = blk.column(g, ch);
                                let mut acc = [0.0f64; 8];
                                let mut it = col.chunks_exact(8);
                                for c in &mut it {
                                    for (a, x) in acc.iter_mut().zip(c) {
                                        *a += x;
                                    }
                                }
                                for (a, x) in acc.iter_mut().zip(it.remainder()) {
                                    *a += x;
                                }
                                sum += acc.iter().sum::<f64>();
                            }
                        }
                    })
                    .expect("run");
                    black_box(sum);
                })
            },
        );
    }
}

criterion_group! {
    name = benches;
    config = Criterion::default().sample_size(20);
    targets = bench_vehicle
}
criterion_main!(benches);
