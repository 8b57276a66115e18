//! Reports of the vehicle layer: the responses of `roadsim simulate`.

use super::{panels_svg, Chart, ReportError, Series};
use crate::io::TimeSeries;
use crate::vehicle::model::{simulate_series, Channel, Response};
use crate::vehicle::Vehicle;

/// The outcome of the `simulate` study: the response and its SVG.
#[derive(Debug, Clone, PartialEq)]
pub struct SimulateStudy {
    /// The simulated channels.
    pub response: Response,
    /// Panels: spindle inputs, then one chart per channel (SVG document).
    pub svg: String,
    /// The worst channel and its estimated error from the reconstruction of the inputs
    /// between samples ([`crate::vehicle::model::interpolation_error`]), when above
    /// [`crate::vehicle::model::INTERPOLATION_WARNING`].
    pub interpolation_error: Option<(String, f64)>,
}

/// Runs the `simulate` study: drives `vehicle` with `data`'s `u_<corner>` columns and renders
/// the responses.
pub fn simulate_study(
    vehicle: &Vehicle,
    data: &TimeSeries,
    channels: &[Channel],
) -> crate::Result<SimulateStudy> {
    let response = simulate_series(vehicle, data, channels)?;
    let svg = responses_svg(vehicle.name(), &response)?;
    let u: Vec<&[f64]> = response.inputs.iter().map(|(_, c)| c.as_slice()).collect();
    let interpolation_error = crate::vehicle::model::interpolation_error(
        vehicle,
        data.dt,
        &u,
        channels,
        &response.values,
    )?
    .and_then(|errors| {
        errors
            .iter()
            .zip(&response.names)
            .map(|(&e, n)| (n.clone(), e))
            .max_by(|a, b| a.1.total_cmp(&b.1))
    })
    .filter(|(_, e)| *e > crate::vehicle::model::INTERPOLATION_WARNING);
    Ok(SimulateStudy {
        response,
        svg,
        interpolation_error,
    })
}

/// Panels of the spindle inputs and every response channel against time.
pub fn responses_svg(title: &str, r: &Response) -> Result<String, ReportError> {
    let mut charts = Vec::with_capacity(r.channels.len() + 1);
    let mut inputs = Chart::new(format!("{title}: spindle displacements"), "t (s)", "u (m)");
    for (name, u) in &r.inputs {
        inputs = inputs.with(Series::line(name.as_str(), &r.t, u));
    }
    charts.push(inputs);
    for ((ch, name), v) in r.channels.iter().zip(&r.names).zip(&r.values) {
        charts.push(
            Chart::new(name.as_str(), "t (s)", format!("{name} ({})", ch.unit()))
                .with(Series::line(name.as_str(), &r.t, v)),
        );
    }
    panels_svg(&charts, 900, 220)
}
