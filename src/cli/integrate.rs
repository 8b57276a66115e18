//! `roadsim integrate`: plays an acceleration channel through G2(s) = K s²/(s + a)⁴.

use std::path::PathBuf;

use roadsim::io::OutputSet;
use roadsim::signal::double_integration::DoubleIntegrator;

use super::bode::table_beside;

/// Options of `roadsim integrate`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Input time series (CSV or Parquet) with `t` and the acceleration column.
    #[arg(long)]
    pub data: PathBuf,
    /// The acceleration column (m/s²).
    #[arg(long)]
    pub column: String,
    /// Gain K of G2.
    #[arg(long, default_value_t = 1.0, allow_negative_numbers = true)]
    pub k: f64,
    /// Corner a of G2, rad/s.
    #[arg(long, default_value_t = 4.0, allow_negative_numbers = true)]
    pub a: f64,
    /// Output table: t, <column>_disp (m); an SVG of acceleration and displacement is
    /// written beside it.
    #[arg(long)]
    pub out: PathBuf,
}

/// Runs `roadsim integrate`.
pub fn run(args: Args) -> roadsim::Result<()> {
    let g = DoubleIntegrator::new(args.k, args.a).map_err(super::usage("options --k/--a"))?;
    let (dir, table, svg_name) = table_beside(&args.out)?;
    let ts = super::read_signal(&args.data, &args.column)?;
    let accel = super::signal_column(&ts, &args.data, &args.column)?;
    let disp = g.integrate(accel, ts.dt).map_err(|e| {
        roadsim::Error::Invalid(format!(
            "G2 with --a {} at the {} s sampling of {}: {e}",
            args.a,
            ts.dt,
            args.data.display()
        ))
    })?;
    // Measured: the error grows from about a·dt = 3 (6e-4 at 1.2, 4.7e-3 at 4, 1.8e-2 at 6).
    if args.a * ts.dt > std::f64::consts::PI {
        super::warn(&format!(
            "--a {} rad/s is not resolved by the {} s sampling of {} (a·dt = {:.3} > π: the \
             filter's corner lies above the Nyquist frequency), so the output loses accuracy; \
             sample faster or lower --a",
            args.a,
            ts.dt,
            args.data.display(),
            args.a * ts.dt
        ));
    }
    let error = g.sampling_error(accel, ts.dt)?;
    if error.abs() > roadsim::signal::sampling::WARN_FRACTION {
        let w = roadsim::signal::sampling::warning(
            "the displacement's r.m.s.",
            "G2",
            error,
            1.0 / ts.dt,
        );
        super::warn(&format!("{}: {w}", args.data.display()));
    }
    let svg = roadsim::report::signal::figure2(&ts.t, accel, &disp)?;
    let name = format!("{}_disp", args.column);
    let mut set = OutputSet::new();
    set.add_table(&table, &[("t", &ts.t), (name.as_str(), &disp)])?;
    set.add_text(svg_name, svg);
    set.commit(&dir)?;
    Ok(())
}
