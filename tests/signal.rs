//! Signal path against independent references: scipy vectors (tests/reference/
//! signal_reference.py → tests/data/signal_*.json), analytic results, and the CLI's error
//! paths for bode, integrate, psd, shape and noise.

mod support;
use support::{assert_one_line_error, assert_usage_error, no_files_but, roadsim, stderr, write};

use std::f64::consts::PI;
use std::path::{Path, PathBuf};

use roadsim::signal::double_integration::DoubleIntegrator;
use roadsim::signal::shape::{
    acceleration_psd, desired_response, fit_shape, paper_eq6, ShapeSettings,
};
use roadsim::signal::stats;
use roadsim::signal::tf::TransferFunction;
use roadsim::signal::welch::Welch;
use serde_json::Value;

fn data(name: &str) -> Value {
    let path = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/data")
        .join(name);
    let text = std::fs::read_to_string(&path).expect("reference data file");
    serde_json::from_str(&text).expect("reference JSON")
}

fn vec_of(v: &Value) -> Vec<f64> {
    v.as_array()
        .expect("array")
        .iter()
        .map(|x| x.as_f64().expect("number"))
        .collect()
}

/// scipy.signal.welch (defaults, nperseg = 256, 255, 1000) to 1e-9 relative.
#[test]
fn welch_matches_scipy() {
    let d = data("signal_welch.json");
    let fs = d["fs"].as_f64().unwrap();
    let x = vec_of(&d["x"]);
    for case in d["cases"].as_array().unwrap() {
        let seg = case["segment"].as_u64().unwrap() as usize;
        let (f_ref, p_ref) = (vec_of(&case["f"]), vec_of(&case["psd"]));
        let mut w = Welch::new(seg).unwrap();
        // Twice through the same workspace: the second call must give the same result.
        let _ = w.psd(&x, fs).unwrap();
        let psd = w.psd(&x, fs).unwrap();
        assert_eq!(psd.f.len(), f_ref.len(), "segment {seg}");
        for k in 0..f_ref.len() {
            assert!((psd.f[k] - f_ref[k]).abs() <= 1e-12 * f_ref[k].max(1.0));
            let rel = (psd.psd[k] - p_ref[k]).abs() / p_ref[k].abs();
            assert!(
                rel < 1e-9,
                "segment {seg} bin {k}: {} vs {}",
                psd.psd[k],
                p_ref[k]
            );
        }
    }
}

/// Parseval for the PSD: with the full record as one rectangular... here with Hann segments
/// the integral of the PSD equals the mean over segments of the windowed energy / Σw², which
/// for the scipy input is checked against the sample variance within the estimator's spread.
#[test]
fn welch_integral_is_variance_of_white_noise() {
    let rec = roadsim::signal::noise::white_noise(11, 0, 1 << 20, 1000.0).unwrap();
    let mut w = Welch::new(4096).unwrap();
    let psd = w.psd(&rec, 1000.0).unwrap();
    let df = 1000.0 / 4096.0;
    let integral: f64 = psd.psd.iter().sum::<f64>() * df;
    let var = stats::variance(&rec);
    assert!((integral / var - 1.0).abs() < 5e-3, "{integral} vs {var}");
    // One-sided PSD 1 unit²/Hz by construction: the mean level over 1–499 Hz is 1.
    let inner: Vec<f64> = psd.psd[5..psd.psd.len() - 5].to_vec();
    let level = stats::mean(&inner);
    assert!((level - 1.0).abs() < 5e-3, "{level}");
}

/// scipy.signal.freqs for G2 (two settings) and eq. 6: magnitude and unwrapped phase.
#[test]
fn freq_response_matches_scipy_freqs() {
    let d = data("signal_freqs.json");
    let f = vec_of(&d["f"]);
    for (name, sys) in d["systems"].as_object().unwrap() {
        let tf = TransferFunction::new(vec_of(&sys["num"]), vec_of(&sys["den"])).unwrap();
        let (m, p) = tf.freq_response(&f);
        let (mr, pr) = (vec_of(&sys["magnitude"]), vec_of(&sys["phase_deg"]));
        for k in 0..f.len() {
            assert!(
                (m[k] - mr[k]).abs() <= 1e-12 * mr[k],
                "{name} |H| at {}",
                f[k]
            );
            assert!(
                (p[k] - pr[k]).abs() <= 1e-9,
                "{name} phase at {}: {} vs {}",
                f[k],
                p[k],
                pr[k]
            );
        }
    }
}

/// The discretised filters against scipy solve_ivp (DOP853, rtol 1e-10) responses to a
/// continuous sum of sines (0.7–23 Hz) from rest, at 500 Hz and 2 kHz, relative to the peak
/// response. The error is the cubic hold's ≈ 0.015 (2πf/fs)⁴ on each component, falling
/// 256× from 500 Hz to 2 kHz.
#[test]
fn filtering_matches_scipy_solve_ivp() {
    let d = data("signal_lsim.json");
    let comps: Vec<(f64, f64, f64)> = d["input"]
        .as_array()
        .unwrap()
        .iter()
        .map(|c| {
            (
                c["amplitude"].as_f64().unwrap(),
                c["f_hz"].as_f64().unwrap(),
                c["phase_rad"].as_f64().unwrap(),
            )
        })
        .collect();
    for case in d["cases"].as_array().unwrap() {
        let tf = TransferFunction::new(vec_of(&case["num"]), vec_of(&case["den"])).unwrap();
        let rate = case["rate_hz"].as_f64().unwrap();
        let n = case["samples"].as_u64().unwrap() as usize;
        let u: Vec<f64> = (0..n)
            .map(|k| {
                let t = k as f64 / rate;
                comps
                    .iter()
                    .map(|(a, f, p)| a * (2.0 * PI * f * t + p).sin())
                    .sum()
            })
            .collect();
        let y = tf.discretize(1.0 / rate).unwrap().filter_vec(&u).unwrap();
        let ks: Vec<usize> = case["k"]
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_u64().unwrap() as usize)
            .collect();
        let yr = vec_of(&case["y"]);
        let scale = yr.iter().fold(0.0f64, |a, v| a.max(v.abs()));
        let err = ks
            .iter()
            .zip(&yr)
            .map(|(&k, r)| (y[k] - r).abs())
            .fold(0.0f64, f64::max)
            / scale;
        // Measured: 3.9e-7 (G2) and 3.8e-7 (eq. 6) at 500 Hz, 9.3e-10 and 8.3e-10 at 2 kHz.
        let bound = if rate < 1000.0 { 6e-7 } else { 1.5e-9 };
        assert!(
            err < bound,
            "{} at {rate} Hz: max error {err:e} of the peak response",
            case["system"]
        );
    }
}

/// numpy references for the statistics.
#[test]
fn statistics_match_numpy() {
    let w = data("signal_welch.json");
    let s = data("signal_stats.json");
    let x = vec_of(&w["x"]);
    let y = vec_of(&s["y"]);
    let acov = stats::cross_covariance(&x, &x, 50).unwrap();
    for (k, r) in vec_of(&s["autocovariance_0_50"]).iter().enumerate() {
        assert!(
            (acov[50 + k] - r).abs() < 1e-12 * r.abs().max(1.0),
            "lag {k}"
        );
    }
    let xcov = stats::cross_covariance(&x, &y, 20).unwrap();
    for (k, r) in vec_of(&s["crosscovariance_m20_20"]).iter().enumerate() {
        assert!(
            (xcov[k] - r).abs() < 1e-12 * r.abs().max(1.0),
            "lag {}",
            k as i64 - 20
        );
    }
    let c = stats::correlation_coefficient(&x, &y).unwrap();
    assert!((c - s["corrcoef"].as_f64().unwrap()).abs() < 1e-13);
    let h = stats::histogram(&x, 20, -3.0, 6.0).unwrap();
    let counts: Vec<u64> = s["histogram"]["counts"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_u64().unwrap())
        .collect();
    assert_eq!(h.counts, counts);
}

/// G2's asymptotes: K ω²/a⁴ below the corner, K/ω² above; they cross at a/2π.
#[test]
fn g2_asymptotes() {
    for (k, a) in [(1.0, 4.0), (2.0, 3.0)] {
        let g = DoubleIntegrator::new(k, a).unwrap();
        let tf = g.transfer_function().unwrap();
        let fc = g.asymptote_crossing_hz();
        assert!((fc - a / (2.0 * PI)).abs() < 1e-15);
        for decade in [1e-3, 1e-2] {
            let lo = fc * decade;
            let r = tf.response_at(lo).norm() / g.low_asymptote(lo);
            // |G2| / (Kω²/a⁴) = 1/(1 + (ω/a)²)² → 1 - 2 (ω/a)².
            assert!((r - 1.0).abs() < 2.1 * decade * decade, "{r}");
            let hi = fc / decade;
            let r = tf.response_at(hi).norm() / g.high_asymptote(hi);
            assert!((r - 1.0).abs() < 2.1 * decade * decade, "{r}");
        }
    }
}

/// Reproduce the paper: S_aa from eq. 6 (eq. 4), desired |H| (eq. 5), shape fit within 1 dB
/// of eq. 6 over 0.5–50 Hz — on the shipped fixture.
#[test]
fn shape_fit_of_fixture_psd_matches_eq6() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("fixtures/field_psd.csv");
    let text = std::fs::read_to_string(&path).unwrap();
    let mut lines = text.lines();
    assert_eq!(lines.next(), Some("f,psd"));
    let (f, p): (Vec<f64>, Vec<f64>) = lines
        .map(|l| {
            let (a, b) = l.split_once(',').unwrap();
            (a.parse::<f64>().unwrap(), b.parse::<f64>().unwrap())
        })
        .unzip();
    let (f, p) = (f.as_slice(), p.as_slice());
    // The fixture is eq. 4 of eq. 6 (written by numpy with full precision).
    let expect = acceleration_psd(&paper_eq6(), f);
    for (a, b) in p.iter().zip(&expect) {
        assert!((a - b).abs() <= 1e-9 * b.abs().max(1e-300));
    }
    let d = desired_response(f, p).unwrap();
    let fit = fit_shape(&d.f, &d.magnitude, &ShapeSettings::default()).unwrap();
    assert!(fit.max_error_db < 1.0);
    let grid: Vec<f64> = (0..=300)
        .map(|i| 0.5 * 10f64.powf(2.0 * i as f64 / 300.0))
        .collect();
    let (a, _) = fit.tf.freq_response(&grid);
    let (b, _) = paper_eq6().freq_response(&grid);
    for (x, y) in a.iter().zip(&b) {
        assert!((20.0 * (x / y).log10()).abs() < 1.0);
    }
}

/// On a PSD as users measure it — scipy's Welch estimate of a record of a known order-5/3
/// process (`tests/reference/shape_welch.py`) — the fit reaches the least-squares optimum that
/// scipy finds from 40 random starts, and so scores better than the true H on the same data.
/// With its former four starts it stopped in a local minimum at 3.66 dB r.m.s. (14.3 dB max).
#[test]
fn shape_reaches_the_optimum_on_a_welch_psd() {
    let reference: Value = serde_json::from_str(
        &std::fs::read_to_string(support::data_path("shape_welch_o5.json")).unwrap(),
    )
    .unwrap();
    let table =
        roadsim::io::read_table(&support::data_path("shape_welch_o5.csv"), &["f", "psd"]).unwrap();
    let d = desired_response(table.column("f").unwrap(), table.column("psd").unwrap()).unwrap();
    let fit = fit_shape(
        &d.f,
        &d.magnitude,
        &ShapeSettings {
            order: 5,
            num_order: Some(3),
            band_hz: (0.2, 70.0),
            ..ShapeSettings::default()
        },
    )
    .unwrap();
    let best = reference["scipy_best_rms_db"].as_f64().unwrap();
    let truth = reference["true_rms_db"].as_f64().unwrap();
    // Measured: 1.2943296490402 dB against scipy's 1.2943296490433 dB.
    assert!(
        fit.rms_error_db <= best * (1.0 + 1e-9),
        "{} vs {best}",
        fit.rms_error_db
    );
    assert!(fit.rms_error_db < truth);
    assert!(fit.tf.is_stable().unwrap());
}

/// Filtered noise: output variance = ∫|H|² df and output PSD = |H|² (eq. 2 with S_nn = 1),
/// in the shaping band and up to the Nyquist frequency.
#[test]
fn noise_output_matches_h_squared() {
    let tf = paper_eq6();
    let rate = 500.0;
    let rec = roadsim::signal::noise::filtered_noise(
        &tf,
        &roadsim::signal::noise::NoiseSettings {
            duration_s: 2000.0,
            rate_hz: rate,
            seed: 5,
            channels: 2,
            warmup_s: None,
        },
    )
    .unwrap();
    let x = &rec.channels[0];
    // Analytic variance ∫₀^∞ |H(j2πf)|² df by a fine trapezoid to 10 kHz (tail < 1e-9).
    let nf = 2_000_000;
    let df = 1e4 / nf as f64;
    let grid: Vec<f64> = (0..=nf).map(|k| k as f64 * df).collect();
    let (m, _) = tf.freq_response(&grid);
    let theory: f64 = m.iter().map(|v| v * v).sum::<f64>() * df - 0.5 * df * m[0] * m[0];
    // The library's quadrature to the Nyquist frequency (what the validation figure draws);
    // the tail above 250 Hz is about 3e-9 of it.
    let design = tf.band_power(0.5 * rate).unwrap();
    assert!((design / theory - 1.0).abs() < 1e-6, "{design} vs {theory}");
    let svg = roadsim::report::signal::noise_validation(&rec, &tf, rate).unwrap();
    assert!(
        svg.contains(&format!(
            "Gaussian of the design, σ = {:.4e}",
            design.sqrt()
        )),
        "the validation figure's PDF is not the design's"
    );
    let v = stats::variance(x);
    // 1e6 samples, correlation time ~ 0.4 s (pole at -2.5 rad/s): ~ 2500 independent blocks,
    // relative standard error ~ 3 %; allow 10 %.
    assert!((v / theory - 1.0).abs() < 0.10, "{v} vs {theory}");
    let mut w = Welch::new(4096).unwrap();
    let psd = w.psd(x, rate).unwrap();
    // Average the PSD/|H|² ratio over 0.5–50 Hz bins (≈ 800 bins × 243 segments).
    let (mut sum, mut cnt) = (0.0, 0.0);
    for (f, p) in psd.f.iter().zip(&psd.psd) {
        if (0.5..=50.0).contains(f) {
            sum += p / tf.response_at(*f).norm_sqr();
            cnt += 1.0;
        }
    }
    let ratio = sum / cnt;
    assert!((ratio - 1.0).abs() < 0.03, "{ratio}");
    // Up to the Nyquist frequency too: before the droop equaliser these bands held 0.86 and
    // 0.65 of |H|² (measured with the former build; the cubic hold's kernel falls off there).
    for (lo, hi) in [(100.0, 150.0), (150.0, 240.0)] {
        let (mut sum, mut cnt) = (0.0, 0.0);
        for (f, p) in psd.f.iter().zip(&psd.psd) {
            if (lo..=hi).contains(f) {
                sum += p / tf.response_at(*f).norm_sqr();
                cnt += 1.0;
            }
        }
        let ratio = sum / cnt;
        assert!((ratio - 1.0).abs() < 0.03, "{lo}-{hi} Hz: {ratio}");
    }
    let r = stats::correlation_coefficient(x, &rec.channels[1]).unwrap();
    assert!(r.abs() < 0.02, "channels correlated: {r}");
}

// ---- CLI ---------------------------------------------------------------------------------

fn accel_csv(dir: &Path) -> PathBuf {
    let mut s = String::from("t,a_fl\n");
    for k in 0..2000 {
        let t = k as f64 / 200.0;
        s.push_str(&format!("{t},{}\n", (2.0 * PI * 3.0 * t).sin()));
    }
    write(dir, "accel.csv", &s)
}

#[test]
fn cli_commands_run_and_reject_bad_input() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path();
    let accel = accel_csv(dir);
    let a = accel.to_str().unwrap();
    let out = |n: &str| dir.join(n).to_string_lossy().into_owned();

    // bode
    let o = roadsim(&[
        "bode",
        "--filter",
        "double-integrator",
        "--points",
        "50",
        "--out",
        &out("g2.csv"),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(dir.join("g2.svg").exists());
    let text = std::fs::read_to_string(dir.join("g2.csv")).unwrap();
    assert!(text.starts_with("f,magnitude,magnitude_db,phase_deg"));
    assert_eq!(text.lines().count(), 51);
    // Option values out of range are usage errors (exit 2), naming the options.
    assert_usage_error(
        &roadsim(&[
            "bode",
            "--filter",
            "double-integrator",
            "--a",
            "-1",
            "--out",
            &out("b.csv"),
        ]),
        "options --k/--a: double integrator corner a",
    );
    assert_usage_error(
        &roadsim(&[
            "bode",
            "--filter",
            "double-integrator",
            "--points",
            "100000000",
            "--out",
            &out("b.csv"),
        ]),
        "2 to 1000000 frequency points",
    );
    assert_usage_error(
        &roadsim(&[
            "bode",
            "--filter",
            "double-integrator",
            "--fmin",
            "10",
            "--fmax",
            "1",
            "--out",
            &out("b.csv"),
        ]),
        "fmin",
    );
    // A response that under- or overflows f64 names the frequency and the options (it failed
    // in the figure code or the table writer, naming neither).
    for extra in [
        ["--fmin", "1e-300", "--fmax", "1e300"],
        ["--k", "1e-320", "--points", "10"],
    ] {
        let mut a = vec!["bode", "--filter", "double-integrator"];
        a.extend_from_slice(&extra);
        let b = out("b.csv");
        a.extend_from_slice(&["--out", &b]);
        assert_one_line_error(&roadsim(&a), "is not representable");
    }
    // Every |G2| finite, only the plot's K/s² reference overflowing at low frequency, or the
    // plot's padding beyond f64: written (they failed in the figure code).
    for extra in [
        ["--k", "1e300", "--fmin", "1e-5"],
        ["--k", "1e308", "--points", "50"],
    ] {
        let mut a = vec!["bode", "--filter", "double-integrator"];
        a.extend_from_slice(&extra);
        let b = out("big.csv");
        a.extend_from_slice(&["--out", &b]);
        let o = roadsim(&a);
        assert!(o.status.success(), "{extra:?}: {}", stderr(&o));
        let text = std::fs::read_to_string(dir.join("big.csv")).unwrap();
        let mags: Vec<f64> = text
            .lines()
            .skip(1)
            .map(|l| l.split(',').nth(1).unwrap().parse().unwrap())
            .collect();
        assert!(mags.iter().all(|m| m.is_finite() && *m > 0.0));
        std::fs::remove_file(dir.join("big.csv")).unwrap();
        std::fs::remove_file(dir.join("big.svg")).unwrap();
    }
    assert_eq!(
        roadsim(&["bode", "--filter", "nope", "--out", &out("b.csv")])
            .status
            .code(),
        Some(2)
    );

    // integrate
    let o = roadsim(&[
        "integrate",
        "--data",
        a,
        "--column",
        "a_fl",
        "--out",
        &out("disp.csv"),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let text = std::fs::read_to_string(dir.join("disp.csv")).unwrap();
    assert!(text.starts_with("t,a_fl_disp"));
    let integrate = |column: &str, extra: &[&str]| {
        let x = out("x.csv");
        let mut args = vec!["integrate", "--data", a, "--column", column, "--out", &x];
        args.extend_from_slice(extra);
        roadsim(&args)
    };
    assert_one_line_error(&integrate("a_rr", &[]), "a_rr");
    assert_usage_error(&integrate("a_fl", &["--k", "0"]), "gain K");
    // A pole far beyond the sample rate: refused (it gave wrong output silently).
    assert_one_line_error(
        &integrate("a_fl", &["--a", "1e12"]),
        "too fast for the sample interval",
    );
    // One faster than the sampling resolves (a·dt > 1): written, with one warning line.
    let o = integrate("a_fl", &["--a", "4000"]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{err}");
    assert!(
        err.starts_with("warning: --a 4000 rad/s is not resolved") && err.lines().count() == 1,
        "{err}"
    );
    assert!(integrate("a_fl", &[]).stderr.is_empty());
    for f in ["x.csv", "x.svg"] {
        std::fs::remove_file(dir.join(f)).unwrap();
    }

    // psd
    let psd = |column: &str, segment: &str, to: &str| {
        roadsim(&[
            "psd",
            "--data",
            a,
            "--column",
            column,
            "--segment",
            segment,
            "--out",
            &out(to),
        ])
    };
    let o = psd("a_fl", "256", "psd.csv");
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let text = std::fs::read_to_string(dir.join("psd.csv")).unwrap();
    assert!(text.starts_with("f,psd"));
    assert_eq!(text.lines().count(), 1 + 129);
    let o = roadsim(&["psd", "--data", a, "--column", "a_fl", "--segment", "256"]);
    assert!(o.status.success());
    assert!(String::from_utf8_lossy(&o.stdout).starts_with("f,psd"));
    assert_one_line_error(&psd("a_fl", "5000", "p2.csv"), "segment");
    // A segment far longer than the record is the same error at once, and one beyond any
    // allocation is refused before the data are read, as bad usage (they allocated first:
    // 5.5 GB for 1e8, an abort with a backtrace for 1e9, "capacity overflow" for usize::MAX).
    for (segment, says, usage) in [
        ("10000000", "fewer than --segment 10000000", false),
        ("100000000", "at most 16777216", true),
        ("18446744073709551615", "at most 16777216", true),
        ("1", "at least 2", true),
    ] {
        let o = psd("a_fl", segment, "p2.csv");
        if usage {
            assert_usage_error(&o, "option --segment");
        } else {
            assert_one_line_error(&o, "--segment");
        }
        assert!(String::from_utf8_lossy(&o.stderr).contains(says), "{o:?}");
    }
    assert_one_line_error(&psd("zz", "256", "p2.csv"), "zz");

    // shape
    let mut psd_text = String::from("f,psd\n");
    let eq6 = paper_eq6();
    for k in 1..=1000 {
        let f = 0.1 * k as f64;
        psd_text.push_str(&format!("{f},{:e}\n", acceleration_psd(&eq6, &[f])[0]));
    }
    let psd_path = write(dir, "field_psd.csv", &psd_text);
    let p = psd_path.to_str().unwrap();
    let o = roadsim(&["shape", "--psd", p, "--out", &out("filter.json")]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(dir.join("filter.svg").exists());
    let filt: Value = support::read_json(dir.join("filter.json"));
    assert_eq!(filt["den"][0].as_f64(), Some(1.0));
    assert!(filt["max_error_db"].as_f64().unwrap() < 1.0);
    assert_eq!(vec_of(&filt["band_hz"]), vec![0.5, 50.0]);
    assert!(
        o.stderr.is_empty(),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    // A band reaching beyond the PSD's 0.1–100 Hz is fitted, and reported, where there is
    // data, with one warning line (it used to be echoed as the fit band): the same filter as
    // the band cut by hand.
    let o = roadsim(&[
        "shape",
        "--psd",
        p,
        "--band",
        "0.5,500",
        "--out",
        &out("wide.json"),
    ]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{err}");
    assert!(
        err.starts_with("warning: the fit band 0.5-500 Hz (--band) reaches beyond")
            && err.contains("fitted over 0.5-100 Hz")
            && err.trim_end().lines().count() == 1,
        "{err}"
    );
    let o = roadsim(&[
        "shape",
        "--psd",
        p,
        "--band",
        "0.5,100",
        "--out",
        &out("cut.json"),
    ]);
    assert!(o.status.success() && o.stderr.is_empty());
    let (wide, cut) = (
        support::read_json(dir.join("wide.json")),
        support::read_json(dir.join("cut.json")),
    );
    assert_eq!(vec_of(&wide["band_hz"]), vec![0.5, 100.0]);
    assert_eq!(wide["num"], cut["num"]);
    assert_eq!(wide["den"], cut["den"]);
    for f in ["wide.json", "wide.svg", "cut.json", "cut.svg"] {
        std::fs::remove_file(dir.join(f)).unwrap();
    }
    // Without numerator zeros the order-4 fit of eq. 6 puts a pole near 875 kHz and one near
    // 1e-6 Hz: `shape` warns, naming the sample rate `noise` needs (which refuses lower
    // rates); the filter is still written and works at that rate.
    let o = roadsim(&[
        "shape",
        "--psd",
        p,
        "--order",
        "4",
        "--num-order",
        "0",
        "--out",
        &out("far.json"),
    ]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{err}");
    let warning = err
        .lines()
        .find(|l| l.contains("far above the band"))
        .unwrap_or_else(|| panic!("{err}"));
    assert!(warning.contains("far below the band"), "{warning}");
    let rate: f64 = warning
        .split("--rate of at least ")
        .nth(1)
        .and_then(|r| r.split(' ').next())
        .and_then(|r| r.parse().ok())
        .unwrap_or_else(|| panic!("{warning}"));
    let noise_at = |hz: f64| {
        roadsim(&[
            "noise",
            "--filter",
            &out("far.json"),
            "--duration",
            "0.5",
            "--rate",
            &format!("{hz}"),
            "--seed",
            "1",
            "--warmup",
            "0",
            "--out",
            &out("far_noise.csv"),
        ])
    };
    assert_one_line_error(&noise_at(0.9 * rate), "too fast");
    let o = noise_at(1.01 * rate);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    for f in [
        "far.json",
        "far.svg",
        "far_noise.csv",
        "far_noise.svg",
        "far_noise_validation.svg",
    ] {
        let _ = std::fs::remove_file(dir.join(f));
    }
    // A PSD on f = 0.1 … 100 Hz that `shape` fits poorly: the filter is written, with one
    // warning line on the fit (and one on far poles, if any); returns the filter JSON.
    let poor_fit = |name: &str, level: &dyn Fn(usize) -> f64, order: &str| -> Value {
        let mut text = String::from("f,psd\n");
        for k in 1..=1000 {
            text.push_str(&format!("{},{:e}\n", 0.1 * k as f64, level(k)));
        }
        let psd = write(dir, &format!("{name}_psd.csv"), &text);
        let json = format!("{name}.json");
        let o = roadsim(&[
            "shape",
            "--psd",
            psd.to_str().unwrap(),
            "--order",
            order,
            "--out",
            &out(&json),
        ]);
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(o.status.success(), "{err}");
        // One poor-fit line (and, when the fit also put a pole far out of band, that line).
        assert!(
            err.lines().all(|l| l.starts_with("warning: H(s) ")),
            "{err}"
        );
        let poor: Vec<&str> = err
            .lines()
            .filter(|l| l.contains("misses the desired response by up to"))
            .collect();
        assert_eq!(poor.len(), 1, "{err}");
        assert!(
            err.lines().count() == 1 || err.contains("outside 0.5-50 Hz"),
            "{err}"
        );
        support::read_json(dir.join(json))
    };
    // A spiky (multisine-like) PSD that no low-order H(s) follows.
    let spiky_fit = poor_fit("spiky", &|k| if k % 50 == 0 { 1e3 } else { 1e-3 }, "2");
    assert!(spiky_fit["max_error_db"].as_f64().unwrap() > 6.0);
    // A jagged PSD (alternating 1e6 and 1e-6) at order 8: the start's SVD never converged and
    // `shape` never returned; now it gives up on that start and finishes.
    poor_fit("jagged", &|k| if k % 2 == 0 { 1e6 } else { 1e-6 }, "8");
    let bad_psd = write(dir, "bad_psd.csv", "f,psd\n1,2\n2,-3\n3,1\n4,1\n5,1\n6,1\n7,1\n8,1\n9,1\n10,1\n11,1\n12,1\n13,1\n14,1\n15,1\n16,1\n");
    assert_one_line_error(
        &roadsim(&[
            "shape",
            "--psd",
            bad_psd.to_str().unwrap(),
            "--out",
            &out("f2.json"),
        ]),
        "row 2",
    );
    // Frequencies that repeat, fall or are negative: not a PSD grid (they used to be sorted
    // and de-duplicated silently).
    let grid = |f: &[f64]| {
        let mut t = String::from("f,psd\n");
        for fi in f {
            t.push_str(&format!("{fi},1\n"));
        }
        write(dir, "bad_psd.csv", &t)
    };
    let rising: Vec<f64> = (0..20).map(f64::from).collect();
    for (edit, needle) in [
        ((5, 4.0), "column f, row 6: frequencies must increase"),
        ((9, 2.0), "column f, row 10: frequencies must increase"),
        ((0, -1.0), "column f, row 1: frequency is negative"),
    ] {
        let mut f = rising.clone();
        f[edit.0] = edit.1;
        let p = grid(&f);
        let o = roadsim(&[
            "shape",
            "--psd",
            p.to_str().unwrap(),
            "--out",
            &out("f2.json"),
        ]);
        assert_one_line_error(&o, needle);
    }
    let no_psd = write(dir, "nopsd.csv", "f,x\n1,2\n2,3\n");
    assert_one_line_error(
        &roadsim(&[
            "shape",
            "--psd",
            no_psd.to_str().unwrap(),
            "--out",
            &out("f2.json"),
        ]),
        "psd",
    );
    assert_usage_error(
        &roadsim(&[
            "shape",
            "--psd",
            p,
            "--band",
            "50,5",
            "--out",
            &out("f2.json"),
        ]),
        "--band",
    );
    assert_one_line_error(
        &roadsim(&[
            "shape",
            "--psd",
            p,
            "--band",
            "200,300",
            "--out",
            &out("f2.json"),
        ]),
        "band",
    );

    // noise
    let f = out("filter.json");
    let run_noise = |name: &str| {
        roadsim(&[
            "noise",
            "--filter",
            &f,
            "--duration",
            "10",
            "--rate",
            "200",
            "--seed",
            "42",
            "--channels",
            "u_fl,u_fr",
            "--out",
            &out(name),
        ])
    };
    let o = run_noise("n1.csv");
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(run_noise("n2.csv").status.success());
    let (b1, b2) = (
        std::fs::read(dir.join("n1.csv")).unwrap(),
        std::fs::read(dir.join("n2.csv")).unwrap(),
    );
    assert_eq!(b1, b2, "same seed, same bytes");
    assert!(String::from_utf8_lossy(&b1).starts_with("t,u_fl,u_fr"));
    assert!(dir.join("n1.svg").exists() && dir.join("n1_validation.svg").exists());
    // Failures: bad filter files are named; bad options are named, not blamed on the filter.
    let noise_with = |filter: &str, extra: &[&str]| {
        let o3 = out("n3.csv");
        let mut a = vec![
            "noise",
            "--filter",
            filter,
            "--duration",
            "1",
            "--rate",
            "100",
            "--seed",
            "1",
            "--out",
            &o3,
        ];
        for pair in extra.chunks(2) {
            match a.iter().position(|x| *x == pair[0]) {
                Some(i) => a[i + 1] = pair[1],
                None => a.extend_from_slice(pair),
            }
        }
        roadsim(&a)
    };
    for (name, text, needle) in [
        ("bad.json", "{\"num\": [1.0], \"den\": ", "bad.json"),
        (
            "improper.json",
            "{\"num\": [1.0, 2.0, 3.0], \"den\": [1.0, 1.0]}",
            "improper",
        ),
        (
            "unstable.json",
            "{\"num\": [1.0], \"den\": [1.0, -1.0]}",
            "unstable",
        ),
        ("noden.json", "{\"num\": [1.0]}", "den"),
        // A gain at the ends of f64: named, not a failure deep in the histogram code.
        (
            "huge.json",
            "{\"num\": [1e160], \"den\": [1.0, 10.0]}",
            "huge.json: key num: the filtered noise peaks at",
        ),
        (
            "tiny.json",
            "{\"num\": [1e-300], \"den\": [1.0, 10.0]}",
            "whose square underflows f64",
        ),
    ] {
        let p = write(dir, name, text);
        assert_one_line_error(&noise_with(p.to_str().unwrap(), &[]), needle);
    }
    for (opt, val, needle) in [
        ("--duration", "-1", "duration must be positive"),
        ("--rate", "0", "rate must be positive"),
        ("--warmup", "-2", "warm-up must be non-negative"),
        // The warm-up counts against the sample limit (it used to abort allocating 8 TB).
        ("--warmup", "1e9", "more than the 5e8 supported"),
        // The count itself, not usize::MAX (it reported 1.8446744073709552e19 samples).
        (
            "--duration",
            "1e300",
            "gives 1.000e302 samples, more than the 5e8",
        ),
        ("--duration", "0.05", "16"),
        // Within the sample limit but beyond memory: 1e8 values need about 15 GB (a run
        // near the former limit was killed for memory without an error line).
        (
            "--duration",
            "1e6",
            "gives 1.000e8 output values, more than the 5e7 supported",
        ),
    ] {
        let o = noise_with(&f, &[opt, val]);
        assert_usage_error(&o, needle);
        assert!(!stderr(&o).contains("filter.json"), "{opt} {val}");
    }
    assert_usage_error(&noise_with(&f, &["--channels", "a,a"]), "duplicate");
    assert_one_line_error(&noise_with(&out("missing.json"), &[]), "missing.json");

    no_files_but(
        dir,
        &[
            "accel.csv",
            "g2.csv",
            "g2.svg",
            "disp.csv",
            "disp.svg",
            "psd.csv",
            "psd.svg",
            "field_psd.csv",
            "filter.json",
            "filter.svg",
            "spiky_psd.csv",
            "spiky.json",
            "spiky.svg",
            "jagged_psd.csv",
            "jagged.json",
            "jagged.svg",
            "bad_psd.csv",
            "nopsd.csv",
            "n1.csv",
            "n1.svg",
            "n1_validation.svg",
            "n2.csv",
            "n2.svg",
            "n2_validation.svg",
            "bad.json",
            "improper.json",
            "unstable.json",
            "noden.json",
            "huge.json",
            "tiny.json",
        ],
    );
}

fn read_csv2(name: &str) -> (Vec<f64>, Vec<f64>) {
    let path = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("fixtures")
        .join(name);
    let text = std::fs::read_to_string(&path).unwrap();
    text.lines()
        .skip(1)
        .map(|l| {
            let (a, b) = l.split_once(',').unwrap();
            (a.parse::<f64>().unwrap(), b.parse::<f64>().unwrap())
        })
        .unzip()
}

/// The demo's reproduction of techniques 1 and 2 on the shipped fixtures: every figure
/// renders and the key numbers are those the paper's checks ask for.
#[test]
fn paper_figures_on_fixtures() {
    let (t, a) = read_csv2("field_accel.csv");
    let (f, p) = read_csv2("field_psd.csv");
    let dt = t[1] - t[0];
    let study = roadsim::report::signal::paper_figures(&a, dt, &f, &p, 1971).unwrap();
    let names: Vec<&str> = study.figures.iter().map(|(n, _)| n.as_str()).collect();
    assert_eq!(
        names,
        [
            "fig1_bode.svg",
            "fig2_accel_disp.svg",
            "fig2b_accuracy.svg",
            "fig3_psd.svg",
            "fig4_shape.svg",
            "fig5_noise.svg",
            "fig5b_noise_validation.svg"
        ]
    );
    for (n, svg) in &study.figures {
        assert!(svg.contains("<svg"), "{n}");
    }
    let k = &study.numbers;
    // Analytic expectation: the laboratory acceleration is T = s² G2 = s⁴/(s + a)⁴ applied to
    // a stationary record of PSD S_aa, so in the band r = ∫Re T S / sqrt(∫S ∫|T|² S).
    let (mut num, mut saa, mut tsq) = (0.0, 0.0, 0.0);
    let eq6 = paper_eq6();
    for i in 0..200_000 {
        let fi = 0.5 + 49.5 * (i as f64 + 0.5) / 200_000.0;
        let s = acceleration_psd(&eq6, &[fi])[0];
        let w = 2.0 * PI * fi;
        let jw = roadsim::signal::tf::C64::new(0.0, w);
        let t = jw.powu(4) / (jw + 4.0).powu(4);
        num += t.re * s;
        saa += s;
        tsq += t.norm_sqr() * s;
    }
    let expect = num / (saa * tsq).sqrt();
    assert!(
        (k.double_integration_correlation - expect).abs() < 0.01,
        "{} vs analytic {expect}",
        k.double_integration_correlation
    );
    assert!(k.fit_vs_eq6_max_db < 1.0 && k.fit_max_error_db < 1.0);
    // 300 s of noise whose correlation time is ~0.4 s (slowest pole -2.5 rad/s): ~750
    // independent samples, so σ ≈ 5 % on the variance and ≈ 0.037 on the correlation; 4σ.
    assert!(
        (k.noise_variance_ratio - 1.0).abs() < 0.2,
        "{}",
        k.noise_variance_ratio
    );
    assert!(
        k.noise_channel_correlation.abs() < 0.15,
        "{}",
        k.noise_channel_correlation
    );
    // Same inputs, same bytes.
    let again = roadsim::report::signal::paper_figures(&a, dt, &f, &p, 1971).unwrap();
    assert_eq!(study, again);
}

/// The whole technique-2 chain on independently made data: Welch PSD of the synthesised
/// field record (numpy spectral synthesis, fixtures/field_accel.csv) → eq. 5 → shape fit,
/// compared with eq. 6, the filter the record was synthesised from.
#[test]
fn shape_fit_of_welch_estimate_recovers_eq6() {
    let (t, a) = read_csv2("field_accel.csv");
    let fs = 1.0 / (t[1] - t[0]);
    // 4096-point segments (0.12 Hz bins): fine enough that Hann leakage does not bias the
    // steep (f⁴) low end of the band; 14 segments average the scatter.
    let psd = Welch::new(4096).unwrap().psd(&a, fs).unwrap();
    let d = desired_response(&psd.f, &psd.psd).unwrap();
    let fit = fit_shape(&d.f, &d.magnitude, &ShapeSettings::default()).unwrap();
    let grid: Vec<f64> = (0..=300)
        .map(|i| 0.5 * 10f64.powf(2.0 * i as f64 / 300.0))
        .collect();
    let (x, _) = fit.tf.freq_response(&grid);
    let (y, _) = paper_eq6().freq_response(&grid);
    let worst = x
        .iter()
        .zip(&y)
        .map(|(p, q)| (20.0 * (p / q).log10()).abs())
        .fold(0.0, f64::max);
    // Measured: 0.30 dB worst over the band (the Welch estimate's scatter, fit rms 0.56 dB).
    assert!(worst < 1.0, "{worst} dB from eq. 6");
    assert!(fit.tf.is_stable().unwrap() && fit.tf.zeros().unwrap().iter().all(|z| z.re < 0.0));
}

/// Writes the paper figures to $ROADSIM_FIGURES for visual inspection (ignored by default).
#[test]
#[ignore]
fn dump_paper_figures() {
    let dir = std::env::var("ROADSIM_FIGURES").unwrap();
    let (t, a) = read_csv2("field_accel.csv");
    let (f, p) = read_csv2("field_psd.csv");
    let study = roadsim::report::signal::paper_figures(&a, t[1] - t[0], &f, &p, 1971).unwrap();
    for (n, svg) in &study.figures {
        std::fs::write(Path::new(&dir).join(n), svg).unwrap();
    }
}

/// The PSD of a constant record is zero in every bin: `psd --out` writes it, with its figure
/// on a linear axis (nothing is positive for a log one). It used to fail "no drawable
/// points" after computing the right numbers.
#[test]
fn psd_of_a_constant_record_is_written_with_its_figure() {
    let d = tempfile::tempdir().unwrap();
    let mut text = String::from("t,a\n");
    for k in 0..200 {
        text.push_str(&format!("{},2.5\n", k as f64 * 0.01));
    }
    let data = write(d.path(), "flat.csv", &text);
    let out = d.path().join("psd.csv");
    let o = roadsim(&[
        "psd",
        "--data",
        data.to_str().unwrap(),
        "--column",
        "a",
        "--segment",
        "32",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let csv = std::fs::read_to_string(&out).unwrap();
    let values: Vec<f64> = csv
        .lines()
        .skip(1)
        .map(|l| l.split(',').nth(1).unwrap().parse().unwrap())
        .collect();
    assert_eq!(values.len(), 17);
    assert!(values.iter().all(|&v| v == 0.0), "{values:?}");
    assert!(std::fs::read_to_string(d.path().join("psd.svg"))
        .unwrap()
        .contains("<svg"));
}
