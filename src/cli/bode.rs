//! `roadsim bode`: frequency response of the double integrator G2(s) = K s²/(s + a)⁴.

use std::path::{Path, PathBuf};

use roadsim::io::OutputSet;

use super::usage;
use roadsim::signal::double_integration::{log_grid, DoubleIntegrator};

/// Which filter to analyse.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Filter {
    /// G2(s) = K s² / (s + a)⁴, the paper's approximate double integrator.
    DoubleIntegrator,
}

/// Options of `roadsim bode`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// The filter.
    #[arg(long, value_enum)]
    pub filter: Filter,
    /// Gain K of G2.
    #[arg(long, default_value_t = 1.0, allow_negative_numbers = true)]
    pub k: f64,
    /// Corner a of G2, rad/s.
    #[arg(long, default_value_t = 4.0, allow_negative_numbers = true)]
    pub a: f64,
    /// Lowest frequency, Hz.
    #[arg(long, default_value_t = 0.01, allow_negative_numbers = true)]
    pub fmin: f64,
    /// Highest frequency, Hz.
    #[arg(long, default_value_t = 100.0, allow_negative_numbers = true)]
    pub fmax: f64,
    /// Number of log-spaced frequencies.
    #[arg(long, default_value_t = 400)]
    pub points: usize,
    /// Output table (CSV or Parquet): f, magnitude, magnitude_db, phase_deg; an SVG Bode plot
    /// is written beside it (same name, .svg).
    #[arg(long)]
    pub out: PathBuf,
}

/// Runs `roadsim bode`.
pub fn run(args: Args) -> roadsim::Result<()> {
    let Filter::DoubleIntegrator = args.filter;
    let g = DoubleIntegrator::new(args.k, args.a).map_err(usage("options --k/--a"))?;
    let f = log_grid(args.fmin, args.fmax, args.points)
        .map_err(usage("options --fmin/--fmax/--points"))?;
    let (dir, table, svg_name) = table_beside(&args.out)?;
    let bode = g.bode(&f)?;
    let svg = roadsim::report::signal::bode_figure(&bode, &g)?;
    let mut set = OutputSet::new();
    set.add_table(
        &table,
        &[
            ("f", &bode.f),
            ("magnitude", &bode.magnitude),
            ("magnitude_db", &bode.magnitude_db),
            ("phase_deg", &bode.phase_deg),
        ],
    )?;
    set.add_text(svg_name, svg);
    set.commit(&dir)?;
    Ok(())
}

/// [`output_beside`] of a table's `--out`, checked to be `.csv` or `.parquet` (a usage error
/// naming the path as given).
pub(crate) fn table_beside(out: &Path) -> roadsim::Result<(PathBuf, PathBuf, PathBuf)> {
    check_table_out(out)?;
    output_beside(out)
}

/// Checks that a JSON `--out` (`comfort`, `shape`) ends in `.json` (a usage error naming
/// the path as given: `--out x.parquet` wrote JSON text into a file named as Parquet).
pub(crate) fn check_json_out(out: &Path) -> roadsim::Result<()> {
    let json = out
        .extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("json"));
    if json {
        Ok(())
    } else {
        Err(roadsim::Error::Usage(format!(
            "--out {}: must be a .json file",
            out.display()
        )))
    }
}

/// [`roadsim::io::check_table_path`] of an `--out` option, as a usage error.
pub(crate) fn check_table_out(out: &Path) -> roadsim::Result<()> {
    roadsim::io::check_table_path(out).map_err(|e| roadsim::Error::Usage(format!("--out {e}")))
}

/// Splits an output path into its folder (`.` if none), its file name, and the name of the
/// SVG beside it (same stem, `.svg`); a path without a file name, or an SVG, is a usage
/// error.
pub(crate) fn output_beside(out: &Path) -> roadsim::Result<(PathBuf, PathBuf, PathBuf)> {
    let name = out.file_name().ok_or_else(|| {
        roadsim::Error::Usage(format!("--out {}: not a file path", out.display()))
    })?;
    let name = PathBuf::from(name);
    if name
        .extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("svg"))
    {
        return Err(roadsim::Error::Usage(format!(
            "--out {}: must be a .csv or .parquet table (the SVG is written beside it)",
            out.display()
        )));
    }
    let dir = match out.parent() {
        Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
        _ => PathBuf::from("."),
    };
    let svg = name.with_extension("svg");
    Ok((dir, name, svg))
}
