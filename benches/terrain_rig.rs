//! Benches: the terrain path (60 s at 1 kHz, M151, ISO class C road) and one drive-iteration
//! step (correction + play) on the M151 rig with a 20 s field-like target at 500 Hz.

use criterion::{criterion_group, criterion_main, Criterion};
use roadsim::rig::iteration::{identify, DriveIterator, IterationSettings};
use roadsim::rig::target::{field_target, FieldTargetSettings};
use roadsim::rig::{ActuatorParams, RigPlant};
use roadsim::vehicle::file::VehicleFile;
use roadsim::vehicle::road::{generate, RoadClass, RoadSettings};
use roadsim::vehicle::terrain::{TerrainModel, TerrainSettings};

fn m151() -> VehicleFile {
    toml::from_str(include_str!("../fixtures/m151.toml")).unwrap()
}

fn terrain(c: &mut Criterion) {
    let v = m151();
    let model = TerrainModel::new(&v).unwrap();
    let road = generate(&RoadSettings::new(RoadClass::C, 620.0, 0.05, 1)).unwrap();
    let mut s = TerrainSettings::new(10.0, 1000.0).unwrap();
    s.duration = Some(60.0);
    c.bench_function("terrain_path_m151_60s_1khz", |b| {
        b.iter(|| model.traverse(&road, &s).unwrap())
    });
}

fn drive_iteration_step(c: &mut Criterion) {
    let v = m151();
    let target = field_target(&v, &FieldTargetSettings::default()).unwrap();
    let plant = RigPlant::new(&v, &ActuatorParams::default(), 500.0).unwrap();
    let settings = IterationSettings::default();
    let frf = identify(&plant, &settings).unwrap();
    let inv = frf.regularised_inverse(settings.regularisation, settings.band_at(500.0));
    let mut it = DriveIterator::new(&plant, inv, target.acceleration.clone(), 0.9, 250).unwrap();
    let mut g = c.benchmark_group("rig");
    g.sample_size(10);
    g.bench_function("drive_iteration_step_m151_20s_500hz", |b| {
        b.iter(|| it.step().unwrap())
    });
    g.finish();
}

criterion_group!(benches, terrain, drive_iteration_step);
criterion_main!(benches);
