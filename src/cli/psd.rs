//! `roadsim psd`: Welch power spectral density of one channel.

use std::path::PathBuf;

use roadsim::io::{encode_table, OutputSet};
use roadsim::signal::welch::Welch;

use super::bode::table_beside;

/// Options of `roadsim psd`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Input time series (CSV or Parquet) with `t` and the column.
    #[arg(long)]
    pub data: PathBuf,
    /// The column to analyse.
    #[arg(long)]
    pub column: String,
    /// Segment length in samples (Hann window, 50 % overlap, as scipy.signal.welch).
    #[arg(long)]
    pub segment: usize,
    /// Output table: f (Hz), psd (unit²/Hz); an SVG is written beside it. Without it the CSV
    /// goes to standard output.
    #[arg(long)]
    pub out: Option<PathBuf>,
}

/// Runs `roadsim psd`.
pub fn run(args: Args) -> roadsim::Result<()> {
    // The option is checked (and named) before the data file is read, and against the
    // record before anything the size of a segment is allocated.
    Welch::check_segment(args.segment).map_err(super::usage("option --segment"))?;
    let out = args.out.as_deref().map(table_beside).transpose()?;
    let ts = super::read_signal(&args.data, &args.column)?;
    let x = super::signal_column(&ts, &args.data, &args.column)?;
    if x.len() < args.segment {
        return Err(roadsim::Error::Invalid(format!(
            "{}: column {} has {} samples, fewer than --segment {}",
            args.data.display(),
            args.column,
            x.len(),
            args.segment
        )));
    }
    let psd = Welch::new(args.segment)
        .map_err(|e| roadsim::Error::Invalid(format!("option --segment: {e}")))?
        .psd(x, ts.rate())?;
    let cols: [(&str, &[f64]); 2] = [("f", &psd.f), ("psd", &psd.psd)];
    match out {
        Some((dir, table, svg_name)) => {
            let svg = roadsim::report::signal::figure3(&psd, None)?;
            let mut set = OutputSet::new();
            set.add_table(&table, &cols)?;
            set.add_text(svg_name, svg);
            set.commit(&dir)?;
        }
        None => {
            let bytes = encode_table(std::path::Path::new("stdout.csv"), &cols)?;
            super::to_stdout(&bytes)?;
        }
    }
    Ok(())
}
