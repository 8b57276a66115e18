//! `roadsim comfort`: ISO 2631-1 evaluation of one acceleration channel.

use std::path::PathBuf;

use roadsim::comfort::{self, Weighting, ABSORBED_POWER_LIMIT_W};

/// Options of `roadsim comfort`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Time series (CSV or Parquet) holding the channel.
    #[arg(long, value_name = "D.csv")]
    data: PathBuf,
    /// The acceleration column (m/s², or rad/s² for `we`).
    #[arg(long, value_name = "C")]
    column: String,
    /// Frequency weighting: wk, wd, we, wc, wf, wj (ISO 2631-1), or absorbed-power
    /// (vertical absorbed power, watts).
    #[arg(
        long,
        default_value = "wk",
        value_name = "W",
        ignore_case = true,
        value_parser = ["wk", "wd", "we", "wc", "wf", "wj", "absorbed-power"]
    )]
    weighting: String,
    /// Also write the JSON to this file.
    #[arg(long, value_name = "FILE.json")]
    out: Option<PathBuf>,
}

/// Runs `roadsim comfort`.
pub fn run(args: Args) -> roadsim::Result<()> {
    let absorbed = args.weighting.eq_ignore_ascii_case("absorbed-power");
    let weighting = if absorbed {
        None
    } else {
        Some(args.weighting.parse::<Weighting>()?)
    };
    if let Some(out) = &args.out {
        super::bode::check_json_out(out)?;
    }
    let ts = super::read_signal(&args.data, &args.column)?;
    let a = super::signal_column(&ts, &args.data, &args.column)?;
    let context = |e: comfort::ComfortError| {
        roadsim::Error::Invalid(format!(
            "{}: column `{}`: {e}",
            args.data.display(),
            args.column
        ))
    };
    let json = match weighting {
        Some(w) => {
            let r = comfort::evaluate(a, ts.dt, w).map_err(context)?;
            for msg in &r.warnings {
                super::warn(msg);
            }
            serde_json::to_value(&r)
        }
        None => {
            let p = comfort::absorbed_power(a, ts.dt).map_err(context)?;
            Ok(serde_json::json!({
                "weighting": "absorbed-power",
                "absorbed_power_w": p,
                "limit_w": ABSORBED_POWER_LIMIT_W,
                "exceeds_limit": p > ABSORBED_POWER_LIMIT_W,
            }))
        }
    }
    .and_then(|v| serde_json::to_string_pretty(&v))
    .map_err(|e| roadsim::Error::Invalid(format!("encoding JSON: {e}")))?;
    let text = json + "\n";
    // Standard output first: when it cannot be written the run fails with no file left.
    super::to_stdout(text.as_bytes())?;
    if let Some(out) = &args.out {
        roadsim::io::write_atomic(out, text.as_bytes())?;
    }
    Ok(())
}
