//! Regenerates the synthetic terrain / rig fixtures (see fixtures/README.md):
//!
//! ```text
//! cargo run --release --example make_fixtures -- [FIXTURES_DIR]
//! ```
//!
//! Writes `belgian_block.csv`, `rig_target.csv` and `m151_rig_run.csv` from
//! `m151.toml`; same code, same bytes.

use std::path::{Path, PathBuf};

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};
use roadsim::io::{read_text, write_table};
use roadsim::rig::iteration::drive_window;
use roadsim::rig::target::{band_limit, field_target, FieldTargetSettings};
use roadsim::rig::{ActuatorParams, RigPlant};
use roadsim::vehicle::file::VehicleFile;
use roadsim::vehicle::road::{
    belgian_block, generate, BelgianBlockSettings, RoadClass, RoadSettings,
};
use roadsim::vehicle::terrain::{TerrainModel, TerrainSettings};

/// The "true" M151 of the rig run: the nominal file changed as fixtures/README.md says.
pub fn true_m151(nominal: &VehicleFile) -> VehicleFile {
    let mut v = nominal.clone();
    for c in &mut v.corners {
        c.spring *= 1.08;
        c.damper *= 0.88;
    }
    v.body.cg_x += 0.040;
    v.body.iyy *= 1.10;
    v
}

fn rms(x: &[f64]) -> f64 {
    (x.iter().map(|v| v * v).sum::<f64>() / x.len() as f64).sqrt()
}

fn main() -> roadsim::Result<()> {
    let dir = std::env::args()
        .nth(1)
        .map_or_else(|| PathBuf::from("fixtures"), PathBuf::from);
    make(&dir)
}

/// Writes the three data fixtures into `dir` from the `m151.toml` there (the test
/// `tests/fixtures.rs` runs this and compares with the committed files).
pub fn make(dir: &Path) -> roadsim::Result<()> {
    let nominal: VehicleFile = toml::from_str(&read_text(&dir.join("m151.toml"))?)
        .map_err(|e| roadsim::Error::Invalid(format!("m151.toml: {e}")))?;

    // 1. Belgian-block-like course, 100 m at 1 cm.
    let (x, l, r) = belgian_block(&BelgianBlockSettings::new(100.0, 0.01, 1971))
        .map_err(roadsim::vehicle::VehicleError::from)?;
    write_table(
        &dir.join("belgian_block.csv"),
        &[("x", &x), ("z_left", &l), ("z_right", &r)],
    )?;

    // 2. Field-like target: class D road, 10 m/s, 500 Hz, 20 s, content to 20 Hz.
    let target = field_target(&nominal, &FieldTargetSettings::default())?;
    let mut cols: Vec<(String, &[f64])> = vec![("t".into(), &target.t)];
    for (n, a) in target.names.iter().zip(&target.acceleration) {
        cols.push((format!("a_{n}"), a));
    }
    write(&dir.join("rig_target.csv"), &cols)?;

    // 3. Rig run of the "true" M151: the terrain-path control signal of the nominal model
    //    over a class C road at 10 m/s (technique 3) played on the rig carrying the true
    //    vehicle, with seeded sensor noise.
    let rate = 500.0;
    let model = TerrainModel::new(&nominal).map_err(roadsim::vehicle::VehicleError::from)?;
    let mut ts = TerrainSettings::new(10.0, rate).map_err(roadsim::vehicle::VehicleError::from)?;
    ts.duration = Some(20.0);
    let road = generate(&RoadSettings::new(RoadClass::C, 210.0, 0.05, 151))
        .map_err(roadsim::vehicle::VehicleError::from)?;
    let spindle = model
        .traverse(&road, &ts)
        .map_err(roadsim::vehicle::VehicleError::from)?;
    let truth = true_m151(&nominal);
    let plant = RigPlant::new(&truth, &ActuatorParams::default(), rate)?;
    // Band-limit the drive as rig drive files are (content to 30 Hz: f/fs <= 0.06, where the
    // cubic-hold input reconstruction of the ride model is exact to ~1e-4), and fade it in and
    // out over 0.5 s so the rig starts and ends at rest.
    let window = drive_window(spindle.t.len(), 250);
    let drive: Vec<Vec<f64>> = spindle
        .u
        .iter()
        .map(|u| {
            band_limit(u, rate, (0.05, 24.0))
                .iter()
                .zip(&window)
                .map(|(v, w)| v * w)
                .collect()
        })
        .collect();
    let resp = plant.play(&drive)?;
    if !resp.limits.is_empty() {
        return Err(roadsim::Error::Invalid(format!(
            "rig limits hit: {:?}",
            resp.limits
        )));
    }
    let mut rng = ChaCha8Rng::seed_from_u64(656);
    let unit = Normal::new(0.0, 1.0).expect("unit normal");
    let mut white = |len: usize| -> Vec<f64> { (0..len).map(|_| unit.sample(&mut rng)).collect() };
    let mut owned: Vec<(String, Vec<f64>)> = vec![("t".into(), spindle.t.clone())];
    for (n, u) in plant.names().iter().zip(&resp.displacement) {
        // Displacement-transducer noise behind the acquisition's anti-alias filter: white
        // noise band-limited to 40 Hz, scaled to 0.1 % of the channel's r.m.s.
        let shaped = band_limit(&white(u.len()), rate, (0.05, 32.0));
        let g = 0.001 * rms(u) / rms(&shaped);
        let noisy = u.iter().zip(&shaped).map(|(v, e)| v + g * e).collect();
        owned.push((format!("u_{n}"), noisy));
    }
    for (n, v) in &resp.body {
        // Body instruments: white noise of 1 % of the channel's r.m.s.
        let g = 0.01 * rms(v);
        let noisy = v
            .iter()
            .zip(white(v.len()))
            .map(|(v, e)| v + g * e)
            .collect();
        owned.push((n.clone(), noisy));
    }
    let cols: Vec<(String, &[f64])> = owned
        .iter()
        .map(|(n, v)| (n.clone(), v.as_slice()))
        .collect();
    write(&dir.join("m151_rig_run.csv"), &cols)?;
    Ok(())
}

fn write(path: &Path, cols: &[(String, &[f64])]) -> roadsim::Result<()> {
    let c: Vec<(&str, &[f64])> = cols.iter().map(|(n, v)| (n.as_str(), *v)).collect();
    write_table(path, &c)?;
    Ok(())
}
