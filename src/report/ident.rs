//! SVG reports of a fit: measured vs initial vs fitted per channel (fit percent in the legend,
//! as MATLAB's `compare`), residuals and their PSD, the parameter correlation heat map, and the
//! cost and step size per iteration.

use super::{heatmap_svg, panels_svg, Chart, ReportError, Scale, Series, Style};
use crate::ident::study::{nrmse, FitOutcome};
use crate::signal::welch::Welch;

/// Most points drawn per series (longer records are thinned by a stride).
const MAX_POINTS: usize = 2500;
/// Panel size, px.
const W: u32 = 900;
const H: u32 = 260;

fn thin(t: &[f64], y: &[f64]) -> (Vec<f64>, Vec<f64>) {
    let stride = y.len().div_ceil(MAX_POINTS).max(1);
    (
        t.iter().step_by(stride).copied().collect(),
        y.iter().step_by(stride).copied().collect(),
    )
}

/// Every SVG of a fit report as `(file name, document)`.
pub fn fit_svgs(out: &FitOutcome) -> Result<Vec<(String, String)>, ReportError> {
    let mut files = Vec::new();
    for (e, tr) in out.traces.iter().enumerate() {
        let len = tr.measured.first().map_or(0, Vec::len);
        let t: Vec<f64> = (0..len).map(|k| k as f64 * tr.dt).collect();
        let mut overlay = Vec::new();
        let mut resid = Vec::new();
        for c in 0..tr.names.len() {
            let (y, y0, y1) = (&tr.measured[c], &tr.initial[c], &tr.fitted[c]);
            let fit0 = 100.0 * (1.0 - nrmse(y, y0));
            let fit1 = 100.0 * (1.0 - nrmse(y, y1));
            let (tt, ym) = thin(&t, y);
            let (_, yi) = thin(&t, y0);
            let (_, yf) = thin(&t, y1);
            let label = format!("{} ({})", tr.names[c], tr.units[c]);
            let mut ch = Chart::new(
                format!("{} — experiment {e}: {}", tr.names[c], tr.label),
                "time (s)",
                label.clone(),
            );
            ch = ch
                .with(Series::line("measured", &tt, &ym))
                .with(
                    Series::line(format!("initial (fit {fit0:.1} %)"), &tt, &yi)
                        .with_style(Style::Dashed),
                )
                .with(Series::line(format!("fitted (fit {fit1:.1} %)"), &tt, &yf));
            overlay.push(ch);
            let r: Vec<f64> = y.iter().zip(y1).map(|(a, b)| a - b).collect();
            let (_, rt) = thin(&t, &r);
            resid.push(
                Chart::new(
                    format!("residual {} — experiment {e}", tr.names[c]),
                    "time (s)",
                    label.clone(),
                )
                .with(Series::line("measured − fitted", &tt, &rt)),
            );
            let fs = 1.0 / tr.dt;
            let psd_err = |e: crate::signal::SignalError| ReportError::Render {
                name: format!("PSD of the residual {}", tr.names[c]),
                msg: e.to_string(),
            };
            let mut welch = Welch::new(1024.min(len)).map_err(psd_err)?;
            let p = welch.psd(&r, fs).map_err(psd_err)?;
            let pm = welch.psd(y, fs).map_err(psd_err)?;
            let (f, p, pm) = (p.f, p.psd, pm.psd);
            let keep = |v: &[f64]| v.iter().skip(1).copied().collect::<Vec<f64>>();
            resid.push(
                Chart::new(
                    format!("PSD of the residual {} — experiment {e}", tr.names[c]),
                    "frequency (Hz)",
                    format!("PSD ({}²/Hz)", tr.units[c]),
                )
                .scales(Scale::Log, Scale::Log)
                .with(Series::line("measured", &keep(&f), &keep(&pm)))
                .with(Series::line("residual", &keep(&f), &keep(&p))),
            );
        }
        files.push((format!("fit_overlay_{e}.svg"), panels_svg(&overlay, W, H)?));
        files.push((format!("fit_residuals_{e}.svg"), panels_svg(&resid, W, H)?));
    }
    if !out.json.correlation.names.is_empty() {
        files.push((
            "fit_correlation.svg".into(),
            heatmap_svg(
                "parameter correlation",
                &out.json.correlation.names,
                &out.json.correlation.matrix,
            )?,
        ));
    }
    let mut it = vec![0.0];
    let mut cost = vec![out.initial_cost];
    let mut step = Vec::new();
    let mut it_step = Vec::new();
    for (i, h) in out.history.iter().enumerate() {
        it.push((i + 1) as f64);
        cost.push(h.cost);
        it_step.push((i + 1) as f64);
        step.push(h.step);
    }
    let mut charts = vec![Chart::new("cost per iteration", "iteration", "cost ½Σr²")
        .scales(Scale::Linear, Scale::Log)
        .with(Series::line("cost", &it, &cost).with_style(Style::Points))];
    if !step.is_empty() {
        charts.push(
            Chart::new("scaled step size per iteration", "iteration", "‖D δ‖")
                .scales(Scale::Linear, Scale::Log)
                .with(Series::line("step", &it_step, &step).with_style(Style::Points)),
        );
    }
    files.push(("fit_convergence.svg".into(), panels_svg(&charts, W, H)?));
    Ok(files)
}

/// The whole output folder of `roadsim fit`: `fitted_vehicle.toml`, the SVGs and `fit.json`,
/// gathered in memory (committed by the caller). `fit.json` comes last, so that it is
/// renamed into place last: it marks a finished fit (`roadsim batch` skips a job whose
/// folder holds it), and a run killed during the commit must not leave it without the rest.
pub fn fit_outputs(out: &FitOutcome) -> crate::Result<crate::io::OutputSet> {
    let mut set = crate::io::OutputSet::new();
    set.add_text("fitted_vehicle.toml", out.fitted.to_toml());
    for (name, svg) in fit_svgs(out)? {
        set.add_text(name, svg);
    }
    set.add_json("fit.json", &out.json)?;
    set.own_family("fit_overlay_", ".svg");
    set.own_family("fit_residuals_", ".svg");
    Ok(set)
}

/// A fit ready for a report page (the demo's fit step): the outcome, its figures, a caption
/// with the key numbers and a parameter table (header row first).
#[derive(Debug, Clone)]
pub struct FitStudy {
    /// The fit.
    pub outcome: FitOutcome,
    /// `(file name, SVG)` of every figure.
    pub figures: Vec<(String, String)>,
    /// One paragraph: status, iterations, cost, fit percent range, warnings (no wall time, so
    /// that the same inputs give the same bytes).
    pub caption: String,
    /// Parameter table: name, initial, fitted, standard error, 95 % interval.
    pub table: Vec<Vec<String>>,
}

/// Fits `data` with `vehicle` (files read through [`crate::io`]) and renders the report.
pub fn fit_study(
    vehicle: &std::path::Path,
    data: &[std::path::PathBuf],
    request: &crate::ident::study::FitRequest,
) -> crate::Result<FitStudy> {
    let outcome = crate::ident::study::fit_files(vehicle, data, request)?;
    let figures = fit_svgs(&outcome)?;
    let j = &outcome.json;
    let (lo, hi) = j
        .channels
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), c| {
            (a.min(c.fit_percent), b.max(c.fit_percent))
        });
    let caption = format!(
        "Bounded trust-region Levenberg–Marquardt fit of {} free parameters to {} channel(s) \
         of {} record(s): {} after {} iterations ({} model evaluations); cost ½Σr² = {:.4}; \
         fit {:.1}–{:.1} % per channel (100 (1 − ‖y − ŷ‖/‖y − ȳ‖)); {} warning(s){}",
        j.parameters.len(),
        j.channels.len(),
        outcome.traces.len(),
        j.status.as_str(),
        j.iterations,
        j.evaluations,
        j.cost,
        lo,
        hi,
        j.warnings.len(),
        if j.warnings.is_empty() {
            ".".to_string()
        } else {
            format!(": {}", j.warnings.join("; "))
        }
    );
    let mut table = vec![vec![
        "parameter".to_string(),
        "initial".into(),
        "fitted".into(),
        "std error".into(),
        "95 % interval".into(),
    ]];
    for p in &j.parameters {
        table.push(vec![
            p.name.clone(),
            format!("{:.6}", p.initial),
            format!("{:.6}", p.value),
            p.std_error
                .map_or("at bound".into(), |s| format!("{s:.3e}")),
            p.ci95
                .map_or("—".into(), |c| format!("[{:.6}, {:.6}]", c[0], c[1])),
        ]);
    }
    Ok(FitStudy {
        outcome,
        figures,
        caption,
        table,
    })
}
