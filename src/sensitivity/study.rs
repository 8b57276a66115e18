//! The whole sensitivity study of `roadsim sensitivity`: nominal index, elasticities (model
//! sensitivities, checked against central differences), one-at-a-time sweeps, acceptable
//! intervals under a limit, Sobol indices and Morris elementary effects — as one
//! serialisable report whose shape is `CONTRACT.md`'s `sensitivity.json` (plus extra
//! fields), and the same results as numeric tables.

use serde::Serialize;

use super::local::{acceptable_interval, central_differences, elasticities, sweeps, Sweep};
use super::morris::{morris, MorrisIndex, MorrisSettings};
use std::sync::atomic::{AtomicUsize, Ordering};

use super::problem::{Bounds, Index, IndexWithGradient};
use super::sobol::{sobol_indices, SobolIndex, SobolSettings};
use super::{Progress, SensitivityError};
use crate::comfort::metrics::{comfort_boundaries, comfort_label};

/// Options of a study.
#[derive(Debug, Clone, PartialEq)]
pub struct StudySettings {
    /// The comfort limit on J (m/s²); `None`: [`default_limit`] of the nominal J.
    pub limit: Option<f64>,
    /// Points per one-at-a-time sweep (≥ 3).
    pub sweep_points: usize,
    /// Relative step of the central-difference check.
    pub fd_step: f64,
    /// Relative tolerance of the acceptable-interval ends (0.1 % = 1e-3).
    pub interval_tolerance: f64,
    /// Sobol settings; `None` skips the Sobol study.
    pub sobol: Option<SobolSettings>,
    /// Morris settings; `None` skips the screening.
    pub morris: Option<MorrisSettings>,
}

impl Default for StudySettings {
    fn default() -> Self {
        Self {
            limit: None,
            sweep_points: 21,
            fd_step: 1e-4,
            interval_tolerance: 1e-3,
            sobol: Some(SobolSettings::default()),
            morris: Some(MorrisSettings::default()),
        }
    }
}

/// The default comfort limit for a nominal index `j0` (m/s²): the a_w at which the Annex C
/// comfort label of `j0` gives way to the next ([`crate::comfort::metrics::comfort_boundaries`]:
/// the geometric means of Annex C's overlapping ranges, so "fairly uncomfortable", 0.5–1.0
/// in Annex C, ends at 0.894) — "no worse than the nominal design's comfort reaction" — or
/// 1.25 `j0` above the last boundary.
pub fn default_limit(j0: f64) -> f64 {
    comfort_boundaries()
        .into_iter()
        .find(|&b| j0 <= b)
        .unwrap_or(1.25 * j0)
}

/// The results for one parameter.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ParameterResult {
    /// Contract name.
    pub name: String,
    /// Nominal value (SI).
    pub nominal: f64,
    /// The range swept and sampled, `[lo, hi]`.
    pub range: [f64; 2],
    /// ∂J/∂p from the model's sensitivities (J units per parameter unit).
    pub gradient: f64,
    /// Elasticity (∂J/∂p)(p0/J0).
    pub elasticity: f64,
    /// The same elasticity from central differences (the check).
    pub elasticity_fd: f64,
    /// The one-at-a-time sweep.
    pub sweep: Sweep,
    /// The interval of p (others nominal) where J ≤ limit, ends to 0.1 %; `null` if none.
    pub acceptable: Option<[f64; 2]>,
    /// Per end of `acceptable` (low, high): true where it is the swept range's bound with J
    /// still within the limit there, so the acceptable values reach further (widen the
    /// range to find that end). `null` with `acceptable`.
    pub acceptable_open: Option<[bool; 2]>,
}

/// The study's report (`sensitivity.json`).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct StudyReport {
    /// Which index: `"a_w_wk"`.
    pub index: String,
    /// The sensor it is evaluated at.
    pub sensor: String,
    /// J0 at the nominal parameters, m/s².
    pub nominal: f64,
    /// Annex C comfort reaction to J0.
    pub comfort: String,
    /// The limit used for the acceptable intervals, m/s².
    pub limit: f64,
    /// Per parameter.
    pub parameters: Vec<ParameterResult>,
    /// Sobol indices (empty when skipped).
    pub sobol: Vec<SobolIndex>,
    /// Sobol base sample size N (0 when skipped).
    pub sobol_samples: usize,
    /// Morris elementary effects (empty when skipped).
    pub morris: Vec<MorrisIndex>,
    /// Model evaluations of the whole study.
    pub evaluations: usize,
    /// Relative step of the `elasticity` column's central differences, when the gradient is
    /// differenced (the road test); absent when it is exact (forward sensitivities).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub gradient_step: Option<f64>,
    /// Relative noise of J estimated at the nominal point (Moré & Wild), when the step was
    /// sized from it; 0 for a J smooth to rounding.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub index_noise: Option<f64>,
    /// A rig test of a vehicle with non-linear corners: the factor on the excitation's rate
    /// the model was integrated at ([`super::vehicle::ComfortIndex::rate_factor`]).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub rate_factor: Option<usize>,
}

/// One column of a result table: numbers, or text (parameter names).
#[derive(Debug, Clone, PartialEq)]
pub enum TableColumn {
    /// Numbers.
    Numbers(Vec<f64>),
    /// Text, one string per row.
    Text(Vec<String>),
    /// Flags, one per row.
    Flags(Vec<bool>),
}

impl TableColumn {
    /// The column as [`crate::io::Cells`] for writing.
    pub fn cells(&self) -> crate::io::Cells<'_> {
        match self {
            TableColumn::Numbers(v) => crate::io::Cells::Numbers(v),
            TableColumn::Text(v) => crate::io::Cells::Text(v),
            TableColumn::Flags(v) => crate::io::Cells::Flags(v),
        }
    }
}

/// A result table: named columns of equal length.
pub type ResultTable = Vec<(String, TableColumn)>;

impl StudyReport {
    /// The results as tables `(stem, columns)`, each led by the text column `parameter`
    /// (the parameter's name): `parameters` (one row per parameter), `acceptable`
    /// (`parameter`, `lo`, `hi`, `lo_open`, `hi_open`: a row for each parameter whose range
    /// holds an acceptable interval, so possibly none; an end is open when it is the range's
    /// own bound with J still within the limit there), `sweeps` (one column of values and one of J per
    /// parameter, no name column), `sobol` and `morris`.
    pub fn tables(&self) -> Vec<(String, ResultTable)> {
        use TableColumn::{Flags, Numbers, Text};
        let names: Vec<String> = self.parameters.iter().map(|p| p.name.clone()).collect();
        let col = |f: &dyn Fn(&ParameterResult) -> f64| -> TableColumn {
            Numbers(self.parameters.iter().map(f).collect())
        };
        let mut out = vec![(
            "parameters".to_string(),
            vec![
                ("parameter".to_string(), Text(names)),
                ("nominal".into(), col(&|p| p.nominal)),
                ("range_lo".into(), col(&|p| p.range[0])),
                ("range_hi".into(), col(&|p| p.range[1])),
                ("gradient".into(), col(&|p| p.gradient)),
                ("elasticity".into(), col(&|p| p.elasticity)),
                ("elasticity_fd".into(), col(&|p| p.elasticity_fd)),
            ],
        )];
        // Only parameters with an acceptable interval have a row (none may).
        let with: Vec<(&str, [f64; 2], [bool; 2])> = self
            .parameters
            .iter()
            .filter_map(|p| {
                p.acceptable
                    .map(|a| (p.name.as_str(), a, p.acceptable_open.unwrap_or([false; 2])))
            })
            .collect();
        out.push((
            "acceptable".into(),
            vec![
                (
                    "parameter".into(),
                    Text(with.iter().map(|w| w.0.to_string()).collect()),
                ),
                ("lo".into(), Numbers(with.iter().map(|w| w.1[0]).collect())),
                ("hi".into(), Numbers(with.iter().map(|w| w.1[1]).collect())),
                (
                    "lo_open".into(),
                    Flags(with.iter().map(|w| w.2[0]).collect()),
                ),
                (
                    "hi_open".into(),
                    Flags(with.iter().map(|w| w.2[1]).collect()),
                ),
            ],
        ));
        let mut sw = Vec::new();
        for p in &self.parameters {
            sw.push((p.name.clone(), Numbers(p.sweep.values.clone())));
            sw.push((format!("{}:a_w", p.name), Numbers(p.sweep.index.clone())));
        }
        out.push(("sweeps".into(), sw));
        if !self.sobol.is_empty() {
            let c = |f: &dyn Fn(&SobolIndex) -> f64| -> TableColumn {
                Numbers(self.sobol.iter().map(f).collect())
            };
            out.push((
                "sobol".into(),
                vec![
                    (
                        "parameter".into(),
                        Text(self.sobol.iter().map(|s| s.name.clone()).collect()),
                    ),
                    ("s1".into(), c(&|s| s.s1)),
                    ("s1_lo".into(), c(&|s| s.s1_ci95[0])),
                    ("s1_hi".into(), c(&|s| s.s1_ci95[1])),
                    ("st".into(), c(&|s| s.st)),
                    ("st_lo".into(), c(&|s| s.st_ci95[0])),
                    ("st_hi".into(), c(&|s| s.st_ci95[1])),
                ],
            ));
        }
        if !self.morris.is_empty() {
            let c = |f: &dyn Fn(&MorrisIndex) -> f64| -> TableColumn {
                Numbers(self.morris.iter().map(f).collect())
            };
            out.push((
                "morris".into(),
                vec![
                    (
                        "parameter".into(),
                        Text(self.morris.iter().map(|m| m.name.clone()).collect()),
                    ),
                    ("mu".into(), c(&|m| m.mu)),
                    ("mu_star".into(), c(&|m| m.mu_star)),
                    ("sigma".into(), c(&|m| m.sigma)),
                ],
            ));
        }
        out
    }
}

/// Runs the study of `index` about `nominal` over `ranges`; `label` names the index and
/// `sensor` the sensor in the report.
pub fn run_study<I: IndexWithGradient + ?Sized>(
    index: &I,
    nominal: &[f64],
    ranges: &Bounds,
    sensor: &str,
    settings: &StudySettings,
    progress: &dyn Progress,
) -> Result<StudyReport, SensitivityError> {
    let d = nominal.len();
    if d == 0 || ranges.len() != d || index.names().len() != d {
        return Err(SensitivityError::Invalid(format!(
            "{} nominal values, {} ranges and {} parameter names",
            d,
            ranges.len(),
            index.names().len()
        )));
    }
    if !(3..=10_000).contains(&settings.sweep_points) {
        return Err(SensitivityError::SampleCount {
            option: "sweep points",
            value: settings.sweep_points,
            expected: "3 to 10000",
        });
    }
    let counted = Counted {
        index,
        count: AtomicUsize::new(0),
    };
    let index = &counted;
    progress.start(
        "nominal, elasticities, finite differences",
        1 + 2 * d as u64,
    );
    let (j0, grad, elast) = elasticities(index, nominal)?;
    progress.advance(1);
    let fd = central_differences(index, nominal, settings.fd_step)?;
    progress.advance(2 * d as u64);
    progress.finish();
    let limit = settings.limit.unwrap_or_else(|| default_limit(j0));
    if !(limit.is_finite() && limit > 0.0) {
        return Err(SensitivityError::Invalid(format!(
            "the comfort limit must be positive, got {limit}"
        )));
    }
    let sw = sweeps(index, nominal, ranges, settings.sweep_points, progress)?;
    progress.start("acceptable intervals (bisection)", d as u64);
    let intervals: Vec<Option<[f64; 2]>> = {
        use rayon::prelude::*;
        (0..d)
            .into_par_iter()
            .map(|i| {
                let r = acceptable_interval(
                    index,
                    nominal,
                    i,
                    &sw[i],
                    limit,
                    settings.interval_tolerance,
                );
                progress.advance(1);
                r
            })
            .collect::<Result<_, _>>()?
    };
    progress.finish();
    let parameters = (0..d)
        .map(|i| ParameterResult {
            name: index.names()[i].clone(),
            nominal: nominal[i],
            range: [ranges.lo[i], ranges.hi[i]],
            gradient: grad[i],
            elasticity: elast[i],
            elasticity_fd: fd[i] * nominal[i] / j0,
            sweep: sw[i].clone(),
            acceptable: intervals[i],
            acceptable_open: intervals[i].map(|[lo, hi]| {
                let (v, f) = (&sw[i].values, &sw[i].index);
                let open = |k: usize, end: f64| {
                    v.get(k).is_some_and(|&x| x == end) && f.get(k).is_some_and(|&j| j <= limit)
                };
                [open(0, lo), open(v.len().wrapping_sub(1), hi)]
            }),
        })
        .collect();
    let (sobol, sobol_samples) = match &settings.sobol {
        Some(s) => {
            let r = sobol_indices(index, ranges, s, progress)?;
            (r.indices, s.samples)
        }
        None => (Vec::new(), 0),
    };
    let morris_res = match &settings.morris {
        Some(m) => morris(index, ranges, m, progress)?,
        None => Vec::new(),
    };
    Ok(StudyReport {
        index: "a_w_wk".into(),
        sensor: sensor.into(),
        nominal: j0,
        comfort: comfort_label(j0).into(),
        limit,
        parameters,
        sobol,
        sobol_samples,
        morris: morris_res,
        evaluations: counted.count.load(Ordering::Relaxed),
        gradient_step: None,
        index_noise: None,
        rate_factor: None,
    })
}

/// An index that counts the model evaluations made through it (a gradient counts
/// `1 + gradient_evaluations()`), so that a study reports what it actually ran.
struct Counted<'a, I: ?Sized> {
    index: &'a I,
    count: AtomicUsize,
}

impl<I: IndexWithGradient + ?Sized> Index for Counted<'_, I> {
    fn names(&self) -> &[String] {
        self.index.names()
    }
    fn evaluate(&self, p: &[f64]) -> Result<f64, SensitivityError> {
        self.count.fetch_add(1, Ordering::Relaxed);
        self.index.evaluate(p)
    }
}

impl<I: IndexWithGradient + ?Sized> IndexWithGradient for Counted<'_, I> {
    fn evaluate_with_gradient(&self, p: &[f64]) -> Result<(f64, Vec<f64>), SensitivityError> {
        self.count
            .fetch_add(1 + self.index.gradient_evaluations(), Ordering::Relaxed);
        self.index.evaluate_with_gradient(p)
    }
    fn gradient_evaluations(&self) -> usize {
        self.index.gradient_evaluations()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sensitivity::NoProgress;

    /// J = 1 + Σ (i + 1) p_i², with its own call counter (a gradient by central differences
    /// that costs 2d calls, reported through `gradient_evaluations`).
    struct Quadratic {
        names: Vec<String>,
        calls: AtomicUsize,
    }

    impl Index for Quadratic {
        fn names(&self) -> &[String] {
            &self.names
        }
        fn evaluate(&self, p: &[f64]) -> Result<f64, SensitivityError> {
            self.calls.fetch_add(1, Ordering::Relaxed);
            Ok(1.0
                + p.iter()
                    .enumerate()
                    .map(|(i, x)| (i + 1) as f64 * x * x)
                    .sum::<f64>())
        }
    }

    impl IndexWithGradient for Quadratic {
        fn evaluate_with_gradient(&self, p: &[f64]) -> Result<(f64, Vec<f64>), SensitivityError> {
            let j = self.evaluate(p)?;
            Ok((
                j,
                crate::sensitivity::local::central_differences(self, p, 1e-3)?,
            ))
        }
        fn gradient_evaluations(&self) -> usize {
            2 * self.names.len()
        }
    }

    /// The report's `evaluations` is every model run of every stage (bisections included),
    /// as the index itself counted them.
    #[test]
    fn evaluations_count_every_model_run() {
        let q = Quadratic {
            names: vec!["a".into(), "b".into(), "c".into()],
            calls: AtomicUsize::new(0),
        };
        let ranges = Bounds::new(&q.names, vec![0.2; 3], vec![2.0; 3]).unwrap();
        let settings = StudySettings {
            limit: Some(8.0),
            sweep_points: 5,
            sobol: Some(SobolSettings {
                samples: 16,
                bootstrap: 10,
                seed: 1,
            }),
            morris: Some(MorrisSettings {
                trajectories: 3,
                levels: 4,
                seed: 1,
            }),
            ..StudySettings::default()
        };
        let r = run_study(&q, &[1.0; 3], &ranges, "seat", &settings, &NoProgress).unwrap();
        let calls = q.calls.load(Ordering::Relaxed);
        // At least: nominal and its gradient (1 + 6), the check differences (6), sweeps
        // (3 × 5), Sobol 16 (3 + 2), Morris 3 (3 + 1) — and bisections on top.
        assert!(calls > 7 + 6 + 15 + 80 + 12, "{calls}");
        assert_eq!(r.evaluations, calls);
    }
}
