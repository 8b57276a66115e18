//! ISO 2631-1 evaluation values of a weighted acceleration: r.m.s. (a_w), vibration dose
//! value, maximum transient vibration value, crest factor, the Annex C comfort reaction,
//! and the seat's point vibration total value.

use serde::Serialize;

use super::filter::DiscreteFilter;
use super::weighting::Weighting;
use super::ComfortError;

/// The r.m.s. of `a` (same unit as `a`). Zero for an empty slice.
pub fn rms(a: &[f64]) -> f64 {
    if a.is_empty() {
        return 0.0;
    }
    (a.iter().map(|v| v * v).sum::<f64>() / a.len() as f64).sqrt()
}

/// Vibration dose value `VDV = (∫ a_w⁴ dt)^¼` (m/s^1.75 for a_w in m/s²), the integral by
/// the rectangle rule over the samples (a dose: it grows with duration as T^¼).
pub fn vdv(a_w: &[f64], dt: f64) -> f64 {
    (a_w.iter().map(|v| (v * v) * (v * v)).sum::<f64>() * dt).powf(0.25)
}

/// Maximum transient vibration value: the maximum over time of the running r.m.s. with
/// linear integration over the last `tau` seconds (ISO 2631-1 eq. 2; τ = 1 s recommended),
/// `a_w(t0) = [1/τ ∫_{t0-τ}^{t0} a_w² dt]^½`, the integral by the rectangle rule over
/// exactly τ: ⌊τ/dt⌋ whole samples and the fraction τ/dt − ⌊τ/dt⌋ of the one before, so
/// that a window of 1 s at 97.3 Hz spans 1 s, not round(97.3) samples (which biased MTVV by
/// up to 0.14 %). Before the first full window the integral starts at the record's start
/// (and is still divided by τ).
pub fn mtvv(a_w: &[f64], dt: f64, tau: f64) -> f64 {
    let span = tau / dt;
    // Whole samples of the window, and the share of the one before them.
    let (w, frac) = if (span - span.round()).abs() <= 1e-9 * span {
        (span.round().max(1.0) as usize, 0.0)
    } else {
        (
            span.floor().max(1.0) as usize,
            (span - span.floor()).max(0.0),
        )
    };
    let mut acc = 0.0;
    let mut best: f64 = 0.0;
    for (k, v) in a_w.iter().enumerate() {
        acc += v * v;
        if k >= w {
            acc -= a_w[k - w] * a_w[k - w];
        }
        let part = if k >= w {
            frac * a_w[k - w] * a_w[k - w]
        } else {
            0.0
        };
        best = best.max((acc + part).max(0.0));
    }
    (best / (w as f64 + frac)).sqrt()
}

/// Crest factor: peak |a_w| over a_w (r.m.s.); 0 for a zero signal.
pub fn crest_factor(a_w: &[f64]) -> f64 {
    let r = rms(a_w);
    if r == 0.0 {
        return 0.0;
    }
    a_w.iter().fold(0.0_f64, |m, v| m.max(v.abs())) / r
}

/// The comfort reactions of ISO 2631-1 Annex C.2.3 (public transport), mildest first.
pub const COMFORT_LABELS: [&str; 6] = [
    "not uncomfortable",
    "a little uncomfortable",
    "fairly uncomfortable",
    "uncomfortable",
    "very uncomfortable",
    "extremely uncomfortable",
];

/// Upper boundaries (m/s²) between consecutive [`COMFORT_LABELS`].
///
/// Annex C gives overlapping ranges: < 0.315; 0.315–0.63; 0.5–1; 0.8–1.6; 1.25–2.5; > 2.
/// Our rule: where two ranges overlap, the boundary is the geometric mean of the overlap
/// (the ranges are spaced logarithmically), i.e. 0.315, √(0.5·0.63) = 0.561,
/// √(0.8·1) = 0.894, √(1.25·1.6) = 1.414, √(2·2.5) = 2.236; a value equal to a boundary
/// gets the milder label.
pub fn comfort_boundaries() -> [f64; 5] {
    [
        0.315,
        (0.5_f64 * 0.63).sqrt(),
        (0.8_f64 * 1.0).sqrt(),
        (1.25_f64 * 1.6).sqrt(),
        (2.0_f64 * 2.5).sqrt(),
    ]
}

/// The Annex C comfort reaction to an overall (total) weighted r.m.s. value `a` (m/s²);
/// see [`comfort_boundaries`] for how the overlapping ranges are resolved.
pub fn comfort_label(a: f64) -> &'static str {
    let idx = comfort_boundaries().iter().take_while(|&&b| a > b).count();
    COMFORT_LABELS[idx]
}

/// The ISO 2631-1 evaluation of one weighted channel.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ComfortReport {
    /// Weighting name (`"wk"`, ...).
    pub weighting: String,
    /// Weighted r.m.s. acceleration a_w, m/s² (rad/s² for `we`).
    pub a_w: f64,
    /// Vibration dose value, m/s^1.75 (rad/s^1.75 for `we`).
    pub vdv: f64,
    /// Maximum transient vibration value (τ = 1 s), m/s².
    pub mtvv: f64,
    /// Peak over r.m.s. of the weighted signal.
    pub crest_factor: f64,
    /// Annex C comfort reaction to a_w; `None` (JSON `null`) for the rotational `we` and the
    /// motion-sickness `wf`, to which Annex C's translational comfort scale does not apply.
    pub comfort: Option<String>,
    /// Plain-language warnings (e.g. a record shorter than the MTVV window); absent from
    /// the JSON when there are none. An addition to the contract's keys.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub warnings: Vec<String>,
}

/// The MTVV integration time ISO 2631-1 recommends, s.
pub const MTVV_TAU: f64 = 1.0;

/// Weights `a` (sampled at interval `dt`, s) with `w` and returns the weighted signal.
pub fn weight(a: &[f64], dt: f64, w: Weighting) -> Result<Vec<f64>, ComfortError> {
    check_signal(a, dt)?;
    w.discretize(dt)?.apply(a)
}

/// Evaluates one acceleration channel `a` (m/s², rad/s² for `we`) sampled at `dt` (s).
///
/// The record is weighted and evaluated divided by a power of two near its peak |a| and the
/// values scaled back, so that the squares and fourth powers neither underflow (1e-300 m/s² gave zeros)
/// nor overflow (beyond about 1e75 m/s²).
pub fn evaluate(a: &[f64], dt: f64, w: Weighting) -> Result<ComfortReport, ComfortError> {
    check_signal(a, dt)?;
    // A power of two near the peak: the scaling is exact, so values in the normal range
    // are bit-for-bit those of the unscaled evaluation.
    let peak = a.iter().fold(0.0_f64, |m, v| m.max(v.abs()));
    let scale = if peak > 0.0 && peak.is_finite() {
        2.0_f64.powi((peak.log2().round() as i32).clamp(-1022, 1023))
    } else {
        1.0
    };
    let unit: Vec<f64> = a.iter().map(|v| v / scale).collect();
    let filter = w.discretize(dt)?;
    let aw = filter.apply(&unit)?;
    let mut r = report_weighted(&aw, dt, w);
    let error = sampling_error(&filter, &unit, w)?;
    if error.abs() > crate::signal::sampling::WARN_FRACTION {
        let msg = crate::signal::sampling::warning("a_w", "weighting", error, 1.0 / dt);
        r.warnings
            .push(msg + "; VDV, MTVV and the crest factor share the error");
    }
    r.a_w *= scale;
    r.vdv *= scale;
    r.mtvv *= scale;
    if r.comfort.is_some() {
        r.comfort = Some(comfort_label(r.a_w).to_string());
    }
    if ![r.a_w, r.vdv, r.mtvv, r.crest_factor]
        .iter()
        .all(|v| v.is_finite())
    {
        return Err(ComfortError::Invalid(
            "the evaluation overflows (accelerations near the f64 limit; is the unit right?)"
                .into(),
        ));
    }
    Ok(r)
}

/// The relative error of a_w that sampling at `filter`'s interval causes for the record `a`
/// ([`crate::signal::sampling::rms_gain_error`], the weighting's slowest pole setting how
/// long its unit-sample response is followed).
pub fn sampling_error(
    filter: &DiscreteFilter,
    a: &[f64],
    w: Weighting,
) -> Result<f64, ComfortError> {
    let cascade = w.cascade();
    let sys = cascade.state_space()?;
    let slowest = sys
        .a
        .complex_eigenvalues()
        .iter()
        .map(|p| -p.re)
        .fold(f64::INFINITY, f64::min);
    let settle = if slowest.is_finite() && slowest > 0.0 {
        30.0 / slowest
    } else {
        0.0
    };
    crate::signal::sampling::rms_gain_error(
        |u| filter.apply(u),
        |f| cascade.gain(f),
        settle,
        a,
        filter.dt(),
    )
}

/// The evaluation values of an already weighted signal.
pub fn report_weighted(a_w: &[f64], dt: f64, w: Weighting) -> ComfortReport {
    let r = rms(a_w);
    let duration = a_w.len() as f64 * dt;
    let mut warnings = Vec::new();
    if duration < MTVV_TAU {
        warnings.push(format!(
            "the record ({duration} s) is shorter than the MTVV window τ = {MTVV_TAU} s: mtvv \
             is its running r.m.s. over a partial window divided by τ (ISO 2631-1 eq. 2), \
             below a_w, and the MTVV/a_w ratio is not meaningful"
        ));
    }
    ComfortReport {
        weighting: w.name().to_string(),
        a_w: r,
        vdv: vdv(a_w, dt),
        mtvv: mtvv(a_w, dt, MTVV_TAU),
        crest_factor: crest_factor(a_w),
        comfort: match w {
            Weighting::We | Weighting::Wf => None,
            _ => Some(comfort_label(r).to_string()),
        },
        warnings,
    }
}

pub(crate) fn check_signal(a: &[f64], dt: f64) -> Result<(), ComfortError> {
    if !(dt.is_finite() && dt > 0.0) {
        return Err(ComfortError::Invalid(format!(
            "sample interval must be positive and finite, got {dt}"
        )));
    }
    if a.len() < 4 {
        return Err(ComfortError::TooShort {
            samples: a.len(),
            needed: 4,
        });
    }
    if let Some(i) = a.iter().position(|v| !v.is_finite()) {
        return Err(ComfortError::NonFinite { index: i });
    }
    Ok(())
}

/// An axis of the seat surface (ISO 2631-1 Figure 1, seated person).
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum SeatAxis {
    /// Fore-aft translation, m/s².
    X,
    /// Lateral translation, m/s².
    Y,
    /// Vertical translation, m/s².
    Z,
    /// Rotation about x, rad/s².
    Roll,
    /// Rotation about y, rad/s².
    Pitch,
    /// Rotation about z, rad/s².
    Yaw,
}

impl SeatAxis {
    /// The weighting and multiplying factor k for comfort on the seat surface
    /// (ISO 2631-1 §8.2.2.1 / Table 1: x, y: Wd, k = 1; z: Wk, k = 1; roll: We,
    /// k = 0.63 m/rad; pitch: We, 0.40 m/rad; yaw: We, 0.20 m/rad).
    pub fn weighting_and_factor(self) -> (Weighting, f64) {
        match self {
            SeatAxis::X | SeatAxis::Y => (Weighting::Wd, 1.0),
            SeatAxis::Z => (Weighting::Wk, 1.0),
            SeatAxis::Roll => (Weighting::We, 0.63),
            SeatAxis::Pitch => (Weighting::We, 0.40),
            SeatAxis::Yaw => (Weighting::We, 0.20),
        }
    }
}

/// One axis' contribution to a point vibration total value.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct AxisValue {
    /// The axis.
    pub axis: SeatAxis,
    /// Its weighting name.
    pub weighting: String,
    /// Multiplying factor k (1, or m/rad for rotations).
    pub k: f64,
    /// Weighted r.m.s. of that axis (m/s² or rad/s²).
    pub a_w: f64,
}

/// The seat's point vibration total value `a_v = √(Σ k_i² a_wi²)` (ISO 2631-1 eq. 9 with the
/// rotational axes of §8.2.2.1), m/s², and the per-axis values.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PointTotal {
    /// a_v, m/s².
    pub value: f64,
    /// Annex C comfort reaction to a_v.
    pub comfort: String,
    /// The axes that were given.
    pub axes: Vec<AxisValue>,
}

/// Combines the given seat axes (each `(axis, acceleration)` sampled at `dt`) into the
/// point vibration total value. At least one axis; each axis at most once.
pub fn point_vibration_total(
    channels: &[(SeatAxis, &[f64])],
    dt: f64,
) -> Result<PointTotal, ComfortError> {
    if channels.is_empty() {
        return Err(ComfortError::Invalid(
            "point vibration total value needs at least one axis".into(),
        ));
    }
    let mut axes: Vec<AxisValue> = Vec::with_capacity(channels.len());
    for &(axis, a) in channels {
        if axes.iter().any(|v| v.axis == axis) {
            return Err(ComfortError::Invalid(format!(
                "seat axis {axis:?} given twice"
            )));
        }
        let (w, k) = axis.weighting_and_factor();
        axes.push(AxisValue {
            axis,
            weighting: w.name().into(),
            k,
            a_w: rms(&weight(a, dt, w)?),
        });
    }
    axes.sort_by_key(|v| v.axis);
    let value = axes
        .iter()
        .map(|v| (v.k * v.a_w).powi(2))
        .sum::<f64>()
        .sqrt();
    Ok(PointTotal {
        value,
        comfort: comfort_label(value).into(),
        axes,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::comfort::absorbed::{absorbed_power, absorbed_power_filter, METRES_PER_FOOT};
    use std::f64::consts::PI;

    /// The evaluation scales with the record exactly: at 1e-300 m/s² the squares and fourth
    /// powers used to underflow to a_w = VDV = MTVV = 0, and beyond about 1e75 m/s² the
    /// fourth powers overflowed; only values whose VDV exceeds the f64 range are an error
    /// (not `null`s in the JSON and a comfort label for an infinite a_w).
    #[test]
    fn evaluation_scales_exactly_from_tiny_to_huge_records() {
        let unit: Vec<f64> = (0..400).map(|k| (k as f64 * 0.1).sin()).collect();
        let r1 = evaluate(&unit, 0.01, Weighting::Wk).unwrap();
        assert!(r1.a_w > 0.1);
        for amp in [1e-300, 1e-80, 1e75, 1e300] {
            let a: Vec<f64> = unit.iter().map(|v| v * amp).collect();
            let r = evaluate(&a, 0.01, Weighting::Wk).unwrap();
            for (got, want) in [(r.a_w, r1.a_w), (r.vdv, r1.vdv), (r.mtvv, r1.mtvv)] {
                assert!(
                    (got / (want * amp) - 1.0).abs() < 1e-12,
                    "{amp}: {got} vs {want}"
                );
            }
            assert!((r.crest_factor / r1.crest_factor - 1.0).abs() < 1e-12);
        }
        let huge: Vec<f64> = (0..4000)
            .map(|k| 0.99 * f64::MAX * (k as f64 * 0.3).sin())
            .collect();
        let e = evaluate(&huge, 0.01, Weighting::Wk)
            .unwrap_err()
            .to_string();
        assert!(e.contains("overflows"), "{e}");
    }

    /// A record shorter than τ = 1 s gets a warning: its MTVV (partial window divided by τ,
    /// as ISO 2631-1 eq. 2 reads) is below a_w. A record of at least τ gets none.
    #[test]
    fn records_shorter_than_the_mtvv_window_are_warned_of() {
        let sine = |n: usize| -> Vec<f64> {
            (0..n)
                .map(|k| (2.0 * PI * 5.0 * k as f64 / 500.0).sin())
                .collect()
        };
        let short = evaluate(&sine(250), 1.0 / 500.0, Weighting::Wk).unwrap();
        assert!(short.mtvv < short.a_w);
        assert_eq!(short.warnings.len(), 1, "{:?}", short.warnings);
        assert!(short.warnings[0].contains("shorter than the MTVV window"));
        let long = evaluate(&sine(500), 1.0 / 500.0, Weighting::Wk).unwrap();
        assert!(long.warnings.is_empty(), "{:?}", long.warnings);
        let json = serde_json::to_value(&long).unwrap();
        assert!(json.get("warnings").is_none());
    }

    /// VDV of A sin(ωt) over whole periods T: (∫ A⁴ sin⁴ dt)^¼ = A (3T/8)^¼.
    #[test]
    fn vdv_of_a_sine_matches_closed_form() {
        let (amp, f, fs, t) = (1.7, 5.0, 1000.0, 8.0);
        let n = (t * fs) as usize;
        let a: Vec<f64> = (0..n)
            .map(|k| amp * (2.0 * PI * f * k as f64 / fs).sin())
            .collect();
        let exact = amp * (3.0 * t / 8.0).powf(0.25);
        assert!((vdv(&a, 1.0 / fs) / exact - 1.0).abs() < 1e-9);
        // Dose, not mean: doubling the duration multiplies VDV by 2^¼.
        let a2: Vec<f64> = a.iter().chain(a.iter()).copied().collect();
        assert!((vdv(&a2, 1.0 / fs) / vdv(&a, 1.0 / fs) - 2f64.powf(0.25)).abs() < 1e-9);
        // Steady sine through Wk: VDV = |Wk| A (3T/8)^¼ (after the transient has decayed).
        let w = Weighting::Wk;
        let settle = 10_000;
        let long: Vec<f64> = (0..settle + n)
            .map(|k| amp * (2.0 * PI * f * k as f64 / fs).sin())
            .collect();
        let aw = weight(&long, 1.0 / fs, w).unwrap();
        let got = vdv(&aw[settle..], 1.0 / fs);
        let expect = w.gain(f) * exact;
        assert!((got / expect - 1.0).abs() < 1e-4, "{got} vs {expect}");
    }

    #[test]
    fn mtvv_crest_and_rms_of_known_signals() {
        let fs = 100.0;
        // 3 s of zeros, 1 s of a 10 Hz sine of amplitude 2, 3 s of zeros.
        let mut a = vec![0.0; 700];
        for (k, v) in a.iter_mut().enumerate().skip(300).take(100) {
            *v = 2.0 * (2.0 * PI * 10.0 * k as f64 / fs).sin();
        }
        // The 1 s window that holds the burst gives its r.m.s. √2.
        assert!((mtvv(&a, 1.0 / fs, 1.0) - 2f64.sqrt()).abs() < 1e-9);
        assert!((rms(&a) - (2.0 * 100.0 / 700.0_f64).sqrt()).abs() < 1e-12);
        let peak = a.iter().fold(0.0_f64, |m, v| m.max(v.abs()));
        assert!((crest_factor(&a) - peak / rms(&a)).abs() < 1e-12);
        assert_eq!(crest_factor(&[0.0; 8]), 0.0);
    }

    /// The sampling-error estimate against the exact error of a sampled sine: a 63 Hz sine
    /// at 200 Hz reads 13.8 % low against the analytic |Wk(63 Hz)|/√2 (the ISO-checked
    /// gain), 40 Hz 3.1 %; the estimate from the record's spectrum matches each to 0.3 %
    /// and the report warns; at 2 kHz neither errs by 1 % nor warns.
    #[test]
    fn sampling_error_near_nyquist_is_estimated_and_warned_of() {
        for (fs, f, warns) in [
            (200.0, 63.0, true),
            (200.0, 40.0, true),
            (2000.0, 63.0, false),
        ] {
            let n = (20.0 * fs) as usize;
            let a: Vec<f64> = (0..n)
                .map(|k| (2.0 * PI * f * k as f64 / fs).sin())
                .collect();
            let r = evaluate(&a, 1.0 / fs, Weighting::Wk).unwrap();
            // The weighting's start-up is over long before the record ends: the exact a_w.
            let exact = Weighting::Wk.gain(f) / 2f64.sqrt();
            let actual = r.a_w / exact - 1.0;
            let filter = Weighting::Wk.discretize(1.0 / fs).unwrap();
            let estimate = sampling_error(&filter, &a, Weighting::Wk).unwrap();
            assert!(
                (estimate - actual).abs() < 3e-3,
                "{fs} Hz, {f} Hz: {estimate} vs {actual}"
            );
            let warned = r.warnings.iter().any(|w| w.starts_with("a_w reads about"));
            assert_eq!(warned, warns, "{fs} Hz, {f} Hz: {:?}", r.warnings);
            assert_eq!(actual.abs() > 0.01, warns, "{actual}");
        }
    }

    /// With τ·fs not whole the window still spans τ: a stationary unit-amplitude square
    /// wave (a² = 1 everywhere) has MTVV exactly 1 at any rate, and a burst shorter than τ
    /// has MTVV² = its energy / τ (the window held round(τ fs) samples and divided by them:
    /// +0.14 % at 97.3 Hz).
    #[test]
    fn mtvv_window_spans_tau_at_any_rate() {
        for fs in [97.3, 150.7, 333.3, 100.0] {
            let dt = 1.0 / fs;
            let ones: Vec<f64> = (0..(10.0 * fs) as usize)
                .map(|k| if k % 2 == 0 { 1.0 } else { -1.0 })
                .collect();
            assert!((mtvv(&ones, dt, 1.0) - 1.0).abs() < 1e-12, "{fs}");
            let mut burst = vec![0.0; (10.0 * fs) as usize];
            let n = (0.6 * fs) as usize;
            for (k, v) in burst.iter_mut().skip(300).take(n).enumerate() {
                *v = (2.0 * PI * 4.0 * k as f64 * dt).sin();
            }
            let energy: f64 = burst.iter().map(|v| v * v * dt).sum();
            assert!(
                (mtvv(&burst, dt, 1.0) - energy.sqrt()).abs() < 1e-12,
                "{fs}"
            );
        }
    }

    #[test]
    fn comfort_labels_follow_annex_c_with_geometric_mean_boundaries() {
        assert_eq!(comfort_label(0.2), "not uncomfortable");
        assert_eq!(comfort_label(0.315), "not uncomfortable");
        assert_eq!(comfort_label(0.4), "a little uncomfortable");
        assert_eq!(comfort_label(0.55), "a little uncomfortable");
        assert_eq!(comfort_label(0.6), "fairly uncomfortable");
        assert_eq!(comfort_label(0.9), "uncomfortable");
        assert_eq!(comfort_label(1.5), "very uncomfortable");
        assert_eq!(comfort_label(2.3), "extremely uncomfortable");
    }

    /// a_v = √(Σ k² a_w²) with ISO 2631-1's seat factors: two axes with known weighted r.m.s.
    #[test]
    fn point_vibration_total_uses_the_standards_factors() {
        let fs = 500.0;
        let n = 20_000;
        let f = 6.3;
        let sine = |amp: f64| -> Vec<f64> {
            (0..n)
                .map(|k| amp * (2.0 * PI * f * k as f64 / fs).sin())
                .collect()
        };
        let z = sine(1.0);
        let pitch = sine(2.0);
        let r = point_vibration_total(&[(SeatAxis::Z, &z), (SeatAxis::Pitch, &pitch)], 1.0 / fs)
            .unwrap();
        let az = Weighting::Wk.gain(f) / 2f64.sqrt();
        let ap = 2.0 * Weighting::We.gain(f) / 2f64.sqrt();
        let expect = (az * az + (0.4 * ap).powi(2)).sqrt();
        // Transient of the first second only: within 1 %.
        assert!(
            (r.value / expect - 1.0).abs() < 0.01,
            "{} vs {expect}",
            r.value
        );
        assert_eq!(r.axes.len(), 2);
        assert!(point_vibration_total(&[(SeatAxis::Z, &z), (SeatAxis::Z, &z)], 0.002).is_err());
    }

    /// Absorbed power of a steady sine: P = |H(jω)|² (A/0.3048)² / 2 from the given H(s).
    #[test]
    fn absorbed_power_of_a_sine_matches_transfer_function() {
        let (amp, f, fs) = (1.0, 5.0, 500.0);
        let w = 2.0 * PI * f;
        // |H|² from the polynomial form 14.5 s (s + 44) / ((s + 63)(s² + 24 s + 750)).
        let num = 14.5 * w * (w * w + 44.0 * 44.0).sqrt();
        let den =
            (w * w + 63.0 * 63.0).sqrt() * ((750.0 - w * w).powi(2) + (24.0 * w).powi(2)).sqrt();
        let h2 = (num / den).powi(2);
        assert!((absorbed_power_filter().gain(f).powi(2) / h2 - 1.0).abs() < 1e-12);
        let n = 100_000; // 200 s: the start-up transient is negligible in the mean
        let a: Vec<f64> = (0..n).map(|k| amp * (w * k as f64 / fs).sin()).collect();
        let p = absorbed_power(&a, 1.0 / fs).unwrap();
        let expect = h2 * (amp / METRES_PER_FOOT).powi(2) / 2.0;
        assert!((p / expect - 1.0).abs() < 2e-3, "{p} vs {expect}");
    }

    /// Against scipy: a multi-sine played through each weighting by solve_ivp (rtol 1e-10)
    /// from the continuous analytic input (tests/reference/comfort_multisine.py).
    #[test]
    fn weighted_values_match_scipy_reference() {
        let text = include_str!("../../tests/data/comfort_multisine.json");
        let v: serde_json::Value = serde_json::from_str(text).unwrap();
        let fs = v["fs"].as_f64().unwrap();
        let dur = v["duration"].as_f64().unwrap();
        let arr = |k: &str| -> Vec<f64> {
            v[k].as_array()
                .unwrap()
                .iter()
                .map(|x| x.as_f64().unwrap())
                .collect()
        };
        let (fr, am, ph) = (arr("freqs"), arr("amps"), arr("phases"));
        let n = (dur * fs).round() as usize + 1;
        let a: Vec<f64> = (0..n)
            .map(|k| {
                let t = k as f64 / fs;
                (0..fr.len())
                    .map(|i| am[i] * (2.0 * PI * fr[i] * t + ph[i]).sin())
                    .sum()
            })
            .collect();
        for w in Weighting::ALL {
            let r = &v["weightings"][w.name()];
            let aw = weight(&a, 1.0 / fs, w).unwrap();
            let rep = report_weighted(&aw, 1.0 / fs, w);
            for (got, key) in [
                (rep.a_w, "a_w"),
                (rep.vdv, "vdv"),
                (rep.mtvv, "mtvv"),
                (rep.crest_factor, "crest_factor"),
            ] {
                let want = r[key].as_f64().unwrap();
                assert!(
                    (got / want - 1.0).abs() < 2e-3,
                    "{w} {key}: {got} vs {want}"
                );
            }
            let every: Vec<f64> = r["sample_every_50"]
                .as_array()
                .unwrap()
                .iter()
                .map(|x| x.as_f64().unwrap())
                .collect();
            let scale = rep.a_w;
            for (i, want) in every.iter().enumerate() {
                let got = aw[i * 50];
                assert!(
                    (got - want).abs() < 2e-3 * scale,
                    "{w} sample {}: {got} vs {want}",
                    i * 50
                );
            }
        }
        let p = absorbed_power(&a, 1.0 / fs).unwrap();
        let want = v["absorbed_power_w"].as_f64().unwrap();
        assert!(
            (p / want - 1.0).abs() < 2e-3,
            "absorbed power {p} vs {want}"
        );
    }

    #[test]
    fn bad_signals_are_errors_not_panics() {
        assert!(matches!(
            evaluate(&[1.0, 2.0], 0.01, Weighting::Wk),
            Err(ComfortError::TooShort { .. })
        ));
        assert!(matches!(
            evaluate(&[0.0, 1.0, f64::NAN, 0.0, 1.0], 0.01, Weighting::Wk),
            Err(ComfortError::NonFinite { index: 2 })
        ));
        assert!(evaluate(&[0.0; 8], 0.0, Weighting::Wk).is_err());
    }
}
