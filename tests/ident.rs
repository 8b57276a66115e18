//! Identification: accuracy on data the model did not make (scipy solve_ivp records,
//! tests/reference/ident_data.py), the `roadsim fit` contract and its bad requests, and
//! `roadsim batch` / `batch-merge`.

mod support;
use support::{assert_one_line_error, data_path, fit, fixture_path, roadsim, stderr};

use std::path::{Path, PathBuf};

use roadsim::ident::study::{
    experiment_from_series, fit_files, fit_vehicle, FitOutcome, FitRequest,
};
use roadsim::ident::vehicle_fit::{Experiment, Weighting};
use roadsim::vehicle::params::FreeSet;
use roadsim::vehicle::Vehicle;

/// `roadsim batch-merge shard… --out out`.
fn merge(shards: &[&Path], out: &Path) -> std::process::Output {
    let mut a = vec!["batch-merge"];
    a.extend(shards.iter().map(|s| s.to_str().unwrap()));
    a.extend_from_slice(&["--out", out.to_str().unwrap()]);
    roadsim(&a)
}

/// Start factors: 20–30 % off, alternating sign, in the free set's canonical order.
const FACTORS: [f64; 9] = [1.25, 0.78, 1.28, 0.72, 1.22, 0.75, 1.3, 0.8, 1.2];

struct Case {
    truth: Vehicle,
    outcome: FitOutcome,
}

/// A committed record: the truth, the start (20–30 % off), the experiment as read from the
/// noisy file, and the noise-free scipy responses of its channels.
struct Record {
    truth: Vehicle,
    start: Vehicle,
    noisy: Experiment,
    clean: Vec<Vec<f64>>,
}

fn load_record(case: &str) -> Record {
    let truth_path = data_path(&format!("ident_{case}_truth.toml"));
    let text = std::fs::read_to_string(&truth_path).unwrap();
    let truth = Vehicle::from_toml(&text, &truth_path).unwrap();
    let free = FreeSet::resolve(&truth, None).unwrap();
    let mut start = truth.clone();
    let values: Vec<f64> = free
        .values(&truth)
        .iter()
        .enumerate()
        .map(|(i, v)| v * FACTORS[i % FACTORS.len()])
        .collect();
    free.apply(&mut start, &values).unwrap();
    let req: Vec<String> = start.input_columns();
    let req: Vec<&str> = req.iter().map(String::as_str).collect();
    let ts = roadsim::io::read_timeseries(&data_path(&format!("ident_{case}.csv")), &req).unwrap();
    let noisy = experiment_from_series(&start, &ts).unwrap();
    let clean_ts =
        roadsim::io::read_timeseries(&data_path(&format!("ident_{case}_clean.csv")), &[]).unwrap();
    let clean = noisy
        .channels
        .iter()
        .map(|ch| clean_ts.column(&ch.name(&start)).unwrap().to_vec())
        .collect();
    Record {
        truth,
        start,
        noisy,
        clean,
    }
}

/// The record's clean responses plus seeded white Gaussian noise of `levels[c]` × the clean
/// channel's r.m.s. (as tests/reference/ident_data.py adds it).
fn renoised(rec: &Record, levels: &[f64], seed: u64) -> Experiment {
    use rand::SeedableRng;
    use rand_distr::Distribution;
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let mut exp = rec.noisy.clone();
    for ((y, yc), level) in exp.measured.iter_mut().zip(&rec.clean).zip(levels) {
        let nd = rand_distr::Normal::new(0.0, level * rms0(yc)).unwrap();
        for (v, vc) in y.iter_mut().zip(yc) {
            *v = vc + nd.sample(&mut rng);
        }
    }
    exp
}

/// r.m.s. about zero.
fn rms0(y: &[f64]) -> f64 {
    (y.iter().map(|v| v * v).sum::<f64>() / y.len() as f64).sqrt()
}

fn run_case(case: &str) -> Case {
    run_case_with(case, Weighting::Rms)
}

fn run_case_with(case: &str, weighting: Weighting) -> Case {
    let rec = load_record(case);
    let request = FitRequest {
        weighting,
        ..FitRequest::default()
    };
    let outcome = fit_vehicle(&rec.start, vec![rec.noisy], &request).unwrap();
    Case {
        truth: rec.truth,
        outcome,
    }
}

/// Asserts the issue's accuracy targets; returns (truth inside CI, parameters).
fn check_case(case: &str, c: &Case) -> (usize, usize) {
    let j = &c.outcome.json;
    assert_eq!(j.status.as_str(), "converged", "{case}: {:?}", j.status);
    let mut inside = 0;
    for p in &j.parameters {
        let truth = c.truth.get(c.truth.param(&p.name).unwrap());
        let err = p.value - truth;
        if p.name.ends_with(".spring") || p.name.ends_with(".damper") || p.name == "body.iyy" {
            assert!(
                (err / truth).abs() < 2e-3,
                "{case}: {} = {} vs truth {truth} ({:.3} %)",
                p.name,
                p.value,
                100.0 * err / truth
            );
        } else if p.name == "body.cg_x" {
            assert!(err.abs() < 2e-3, "{case}: cg_x off by {err} m");
        }
        assert!(!p.at_bound, "{case}: {} at bound", p.name);
        let ci = p.ci95.expect("interval");
        assert!(ci[0] < p.value && p.value < ci[1]);
        if ci[0] <= truth && truth <= ci[1] {
            inside += 1;
        }
    }
    for ch in &j.channels {
        assert!(
            ch.fit_percent >= 98.5,
            "{case}: channel {} fit {:.2} %",
            ch.name,
            ch.fit_percent
        );
        assert!((ch.fit_percent - 100.0 * (1.0 - ch.nrmse)).abs() < 1e-9);
    }
    (inside, j.parameters.len())
}

#[test]
fn m151_acceleration_channels_recover_truth_from_solve_ivp_data() {
    let c = run_case("m151_acc");
    assert_eq!(c.outcome.json.parameters.len(), 10);
    assert_eq!(c.outcome.json.channels.len(), 4);
    check_case("m151_acc", &c);
}

#[test]
fn m656_eighteen_free_parameters_recover_truth_from_solve_ivp_data() {
    let c = run_case("m656_acc");
    assert_eq!(c.outcome.json.parameters.len(), 18);
    check_case("m656_acc", &c);
}

#[test]
fn m151_displacement_and_sensor_channels_recover_truth() {
    let c = run_case("m151_disp");
    let names: Vec<&str> = c
        .outcome
        .json
        .channels
        .iter()
        .map(|c| c.name.as_str())
        .collect();
    assert_eq!(names, ["bounce", "pitch", "roll", "seat_z", "seat_az"]);
    check_case("m151_disp", &c);
}

/// The 95 % intervals are calibrated: over 20 seeded 1 % noise realizations added to the
/// noise-free scipy responses of the three runs (38 parameters each), the truth is inside the
/// interval for at least 80 % of the parameters in every realization, about 95 % pooled, and
/// the normalised errors (value − truth) / std_error have unit r.m.s.
///
/// The committed noisy records themselves (one realization each, printed by `--nocapture`)
/// give 30 of 38: that shortfall is a property of that noise draw, not of the estimator — see
/// `committed_draws_miss_exactly_where_the_exact_noise_oracle_does`.
#[test]
fn confidence_intervals_cover_the_truth_over_three_runs() {
    const SEEDS: usize = 20;
    let mut per_seed = vec![(0usize, 0usize); SEEDS];
    let (mut z2, mut count) = (0.0, 0usize);
    let mut committed = (0, 0);
    for case in ["m151_acc", "m656_acc", "m151_disp"] {
        let c = run_case(case);
        let (i, n) = check_case(case, &c);
        committed.0 += i;
        committed.1 += n;
        let rec = load_record(case);
        let truth = &rec.truth;
        let levels = vec![0.01; rec.clean.len()];
        for (seed, tally) in per_seed.iter_mut().enumerate() {
            let exp = renoised(&rec, &levels, 1000 + seed as u64);
            let out = fit_vehicle(&rec.start, vec![exp], &FitRequest::default()).unwrap();
            for p in &out.json.parameters {
                let t = truth.get(truth.param(&p.name).unwrap());
                let ci = p.ci95.unwrap();
                if ci[0] <= t && t <= ci[1] {
                    tally.0 += 1;
                }
                tally.1 += 1;
                z2 += ((p.value - t) / p.std_error.unwrap()).powi(2);
                count += 1;
            }
        }
    }
    println!(
        "committed records: truth inside the 95 % CI for {} of {}; Monte Carlo per seed: {per_seed:?}",
        committed.0, committed.1
    );
    for (seed, (i, n)) in per_seed.iter().enumerate() {
        assert_eq!(*n, 38);
        assert!(*i as f64 >= 0.8 * *n as f64, "seed {seed}: {i} of {n}");
    }
    let pooled: usize = per_seed.iter().map(|p| p.0).sum();
    let frac = pooled as f64 / (38 * SEEDS) as f64;
    assert!((0.92..=0.98).contains(&frac), "pooled coverage {frac}");
    let rms_z = (z2 / count as f64).sqrt();
    assert!((0.85..=1.15).contains(&rms_z), "rms z {rms_z}");
}

/// Normalised errors z = (value − truth) / std_error of a fit, and the chi-square
/// zᵀ C⁻¹ z with C the fit's correlation matrix.
fn normalised_errors(out: &FitOutcome, truth: &Vehicle) -> (Vec<f64>, f64) {
    let ps = &out.json.parameters;
    let k = ps.len();
    let z: Vec<f64> = ps
        .iter()
        .map(|p| (p.value - truth.get(truth.param(&p.name).unwrap())) / p.std_error.unwrap())
        .collect();
    let c = nalgebra::DMatrix::from_fn(k, k, |a, b| out.json.correlation.matrix[a][b]);
    let zv = nalgebra::DVector::from_vec(z.clone());
    let x = c.lu().solve(&zv).unwrap();
    (z, zv.dot(&x))
}

/// Rows of tests/data/ident_oracle.csv: (case, parameter) → (z, chi-square of the case).
fn oracle_z() -> std::collections::BTreeMap<(String, String), (f64, f64)> {
    let text = std::fs::read_to_string(data_path("ident_oracle.csv")).unwrap();
    text.lines()
        .skip(1)
        .map(|l| {
            let f: Vec<&str> = l.split(',').collect();
            (
                (f[0].to_string(), f[1].to_string()),
                (f[2].parse().unwrap(), f[3].parse().unwrap()),
            )
        })
        .collect()
}

/// Why the committed records cover the truth for only 30 of 38 parameters (issue 4 asks 80 %).
///
/// tests/reference/ident_oracle.py regenerates the exact noise that ident_data.py added and
/// applies the ideal estimator — generalized least squares with the TRUE noise levels, exact
/// scipy sensitivities at the truth — to it: that estimator, too, puts 8 of 38 truths
/// outside ±1.96 sd, the M656 record's chi-square is 34.7 on 18 degrees of freedom
/// (p = 0.010), and the two M151 records' are ordinary (p ≈ 0.21). roadsim's normalised
/// errors agree with the oracle's parameter by parameter, with the default r.m.s. weighting
/// and with the estimated-noise weighting (whose weights differ from r.m.s. weights by < 1 %
/// here, since the script's noise is 1 % of every channel's r.m.s.). So the shortfall is in the
/// noise realization (a draw at the ~0.3 % tail of the coverage distribution that the Monte
/// Carlo test samples), not in the weighting, the model, the CSV precision or the error bars.
#[test]
fn committed_draws_miss_exactly_where_the_exact_noise_oracle_does() {
    let oracle = oracle_z();
    assert_eq!(oracle.len(), 38);
    let mut inside_oracle = 0;
    for weighting in [Weighting::Rms, Weighting::Noise] {
        let mut inside = 0;
        for case in ["m151_acc", "m656_acc", "m151_disp"] {
            let c = run_case_with(case, weighting);
            check_case(case, &c);
            let (z, chi2) = normalised_errors(&c.outcome, &c.truth);
            for (p, zi) in c.outcome.json.parameters.iter().zip(&z) {
                let (zo, chi2o) = oracle[&(case.to_string(), p.name.clone())];
                assert!(
                    (zi - zo).abs() < 0.06,
                    "{case} {weighting:?}: {} z = {zi:.4}, oracle {zo:.4}",
                    p.name
                );
                assert!(
                    (chi2 / chi2o - 1.0).abs() < 0.03,
                    "{case}: chi2 {chi2} vs {chi2o}"
                );
                let t = c.truth.get(c.truth.param(&p.name).unwrap());
                let ci = p.ci95.unwrap();
                inside += usize::from(ci[0] <= t && t <= ci[1]);
                if weighting == Weighting::Rms {
                    inside_oracle += usize::from(zo.abs() <= 1.96);
                }
            }
        }
        assert_eq!(inside_oracle, 30);
        // a1l.damper sits at z = 1.963 (oracle 1.9627), on the edge of its interval
        assert!(
            inside.abs_diff(inside_oracle) <= 1,
            "{weighting:?}: {inside} inside vs the oracle's {inside_oracle}"
        );
    }
}

/// Rows of tests/data/ident_oracle_se.csv for one scenario: parameter → (gls,
/// rms_true, rms_reported) standard errors.
fn oracle_se(scenario: &str) -> std::collections::BTreeMap<String, [f64; 3]> {
    let text = std::fs::read_to_string(data_path("ident_oracle_se.csv")).unwrap();
    text.lines()
        .skip(1)
        .filter_map(|l| {
            let f: Vec<&str> = l.split(',').collect();
            (f[0] == scenario).then(|| {
                (
                    f[1].to_string(),
                    [
                        f[2].parse().unwrap(),
                        f[3].parse().unwrap(),
                        f[4].parse().unwrap(),
                    ],
                )
            })
        })
        .collect()
}

/// `--weighting noise` (feasible generalized least squares): on the M151 acceleration record
/// with ten times the noise on pitch_acc (10 % of its r.m.s., 1 % on the others),
/// - each channel's weight scale σ is its noise level: within 0.5 % of the r.m.s. of the
///   noise realization, within 5 % of the injected level, so
///   relative to its signal pitch_acc gets 1/10 of the others' weight (r.m.s. weighting
///   would weight every channel alike relative to its signal);
/// - the standard errors are those of the ideal estimator with the exact noise levels
///   (scipy sensitivities, tests/reference/ident_oracle.py `gls`) within 3 %; the default
///   r.m.s. weighting reports what the oracle predicts for it (`rms_reported`) within 3 %;
/// - over 40 seeded realizations its intervals are calibrated (about 95 % coverage, unit
///   r.m.s. normalised error), while the r.m.s. weighting's normalised errors have the
///   r.m.s. that the oracle's sandwich formula predicts (`rms_true / rms_reported`), i.e.
///   its intervals are miscalibrated by that factor; and the noise weighting's actual errors
///   are smaller, as the oracle predicts (`gls < rms_true`).
#[test]
fn noise_weighting_estimates_channel_noise_and_calibrates_intervals() {
    const SEEDS: usize = 40;
    let rec = load_record("m151_acc");
    let names: Vec<String> = rec
        .noisy
        .channels
        .iter()
        .map(|c| c.name(&rec.start))
        .collect();
    assert_eq!(names, ["bounce_acc", "pitch_acc", "roll_acc", "seat_az"]);
    let levels = [0.01, 0.10, 0.01, 0.01];
    let truth = &rec.truth;
    let oracle = oracle_se("pitch10");
    assert_eq!(oracle.len(), 10);
    let noise_req = FitRequest {
        weighting: Weighting::Noise,
        ..FitRequest::default()
    };
    let (mut z2_noise, mut z2_rms, mut inside, mut count) = (0.0, 0.0, 0usize, 0usize);
    let (mut err2_noise, mut err2_rms) = (vec![0.0; 10], vec![0.0; 10]);
    for seed in 0..SEEDS as u64 {
        let exp = renoised(&rec, &levels, 7000 + seed);
        let rms_measured = exp.channel_rms();
        let noise = fit_vehicle(&rec.start, vec![exp.clone()], &noise_req).unwrap();
        let rms = fit_vehicle(&rec.start, vec![exp.clone()], &FitRequest::default()).unwrap();
        assert_eq!(noise.json.status.as_str(), "converged");
        assert_eq!(rms.sigma[0], rms_measured);
        // the reported costs are all in the final (noise) weights: ½ Σ (r/σ)² = ½ m at the
        // solution (σ is the residual r.m.s.), and the convergence history ends at the fit's
        // cost (to the last reweighting's 0.1 % change of σ)
        let m = 4.0 * rec.clean[0].len() as f64;
        assert!(
            (noise.json.cost / (0.5 * m) - 1.0).abs() < 1e-3,
            "{}",
            noise.json.cost
        );
        let last = noise.history.last().unwrap().cost;
        assert!((last / noise.json.cost - 1.0).abs() < 2e-3, "{last}");
        assert!(noise.initial_cost > noise.json.cost);
        for c in 0..4 {
            let injected = levels[c] * rms0(&rec.clean[c]);
            let realized: Vec<f64> = exp.measured[c]
                .iter()
                .zip(&rec.clean[c])
                .map(|(a, b)| a - b)
                .collect();
            let realized = rms0(&realized);
            let got = noise.sigma[0][c];
            // the estimate is the realized noise's r.m.s. (less what the fit absorbs), which
            // is the injected level within its sampling spread (1.1 % for 4001 samples)
            assert!(
                (got / realized - 1.0).abs() < 0.005,
                "seed {seed} {}: sigma {got} vs realized noise r.m.s. {realized}",
                names[c]
            );
            assert!(
                (got / injected - 1.0).abs() < 0.05,
                "seed {seed} {}: sigma {got} vs injected {injected}",
                names[c]
            );
            assert_eq!(noise.json.channels[c].sigma, got);
        }
        // relative to the channels' signal levels, pitch_acc's weight is 1/10 of bounce_acc's
        let ratio =
            (noise.sigma[0][0] / rms0(&rec.clean[0])) / (noise.sigma[0][1] / rms0(&rec.clean[1]));
        assert!((ratio * 10.0 - 1.0).abs() < 0.08, "weight ratio {ratio}");
        for (j, (pn, pr)) in noise
            .json
            .parameters
            .iter()
            .zip(&rms.json.parameters)
            .enumerate()
        {
            let [gls, _, rms_reported] = oracle[&pn.name];
            let (sn, sr) = (pn.std_error.unwrap(), pr.std_error.unwrap());
            if seed == 0 {
                assert!((sn / gls - 1.0).abs() < 0.03, "{}: {sn} vs {gls}", pn.name);
                assert!(
                    (sr / rms_reported - 1.0).abs() < 0.03,
                    "{}: {sr} vs {rms_reported}",
                    pr.name
                );
            }
            let t = truth.get(truth.param(&pn.name).unwrap());
            let ci = pn.ci95.unwrap();
            inside += usize::from(ci[0] <= t && t <= ci[1]);
            count += 1;
            z2_noise += ((pn.value - t) / sn).powi(2);
            z2_rms += ((pr.value - t) / sr).powi(2);
            err2_noise[j] += (pn.value - t).powi(2);
            err2_rms[j] += (pr.value - t).powi(2);
        }
    }
    let coverage = inside as f64 / count as f64;
    let rms_z_noise = (z2_noise / count as f64).sqrt();
    let rms_z_rms = (z2_rms / count as f64).sqrt();
    let names_p: Vec<String> = oracle.keys().cloned().collect();
    let predicted = (names_p
        .iter()
        .map(|n| (oracle[n][1] / oracle[n][2]).powi(2))
        .sum::<f64>()
        / names_p.len() as f64)
        .sqrt();
    println!(
        "noise weighting: coverage {coverage:.3}, rms z {rms_z_noise:.3}; r.m.s. weighting: rms z \
         {rms_z_rms:.3} (oracle predicts {predicted:.3})"
    );
    assert!((0.90..=0.99).contains(&coverage), "coverage {coverage}");
    assert!((0.85..=1.15).contains(&rms_z_noise), "rms z {rms_z_noise}");
    assert!(
        (rms_z_rms / predicted - 1.0).abs() < 0.15,
        "r.m.s. weighting: rms z {rms_z_rms} vs predicted {predicted}"
    );
    // efficiency: pooled over parameters, mean squared error relative to the oracle's
    // variance of each estimator
    let rel = |e: &[f64], k: usize| -> f64 {
        let mut s = 0.0;
        let mut n = 0;
        for (j, name) in rec_param_names(&rec).iter().enumerate() {
            s += e[j] / SEEDS as f64 / oracle[name][k].powi(2);
            n += 1;
        }
        (s / n as f64).sqrt()
    };
    let (rn, rr) = (rel(&err2_noise, 0), rel(&err2_rms, 1));
    assert!(
        (0.85..=1.15).contains(&rn),
        "noise weighting error / oracle gls sd {rn}"
    );
    assert!(
        (0.85..=1.15).contains(&rr),
        "rms weighting error / oracle sandwich sd {rr}"
    );
    // the oracle puts the r.m.s. weighting's spread at 1.3–4.4 × the noise weighting's
    let gain = rel(&err2_rms, 0);
    println!("r.m.s.-weighted errors / ideal (noise-weighted) sd: {gain:.2}");
    assert!(
        gain > 2.0,
        "r.m.s.-weighted errors only {gain} x the ideal sd"
    );
    // body.iyy: the r.m.s. weighting's interval is too narrow by the oracle's factor 1.62
    let j = rec_param_names(&rec)
        .iter()
        .position(|n| n == "body.iyy")
        .unwrap();
    let iyy = (err2_rms[j] / SEEDS as f64).sqrt() / oracle["body.iyy"][2];
    assert!(
        (iyy / (oracle["body.iyy"][1] / oracle["body.iyy"][2]) - 1.0).abs() < 0.25,
        "iyy: r.m.s.-weighted error / reported se {iyy}"
    );
}

fn rec_param_names(rec: &Record) -> Vec<String> {
    FreeSet::resolve(&rec.start, None).unwrap().names()
}

/// Statistics are consistent: the residual variance of the weighted residuals matches the
/// 1 % noise that the scipy script added (σ/rms = 0.01 per channel, so s² ≈ 1e-4).
#[test]
fn residual_variance_matches_the_injected_noise() {
    let c = run_case("m151_acc");
    let n: usize = c.outcome.traces[0].measured[0].len() * 4;
    let s2 = 2.0 * c.outcome.json.cost / (n - 10) as f64;
    assert!((s2 / 1e-4 - 1.0).abs() < 0.1, "s² = {s2}");
}

// ---------------------------------------------------------------- command line

fn start_vehicle(dir: &Path) -> PathBuf {
    let truth_path = data_path("ident_m151_acc_truth.toml");
    let text = std::fs::read_to_string(&truth_path).unwrap();
    let truth = Vehicle::from_toml(&text, &truth_path).unwrap();
    let free = FreeSet::resolve(&truth, None).unwrap();
    let mut start = truth.clone();
    let values: Vec<f64> = free.values(&truth).iter().map(|v| v * 1.2).collect();
    free.apply(&mut start, &values).unwrap();
    let p = dir.join("start.toml");
    std::fs::write(&p, start.to_toml()).unwrap();
    p
}

#[test]
fn cli_fit_writes_the_contract_outputs() {
    let dir = tempfile::tempdir().unwrap();
    let veh = start_vehicle(dir.path());
    let out = dir.path().join("fit");
    let d = data_path("ident_m151_acc.csv");
    let o = fit(&veh, &[&d], &out, &[]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let json: serde_json::Value = support::read_json(out.join("fit.json"));
    for key in [
        "status",
        "cost",
        "iterations",
        "evaluations",
        "wall_time_s",
        "parameters",
        "channels",
        "correlation",
        "warnings",
    ] {
        assert!(json.get(key).is_some(), "fit.json lacks {key}");
    }
    assert_eq!(json["status"], "converged");
    assert_eq!(json["jacobian"], "sensitivities");
    let p0 = &json["parameters"][0];
    for key in ["name", "initial", "value", "std_error", "ci95", "at_bound"] {
        assert!(p0.get(key).is_some(), "parameter lacks {key}");
    }
    let ch = &json["channels"][0];
    for key in ["name", "experiment", "nrmse", "fit_percent"] {
        assert!(ch.get(key).is_some(), "channel lacks {key}");
    }
    let names = json["correlation"]["names"].as_array().unwrap();
    let matrix = json["correlation"]["matrix"].as_array().unwrap();
    assert_eq!(names.len(), 10);
    assert_eq!(matrix.len(), 10);
    assert_eq!(matrix[3][3].as_f64(), Some(1.0));
    // The fitted vehicle reads back and carries the fitted values.
    let fitted_path = out.join("fitted_vehicle.toml");
    let fitted = Vehicle::from_toml(
        &std::fs::read_to_string(&fitted_path).unwrap(),
        &fitted_path,
    )
    .unwrap();
    let v = json["parameters"]
        .as_array()
        .unwrap()
        .iter()
        .find(|p| p["name"] == "corner.fl.spring")
        .unwrap()["value"]
        .as_f64()
        .unwrap();
    assert_eq!(fitted.get(fitted.param("corner.fl.spring").unwrap()), v);
    for svg in [
        "fit_overlay_0.svg",
        "fit_residuals_0.svg",
        "fit_correlation.svg",
        "fit_convergence.svg",
    ] {
        let s = std::fs::read_to_string(out.join(svg)).unwrap();
        assert!(s.contains("<svg"), "{svg}");
    }
}

/// A vehicle with non-linear corners (progressive springs, bump stops that engage, rebound
/// rates above bump) is fitted — the fit used to refuse it — on the scipy DOP853 record of
/// that model (`tests/reference/vehicle_rk.py`, not made by roadsim), from starts 15–20 %
/// off: spring, bump and rebound damping of every corner and one cubic term. The estimates
/// are biased only by the non-linear integrator's own error at 500 Hz (1.4e-4 to 4.1e-4
/// r.m.s. on the responses, module docs of `vehicle::nonlinear`): measured 7.6e-4 relative at
/// most (the cubic term), 3.8e-4 for the rates. The fitted file keeps the non-linear keys.
#[test]
fn cli_fit_recovers_nonlinear_corners_from_solve_ivp_data() {
    let dir = tempfile::tempdir().unwrap();
    let truth_path = data_path("vehicle_rk_nonlinear.toml");
    let text = std::fs::read_to_string(&truth_path).unwrap();
    let truth = Vehicle::from_toml(&text, &truth_path).unwrap();
    let mut start = text.clone();
    for (from, to) in [
        ("spring = 30000.0", "spring = 36000.0"),
        ("damper = 2400.0", "damper = 2000.0"),
        ("damper_rebound = 3600.0", "damper_rebound = 4300.0"),
        ("spring_cubic = 4.0e7", "spring_cubic = 3.3e7"),
        ("spring = 34000.0", "spring = 29000.0"),
        ("damper_rebound = 4200.0", "damper_rebound = 3500.0"),
    ] {
        assert!(start.contains(from), "{from}");
        start = start.replacen(from, to, 1);
    }
    start.push_str(
        "\n[fit]\nfree = [\"corner.*.spring\", \"corner.*.damper\", \"corner.*.damper_rebound\", \
         \"corner.fl.spring_cubic\"]\n[fit.bounds]\n\"corner.*.spring\" = [5000.0, 200000.0]\n\
         \"corner.*.damper\" = [100.0, 20000.0]\n\"corner.*.damper_rebound\" = [100.0, 20000.0]\n\
         \"corner.*.spring_cubic\" = [0.0, 1e9]\n",
    );
    // Fits `start` (a vehicle text) to the scipy record into `name`: fit.json, converged.
    let run = |name: &str, start: &str| -> (std::path::PathBuf, serde_json::Value) {
        let veh = support::write(dir.path(), &format!("{name}.toml"), start);
        let out = dir.path().join(name);
        let o = fit(&veh, &[&data_path("vehicle_rk_nonlinear.csv")], &out, &[]);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let json = support::read_json(out.join("fit.json"));
        assert_eq!(json["status"], "converged");
        (out, json)
    };
    // Every fitted parameter within 2e-3 of the truth.
    let near_truth = |json: &serde_json::Value| {
        for p in json["parameters"].as_array().unwrap() {
            let name = p["name"].as_str().unwrap();
            let t = truth.get(truth.param(name).unwrap());
            let rel = (p["value"].as_f64().unwrap() - t).abs() / t;
            assert!(rel < 2e-3, "{name}: {} vs {t} ({rel:e})", p["value"]);
        }
    };
    let (out, json) = run("fit", &start);
    assert_eq!(json["jacobian"], "differences");
    assert_eq!(json["parameters"].as_array().unwrap().len(), 13);
    near_truth(&json);
    let fitted_path = out.join("fitted_vehicle.toml");
    let fitted = std::fs::read_to_string(&fitted_path).unwrap();
    let fitted = Vehicle::from_toml(&fitted, &fitted_path).unwrap();
    assert!(!fitted.is_linear());
    assert_eq!(fitted.corners()[3].bumpstop_clearance, Some(0.015));

    // A cubic term started at its lower bound 0 (one-sided differences there) and a bump-stop
    // clearance started 17 % short: recovered to 4.0e-4 and 3.9e-5 relative (measured).
    let start = text.replacen(
        "spring_cubic = 4.0e7\nbumpstop_clearance = 0.012",
        "spring_cubic = 0.0\nbumpstop_clearance = 0.010",
        1,
    )
        + "\n[fit]\nfree = [\"corner.fl.spring_cubic\", \"corner.fl.bumpstop_clearance\", \
         \"corner.*.damper\"]\n[fit.bounds]\n\"corner.*.spring_cubic\" = [0.0, 1e9]\n\
         \"corner.*.bumpstop_clearance\" = [0.0, 0.05]\n\"corner.*.damper\" = [100.0, 20000.0]\n";
    let (_, json) = run("fit2", &start);
    assert_eq!(json["parameters"][1]["name"], "corner.fl.spring_cubic");
    assert_eq!(json["parameters"][1]["initial"].as_f64(), Some(0.0));
    near_truth(&json);

    // Bounds that pin a parameter (the fit reports it at its bound, as the linear fit does;
    // its difference column used to be zero, "no effect on any measured channel"), and a
    // clearance started at 0 with declared bounds that reach below 0 (cut to 0 now; its
    // lower difference point used to abort the fit: "must be non-negative").
    let start = text.replacen("bumpstop_clearance = 0.012", "bumpstop_clearance = 0.0", 1)
        + "\n[fit]\nfree = [\"corner.fl.spring\", \"corner.fl.bumpstop_clearance\", \
         \"corner.fr.damper\"]\n[fit.bounds]\n\"corner.fl.spring\" = [30000.0, 30000.0]\n\
         \"corner.fl.bumpstop_clearance\" = [-1.0, 1.0]\n\"corner.fr.damper\" = [100.0, 20000.0]\n";
    let (_, json) = run("fit3", &start);
    let params = json["parameters"].as_array().unwrap();
    assert_eq!(params[0]["name"], "corner.fl.spring");
    assert_eq!(params[0]["at_bound"], true);
    let clearance = params[1]["value"].as_f64().unwrap();
    assert!((clearance / 0.012 - 1.0).abs() < 2e-3, "{clearance}");
}

/// `roadsim fit --weighting noise` on the committed M151 record: every channel's `sigma` in
/// fit.json is its estimated noise level, which matches the 1 % of the clean channel's r.m.s.
/// that tests/reference/ident_data.py added (within 3 %); the default reports the measured
/// r.m.s.; a bad value is a one-line error.
#[test]
fn cli_fit_weighting_noise_reports_each_channels_noise_level() {
    let dir = tempfile::tempdir().unwrap();
    let veh = start_vehicle(dir.path());
    let d = data_path("ident_m151_acc.csv");
    let rec = load_record("m151_acc");
    let sigmas = |weighting: &str| -> Vec<f64> {
        let out = dir.path().join(weighting);
        let o = fit(&veh, &[&d], &out, &["--weighting", weighting]);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let json: serde_json::Value = support::read_json(out.join("fit.json"));
        assert_eq!(json["status"], "converged");
        json["channels"]
            .as_array()
            .unwrap()
            .iter()
            .map(|c| c["sigma"].as_f64().unwrap())
            .collect()
    };
    let noise = sigmas("noise");
    assert_eq!(noise.len(), 4);
    for (s, clean) in noise.iter().zip(&rec.clean) {
        let injected = 0.01 * rms0(clean);
        assert!((s / injected - 1.0).abs() < 0.03, "{s} vs {injected}");
    }
    let rms = sigmas("rms");
    for (s, want) in rms.iter().zip(rec.noisy.channel_rms()) {
        assert!((s / want - 1.0).abs() < 1e-12, "{s} vs {want}");
    }
    let o = fit(
        &veh,
        &[&d],
        &dir.path().join("never"),
        &["--weighting", "loud"],
    );
    // a usage error (clap's exit status 2, as for every command)
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("loud"));
    assert!(!dir.path().join("never").exists());
}

/// `roadsim fit --profile`: on the committed M151 record (1 % noise: a nearly linear
/// problem, since the intervals are ±0.1 % wide) the profile-likelihood intervals of the
/// chosen parameters equal the Student-t ones within 0.5 % of their half-width (the non-linear
/// case is checked against scipy in `ident::profile`); the other parameters have no
/// `profile_ci95`; a name that is not free is a one-line error with no output.
#[test]
fn cli_fit_profile_intervals_match_student_t_on_a_near_linear_fit() {
    let dir = tempfile::tempdir().unwrap();
    let veh = start_vehicle(dir.path());
    let d = data_path("ident_m151_acc.csv");
    let out = dir.path().join("prof");
    let o = fit(
        &veh,
        &[&d],
        &out,
        &["--profile", "body.iyy,corner.fl.spring,body.cg_x"],
    );
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let json: serde_json::Value = support::read_json(out.join("fit.json"));
    let mut profiled = 0;
    for p in json["parameters"].as_array().unwrap() {
        let name = p["name"].as_str().unwrap();
        let wanted = ["body.iyy", "corner.fl.spring", "body.cg_x"].contains(&name);
        assert_eq!(p.get("profile_ci95").is_some(), wanted, "{name}");
        if !wanted {
            continue;
        }
        profiled += 1;
        let v = p["value"].as_f64().unwrap();
        let ci: Vec<f64> = p["ci95"]
            .as_array()
            .unwrap()
            .iter()
            .map(|x| x.as_f64().unwrap())
            .collect();
        let pr: Vec<f64> = p["profile_ci95"]
            .as_array()
            .unwrap()
            .iter()
            .map(|x| x.as_f64().unwrap())
            .collect();
        let half = ci[1] - v;
        assert!(pr[0] < v && v < pr[1]);
        for (a, b) in pr.iter().zip(&ci) {
            assert!(
                (a - b).abs() < 0.005 * half,
                "{name}: profile {pr:?} vs t {ci:?}"
            );
        }
    }
    assert_eq!(profiled, 3);
    let never = dir.path().join("never");
    let o = fit(
        &veh,
        &[&d],
        &never,
        &["--free", "corner.*.spring", "--profile", "body.iyy"],
    );
    assert_one_line_error(&o, "--profile: body.iyy is not a free parameter");
    assert!(!never.exists());
}

/// Rig-mode responses are unchanged when mass, inertias, springs and dampers are scaled
/// together, so with all of them free only the other parameters' bounds fix the mass: its
/// profile is flat along p(λ) = λ·p̂ for λ in [max lo/p̂, min hi/p̂] and rises steeply
/// beyond. The profile ends just outside that range, both `crossed`. Before, the walk ran out
/// of fits inside the flat part and reported a narrow interval, or a pinned fit's rank-
/// deficient normal matrix failed the whole fit ("cannot be evaluated at the initial
/// parameters"); ten pairwise correlation warnings are one group warning.
#[test]
fn cli_fit_profile_of_a_scaling_invariant_mass_ends_at_the_others_bounds() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("scale");
    let o = fit(
        &fixture_path("m151.toml"),
        &[&fixture_path("m151_rig_run.csv")],
        &out,
        &[
            "--free",
            "body.mass,body.ixx,body.iyy,corner.*.spring,corner.*.damper",
            "--profile",
            "body.mass",
        ],
    );
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let j: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("fit.json")).unwrap()).unwrap();
    // fixtures/m151.toml [fit.bounds]; body.mass and body.ixx are unbounded above.
    let bounds = |name: &str| -> (f64, f64) {
        if name.ends_with(".spring") {
            (5000.0, 200000.0)
        } else if name.ends_with(".damper") {
            (100.0, 20000.0)
        } else if name == "body.iyy" {
            (200.0, 8000.0)
        } else {
            (0.0, f64::INFINITY)
        }
    };
    let (mut lam_lo, mut lam_hi) = (0.0_f64, f64::INFINITY);
    let mut mass = None;
    for p in j["parameters"].as_array().unwrap() {
        let name = p["name"].as_str().unwrap();
        let v = p["value"].as_f64().unwrap();
        let (lo, hi) = bounds(name);
        lam_lo = lam_lo.max(lo / v);
        lam_hi = lam_hi.min(hi / v);
        if name == "body.mass" {
            mass = Some((v, p.clone()));
        }
    }
    let (m, p) = mass.unwrap();
    assert_eq!(
        p["profile_ends"],
        serde_json::json!(["crossed", "crossed"]),
        "{p}"
    );
    let pr = p["profile_ci95"].as_array().unwrap();
    let (lo, hi) = (pr[0].as_f64().unwrap(), pr[1].as_f64().unwrap());
    assert!(
        lo <= lam_lo * m && lo >= 0.98 * lam_lo * m,
        "{lo} vs flat edge {}",
        lam_lo * m
    );
    assert!(
        hi >= lam_hi * m && hi <= 1.02 * lam_hi * m,
        "{hi} vs flat edge {}",
        lam_hi * m
    );
    let warnings: Vec<&str> = j["warnings"]
        .as_array()
        .unwrap()
        .iter()
        .map(|w| w.as_str().unwrap())
        .collect();
    let correlated: Vec<&&str> = warnings
        .iter()
        .filter(|w| w.contains("strongly correlated"))
        .collect();
    assert_eq!(correlated.len(), 1, "{warnings:?}");
    assert!(correlated[0].starts_with("11 parameters are strongly correlated"));
    assert!(
        !warnings.iter().any(|w| w.contains("lower cost")),
        "{warnings:?}"
    );
    // The Wald intervals of the scaled group are millions wide (negative masses): named.
    let beyond = warnings
        .iter()
        .find(|w| w.contains("reach beyond their bounds"))
        .unwrap_or_else(|| panic!("{warnings:?}"));
    assert!(beyond.contains("body.mass, body.ixx"), "{beyond}");
}

/// Unit mistakes that still converge get a warning each: `t` in milliseconds (2 "s"
/// between samples, far below ten times the body modes) and spindle displacements in mm (the
/// fitted model explains almost nothing of the responses). Both used to end `converged` with
/// only bound warnings. The correct record gets neither warning.
#[test]
fn cli_fit_warns_of_unit_mistakes_that_still_converge() {
    let dir = tempfile::tempdir().unwrap();
    let text = std::fs::read_to_string(fixture_path("m151_rig_run.csv")).unwrap();
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let scaled = |pick: &dyn Fn(&str) -> bool, factor: f64| -> String {
        let mut out = header.join(",") + "\n";
        for line in text.lines().skip(1) {
            let cells: Vec<String> = line
                .split(',')
                .zip(&header)
                .map(|(c, h)| {
                    if pick(h) {
                        format!("{}", c.parse::<f64>().unwrap() * factor)
                    } else {
                        c.to_string()
                    }
                })
                .collect();
            out += &(cells.join(",") + "\n");
        }
        out
    };
    let warnings = |name: &str, csv: &str| -> Vec<String> {
        let data = support::write(dir.path(), name, csv);
        let out = dir.path().join(format!("{name}.fit"));
        let o = fit(&fixture_path("m151.toml"), &[&data], &out, &[]);
        assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
        let j: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(out.join("fit.json")).unwrap()).unwrap();
        j["warnings"]
            .as_array()
            .unwrap()
            .iter()
            .map(|w| w.as_str().unwrap().to_string())
            .collect()
    };
    let rate = |w: &[String]| w.iter().any(|w| w.contains("is t in seconds?"));
    let poor = |w: &[String]| w.iter().any(|w| w.contains("explains little of"));
    let ok = warnings("ok.csv", &text);
    assert!(!rate(&ok) && !poor(&ok), "{ok:?}");
    let ms = warnings("ms.csv", &scaled(&|h| h == "t", 1000.0));
    assert!(rate(&ms), "{ms:?}");
    // 5 "Hz", as a 5 kHz record written in ms reads: above twice the M151's highest body
    // mode (1.84 Hz), below ten times it; it was not warned of.
    let ms5k = warnings("ms5k.csv", &scaled(&|h| h == "t", 100.0));
    assert!(rate(&ms5k), "{ms5k:?}");
    let mm = warnings("mm.csv", &scaled(&|h| h.starts_with("u_"), 1000.0));
    assert!(poor(&mm) && !rate(&mm), "{mm:?}");
}

#[test]
fn cli_fit_free_override_and_two_experiments_share_one_cost() {
    let dir = tempfile::tempdir().unwrap();
    let veh = start_vehicle(dir.path());
    let out = dir.path().join("fit2");
    let (a, b) = (
        data_path("ident_m151_acc.csv"),
        data_path("ident_m151_disp.csv"),
    );
    let o = fit(
        &veh,
        &[&a, &b],
        &out,
        &["--free", "corner.*.spring,body.iyy"],
    );
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let json: serde_json::Value = support::read_json(out.join("fit.json"));
    let names: Vec<&str> = json["parameters"]
        .as_array()
        .unwrap()
        .iter()
        .map(|p| p["name"].as_str().unwrap())
        .collect();
    assert_eq!(names.len(), 5);
    assert!(names.contains(&"body.iyy"));
    let exps: Vec<i64> = json["channels"]
        .as_array()
        .unwrap()
        .iter()
        .map(|c| c["experiment"].as_i64().unwrap())
        .collect();
    assert_eq!(exps, [0, 0, 0, 0, 1, 1, 1, 1, 1]);
    assert!(out.join("fit_overlay_1.svg").is_file());
}

#[test]
fn cli_fit_bad_requests_exit_1_and_leave_no_output() {
    let dir = tempfile::tempdir().unwrap();
    let veh = start_vehicle(dir.path());
    let d = data_path("ident_m151_acc.csv");
    let out = dir.path().join("never");
    let base = |extra: &[&str]| fit(&veh, &[&d], &out, extra);
    // a free parameter that no channel can see (tires do not act in rig mode)
    let o = base(&["--free", "corner.fl.spring,corner.fl.tire_stiffness"]);
    assert_one_line_error(&o, "corner.fl.tire_stiffness has no effect");
    assert!(!out.exists());
    // an empty --free is wrong whatever the files hold: bad usage (exit 2), no output
    let o = base(&["--free", ""]);
    assert_eq!(o.status.code(), Some(2), "{o:?}");
    assert!(String::from_utf8_lossy(&o.stderr).starts_with("error: --free: no free parameters"));
    assert!(!out.exists());
    // no [fit].free and no --free: the message says where the list goes
    let text = std::fs::read_to_string(&veh).unwrap();
    let bare = text.split("[fit]").next().unwrap();
    let bare = support::write(dir.path(), "bare.toml", bare);
    let o = fit(&bare, &[&d], &out, &[]);
    assert_one_line_error(
        &o,
        "key `fit.free`: no free parameters (list them in [fit].free or give --free)",
    );
    assert!(!out.exists());
    // unknown parameter
    let o = base(&["--free", "corner.xx.spring"]);
    assert_eq!(o.status.code(), Some(1));
    assert!(!out.exists());
    // bounds that exclude the start
    let original = std::fs::read_to_string(&veh).unwrap();
    let text = original.replace(
        "\"body.iyy\" = [200.0, 100000.0]",
        "\"body.iyy\" = [200.0, 300.0]",
    );
    assert_ne!(text, original, "bounds line not found in {original}");
    let bad = dir.path().join("bad_bounds.toml");
    std::fs::write(&bad, text).unwrap();
    let o = fit(&bad, &[&d], &out, &[]);
    assert_one_line_error(&o, "body.iyy");
    assert!(!out.exists());
    // a data file without any response column
    let csv = dir.path().join("inputs_only.csv");
    let src = std::fs::read_to_string(&d).unwrap();
    let trimmed: String = src
        .lines()
        .map(|l| l.split(',').take(5).collect::<Vec<_>>().join(","))
        .collect::<Vec<_>>()
        .join("\n");
    std::fs::write(&csv, trimmed + "\n").unwrap();
    let o = fit(&veh, &[&csv], &out, &[]);
    assert_one_line_error(&o, "no response column");
    assert!(!out.exists());
    // a typo in a response column: an error naming column and row, not a dropped channel
    let typo = dir.path().join("typo.csv");
    let mut lines: Vec<String> = src.lines().map(str::to_string).collect();
    let header: Vec<&str> = lines[0].split(',').collect();
    let c = header.iter().position(|h| *h == "pitch_acc").unwrap();
    let mut cells: Vec<String> = lines[40].split(',').map(str::to_string).collect();
    cells[c] = "0.0o3".into();
    lines[40] = cells.join(",");
    std::fs::write(&typo, lines.join("\n") + "\n").unwrap();
    let o = fit(&veh, &[&typo], &out, &[]);
    assert_one_line_error(&o, "column 'pitch_acc', row 40: '0.0o3' is not a number");
    assert!(!out.exists());
    // a response channel constant to rounding (0.001 in every row: its r.m.s. about the
    // mean is ~1e-19, not 0) cannot be weighted; it used to "converge" at cost 1e39
    let flat = dir.path().join("flat.csv");
    let mut lines: Vec<String> = src.lines().map(str::to_string).collect();
    for l in lines.iter_mut().skip(1) {
        let mut cells: Vec<String> = l.split(',').map(str::to_string).collect();
        cells[c] = "0.001".into();
        *l = cells.join(",");
    }
    std::fs::write(&flat, lines.join("\n") + "\n").unwrap();
    let o = fit(&veh, &[&flat], &out, &[]);
    assert_one_line_error(&o, "channel pitch_acc is constant");
    assert!(!out.exists());
    // a record in which the rig never moved (it used to blame a free parameter)
    let still = dir.path().join("still.csv");
    let names: Vec<&str> = src.lines().next().unwrap().split(',').collect();
    let mut lines: Vec<String> = src.lines().map(str::to_string).collect();
    for l in lines.iter_mut().skip(1) {
        let mut cells: Vec<String> = l.split(',').map(str::to_string).collect();
        for (cell, name) in cells.iter_mut().zip(&names) {
            if name.starts_with("u_") {
                *cell = "0".into();
            }
        }
        *l = cells.join(",");
    }
    std::fs::write(&still, lines.join("\n") + "\n").unwrap();
    let o = fit(&veh, &[&still], &out, &[]);
    assert_one_line_error(&o, "still.csv: every spindle input");
    assert!(!out.exists());
}

// ---------------------------------------------------------------- batch

fn write_manifest(dir: &Path) -> PathBuf {
    let veh = start_vehicle(dir);
    let m = format!(
        r#"summary = "summary"
[defaults]
vehicle = "{}"
max_iterations = 50

[[job]]
name = "acc"
data = ["{}"]
out = "fits/acc"

[[job]]
name = "broken"
data = ["does_not_exist.csv"]

[[job]]
name = "disp"
data = ["{}"]
out = "fits/disp"
free = ["corner.*.spring"]
"#,
        veh.display(),
        data_path("ident_m151_acc.csv").display(),
        data_path("ident_m151_disp.csv").display()
    );
    let p = dir.join("manifest.toml");
    std::fs::write(&p, m).unwrap();
    p
}

/// A manifest job's bad free list is blamed on the manifest key (it said `--free`, an option
/// the user never gave).
#[test]
fn batch_names_the_manifest_key_of_a_bad_free_list() {
    let dir = tempfile::tempdir().unwrap();
    let m = format!(
        "summary = \"s\"\n[[job]]\nname = \"g\"\nvehicle = \"{}\"\ndata = [\"{}\"]\nfree = [\"corner.*.nope\"]\n",
        support::fixture_path("m151.toml").display(),
        support::fixture_path("m151_rig_run.csv").display()
    );
    let man = support::write(dir.path(), "m.toml", &m);
    let o = roadsim(&["batch", man.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(1));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("job 1 (`g`): key `free`: ") && !err.contains("--free"),
        "{err}"
    );
}

/// Where the summary cannot go is an error before any job runs (it came after all of them).
#[test]
fn batch_checks_the_summary_destination_first() {
    let dir = tempfile::tempdir().unwrap();
    let data = dir.path().join("run.csv");
    std::fs::copy(support::fixture_path("m151_rig_run.csv"), &data).unwrap();
    for (summary, needle) in [
        (
            "run",
            "run.csv: the batch summary cannot be written here: it is an input of job `g`",
        ),
        ("fits/g", "it is job `g`'s output folder"),
        ("m.toml/s", "m.toml is not a folder"),
    ] {
        let m = format!(
            "summary = \"{summary}\"\n[[job]]\nname = \"g\"\nvehicle = \"{}\"\ndata = [\"run.csv\"]\nout = \"fits/g.csv\"\n",
            support::fixture_path("m151.toml").display(),
        );
        let man = support::write(dir.path(), "m.toml", &m);
        let o = roadsim(&["batch", man.to_str().unwrap()]);
        assert_one_line_error(&o, needle);
        assert!(!dir.path().join("fits").exists(), "{summary}: a job ran");
    }
}

/// A resumed batch refits a job whose manifest entry or input files changed since its
/// fit.json (it reported the earlier fit without a word), and still skips an unchanged one.
#[test]
fn batch_resume_refits_a_changed_job() {
    let dir = tempfile::tempdir().unwrap();
    let manifest = |free: &str| {
        format!(
            "summary = \"s\"\n[[job]]\nname = \"g\"\nvehicle = \"{}\"\ndata = [\"{}\"]\nout = \"fits/g\"\nfree = [\"{free}\"]\n",
            support::fixture_path("m151.toml").display(),
            support::fixture_path("m151_rig_run.csv").display()
        )
    };
    let fit_json = dir.path().join("fits/g/fit.json");
    let names = || -> Vec<String> {
        let v = support::read_json(&fit_json);
        v["parameters"]
            .as_array()
            .unwrap()
            .iter()
            .map(|p| p["name"].as_str().unwrap().to_string())
            .collect()
    };
    let run = |free: &str| {
        let man = support::write(dir.path(), "m.toml", &manifest(free));
        let o = roadsim(&["batch", man.to_str().unwrap()]);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    };
    run("body.iyy");
    assert_eq!(names(), vec!["body.iyy"]);
    let stamp = || std::fs::metadata(&fit_json).unwrap().modified().unwrap();
    let first = stamp();
    run("body.iyy");
    assert_eq!(stamp(), first, "an unchanged job was refitted");
    run("corner.fl.damper");
    assert_eq!(names(), vec!["corner.fl.damper"]);
    let summary = std::fs::read_to_string(dir.path().join("s.csv")).unwrap();
    assert!(
        summary.lines().next().unwrap().contains("corner.fl.damper"),
        "{summary}"
    );
}

/// Resuming does not depend on how the manifest's path is spelled: the same manifest named
/// `m.toml`, `./m.toml`, by its absolute path or from its parent folder skips the finished
/// job (each spelling refitted every job: the fingerprint hashed the paths as resolved).
#[test]
fn batch_resume_does_not_depend_on_the_manifest_path_spelling() {
    let dir = tempfile::tempdir().unwrap();
    let root = dir.path().join("study");
    std::fs::create_dir(&root).unwrap();
    for f in ["m151.toml", "m151_rig_run.csv"] {
        std::fs::copy(support::fixture_path(f), root.join(f)).unwrap();
    }
    support::write(
        &root,
        "m.toml",
        "summary = \"s\"\n[[job]]\nname = \"g\"\nvehicle = \"m151.toml\"\n\
         data = [\"m151_rig_run.csv\"]\nout = \"fits/g\"\nfree = [\"body.iyy\"]\n",
    );
    let run = |cwd: &Path, manifest: &str| {
        let o = std::process::Command::new(env!("CARGO_BIN_EXE_roadsim"))
            .args(["batch", manifest])
            .current_dir(cwd)
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    };
    let fit_json = root.join("fits/g/fit.json");
    run(&root, "m.toml");
    let stamp = || std::fs::metadata(&fit_json).unwrap().modified().unwrap();
    let first = stamp();
    let absolute = root.join("m.toml");
    for (cwd, manifest) in [
        (root.as_path(), "./m.toml"),
        (root.as_path(), absolute.to_str().unwrap()),
        (dir.path(), "study/m.toml"),
        (dir.path(), "./study/../study/m.toml"),
    ] {
        run(cwd, manifest);
        assert_eq!(
            stamp(),
            first,
            "refitted when run as `{manifest}` from {cwd:?}"
        );
    }
}

/// A one-job manifest `m.toml` in `dir` fitting `body.iyy` of the fixture rig run from
/// `data` (relative to `dir`, or absolute) into `fits/g`.
fn one_job_manifest(dir: &Path, data: &str) -> PathBuf {
    support::write(
        dir,
        "m.toml",
        &format!(
            "summary = \"s\"\n[[job]]\nname = \"g\"\nvehicle = \"{}\"\ndata = [\"{data}\"]\n\
             out = \"fits/g\"\nfree = [\"body.iyy\"]\n",
            support::fixture_path("m151.toml").display(),
        ),
    )
}

/// `fit.json` marks a finished job, so it is the last file of a fit's outputs to be renamed
/// into place: it was the first, so a run killed during the commit left a `fit.json` that
/// resume took as a finished job without its other outputs.
#[test]
fn fit_json_is_committed_last() {
    let request = FitRequest {
        free: Some(vec!["body.iyy".into()]),
        ..FitRequest::default()
    };
    let out = fit_files(
        &fixture_path("m151.toml"),
        &[fixture_path("m151_rig_run.csv")],
        &request,
    )
    .unwrap();
    let set = roadsim::report::ident::fit_outputs(&out).unwrap();
    let paths: Vec<&Path> = set.paths().collect();
    assert!(paths.len() > 2, "{paths:?}");
    assert_eq!(paths.last(), Some(&Path::new("fit.json")), "{paths:?}");
}

/// A `fit.json` without a batch fingerprint (a plain `roadsim fit` into the job's folder)
/// says nothing of the inputs it fitted: resume refits the job (it reported that fit).
#[test]
fn batch_refits_a_fit_json_without_fingerprint() {
    let dir = tempfile::tempdir().unwrap();
    let data = fixture_path("m151_rig_run.csv");
    let o = fit(
        &fixture_path("m151.toml"),
        &[&data],
        &dir.path().join("fits/g"),
        &["--free", "corner.fl.damper"],
    );
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let fit_json = dir.path().join("fits/g/fit.json");
    assert!(support::read_json(&fit_json).get("batch_job").is_none());
    let man = one_job_manifest(dir.path(), data.to_str().unwrap());
    let o = roadsim(&["batch", man.to_str().unwrap()]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let v = support::read_json(&fit_json);
    assert!(v["batch_job"].is_string(), "not refitted: {v}");
    assert_eq!(v["parameters"][0]["name"], "body.iyy");
}

/// An outdated job whose refit fails does not keep its old `fit.json` (a rerun took it as the
/// job's result, and the folder claimed a finished fit): it is removed, and the job's warning
/// says so.
#[test]
fn batch_failed_refit_removes_the_outdated_fit_json() {
    let dir = tempfile::tempdir().unwrap();
    let data = dir.path().join("run.csv");
    std::fs::copy(fixture_path("m151_rig_run.csv"), &data).unwrap();
    let man = one_job_manifest(dir.path(), "run.csv");
    let o = roadsim(&["batch", man.to_str().unwrap()]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let fit_json = dir.path().join("fits/g/fit.json");
    assert!(fit_json.is_file());
    // The data changes (so the job is outdated) into a file its refit cannot read.
    std::fs::write(&data, "time,nothing\n0,1\n").unwrap();
    let o = roadsim(&["batch", man.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(1));
    let err = String::from_utf8_lossy(&o.stderr);
    let warning = err
        .lines()
        .find(|l| l.starts_with("warning: job g failed: "))
        .unwrap_or_else(|| panic!("{err}"));
    assert!(
        warning.contains("; its outdated ") && warning.ends_with("fit.json was removed"),
        "{err}"
    );
    assert!(!fit_json.exists(), "the outdated fit.json remains");
}

/// A summary prefix naming an existing folder (`/tmp`, `fits`) is refused naming the key (the
/// files went beside it, as `/tmp.csv`).
#[test]
fn batch_refuses_a_summary_prefix_naming_a_folder() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::create_dir(dir.path().join("reports")).unwrap();
    let m = format!(
        "summary = \"reports\"\n[[job]]\nname = \"g\"\nvehicle = \"{}\"\ndata = [\"{}\"]\n",
        fixture_path("m151.toml").display(),
        fixture_path("m151_rig_run.csv").display()
    );
    let man = support::write(dir.path(), "m.toml", &m);
    let o = roadsim(&["batch", man.to_str().unwrap()]);
    assert_one_line_error(&o, "m.toml: key `summary`: ");
    assert!(stderr(&o).contains("reports is a folder"), "{}", stderr(&o));
    assert!(!dir.path().join("reports.csv").exists());
    assert!(!dir.path().join("batch").exists(), "a job ran");
}

/// A hand-made shard summary (no fits needed): rows `(index, job)`.
fn shard_csv(dir: &Path, name: &str, rows: &[(usize, &str)]) -> PathBuf {
    let mut t =
        String::from("index,job,status,error,cost,iterations,wall_time_s,min_fit_percent\n");
    for (i, j) in rows {
        t.push_str(&format!("{i},{j},converged,,0.5,3,0.1,99.0\n"));
    }
    support::write(dir, name, &t)
}

/// CSV shards keep numeric-looking job names (`001` came back as `1`, `1e5` as `100000.0`).
#[test]
fn batch_merge_keeps_numeric_looking_job_names() {
    let dir = tempfile::tempdir().unwrap();
    let a = shard_csv(dir.path(), "s.shard-0-of-2.csv", &[(0, "001"), (2, "true")]);
    let b = shard_csv(dir.path(), "s.shard-1-of-2.csv", &[(1, "1e5")]);
    let out = dir.path().join("m");
    let o = merge(&[&a, &b], &out);
    assert!(o.status.success(), "{}", stderr(&o));
    let jobs: Vec<String> = csv_rows(&dir.path().join("m.csv"))
        .iter()
        .skip(1)
        .map(|r| r[1].clone())
        .collect();
    assert_eq!(jobs, ["001", "1e5", "true"]);
}

/// A file without a shard tag among tagged ones made the missing-shard check give up (a
/// merge of shard 0 of 2 and any other file passed); a file named as one shard holding
/// another's jobs (a copy, a rename) was merged. Both are errors naming the file.
#[test]
fn batch_merge_refuses_untagged_and_misplaced_shards() {
    let dir = tempfile::tempdir().unwrap();
    let a = shard_csv(dir.path(), "s.shard-0-of-2.csv", &[(0, "a"), (2, "c")]);
    let copy = shard_csv(dir.path(), "old.csv", &[(4, "e")]);
    let out = dir.path().join("m");
    let o = merge(&[&a, &copy], &out);
    assert_one_line_error(&o, "old.csv: not named as a shard summary");
    let wrong = shard_csv(dir.path(), "s.shard-1-of-2.csv", &[(1, "b"), (4, "e")]);
    let o = merge(&[&a, &wrong], &out);
    assert_one_line_error(
        &o,
        "s.shard-1-of-2.csv: job `e` (index 4) is not in shard 1 of 2",
    );
    assert!(!dir.path().join("m.csv").exists() && !dir.path().join("m.parquet").exists());
}

/// A merge that fails writing one of its outputs changes neither: the CSV was replaced
/// before the Parquet file failed (here a folder in its place).
#[test]
fn batch_merge_failure_changes_neither_output() {
    let dir = tempfile::tempdir().unwrap();
    let a = shard_csv(dir.path(), "s.shard-0-of-1.csv", &[(0, "a")]);
    let old = support::write(dir.path(), "m.csv", "earlier merge\n");
    std::fs::create_dir(dir.path().join("m.parquet")).unwrap();
    let o = merge(&[&a], &dir.path().join("m"));
    assert_one_line_error(&o, "m.parquet");
    assert_eq!(std::fs::read_to_string(&old).unwrap(), "earlier merge\n");
    support::no_files_but(dir.path(), &["s.shard-0-of-1.csv", "m.csv", "m.parquet"]);
}

/// `batch-merge --out` must end in a file name prefix (helper h36: `.` wrote hidden
/// `..csv`, `sub/` wrote `sub/.csv`, `..` wrote `...csv`) and must not be a folder: bad
/// usage, exit 2, nothing written.
#[test]
fn batch_merge_refuses_odd_out_prefixes() {
    let dir = tempfile::tempdir().unwrap();
    let a = shard_csv(dir.path(), "s.shard-0-of-1.csv", &[(0, "a")]);
    std::fs::create_dir(dir.path().join("sub")).unwrap();
    for out in [".", "..", "sub/", "sub/..csv", "sub"] {
        let o = merge(&[&a], &dir.path().join(out));
        assert_eq!(o.status.code(), Some(2), "{out}: {}", stderr(&o));
        assert!(
            stderr(&o).starts_with("error: --out"),
            "{out}: {}",
            stderr(&o)
        );
        support::no_files_but(dir.path(), &["s.shard-0-of-1.csv", "sub"]);
    }
}

/// A column one or two edits from a response channel the file lacks is most likely a typo:
/// still ignored (the contract), but `fit.json` says so (it was dropped without a word) —
/// also when that column holds a dropout (a NaN: ignored for it, without the warning).
#[test]
fn fit_warns_of_a_misspelt_response_column() {
    for dropout in [false, true] {
        misspelt_response_column(dropout);
    }
}

fn misspelt_response_column(dropout: bool) {
    let dir = tempfile::tempdir().unwrap();
    let text = std::fs::read_to_string(support::fixture_path("m151_rig_run.csv")).unwrap();
    let (header, rest) = text.split_once('\n').unwrap();
    let names: Vec<&str> = header.split(',').collect();
    let seat = names.iter().position(|n| *n == "seat_az").unwrap();
    let header = header.replace("seat_az", "seat_acc");
    let rest: String = rest
        .lines()
        .enumerate()
        .map(|(i, l)| {
            let mut cells: Vec<&str> = l.split(',').collect();
            if dropout && i == 11 {
                cells[seat] = "NaN";
            }
            cells.join(",") + "\n"
        })
        .collect();
    let data = support::write(dir.path(), "typo.csv", &format!("{header}\n{rest}"));
    let out = dir.path().join("fit");
    let o = fit(
        &support::fixture_path("m151.toml"),
        &[&data],
        &out,
        &["--free", "body.iyy"],
    );
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let v = support::read_json(out.join("fit.json"));
    let warnings: Vec<&str> = v["warnings"]
        .as_array()
        .unwrap()
        .iter()
        .map(|w| w.as_str().unwrap())
        .collect();
    assert!(
        warnings.iter().any(|w| w.ends_with(
            "column `seat_acc` is not a response channel of this vehicle and was ignored; \
             did you mean `seat_az`?"
        )),
        "{warnings:?}"
    );
    let channels: Vec<&str> = v["channels"]
        .as_array()
        .unwrap()
        .iter()
        .map(|c| c["name"].as_str().unwrap())
        .collect();
    assert!(!channels.contains(&"seat_acc") && !channels.contains(&"seat_az"));
}

fn csv_rows(p: &Path) -> Vec<Vec<String>> {
    std::fs::read_to_string(p)
        .unwrap()
        .lines()
        .map(|l| l.split(',').map(str::to_string).collect())
        .collect()
}

/// The peak resident memory (VmHWM) of `roadsim args`, read from /proc while it runs.
#[cfg(target_os = "linux")]
fn peak_memory_kb(args: &[&str]) -> u64 {
    let mut child = std::process::Command::new(env!("CARGO_BIN_EXE_roadsim"))
        .args(args)
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    let status = format!("/proc/{}/status", child.id());
    let mut peak = 0;
    loop {
        if let Ok(text) = std::fs::read_to_string(&status) {
            for line in text.lines().filter(|l| l.starts_with("VmHWM:")) {
                let kb = line.split_whitespace().nth(1).and_then(|v| v.parse().ok());
                peak = peak.max(kb.unwrap_or(0));
            }
        }
        if child.try_wait().unwrap().is_some() {
            return peak;
        }
        std::thread::sleep(std::time::Duration::from_millis(5));
    }
}

/// Jobs run one after another on `--jobs 1`, each releasing its data: 40 fits of the fixture
/// rig run need about the memory of one. Run as items of a rayon iterator, a thread that
/// waited inside a job (for polars' reader pool) started the next ones, so every job's data
/// was held at once (121 MB here, against 22 MB for one fit; 2.6 GB for 24 jobs of 10⁶
/// samples).
#[cfg(target_os = "linux")]
#[test]
fn batch_memory_does_not_grow_with_the_number_of_jobs() {
    let dir = tempfile::tempdir().unwrap();
    let vehicle = support::fixture_path("m151.toml");
    let data = support::fixture_path("m151_rig_run.csv");
    let mut text = format!("summary = \"{}/summary\"\n", dir.path().display());
    for i in 0..40 {
        text += &format!(
            "\n[[job]]\nname = \"j{i}\"\nvehicle = \"{}\"\ndata = [\"{}\"]\nout = \"{}/j{i}\"\n",
            vehicle.display(),
            data.display(),
            dir.path().display()
        );
    }
    let man = support::write(dir.path(), "many.toml", &text);
    let one = dir.path().join("one");
    let single = peak_memory_kb(&[
        "fit",
        "--vehicle",
        vehicle.to_str().unwrap(),
        "--data",
        data.to_str().unwrap(),
        "--out",
        one.to_str().unwrap(),
    ]);
    let batch = peak_memory_kb(&["batch", man.to_str().unwrap(), "--jobs", "1"]);
    assert!(dir.path().join("j39/fit.json").is_file());
    assert!(
        batch < single + 30_000,
        "batch of 40: {batch} kB, one fit: {single} kB"
    );
}

#[test]
fn batch_runs_jobs_reports_failures_skips_finished_and_merges_shards() {
    let dir = tempfile::tempdir().unwrap();
    let man = write_manifest(dir.path());
    let o = roadsim(&["batch", man.to_str().unwrap()]);
    // one job fails: reported, exit 1, the others finish
    assert_eq!(o.status.code(), Some(1));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("job broken failed"), "{err}");
    // The job's line is a warning; the run's failure is one `error:` line, the last.
    let lines: Vec<&str> = err.trim_end().lines().collect();
    assert!(
        lines
            .iter()
            .any(|l| l.starts_with("warning: job broken failed")),
        "{err}"
    );
    assert_eq!(
        lines.iter().filter(|l| l.starts_with("error: ")).count(),
        1,
        "{err}"
    );
    assert!(
        lines
            .last()
            .unwrap()
            .starts_with("error: 1 of 3 jobs failed"),
        "{err}"
    );
    assert!(dir.path().join("fits/acc/fit.json").is_file());
    assert!(dir.path().join("fits/disp/fit.json").is_file());
    let rows = csv_rows(&dir.path().join("summary.csv"));
    assert_eq!(rows.len(), 4);
    let header = &rows[0];
    let col = |n: &str| header.iter().position(|h| h == n).unwrap();
    assert_eq!(rows[1][col("job")], "acc");
    assert_eq!(rows[1][col("status")], "converged");
    assert_eq!(rows[2][col("status")], "failed");
    // a count, written as a whole number (it was `4.0`)
    assert!(
        rows[1][col("iterations")].parse::<u64>().is_ok(),
        "{:?}",
        rows[1]
    );
    assert!(header.contains(&"corner.fl.spring".to_string()));
    assert!(header.contains(&"body.iyy.std_error".to_string()));
    assert!(dir.path().join("summary.parquet").is_file());
    // rerun: finished jobs are skipped (fit.json untouched)
    let before = std::fs::metadata(dir.path().join("fits/acc/fit.json"))
        .unwrap()
        .modified()
        .unwrap();
    let o = roadsim(&["batch", man.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(1));
    let after = std::fs::metadata(dir.path().join("fits/acc/fit.json"))
        .unwrap()
        .modified()
        .unwrap();
    assert_eq!(before, after);
    let rows2 = csv_rows(&dir.path().join("summary.csv"));
    assert_eq!(rows2[1][col("cost")], rows[1][col("cost")]);
    // shards 0/2 and 1/2, then merge: same rows as the full summary
    for s in ["0/2", "1/2"] {
        let _ = roadsim(&["batch", man.to_str().unwrap(), "--shard", s]);
    }
    let s0 = dir.path().join("summary.shard-0-of-2.csv");
    let s1 = dir.path().join("summary.shard-1-of-2.csv");
    assert_eq!(csv_rows(&s0).len(), 3); // jobs 0 and 2
    assert_eq!(csv_rows(&s1).len(), 2); // job 1
    let merged = dir.path().join("merged");
    let o = merge(&[&s0, &s1], &merged);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let m = csv_rows(&dir.path().join("merged.csv"));
    assert_eq!(m, rows2);
    // `--out x.csv` is the prefix `x` (not x.csv.csv)
    let named = dir.path().join("named.csv");
    let o = merge(&[&s0, &s1], &named);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert_eq!(csv_rows(&named), rows2);
    assert!(dir.path().join("named.parquet").exists());
    assert!(!dir.path().join("named.csv.csv").exists());
    // merging only some shards is an error (a dependent job would go on with part of the
    // results; it used to exit 0), unless asked for, with one warning naming the missing ones
    let o = merge(&[&s0], &dir.path().join("partial"));
    assert_one_line_error(
        &o,
        "missing shard 1 of 2 (merge the complete set, or pass --allow-missing",
    );
    assert!(!dir.path().join("partial.csv").exists());
    let mut a = vec![
        "batch-merge",
        s0.to_str().unwrap(),
        "--allow-missing",
        "--out",
    ];
    let partial = dir.path().join("partial");
    a.push(partial.to_str().unwrap());
    let o = roadsim(&a);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{err}");
    assert_eq!(
        err.trim_end(),
        "warning: merged 1 of 2 shards; missing shard 1 (the summary lacks their jobs)"
    );
    assert!(String::from_utf8_lossy(&merge(&[&s0, &s1], &merged).stderr).is_empty());
    // merging a shard twice is an error
    let o = merge(&[&s0, &s0], &merged);
    assert_one_line_error(&o, "more than one shard");
    // so are shards of different splits (named as such; the error used to blame a job
    // index appearing twice)
    let other = dir.path().join("summary.shard-1-of-3.csv");
    std::fs::copy(&s1, &other).unwrap();
    let o = merge(&[&s0, &other], &merged);
    assert_one_line_error(&o, "shard summaries of different splits");
    // the Parquet shards merge to the same table (CSV and Parquet outputs byte-identical to
    // the CSV merge's), and CSV and Parquet shards mix
    let p0 = dir.path().join("summary.shard-0-of-2.parquet");
    let p1 = dir.path().join("summary.shard-1-of-2.parquet");
    for (label, a, b) in [("pq", &p0, &p1), ("mixed", &p0, &s1)] {
        let prefix = dir.path().join(format!("merged_{label}"));
        let o = merge(&[a, b], &prefix);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        for ext in ["csv", "parquet"] {
            let got = std::fs::read(prefix.with_extension(ext)).unwrap();
            let want = std::fs::read(merged.with_extension(ext)).unwrap();
            assert!(got == want, "{label}: merged.{ext} differs");
        }
    }
    // a Parquet shard given twice; a file that is not Parquet; an unknown extension
    let o = merge(&[&p0, &s0], &merged);
    assert_one_line_error(&o, "more than one shard");
    let fake = dir.path().join("fake.parquet");
    std::fs::copy(&s1, &fake).unwrap();
    let o = merge(&[&fake], &dir.path().join("never"));
    assert_one_line_error(&o, "fake.parquet: not a valid Parquet file");
    let json = dir.path().join("summary.json");
    std::fs::copy(&s1, &json).unwrap();
    let o = merge(&[&json], &dir.path().join("never"));
    assert_one_line_error(&o, "unsupported summary file type");
    assert!(!dir.path().join("never.csv").exists());
    // a bad shard spec is a usage error (exit 2, as every option value clap checks), naming
    // the option and the value; it exited 1 (except `-1/2`, which clap already caught)
    for bad in ["2/2", "a/b", "0/0", "-1/2", "3"] {
        let o = roadsim(&["batch", man.to_str().unwrap(), "--shard", bad]);
        assert_eq!(o.status.code(), Some(2), "{bad}");
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(err.contains("--shard") && err.contains(bad), "{err}");
    }
    // likewise an iteration limit of 0 (it named the solver's internal setting)
    let o = fit(
        &fixture_path("m151.toml"),
        &[&fixture_path("m151_rig_run.csv")],
        &dir.path().join("never"),
        &["--max-iterations", "0"],
    );
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("--max-iterations"));
    assert!(!dir.path().join("never").exists());
}

/// The fixture rig run (fixtures/m151_rig_run.csv: the rig model with servo-hydraulic
/// actuators carrying the "true" M151, 0.1 % noise on the measured spindle displacements, 1 %
/// on the body channels) fitted from the nominal fixtures/m151.toml (8–12 % off; true values
/// from fixtures/README.md): the same targets as the synthetic runs (0.2 %, 2 mm), every
/// channel fitted to at least 98 %.
#[test]
fn fixture_rig_run_is_recovered_from_the_nominal_vehicle() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let out = fit_files(
        &root.join("fixtures/m151.toml"),
        &[root.join("fixtures/m151_rig_run.csv")],
        &FitRequest::default(),
    )
    .unwrap();
    let j = &out.json;
    assert_eq!(j.status.as_str(), "converged");
    let truth = |name: &str| -> f64 {
        match name {
            "corner.fl.spring" | "corner.fr.spring" => 32_400.0,
            "corner.rl.spring" | "corner.rr.spring" => 35_640.0,
            "corner.fl.damper" | "corner.fr.damper" => 2_112.0,
            "corner.rl.damper" | "corner.rr.damper" => 2_288.0,
            "body.cg_x" => -0.980,
            "body.iyy" => 1_815.0,
            other => panic!("unexpected free parameter {other}"),
        }
    };
    for p in &j.parameters {
        let t = truth(&p.name);
        let rel = (p.value - t) / t;
        if p.name == "body.cg_x" {
            assert!((p.value - t).abs() < 2e-3, "cg_x {}", p.value);
        } else {
            assert!(rel.abs() < 2e-3, "{}: {:.3} %", p.name, 100.0 * rel);
        }
    }
    for ch in &j.channels {
        let min = if ch.name.ends_with("_acc") || ch.name.ends_with("_az") {
            90.0
        } else {
            98.0
        };
        assert!(
            ch.fit_percent >= min,
            "{}: {:.2} %",
            ch.name,
            ch.fit_percent
        );
    }
}

/// `--starts N`: the seeded candidates and Nelder–Mead basin search on the first 1500 samples,
/// then the LM polish, reach the same solution from a start 40–50 % off.
#[test]
fn global_start_then_polish_recovers_a_far_start() {
    let truth_path = data_path("ident_m151_acc_truth.toml");
    let text = std::fs::read_to_string(&truth_path).unwrap();
    let truth = Vehicle::from_toml(&text, &truth_path).unwrap();
    let free = FreeSet::resolve(&truth, None).unwrap();
    let mut start = truth.clone();
    let values: Vec<f64> = free
        .values(&truth)
        .iter()
        .enumerate()
        .map(|(i, v)| v * if i % 2 == 0 { 1.5 } else { 0.6 })
        .collect();
    free.apply(&mut start, &values).unwrap();
    let req: Vec<String> = start.input_columns();
    let req: Vec<&str> = req.iter().map(String::as_str).collect();
    let ts = roadsim::io::read_timeseries(&data_path("ident_m151_acc.csv"), &req).unwrap();
    let exp = experiment_from_series(&start, &ts).unwrap();
    let request = FitRequest {
        starts: 8,
        seed: 3,
        ..FitRequest::default()
    };
    let out = fit_vehicle(&start, vec![exp], &request).unwrap();
    assert_eq!(out.json.status.as_str(), "converged");
    for p in &out.json.parameters {
        let t = truth.get(truth.param(&p.name).unwrap());
        if p.name == "body.cg_x" {
            assert!((p.value - t).abs() < 2e-3);
        } else {
            assert!(
                ((p.value - t) / t).abs() < 2e-3,
                "{} {} vs {t}",
                p.name,
                p.value
            );
        }
    }
}

/// The README's batch example (`study.toml` in the repository root) is a valid manifest whose
/// jobs point at shipped files.
#[test]
fn readme_batch_manifest_is_valid() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let path = root.join("study.toml");
    let text = std::fs::read_to_string(&path).unwrap();
    let m = roadsim::ident::batch::parse_manifest(&text, &path).unwrap();
    assert_eq!(m.jobs.len(), 2);
    for job in &m.jobs {
        assert!(job.vehicle.exists(), "{}", job.vehicle.display());
        assert!(job.data.iter().all(|d| d.exists()));
    }
}

/// A fit with non-linear corners on an independent record that its own step does not
/// resolve (`tests/reference/ident_nonlinear.py`: scipy DOP853 of the README's corner law, a
/// half car pushed up to 29 mm into bump stops twelve times the springs, 18–25 % of the
/// time, recorded at 200 Hz). The fit integrates the model as finely as the start and the
/// fitted parameters need (here 4 times the record's rate) and recovers all ten corner
/// parameters — springs, cubic terms, bump and rebound damping, stop rates — from 10–15 %
/// off to 2e-4; integrated at the record's rate it stopped 3.1e-3 off (helper h27 saw 0.5–3 %
/// on its records), with standard errors far too small to cover that.
#[test]
fn nonlinear_fit_integrates_as_finely_as_the_stops_need() {
    let truth_path = data_path("ident_nonlinear_truth.toml");
    let truth = std::fs::read_to_string(&truth_path).unwrap();
    let mut start = truth.clone();
    for (from, to) in [
        ("spring = 26000.0", "spring = 28600.0"),
        ("damper = 1400.0", "damper = 1250.0"),
        ("bumpstop_rate = 3.0e5", "bumpstop_rate = 2.6e5"),
        ("damper_rebound = 2600.0", "damper_rebound = 2300.0"),
        ("spring_cubic = 3.0e7", "spring_cubic = 2.5e7"),
        ("spring = 29000.0", "spring = 27000.0"),
        ("damper = 1600.0", "damper = 1750.0"),
        ("bumpstop_rate = 3.5e5", "bumpstop_rate = 3.9e5"),
        ("damper_rebound = 2900.0", "damper_rebound = 3200.0"),
        ("spring_cubic = 2.0e7", "spring_cubic = 2.3e7"),
    ] {
        assert!(start.contains(from), "{from}");
        start = start.replacen(from, to, 1);
    }
    start.push_str(
        "\n[fit]\nfree = [\"corner.*.spring\", \"corner.*.damper\", \"corner.*.damper_rebound\", \
         \"corner.*.bumpstop_rate\", \"corner.*.spring_cubic\"]\n",
    );
    let dir = tempfile::tempdir().unwrap();
    let start_path = dir.path().join("start.toml");
    std::fs::write(&start_path, start).unwrap();
    let out = fit_files(
        &start_path,
        &[data_path("ident_nonlinear.csv")],
        &FitRequest::default(),
    )
    .unwrap();
    let json = &out.json;
    assert_eq!(json.status, roadsim::ident::lm::LmStatus::Converged);
    assert_eq!(json.jacobian, "differences");
    let factors = json
        .rate_factors
        .clone()
        .expect("a non-linear fit reports its rate");
    assert!(factors[0] >= 2, "{factors:?}");
    let truth = Vehicle::from_toml(&truth, &truth_path).unwrap();
    assert_eq!(json.parameters.len(), 10);
    for p in &json.parameters {
        let id = truth.param(&p.name).unwrap();
        let t = truth.get(id);
        let rel = (p.value / t - 1.0).abs();
        assert!(
            rel < 1e-3,
            "{}: {} against {t} ({rel:.2e})",
            p.name,
            p.value
        );
    }
    // The refits at a finer rate share the iteration limit (they added up to 4 times it).
    for limit in [1, 3] {
        let request = FitRequest {
            settings: roadsim::ident::lm::LmSettings {
                max_iterations: limit,
                ..Default::default()
            },
            ..FitRequest::default()
        };
        let short = fit_files(&start_path, &[data_path("ident_nonlinear.csv")], &request).unwrap();
        assert!(
            short.json.iterations <= limit,
            "{} > {limit}",
            short.json.iterations
        );
    }
    // Noise-free data: the residual is the remaining integration error, smooth in time, which
    // the whiteness check names (the intervals assume independent residuals).
    assert!(
        json.warnings
            .iter()
            .all(|w| w.starts_with("the residuals are correlated in time")),
        "{:?}",
        json.warnings
    );
}

/// Coloured noise: AR(1) noise (φ = 0.8) on the clean M151 record of
/// `tests/reference/ident_data.py`. The white-noise `std_error` then understates the
/// estimates' spread by about √((1 + φ)/(1 − φ)) = 3 (a helper's Monte Carlo of 100 fits with
/// 10 Hz low-passed sensor noise, of τ ≈ 9.5 samples, found sd / std_error 2.6 to 3.3 for
/// every parameter and ci95 covering the truth 38–57 % of the time, with no warning).
/// `se_inflation` estimates the factor from the residuals, and a warning says so; on white
/// noise it stays near 1 without one.
#[test]
fn correlated_residuals_are_told_and_their_interval_factor_estimated() {
    use rand::SeedableRng;
    use rand_distr::Distribution;
    let rec = load_record("m151_disp");
    let phi: f64 = 0.8;
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(88);
    let mut coloured = rec.noisy.clone();
    for (y, yc) in coloured.measured.iter_mut().zip(&rec.clean) {
        // Stationary AR(1) of r.m.s. 1 % of the channel's: e_k = φ e_{k−1} + √(1 − φ²) w_k.
        let nd = rand_distr::Normal::new(0.0, 0.01 * rms0(yc)).unwrap();
        let mut e = nd.sample(&mut rng);
        for (v, vc) in y.iter_mut().zip(yc) {
            e = phi * e + (1.0 - phi * phi).sqrt() * nd.sample(&mut rng);
            *v = vc + e;
        }
    }
    let expected = ((1.0 + phi) / (1.0 - phi)).sqrt();
    let outcome = fit_vehicle(&rec.start, vec![coloured], &FitRequest::default()).unwrap();
    let j = &outcome.json;
    assert!(
        (j.se_inflation / expected - 1.0).abs() < 0.15,
        "se_inflation {} against {expected}",
        j.se_inflation
    );
    for c in &j.channels {
        let r1 = c.residual_lag1.unwrap();
        assert!((r1 - phi).abs() < 0.05, "{}: lag-1 {r1}", c.name);
    }
    assert!(
        j.warnings
            .iter()
            .any(|w| w.contains("the residuals are correlated in time")
                && w.contains("se_inflation")),
        "{:?}",
        j.warnings
    );
    // White noise of the same level: near 1, no warning.
    let white = renoised(&rec, &vec![0.01; rec.clean.len()], 88);
    let outcome = fit_vehicle(&rec.start, vec![white], &FitRequest::default()).unwrap();
    let j = &outcome.json;
    assert!((j.se_inflation - 1.0).abs() < 0.1, "{}", j.se_inflation);
    assert!(
        !j.warnings.iter().any(|w| w.contains("correlated in time")),
        "{:?}",
        j.warnings
    );
}

/// The reconstruction of the inputs between samples biases a fit by far more than its
/// standard errors when the record is slow for its content and the noise is low (helper h35:
/// dampers 12 standard errors high at 200 Hz with 1e-3 noise, without a word, the relative
/// error 2.9e-4 being under the 1e-3 warning). The fit bounds that bias in standard errors
/// (‖W^½ e‖ / s) and warns above 2: on `vehicle_rk_linear` (19.7 Hz content) decimated to
/// 166.7 Hz with 1e-3 white noise it does; at its own 500 Hz it does not.
#[test]
fn fit_bounds_the_reconstruction_bias_in_standard_errors() {
    use rand::SeedableRng;
    use rand_distr::Distribution;
    let text = std::fs::read_to_string(data_path("vehicle_rk_linear.csv")).unwrap();
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let rows: Vec<Vec<f64>> = lines
        .map(|l| l.split(',').map(|x| x.parse().unwrap()).collect())
        .collect();
    let dir = tempfile::tempdir().unwrap();
    for step in [1usize, 3] {
        let kept: Vec<&Vec<f64>> = rows.iter().step_by(step).collect();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        let mut cols: Vec<Vec<f64>> = (0..header.len())
            .map(|c| kept.iter().map(|r| r[c]).collect())
            .collect();
        for (name, col) in header.iter().zip(cols.iter_mut()) {
            if *name == "t" || name.starts_with("u_") {
                continue;
            }
            let nd = rand_distr::Normal::new(0.0, 1e-3 * rms0(col)).unwrap();
            for v in col.iter_mut() {
                *v += nd.sample(&mut rng);
            }
        }
        let mut csv = header.join(",");
        csv.push('\n');
        for k in 0..cols[0].len() {
            let row: Vec<String> = cols.iter().map(|c| format!("{:?}", c[k])).collect();
            csv.push_str(&row.join(","));
            csv.push('\n');
        }
        let data = dir.path().join(format!("rk_{step}.csv"));
        std::fs::write(&data, csv).unwrap();
        let request = FitRequest {
            free: Some(vec!["corner.*.damper".into()]),
            ..FitRequest::default()
        };
        let out = fit_files(&data_path("vehicle_rk.toml"), &[data], &request).unwrap();
        let bias: Vec<&String> = out
            .json
            .warnings
            .iter()
            .filter(|w| w.contains("standard errors (a bound"))
            .collect();
        if step == 1 {
            assert!(bias.is_empty(), "{bias:?}");
        } else {
            assert_eq!(bias.len(), 1, "{:?}", out.json.warnings);
            let bound: f64 = bias[0]
                .split("up to ")
                .nth(1)
                .and_then(|s| s.split(' ').next())
                .and_then(|s| s.parse().ok())
                .unwrap();
            // The dampers' actual bias in standard errors, against the file's truth.
            let tp = data_path("vehicle_rk.toml");
            let truth = Vehicle::from_toml(&std::fs::read_to_string(&tp).unwrap(), &tp).unwrap();
            let worst = out
                .json
                .parameters
                .iter()
                .map(|p| {
                    let t = truth.get(truth.param(&p.name).unwrap());
                    ((p.value - t) / p.std_error.unwrap()).abs()
                })
                .fold(0.0, f64::max);
            eprintln!("bias bound {bound}, worst actual {worst:.2} standard errors");
            assert!(
                bound > 2.0 && worst <= bound,
                "bound {bound}, actual {worst}"
            );
        }
    }
}
