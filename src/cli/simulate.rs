//! `roadsim simulate`: drive the ride model on the rig with a file's spindle displacements.

use std::path::PathBuf;

use roadsim::io::{self, OutputSet};
use roadsim::vehicle::model::Channel;
use roadsim::vehicle::Vehicle;

/// Options of `roadsim simulate`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Vehicle file (TOML, CONTRACT §1).
    #[arg(long, value_name = "V.toml")]
    pub vehicle: PathBuf,
    /// Time series (CSV or Parquet) with `t` and every `u_<corner>` column (m); the model
    /// starts from rest at static equilibrium at the first sample.
    #[arg(long, value_name = "D.csv")]
    pub data: PathBuf,
    /// Output time series (CSV or Parquet by extension): `t` and the response channels.
    /// An SVG of inputs and responses is written beside it (same name, `.svg`).
    #[arg(long, value_name = "SIM.csv")]
    pub out: PathBuf,
    /// Comma-separated channels (default: all: bounce, pitch, roll, bounce_acc, pitch_acc,
    /// roll_acc, and <sensor>_z, <sensor>_az for every sensor).
    #[arg(long, value_name = "LIST")]
    pub channels: Option<String>,
}

/// An empty `--channels` list, or a name given twice, is wrong whatever the vehicle: bad
/// usage (a name the vehicle lacks is its file's matter).
fn check_channel_list(list: &str) -> roadsim::Result<()> {
    let items: Vec<&str> = list
        .split(',')
        .map(str::trim)
        .filter(|s| !s.is_empty())
        .collect();
    if items.is_empty() {
        return Err(roadsim::Error::Usage(
            "--channels: the channel list is empty".into(),
        ));
    }
    if let Some(item) = items
        .iter()
        .enumerate()
        .find_map(|(i, it)| items[..i].contains(it).then_some(it))
    {
        return Err(roadsim::Error::Usage(format!(
            "--channels: channel `{item}` is listed twice"
        )));
    }
    Ok(())
}

/// Runs `roadsim simulate`.
pub fn run(args: Args) -> roadsim::Result<()> {
    super::bode::check_table_out(&args.out)?;
    let text = io::read_text(&args.vehicle)?;
    let vehicle = Vehicle::from_toml(&text, &args.vehicle)?;
    let channels = match &args.channels {
        Some(list) => {
            check_channel_list(list)?;
            Channel::parse_list(list, &vehicle)
                .map_err(|e| roadsim::Error::Invalid(format!("--channels: {e}")))?
        }
        None => Channel::all(&vehicle),
    };
    let inputs = vehicle.input_columns();
    let required: Vec<&str> = inputs.iter().map(String::as_str).collect();
    let data = io::read_timeseries(&args.data, &required)?;
    let study = roadsim::report::vehicle::simulate_study(&vehicle, &data, &channels)?;

    let file = args.out.file_name().ok_or_else(|| {
        roadsim::Error::Usage(format!("--out {}: not a file name", args.out.display()))
    })?;
    let dir = match args.out.parent() {
        Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
        _ => PathBuf::from("."),
    };
    let r = &study.response;
    // A body mode beyond Nyquist: nothing in the record resolves it, and the accelerations
    // carry the input reconstruction's error times k/m (a mass of 1e-3 kg read 11 000 m/s²
    // from the M151's 0.04 m inputs, silently): most often a unit mistake.
    let unresolved_mode = warn_unresolved_mode(&vehicle, &args.vehicle, &args.data, data.dt);
    // (A mode beyond Nyquist is the cause of any large reconstruction error: said once.)
    if let Some((name, e)) = study
        .interpolation_error
        .as_ref()
        .filter(|_| !unresolved_mode)
    {
        super::warn(&format!(
            "{}: its content near the Nyquist frequency leaves the response about {e:.1e} off \
             (relative r.m.s., {name}; an estimate for smooth inputs, low near kinks or \
             steps) through the reconstruction of the inputs between samples (a cubic: the \
             error falls as the rate to the fourth power), the damper forces and accelerations \
             most; a faster record helps",
            args.data.display()
        ));
    }
    if let Some(res) = r.resolution {
        let rate = roadsim::io::ten_digits(res.factor as f64 / data.dt);
        if !res.resolved {
            super::warn(&format!(
                "the non-linear corners are not resolved even at {} times the record's rate \
                 ({rate} Hz): the response still differs by {:.2e} (relative r.m.s., the worst \
                 channel) from the one at twice that rate, so it may be that far off (stiff \
                 bump stops need a fine step; a gentler stop or a higher-rate record helps)",
                res.factor, res.estimated_error
            ));
        } else if res.factor > 1 {
            super::warn(&format!(
                "the non-linear corners needed {} times the record's rate ({rate} Hz) to \
                 resolve: the response was computed there (within {:.2e} of the one at twice \
                 that rate) and is written at the record's samples",
                res.factor, res.estimated_error
            ));
        }
    }
    let mut cols: Vec<(&str, &[f64])> = vec![("t", &r.t)];
    for (name, v) in r.names.iter().zip(&r.values) {
        cols.push((name.as_str(), v.as_slice()));
    }
    let mut out = OutputSet::new();
    out.add_table(PathBuf::from(file), &cols)?;
    out.add_text(PathBuf::from(file).with_extension("svg"), study.svg);
    out.commit(&dir)?;
    Ok(())
}

/// Warns (and returns true) when the body's fastest mode lies above the Nyquist frequency of
/// the record `data` (sample interval `dt`, s) that drives `vehicle` (read from `path`):
/// nothing in the record resolves it, and the accelerations carry the input reconstruction's
/// error times k/m — most often a unit mistake (a mass in tonnes, `t` in milliseconds).
pub(crate) fn warn_unresolved_mode(
    vehicle: &roadsim::vehicle::Vehicle,
    path: &std::path::Path,
    data: &std::path::Path,
    dt: f64,
) -> bool {
    let top = roadsim::vehicle::model::RigModel::new(vehicle).highest_mode_hz();
    let unresolved = top.is_finite() && top > 0.5 / dt;
    if unresolved {
        super::warn(&format!(
            "{}: the body's fastest mode ({top:.4e} Hz) lies above the Nyquist frequency of {} \
             ({} Hz), so the record cannot resolve it and the accelerations are unreliable: \
             are the body's mass and inertias in kg and kg m², and the record's t in seconds?",
            path.display(),
            data.display(),
            roadsim::io::ten_digits(0.5 / dt)
        ));
    }
    unresolved
}
