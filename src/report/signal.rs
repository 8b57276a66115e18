//! Figures of the signal path (the paper's Figures 1–5 and the validation of the filtered
//! noise), and [`paper_figures`], the whole reproduction of techniques 1 and 2 for the demo.

use std::f64::consts::PI;

use super::{chart_svg, panels_svg, Chart, ReportError, Scale, Series, Style};
use crate::signal::double_integration::{
    accuracy_check, log_grid, AccuracyCheck, Bode, DoubleIntegrator,
};
use crate::signal::noise::{filtered_noise, NoiseRecord, NoiseSettings};
use crate::signal::shape::{
    acceleration_psd, desired_response, fit_shape, paper_eq6, ShapeFit, ShapeSettings,
};
use crate::signal::stats::{
    autocorrelation, cross_correlation, gaussian_pdf, histogram, mean, variance,
};
use crate::signal::tf::TransferFunction;
use crate::signal::welch::{Psd, Welch};

const W: u32 = 900;
const H: u32 = 520;
const PANEL_H: u32 = 360;

/// Bode plot of a double integrator (magnitude with the ideal `K/s²` and the asymptotes'
/// crossing marked, and phase) — the SVG of `roadsim bode`.
pub fn bode_figure(bode: &Bode, g: &DoubleIntegrator) -> Result<String, ReportError> {
    // The reference K/s² is drawn where it is a finite number (it grows as 1/f² below the
    // corner and overflows long before |G2| does, e.g. K = 1e300 at 1e-5 Hz).
    let (fi, ideal): (Vec<f64>, Vec<f64>) = bode
        .f
        .iter()
        .map(|&f| (f, g.high_asymptote(f)))
        .filter(|(_, m)| m.is_finite() && *m > 0.0)
        .unzip();
    let fc = g.asymptote_crossing_hz();
    let mut mag = Chart::new(
        format!("G2(s) = {} s²/(s + {})⁴", g.k, g.a),
        "frequency (Hz)",
        "|G2| (m per m/s²)",
    )
    .scales(Scale::Log, Scale::Log)
    .with(Series::line("G2", &bode.f, &bode.magnitude))
    .with(Series::line("ideal K/s²", &fi, &ideal).with_style(Style::Dashed));
    mag.vlines.push((fc, format!("a/2π = {fc:.3} Hz")));
    let phase = Chart::new("phase", "frequency (Hz)", "phase (deg)")
        .scales(Scale::Log, Scale::Linear)
        .with(Series::line("∠G2", &bode.f, &bode.phase_deg));
    panels_svg(&[mag, phase], W, PANEL_H)
}

/// Figure 1: G2 with K = 1, a = 4 against the ideal 1/s², log-log, the asymptotes' crossing
/// at a/2π = 0.636 Hz marked, and G2 with a = 3, K = 2 for the trade-off.
pub fn figure1() -> Result<String, ReportError> {
    let f = log_grid(0.01, 100.0, 400).map_err(|e| render("Figure 1", e))?;
    let g = DoubleIntegrator::default();
    let g3 = DoubleIntegrator { k: 2.0, a: 3.0 };
    let b = g.bode(&f).map_err(|e| render("Figure 1", e))?;
    let b3 = g3.bode(&f).map_err(|e| render("Figure 1", e))?;
    let ideal: Vec<f64> = f.iter().map(|&x| 1.0 / (2.0 * PI * x).powi(2)).collect();
    let mut c = Chart::new(
        "Figure 1. Bode plot: G2(s) = K s²/(s + a)⁴ against 1/s²",
        "frequency (Hz)",
        "magnitude (s²)",
    )
    .scales(Scale::Log, Scale::Log)
    .with(Series::line("G2, K = 1, a = 4", &f, &b.magnitude))
    .with(Series::line("G2, K = 2, a = 3", &f, &b3.magnitude))
    .with(Series::line("G1 = 1/s²", &f, &ideal).with_style(Style::Dashed));
    c.y_range = Some((1e-8, 1e3));
    c.vlines
        .push((g.asymptote_crossing_hz(), "0.636 Hz (a = 4)".into()));
    c.vlines
        .push((g3.asymptote_crossing_hz(), "0.477 Hz (a = 3)".into()));
    chart_svg(&c, W, H)
}

/// Reduces a long trace to at most `max_points` points for plotting, keeping each bucket's
/// minimum and maximum in time order (so peaks survive).
pub fn envelope(t: &[f64], y: &[f64], max_points: usize) -> (Vec<f64>, Vec<f64>) {
    let n = t.len().min(y.len());
    if n <= max_points || max_points < 4 {
        return (t[..n].to_vec(), y[..n].to_vec());
    }
    let buckets = max_points / 2;
    let size = n.div_ceil(buckets);
    let (mut tt, mut yy) = (
        Vec::with_capacity(max_points),
        Vec::with_capacity(max_points),
    );
    for start in (0..n).step_by(size) {
        let end = (start + size).min(n);
        let (mut imin, mut imax) = (start, start);
        for i in start..end {
            if y[i] < y[imin] {
                imin = i;
            }
            if y[i] > y[imax] {
                imax = i;
            }
        }
        let (a, b) = if imin <= imax {
            (imin, imax)
        } else {
            (imax, imin)
        };
        tt.push(t[a]);
        yy.push(y[a]);
        if b != a {
            tt.push(t[b]);
            yy.push(y[b]);
        }
    }
    (tt, yy)
}

/// Most points drawn per time trace.
const MAX_TRACE: usize = 4000;

/// Figure 2: an acceleration record and the displacement G2 makes of it.
pub fn figure2(t: &[f64], accel: &[f64], disp: &[f64]) -> Result<String, ReportError> {
    let (ta, ya) = envelope(t, accel, MAX_TRACE);
    let (td, yd) = envelope(t, disp, MAX_TRACE);
    let a = Chart::new(
        "Figure 2. Acceleration (spindle, vertical)",
        "time (s)",
        "acceleration (m/s²)",
    )
    .with(Series::line("field acceleration", &ta, &ya));
    let d = Chart::new(
        "displacement control signal G2 · a",
        "time (s)",
        "displacement (m)",
    )
    .with(Series::line("displacement", &td, &yd));
    panels_svg(&[a, d], W, PANEL_H)
}

/// The accuracy check: band-limited original and twice-differentiated displacement over a
/// window of `window_s` seconds, with the correlation coefficient in the title.
pub fn accuracy_figure(
    dt: f64,
    check: &AccuracyCheck,
    window_s: f64,
) -> Result<String, ReportError> {
    let start = check.start;
    let len = ((window_s / dt) as usize)
        .max(2)
        .min(check.end - start)
        .min(MAX_TRACE);
    let t: Vec<f64> = (start..start + len).map(|k| k as f64 * dt).collect();
    let c = Chart::new(
        format!(
            "Accuracy of the double integration: r = {:.4} in {}–{} Hz",
            check.correlation, check.band_hz.0, check.band_hz.1
        ),
        "time (s)",
        "acceleration (m/s²)",
    )
    .with(Series::line(
        "field (band-limited)",
        &t,
        &check.original[start..start + len],
    ))
    .with(
        Series::line(
            "d²/dt² of displacement",
            &t,
            &check.reconstructed[start..start + len],
        )
        .with_style(Style::Dashed),
    );
    chart_svg(&c, W, H)
}

/// Figure 3: the acceleration PSD (Welch estimate, and optionally the reference S_aa).
pub fn figure3(psd: &Psd, reference: Option<(&[f64], &[f64])>) -> Result<String, ReportError> {
    // Zero bins cannot go on the log axis; a PSD that is zero throughout (a constant record)
    // keeps them and is drawn on a linear axis (see `draw_chart`).
    let any_positive = psd.psd.iter().any(|&p| p > 0.0);
    let (f, p): (Vec<f64>, Vec<f64>) = psd
        .f
        .iter()
        .zip(&psd.psd)
        .filter(|(f, p)| **f > 0.0 && (**p > 0.0 || !any_positive))
        .map(|(a, b)| (*a, *b))
        .unzip();
    let mut c = Chart::new(
        "Figure 3. PSD of the vertical wheel acceleration",
        "frequency (Hz)",
        "PSD ((m/s²)²/Hz)",
    )
    .scales(Scale::Log, Scale::Log)
    .with(Series::line(
        format!("Welch, {} segments", psd.segments),
        &f,
        &p,
    ));
    if let Some((rf, rp)) = reference {
        c = c.with(Series::line("S_aa from eq. 6 (eq. 4)", rf, rp).with_style(Style::Dashed));
    }
    chart_svg(&c, W, H)
}

/// Figure 4: desired and fitted shaping-filter responses (the SVG of `roadsim shape`);
/// optionally a reference filter (eq. 6) too.
pub fn figure4(
    fit: &ShapeFit,
    reference: Option<(&str, &TransferFunction)>,
) -> Result<String, ReportError> {
    let mut c = Chart::new(
        format!(
            "Figure 4. Desired and fitted filter: max error {:.2e} dB, rms {:.2e} dB",
            fit.max_error_db, fit.rms_error_db
        ),
        "frequency (Hz)",
        "|H(j2πf)|",
    )
    .scales(Scale::Log, Scale::Log)
    .with(Series::line(
        "desired sqrt(S_aa)/(2πf)²",
        &fit.f,
        &fit.desired,
    ))
    .with(Series::line("fitted H(s)", &fit.f, &fit.fitted).with_style(Style::Dashed));
    if let (Some((label, tf)), Some(&lo), Some(&hi)) = (reference, fit.f.first(), fit.f.last()) {
        // Markers on a sparse log grid so the curves stay visible.
        let grid = log_grid(lo, hi, 40).map_err(|e| render("Figure 4", e))?;
        let (m, _) = tf.freq_response(&grid);
        c = c.with(Series::line(label, &grid, &m).with_style(Style::Points));
    }
    chart_svg(&c, W, H)
}

/// Figure 5: the position control signal (the first `window_s` seconds of each channel).
pub fn figure5(
    record: &NoiseRecord,
    names: &[String],
    window_s: f64,
) -> Result<String, ReportError> {
    let dt = record.t.get(1).copied().unwrap_or(1.0) - record.t.first().copied().unwrap_or(0.0);
    let len = ((window_s / dt) as usize)
        .clamp(2, record.t.len().max(2))
        .min(record.t.len());
    let mut c = Chart::new(
        "Figure 5. Position control signal (filtered noise)",
        "time (s)",
        "displacement (m)",
    );
    for (ch, name) in record.channels.iter().zip(names) {
        let (t, y) = envelope(&record.t[..len], &ch[..len], MAX_TRACE);
        c = c.with(Series::line(name.clone(), &t, &y));
    }
    chart_svg(&c, W, H)
}

/// The paper's validation of filtered noise: histogram against the Gaussian PDF,
/// autocorrelation, cross-correlation between the first two channels (if any), and the
/// output PSD against |H|².
pub fn noise_validation(
    record: &NoiseRecord,
    tf: &TransferFunction,
    rate_hz: f64,
) -> Result<String, ReportError> {
    let name = "noise validation";
    let x = record.channels.first().ok_or_else(|| ReportError::Render {
        name: name.into(),
        msg: "no channel".into(),
    })?;
    let (mu, sd) = (mean(x), variance(x).sqrt());
    let hist = histogram(x, 60, mu - 4.0 * sd, mu + 4.0 * sd).map_err(|e| render(name, e))?;
    // The design's PDF: mean 0 and σ² = ∫₀^{fs/2} |H|² df, what the record should hold (a
    // Gaussian fitted to the record itself would hide a wrong level).
    let design = tf
        .band_power(0.5 * rate_hz)
        .map(f64::sqrt)
        .ok()
        .filter(|s| s.is_finite() && *s > 0.0);
    let (pdf_mu, pdf_sd, label) = match design {
        Some(s) => (
            0.0,
            s,
            format!("Gaussian of the design, σ = {s:.4e} (record {sd:.4e})"),
        ),
        None => (mu, sd, "Gaussian, the record's mean and σ".to_string()),
    };
    let pdf: Vec<f64> = hist
        .centres
        .iter()
        .map(|&v| gaussian_pdf(v, pdf_mu, pdf_sd))
        .collect();
    let h = Chart::new(
        "histogram and Gaussian PDF",
        "displacement (m)",
        "probability density (1/m)",
    )
    .with(Series::line("histogram", &hist.centres, &hist.density).with_style(Style::Bars))
    .with(Series::line(label, &hist.centres, &pdf));
    let max_lag = ((2.0 * rate_hz) as usize).min(x.len() / 4).clamp(1, 2000);
    let lags: Vec<f64> = (0..=max_lag).map(|k| k as f64 / rate_hz).collect();
    let ac = autocorrelation(x, max_lag).map_err(|e| render(name, e))?;
    let a = Chart::new("autocorrelation", "lag (s)", "ρ_xx").with(Series::line(
        "channel 1",
        &lags,
        &ac,
    ));
    let mut charts = vec![h, a];
    if let Some(y) = record.channels.get(1) {
        let cc = cross_correlation(x, y, max_lag).map_err(|e| render(name, e))?;
        let l2: Vec<f64> = (0..cc.len())
            .map(|i| (i as f64 - max_lag as f64) / rate_hz)
            .collect();
        charts.push(
            Chart::new(
                "cross-correlation between channels 1 and 2",
                "lag (s)",
                "ρ_xy",
            )
            .with(Series::line("channels 1, 2", &l2, &cc)),
        );
    }
    let seg = 4096.min(x.len()).max(2);
    let psd = Welch::new(seg)
        .and_then(|mut w| w.psd(x, rate_hz))
        .map_err(|e| render(name, e))?;
    // Zero bins cannot go on the log axis; a PSD that is zero throughout (a constant record)
    // keeps them and is drawn on a linear axis (see `draw_chart`).
    let any_positive = psd.psd.iter().any(|&p| p > 0.0);
    let (f, p): (Vec<f64>, Vec<f64>) = psd
        .f
        .iter()
        .zip(&psd.psd)
        .filter(|(f, p)| **f > 0.0 && (**p > 0.0 || !any_positive))
        .map(|(a, b)| (*a, *b))
        .unzip();
    let (m, _) = tf.freq_response(&f);
    let h2: Vec<f64> = m.iter().map(|v| v * v).collect();
    charts.push(
        Chart::new("output PSD against |H|²", "frequency (Hz)", "PSD (m²/Hz)")
            .scales(Scale::Log, Scale::Log)
            .with(Series::line("Welch PSD of the output", &f, &p))
            .with(Series::line("|H(j2πf)|²", &f, &h2).with_style(Style::Dashed)),
    );
    panels_svg(&charts, W, PANEL_H)
}

fn render(name: &str, e: impl std::fmt::Display) -> ReportError {
    ReportError::Render {
        name: name.into(),
        msg: e.to_string(),
    }
}

/// Key numbers of the reproduction of the paper's techniques 1 and 2.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct SignalNumbers {
    /// Correlation coefficient of the field acceleration with the second derivative of G2's
    /// displacement, 0.5–50 Hz band (technique 1's accuracy check).
    pub double_integration_correlation: f64,
    /// Fitted shaping filter numerator (highest power of s first).
    pub fit_num: Vec<f64>,
    /// Fitted shaping filter denominator (`den[0] = 1`).
    pub fit_den: Vec<f64>,
    /// Fit error against the desired response, dB.
    pub fit_max_error_db: f64,
    /// Log-frequency-weighted rms fit error, dB.
    pub fit_rms_error_db: f64,
    /// Largest deviation of the fitted filter from eq. 6 over 0.5–50 Hz, dB.
    pub fit_vs_eq6_max_db: f64,
    /// Variance of the filtered noise over its theoretical value ∫|H|² df.
    pub noise_variance_ratio: f64,
    /// Cross-correlation coefficient (lag 0) between two noise channels.
    pub noise_channel_correlation: f64,
}

/// The signal path's figures (file name, SVG) and key numbers.
#[derive(Debug, Clone, PartialEq)]
pub struct SignalStudy {
    /// Figures in order: (file name, SVG document).
    pub figures: Vec<(String, String)>,
    /// Key numbers.
    pub numbers: SignalNumbers,
}

/// Reproduces techniques 1 and 2 of the paper and renders Figures 1–5 plus the accuracy check
/// and the noise validation. `accel` is a field (or field-like) spindle acceleration (m/s²)
/// sampled every `dt` s — e.g. `fixtures/field_accel.csv`; `psd_f`, `psd` the acceleration
/// PSD to shape from — e.g. `fixtures/field_psd.csv`; `seed` seeds the noise (300 s, 2 channels
/// at the record's rate).
pub fn paper_figures(
    accel: &[f64],
    dt: f64,
    psd_f: &[f64],
    psd: &[f64],
    seed: u64,
) -> crate::Result<SignalStudy> {
    let mut figures = Vec::new();
    figures.push(("fig1_bode.svg".to_string(), figure1()?));
    // Technique 1: double integration.
    let g = DoubleIntegrator::default();
    let disp = g.integrate(accel, dt)?;
    let t: Vec<f64> = (0..accel.len()).map(|k| k as f64 * dt).collect();
    figures.push(("fig2_accel_disp.svg".into(), figure2(&t, accel, &disp)?));
    let settle = 10.0 / g.a;
    let check = accuracy_check(accel, &disp, dt, (0.5, 50.0), settle)?;
    figures.push((
        "fig2b_accuracy.svg".into(),
        accuracy_figure(dt, &check, 2.0)?,
    ));
    // Technique 2: PSD, shape, noise.
    let rate = 1.0 / dt;
    let seg = 4096.min(accel.len());
    let welch = Welch::new(seg)?.psd(accel, rate)?;
    let eq6 = paper_eq6();
    let ref_f = log_grid(0.1, (rate / 2.0).min(200.0), 300)?;
    let ref_p = acceleration_psd(&eq6, &ref_f);
    figures.push((
        "fig3_psd.svg".into(),
        figure3(&welch, Some((&ref_f, &ref_p)))?,
    ));
    let desired = desired_response(psd_f, psd)?;
    let fit = fit_shape(&desired.f, &desired.magnitude, &ShapeSettings::default())?;
    figures.push((
        "fig4_shape.svg".into(),
        figure4(&fit, Some(("eq. 6", &eq6)))?,
    ));
    let band_grid = log_grid(0.5, 50.0, 400)?;
    let (a, _) = fit.tf.freq_response(&band_grid);
    let (b, _) = eq6.freq_response(&band_grid);
    let fit_vs_eq6_max_db = a
        .iter()
        .zip(&b)
        .map(|(x, y)| (20.0 * (x / y).log10()).abs())
        .fold(0.0, f64::max);
    let settings = NoiseSettings {
        duration_s: 300.0,
        rate_hz: rate,
        seed,
        channels: 2,
        warmup_s: None,
    };
    let record = filtered_noise(&fit.tf, &settings)?;
    let names = vec!["u1".to_string(), "u2".to_string()];
    figures.push(("fig5_noise.svg".into(), figure5(&record, &names, 20.0)?));
    figures.push((
        "fig5b_noise_validation.svg".into(),
        noise_validation(&record, &fit.tf, rate)?,
    ));
    // Theoretical variance ∫₀^{fs/2} |H|² df by the trapezoid rule on a fine grid.
    let nf = 200_000;
    let df = rate / 2.0 / nf as f64;
    let grid: Vec<f64> = (0..=nf).map(|k| k as f64 * df).collect();
    let (m, _) = fit.tf.freq_response(&grid);
    let theory: f64 = m
        .iter()
        .enumerate()
        .map(|(k, v)| if k == 0 || k == nf { 0.5 } else { 1.0 } * v * v)
        .sum::<f64>()
        * df;
    let noise_variance_ratio = variance(&record.channels[0]) / theory;
    let noise_channel_correlation =
        crate::signal::stats::correlation_coefficient(&record.channels[0], &record.channels[1])?;
    Ok(SignalStudy {
        figures,
        numbers: SignalNumbers {
            double_integration_correlation: check.correlation,
            fit_num: fit.tf.num.clone(),
            fit_den: fit.tf.den.clone(),
            fit_max_error_db: fit.max_error_db,
            fit_rms_error_db: fit.rms_error_db,
            fit_vs_eq6_max_db,
            noise_variance_ratio,
            noise_channel_correlation,
        },
    })
}
