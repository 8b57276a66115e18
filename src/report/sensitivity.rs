//! Figures of a sensitivity study and a design optimisation: the tornado of elasticities,
//! the one-at-a-time sweeps with the limit line and the acceptable ranges shaded, the Sobol
//! indices with their bootstrap intervals, the Morris screening plane, and the
//! comfort–travel Pareto front.

use super::{bars_svg, chart_svg, panels_svg, Chart, ReportError, Series, Style};
use crate::sensitivity::design::ParetoPoint;
use crate::sensitivity::study::StudyReport;

/// Tornado chart: the elasticities (∂J/∂p)(p/J), largest magnitude on top.
pub fn tornado_svg(report: &StudyReport) -> Result<String, ReportError> {
    let mut order: Vec<usize> = (0..report.parameters.len()).collect();
    order.sort_by(|&a, &b| {
        report.parameters[b]
            .elasticity
            .abs()
            .total_cmp(&report.parameters[a].elasticity.abs())
    });
    let labels: Vec<String> = order
        .iter()
        .map(|&i| report.parameters[i].name.clone())
        .collect();
    let values: Vec<f64> = order
        .iter()
        .map(|&i| report.parameters[i].elasticity)
        .collect();
    bars_svg(
        &format!(
            "Elasticity of a_w (Wk, {}) = {:.3} m/s²",
            report.sensor, report.nominal
        ),
        "elasticity (dJ/dp)(p/J)  [%/%]",
        &labels,
        &values,
        None,
    )
}

/// One panel per parameter: J over the sweep, the limit as a horizontal line, the acceptable
/// interval shaded and the nominal value as a vertical line.
pub fn sweeps_svg(report: &StudyReport) -> Result<String, ReportError> {
    let charts: Vec<Chart> = report
        .parameters
        .iter()
        .map(|p| {
            let mut c = Chart::new(
                format!("{}: a_w over its range", p.name),
                p.name.clone(),
                "a_w (Wk) [m/s²]",
            )
            .with(Series::line("a_w", &p.sweep.values, &p.sweep.index))
            .with(Series::line("", &p.sweep.values, &p.sweep.index).with_style(Style::Points));
            c.hlines
                .push((report.limit, format!("limit {:.3} m/s²", report.limit)));
            c.vlines.push((p.nominal, "nominal".into()));
            if let Some([lo, hi]) = p.acceptable {
                c.bands.push((lo, hi));
            }
            c
        })
        .collect();
    panels_svg(&charts, 640, 240)
}

/// First-order and total Sobol indices with their 95 % bootstrap intervals.
pub fn sobol_svg(report: &StudyReport) -> Result<String, ReportError> {
    let mut labels = Vec::with_capacity(2 * report.sobol.len());
    let mut values = Vec::with_capacity(2 * report.sobol.len());
    let mut intervals = Vec::with_capacity(2 * report.sobol.len());
    for s in &report.sobol {
        labels.push(format!("{} S1", s.name));
        values.push(s.s1);
        intervals.push(s.s1_ci95);
        labels.push(format!("{} ST", s.name));
        values.push(s.st);
        intervals.push(s.st_ci95);
    }
    bars_svg(
        &format!(
            "Sobol indices of a_w (N = {}, 95 % bootstrap intervals)",
            report.sobol_samples
        ),
        "index",
        &labels,
        &values,
        Some(&intervals),
    )
}

/// Morris screening plane: σ over μ* of the elementary effects.
pub fn morris_svg(report: &StudyReport) -> Result<String, ReportError> {
    let mut c = Chart::new(
        "Morris elementary effects of a_w",
        "μ* (mean |EE|) [m/s² per range]",
        "σ (EE) [m/s² per range]",
    );
    for m in &report.morris {
        c.series
            .push(Series::line(m.name.clone(), &[m.mu_star], &[m.sigma]).with_style(Style::Points));
    }
    chart_svg(&c, 640, 420)
}

/// The comfort–travel trade-off: optimal a_w over the travel limit. Points whose
/// optimisation found no design within the feasibility tolerance are drawn apart as "no feasible design" and not joined to the front.
pub fn pareto_svg(front: &[ParetoPoint], measure: &str) -> Result<String, ReportError> {
    let (ok, bad): (Vec<&ParetoPoint>, Vec<&ParetoPoint>) = front.iter().partition(|p| p.feasible);
    let xy = |pts: &[&ParetoPoint]| -> (Vec<f64>, Vec<f64>) {
        (
            pts.iter().map(|p| p.travel_limit * 1000.0).collect(),
            pts.iter().map(|p| p.index).collect(),
        )
    };
    let (x, y) = xy(&ok);
    let mut c = Chart::new(
        "Comfort–travel Pareto front (optimal a_w per travel limit)",
        format!("suspension travel limit ({measure}) [mm]"),
        "optimal a_w (Wk) [m/s²]",
    )
    .with(Series::line("optimum", &x, &y))
    .with(Series::line("", &x, &y).with_style(Style::Points));
    if !bad.is_empty() {
        let (xb, yb) = xy(&bad);
        c = c.with(
            Series::line("no feasible design (best compromise)", &xb, &yb)
                .with_style(Style::Points),
        );
    }
    chart_svg(&c, 640, 420)
}

/// Every figure of a study as `(file name, SVG)`: `tornado.svg`, `sweeps.svg`, and, when
/// computed, `sobol.svg` and `morris.svg`.
pub fn study_figures(report: &StudyReport) -> Result<Vec<(String, String)>, ReportError> {
    let mut out = vec![
        ("tornado.svg".to_string(), tornado_svg(report)?),
        ("sweeps.svg".to_string(), sweeps_svg(report)?),
    ];
    if !report.sobol.is_empty() {
        out.push(("sobol.svg".into(), sobol_svg(report)?));
    }
    if !report.morris.is_empty() {
        out.push(("morris.svg".into(), morris_svg(report)?));
    }
    Ok(out)
}

/// The comfort evaluation of the nominal design at the sensor.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct NominalComfort {
    /// ISO 2631-1 values (Wk) of the sensor's vertical acceleration.
    pub iso2631: crate::comfort::ComfortReport,
    /// Absorbed power (Pradko–Lee, vertical), W.
    pub absorbed_power_w: f64,
}

/// Everything the whole-study report needs from the comfort part.
#[derive(Debug, Clone, PartialEq)]
pub struct ComfortStudy {
    /// Comfort values of the nominal design.
    pub nominal: NominalComfort,
    /// The sensitivity study (`sensitivity.json`).
    pub sensitivity: StudyReport,
    /// The design optimisation (`optimize.json`), when requested.
    pub design: Option<crate::sensitivity::vehicle::DesignStudy>,
    /// Every figure as `(file name, SVG)`: tornado, sweeps, Sobol, Morris, Pareto.
    pub figures: Vec<(String, String)>,
    /// Key numbers in plain words, one line each (for captions).
    pub summary: Vec<String>,
}

/// What the design part of [`comfort_study`] optimises.
#[derive(Debug, Clone)]
pub struct DesignRequest {
    /// The parameters to optimise.
    pub params: Vec<crate::vehicle::params::ParamId>,
    /// Constraint limits (`travel` NaN: the nominal design's travel).
    pub limits: crate::sensitivity::design::DesignLimits,
    /// Pareto-front points.
    pub pareto_points: usize,
    /// Solver settings.
    pub settings: crate::sensitivity::design::SqpSettings,
}

/// The library entry point of the comfort part of `roadsim demo`: the nominal comfort
/// values, the sensitivity study of `params` and, optionally, the comfort-optimal design,
/// with every figure rendered and the key numbers summarised.
pub fn comfort_study(
    vehicle: &crate::vehicle::Vehicle,
    params: &[crate::vehicle::params::ParamId],
    sensor: &str,
    excitation: &crate::sensitivity::vehicle::Excitation,
    settings: &crate::sensitivity::study::StudySettings,
    design: Option<&DesignRequest>,
    progress: &dyn crate::sensitivity::Progress,
) -> crate::Result<ComfortStudy> {
    use crate::sensitivity::vehicle::ComfortIndex;
    let index = ComfortIndex::new(vehicle, params, sensor, excitation)?;
    let p0 = index.nominal();
    let a = index.acceleration(&p0)?;
    let nominal = NominalComfort {
        iso2631: crate::comfort::evaluate(&a, index.dt(), crate::comfort::Weighting::Wk)
            .map_err(crate::sensitivity::SensitivityError::from)?,
        absorbed_power_w: crate::comfort::absorbed_power(&a, index.dt())
            .map_err(crate::sensitivity::SensitivityError::from)?,
    };
    let sensitivity = crate::sensitivity::study::run_study(
        &index,
        &p0,
        &index.ranges()?,
        sensor,
        settings,
        progress,
    )?;
    let mut figures = study_figures(&sensitivity)?;
    let design = match design {
        Some(req) => {
            let d = crate::sensitivity::vehicle::design_study(
                vehicle,
                &req.params,
                sensor,
                crate::sensitivity::vehicle::DesignSource::Rig(excitation),
                &req.limits,
                req.pareto_points,
                &req.settings,
                &crate::sensitivity::design::StartSettings::default(),
                progress,
            )?;
            if !d.pareto.is_empty() {
                let m = match d.travel_measure {
                    crate::sensitivity::design::TravelMeasure::Peak => "peak",
                    crate::sensitivity::design::TravelMeasure::Rms => "rms",
                };
                figures.push(("pareto.svg".into(), pareto_svg(&d.pareto, m)?));
            }
            Some(d)
        }
        None => None,
    };
    let mut summary = vec![
        format!(
            "Nominal {sensor}: a_w = {:.3} m/s² (Wk) — \"{}\" (ISO 2631-1 Annex C); VDV = {:.3} m/s^1.75; MTVV = {:.3} m/s²; crest factor {:.2}; absorbed power {:.2} W (limit 6 W).",
            nominal.iso2631.a_w,
            nominal.iso2631.comfort.as_deref().unwrap_or_default(),
            nominal.iso2631.vdv,
            nominal.iso2631.mtvv,
            nominal.iso2631.crest_factor,
            nominal.absorbed_power_w
        ),
        format!("Comfort limit for the acceptable ranges: a_w ≤ {:.3} m/s².", sensitivity.limit),
    ];
    for p in &sensitivity.parameters {
        let range = match p.acceptable {
            Some([lo, hi]) => format!("acceptable {lo:.4} … {hi:.4}"),
            None => "no acceptable value in its range".into(),
        };
        summary.push(format!(
            "{}: nominal {:.4}, elasticity {:+.3}, {range}.",
            p.name, p.nominal, p.elasticity
        ));
    }
    if let Some(top) = sensitivity
        .sobol
        .iter()
        .max_by(|a, b| a.st.total_cmp(&b.st))
    {
        summary.push(format!(
            "Largest total Sobol index: {} (ST = {:.3}, S1 = {:.3}).",
            top.name, top.st, top.s1
        ));
    }
    if let Some(d) = &design {
        summary.push(format!(
            "Design: a_w {:.3} → {:.3} m/s² ({:+.1} %), status {:?}, active constraints: {}.",
            d.result.index_initial,
            d.result.index,
            100.0 * (d.result.index / d.result.index_initial - 1.0),
            d.result.status,
            if d.active_constraints.is_empty() {
                "none".to_string()
            } else {
                d.active_constraints.join(", ")
            }
        ));
    }
    Ok(ComfortStudy {
        nominal,
        sensitivity,
        design,
        figures,
        summary,
    })
}
