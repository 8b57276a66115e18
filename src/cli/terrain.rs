//! `roadsim terrain`: terrain profile → tire and vehicle model → spindle control signals.

use std::path::{Path, PathBuf};

use roadsim::io::{read_table_with, read_text, OutputSet};
use roadsim::report::rig::terrain_study;
use roadsim::vehicle::file::VehicleFile;
use roadsim::vehicle::terrain::{Profile, TerrainSettings};
use roadsim::vehicle::{Vehicle, VehicleError};

/// Options of `roadsim terrain`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Vehicle file (TOML, CONTRACT.md §1; corners need unsprung_mass, tire_stiffness,
    /// tire_damping, optionally tire_cubic).
    #[arg(long)]
    pub vehicle: PathBuf,
    /// Terrain profile (CSV or Parquet): x (m, increasing) and z, or z_left and z_right (m).
    #[arg(long)]
    pub profile: PathBuf,
    /// Vehicle speed, m/s (> 0).
    #[arg(long, allow_negative_numbers = true)]
    pub speed: f64,
    /// Output sample rate, Hz (> 0).
    #[arg(long, allow_negative_numbers = true)]
    pub rate: f64,
    /// Output time series (CSV or Parquet): t, u_<corner>, lift_<corner>. An SVG of profile,
    /// spindle signals and lift-off is written beside it (same name, .svg).
    #[arg(long)]
    pub out: PathBuf,
    /// Largest integration sub-step (RK4), s.
    #[arg(long, default_value_t = 2.5e-4, allow_negative_numbers = true)]
    pub max_step: f64,
    /// Also write the spindle accelerations a_<corner> (m/s²) to the output.
    #[arg(long)]
    pub accelerations: bool,
}

/// Reads and validates a vehicle file (every `CONTRACT.md` §1 check), naming the file on error.
pub fn load_vehicle(path: &Path) -> roadsim::Result<VehicleFile> {
    let text = read_text(path)?;
    Ok(Vehicle::from_toml(&text, path)?.file().clone())
}

/// [`load_vehicle`] for the terrain path: every corner must also set `unsprung_mass`,
/// `tire_stiffness` and `tire_damping` (the error names the file and the missing key).
pub fn load_terrain_vehicle(path: &Path) -> roadsim::Result<VehicleFile> {
    let text = read_text(path)?;
    let vehicle = Vehicle::from_toml(&text, path)?;
    vehicle.check_terrain_keys()?;
    Ok(vehicle.file().clone())
}

/// The folder and file name of an output path.
pub fn split_out(out: &Path) -> roadsim::Result<(PathBuf, PathBuf)> {
    let name = out
        .file_name()
        .ok_or_else(|| roadsim::Error::Usage(format!("{}: not a file name", out.display())))?;
    let dir = match out.parent() {
        Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
        _ => PathBuf::from("."),
    };
    Ok((dir, PathBuf::from(name)))
}

/// A failure of the traverse, naming where it comes from: the vehicle file for its
/// parameters, loads and modes, the profile and the options for the traverse's length.
fn name_source(e: roadsim::Error, args: &Args) -> roadsim::Error {
    use roadsim::vehicle::terrain::TerrainError as T;
    let terrain = match &e {
        roadsim::Error::Vehicle(VehicleError::Terrain(t)) => t,
        _ => return e,
    };
    let msg = match terrain {
        T::Parameter { .. } | T::StaticLoad { .. } | T::Diverged { .. } | T::Unstable { .. } => {
            format!("{}: {terrain}", args.vehicle.display())
        }
        T::TooLong { .. } | T::TooShort { .. } => format!(
            "{} at --speed {} m/s and --rate {} Hz: {terrain}",
            args.profile.display(),
            args.speed,
            args.rate
        ),
        _ => return e,
    };
    roadsim::Error::Invalid(msg)
}

/// Runs `roadsim terrain`.
pub fn run(args: Args) -> roadsim::Result<()> {
    super::bode::check_table_out(&args.out)?;
    let (dir, name) = split_out(&args.out)?;
    let option = super::usage("options --speed/--rate/--max-step");
    let settings = TerrainSettings::new(args.speed, args.rate).and_then(|mut s| {
        s.max_step = args.max_step;
        s.validate().map(|()| s)
    });
    let settings = settings.map_err(option)?;
    let vehicle = load_terrain_vehicle(&args.vehicle)?;
    let table = read_table_with(&args.profile, &["x"], Profile::COLUMNS)?;
    let profile = Profile::from_table(&table).map_err(VehicleError::from)?;
    let study = terrain_study(&vehicle, &profile, &settings).map_err(|e| name_source(e, &args))?;
    let rec = &study.record;
    let mut cols = rec.contract_columns();
    if args.accelerations {
        for (n, a) in rec.names.iter().zip(&rec.a) {
            cols.push((format!("a_{n}"), a));
        }
    }
    let cols: Vec<(&str, &[f64])> = cols.iter().map(|(n, c)| (n.as_str(), *c)).collect();
    let mut set = OutputSet::new();
    set.add_table(&name, &cols)?;
    set.add_text(name.with_extension("svg"), study.svg);
    set.commit(&dir)?;
    let (mode, product) = &study.step_resolution;
    if *product > 1.0 {
        super::warn(&format!(
            "the integration step resolves {mode} coarsely (|λ h| = \
             {product:.2}): spindle motion may be well off; a smaller --max-step (the default \
             is 2.5e-4 s) keeps |λ h| under 1"
        ));
    }
    Ok(())
}
