//! `roadsim shape`: designs the filtered-noise shaping filter from an acceleration PSD.

use std::path::PathBuf;

use roadsim::io::{read_table, OutputSet};
use roadsim::signal::noise::{full_warmup, MAX_WARMUP_S};
use roadsim::signal::shape::{desired_response, fit_shape, FilterFile, ShapeSettings};

use super::bode::output_beside;

/// Options of `roadsim shape`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Acceleration PSD table (CSV or Parquet) with columns f (Hz) and psd (unit²/Hz).
    #[arg(long)]
    pub psd: PathBuf,
    /// Denominator order of H(s).
    #[arg(long, default_value_t = 4)]
    pub order: usize,
    /// Numerator order of H(s) (default: order - 2).
    #[arg(long)]
    pub num_order: Option<usize>,
    /// Fit band FMIN,FMAX in Hz.
    #[arg(long, default_value = "0.5,50", allow_hyphen_values = true)]
    pub band: String,
    /// Output filter JSON; an SVG of desired and fitted responses is written beside it.
    #[arg(long)]
    pub out: PathBuf,
}

/// Parses `FMIN,FMAX`.
pub(crate) fn parse_band(s: &str) -> roadsim::Result<(f64, f64)> {
    let bad = || roadsim::Error::Usage(format!("--band {s}: expected FMIN,FMAX in Hz"));
    let (a, b) = s.split_once(',').ok_or_else(bad)?;
    let lo: f64 = a.trim().parse().map_err(|_| bad())?;
    let hi: f64 = b.trim().parse().map_err(|_| bad())?;
    if !(lo.is_finite() && hi.is_finite() && lo > 0.0 && hi > lo) {
        return Err(roadsim::Error::Usage(format!(
            "--band {s}: need 0 < FMIN < FMAX"
        )));
    }
    Ok((lo, hi))
}

/// Runs `roadsim shape`.
pub fn run(args: Args) -> roadsim::Result<()> {
    let band = parse_band(&args.band)?;
    let settings = ShapeSettings {
        order: args.order,
        num_order: args.num_order,
        band_hz: band,
        ..ShapeSettings::default()
    };
    // The options are checked (and named) before the PSD file is read.
    settings
        .validate()
        .map_err(super::usage("options --order/--num-order/--band"))?;
    super::bode::check_json_out(&args.out)?;
    let (dir, name, svg_name) = output_beside(&args.out)?;
    let table = read_table(&args.psd, &["f", "psd"])?;
    let missing =
        |c: &str| roadsim::Error::Invalid(format!("{}: missing column {c}", args.psd.display()));
    let f = table.column("f").ok_or_else(|| missing("f"))?;
    let p = table.column("psd").ok_or_else(|| missing("psd"))?;
    let desired = desired_response(f, p)
        .map_err(|e| roadsim::Error::Invalid(format!("{}: {e}", args.psd.display())))?;
    let fit = fit_shape(&desired.f, &desired.magnitude, &settings)
        .map_err(|e| roadsim::Error::Invalid(format!("{}: {e}", args.psd.display())))?;
    if band.0 < fit.data_hz.0 || band.1 > fit.data_hz.1 {
        super::warn(&format!(
            "the fit band {}-{} Hz (--band) reaches beyond the frequencies of {}; H(s) is fitted \
             over {}-{} Hz, where the PSD has data (band_hz in {})",
            band.0,
            band.1,
            args.psd.display(),
            fit.band_hz.0,
            fit.band_hz.1,
            args.out.display()
        ));
    }
    let svg = roadsim::report::signal::figure4(&fit, None)?;
    let mut set = OutputSet::new();
    set.add_json(&name, &FilterFile::from_fit(&fit))?;
    set.add_text(svg_name, svg);
    set.commit(&dir)?;
    for w in &fit.warnings {
        super::warn(&format!("{}: {w}", args.psd.display()));
    }
    if let Some(msg) = out_of_band_poles(&fit)? {
        super::warn(&msg);
    }
    if fit.max_error_db > POOR_FIT_DB {
        super::warn(&format!(
            "H(s) misses the desired response by up to {:.1} dB ({:.1} dB r.m.s.) \
             in {}-{} Hz; a higher --order or a narrower --band may fit better \
             (the filter is written; max_error_db in {})",
            fit.max_error_db,
            fit.rms_error_db,
            fit.band_hz.0,
            fit.band_hz.1,
            args.out.display()
        ));
    }
    Ok(())
}

/// How far outside the fit band (factor on the band's edge frequencies) a pole may lie
/// before `shape` warns.
const OUT_OF_BAND: f64 = 100.0;

/// A warning for poles far outside the fit band: the data did not ask for them (a fit
/// short of order or of numerator order puts them there), and a pole far above the band
/// makes `noise` refuse sample rates below |s|·1e-3 Hz·s (its step limit |s| dt ≤ 1e3).
fn out_of_band_poles(fit: &roadsim::signal::shape::ShapeFit) -> roadsim::Result<Option<String>> {
    let poles = fit.tf.poles()?;
    let (lo, hi) = fit.band_hz;
    let tau = std::f64::consts::TAU;
    let fast = poles.iter().map(|p| p.norm()).fold(0.0_f64, f64::max);
    let slow = poles.iter().map(|p| p.norm()).fold(f64::INFINITY, f64::min);
    let mut parts = Vec::new();
    // A pole far above the band matters when `noise` then needs a rate above a usual one
    // for the band (four times its upper edge).
    let needed = fast / roadsim::signal::tf::MAX_POLE_STEP;
    if fast > OUT_OF_BAND * tau * hi && needed > 4.0 * hi {
        parts.push(format!(
            "a pole at {:.4} Hz, far above the band, which the data do not ask for (a \
             different --order or --num-order may avoid it): `noise` needs --rate of at \
             least {needed:.4} Hz for it",
            fast / tau
        ));
    }
    // One far below it may be what the data ask for (a road's |H| ∝ 1/f is an integrator),
    // but `noise` cannot warm it up.
    let warmup = full_warmup(&fit.tf)?;
    if slow.is_finite() && slow * OUT_OF_BAND < tau * lo && warmup > MAX_WARMUP_S {
        parts.push(format!(
            "a pole at {:.4e} Hz, far below the band: `noise`'s default warm-up (ten time \
             constants, {warmup:.3e} s) is cut to {MAX_WARMUP_S} s, so its records start \
             short of stationary at the lowest frequencies (give --warmup, or --band with a \
             higher low edge)",
            slow / tau
        ));
    }
    if parts.is_empty() {
        return Ok(None);
    }
    Ok(Some(format!(
        "H(s) has {} (more than {OUT_OF_BAND} times outside {lo}-{hi} Hz)",
        parts.join("; and ")
    )))
}

/// A fit error beyond which `shape` warns (6 dB: a factor of two in |H|), dB.
const POOR_FIT_DB: f64 = 6.0;
