//! `roadsim noise`: seeded white noise through a shaping filter.

use std::path::PathBuf;

use roadsim::io::{read_text, OutputSet};
use roadsim::signal::noise::{filtered_noise, NoiseSettings};
use roadsim::signal::shape::FilterFile;

use super::bode::table_beside;

/// Options of `roadsim noise`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Filter JSON with `num` and `den` (coefficients in s, highest power first), e.g. from
    /// `roadsim shape`.
    #[arg(long)]
    pub filter: PathBuf,
    /// Duration, s.
    #[arg(long, allow_negative_numbers = true)]
    pub duration: f64,
    /// Sampling rate, Hz.
    #[arg(long, allow_negative_numbers = true)]
    pub rate: f64,
    /// Random seed.
    #[arg(long)]
    pub seed: u64,
    /// Comma-separated output channel names (independent noise each).
    #[arg(long, default_value = "u")]
    pub channels: String,
    /// Warm-up before t = 0, s (default: ten time constants of the slowest pole, so the record
    /// is stationary; 0 starts from rest).
    #[arg(long, allow_negative_numbers = true)]
    pub warmup: Option<f64>,
    /// Output table: t and one column per channel; SVGs of the signal (Figure 5) and of its
    /// validation are written beside it.
    #[arg(long)]
    pub out: PathBuf,
}

/// Parses and checks the channel names.
fn channel_names(list: &str) -> roadsim::Result<Vec<String>> {
    let names: Vec<String> = list.split(',').map(|s| s.trim().to_string()).collect();
    for (i, n) in names.iter().enumerate() {
        if n.is_empty() || !n.chars().all(|c| c.is_ascii_alphanumeric() || c == '_') {
            return Err(roadsim::Error::Usage(format!(
                "--channels: name {:?} must be non-empty letters, digits or _",
                n
            )));
        }
        if n == "t" {
            return Err(roadsim::Error::Usage(
                "--channels: t is the time column".into(),
            ));
        }
        if names[..i].contains(n) {
            return Err(roadsim::Error::Usage(format!(
                "--channels: duplicate name {n}"
            )));
        }
    }
    Ok(names)
}

/// Runs `roadsim noise`.
pub fn run(args: Args) -> roadsim::Result<()> {
    let names = channel_names(&args.channels)?;
    let settings = NoiseSettings {
        duration_s: args.duration,
        rate_hz: args.rate,
        seed: args.seed,
        channels: names.len(),
        warmup_s: args.warmup,
    };
    // The options are checked (and named) before the filter file is read.
    settings
        .validate()
        .map_err(super::usage("options --duration/--rate/--warmup"))?;
    let (dir, table, svg_name) = table_beside(&args.out)?;
    let path = args.filter.display().to_string();
    let text = read_text(&args.filter)?;
    let file: FilterFile = serde_json::from_str(&text)
        .map_err(|e| roadsim::Error::Invalid(format!("{path}: invalid filter JSON: {e}")))?;
    let tf = file
        .transfer_function()
        .map_err(|e| roadsim::Error::Invalid(format!("{path}: keys num/den: {e}")))?;
    let record = filtered_noise(&tf, &settings)
        .map_err(|e| roadsim::Error::Invalid(format!("{path}: {e}")))?;
    for w in &record.warnings {
        super::warn(&format!("{path}: {w}"));
    }
    let fig5 = roadsim::report::signal::figure5(&record, &names, 20.0)?;
    let validation = roadsim::report::signal::noise_validation(&record, &tf, args.rate)?;
    let mut cols: Vec<(&str, &[f64])> = vec![("t", &record.t)];
    for (n, c) in names.iter().zip(&record.channels) {
        cols.push((n.as_str(), c));
    }
    let mut set = OutputSet::new();
    set.add_table(&table, &cols)?;
    let stem = svg_name
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_else(|| "noise".into());
    set.add_text(svg_name, fig5);
    set.add_text(format!("{stem}_validation.svg"), validation);
    set.commit(&dir)?;
    Ok(())
}
