//! Field-like drive-iteration targets: the spindle accelerations a vehicle would record on a
//! rough road, synthesised with the terrain path.
//!
//! An ISO 8608 road ([`crate::vehicle::road`]) is traversed at constant speed by the full
//! vehicle model ([`crate::vehicle::terrain`]); the recorded unsprung (spindle) accelerations
//! are band-limited by an FFT filter to `[0.5 Hz, cutoff]` (raised-cosine edges from
//! 0.33 Hz and from 0.8 × cutoff, nothing above the cutoff), the way field recordings are
//! AC-coupled and anti-alias filtered, and faded in and out over `taper` seconds
//! (half-cosine) so the record starts and ends at rest.

use rustfft::{num_complex::Complex, FftPlanner};

use super::frf::band_weight;
use super::RigError;
use crate::vehicle::file::VehicleFile;
use crate::vehicle::road::{generate, RoadClass, RoadSettings};
use crate::vehicle::terrain::{TerrainModel, TerrainSettings};

/// How to synthesise a field-like target.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FieldTargetSettings {
    /// Road class (default D, a rough road).
    pub class: RoadClass,
    /// Vehicle speed, m/s (default 10).
    pub speed: f64,
    /// Sample rate, Hz (default 500).
    pub rate: f64,
    /// Duration, s (default 20).
    pub duration: f64,
    /// Highest frequency in the target, Hz (default 20).
    pub cutoff_hz: f64,
    /// Fade-in and fade-out time, s (default 1).
    pub taper: f64,
    /// Seed of the road.
    pub seed: u64,
}

impl Default for FieldTargetSettings {
    fn default() -> Self {
        Self {
            class: RoadClass::D,
            speed: 10.0,
            rate: 500.0,
            duration: 20.0,
            cutoff_hz: 20.0,
            taper: 1.0,
            seed: 8608,
        }
    }
}

/// A target: time and spindle acceleration per corner.
#[derive(Debug, Clone, PartialEq)]
pub struct FieldTarget {
    /// Corner names.
    pub names: Vec<String>,
    /// Time, s.
    pub t: Vec<f64>,
    /// Target spindle acceleration per corner, m/s².
    pub acceleration: Vec<Vec<f64>>,
}

/// Band-limits `x` (sampled at `rate` Hz) to `band` with [`band_weight`] by FFT.
pub fn band_limit(x: &[f64], rate: f64, band: (f64, f64)) -> Vec<f64> {
    let n = x.len();
    if n == 0 {
        return Vec::new();
    }
    let mut planner = FftPlanner::<f64>::new();
    let mut buf: Vec<Complex<f64>> = x.iter().map(|&v| Complex::new(v, 0.0)).collect();
    planner.plan_fft_forward(n).process(&mut buf);
    for (j, v) in buf.iter_mut().enumerate() {
        let f = j.min(n - j) as f64 * rate / n as f64;
        *v *= band_weight(f, band);
    }
    planner.plan_fft_inverse(n).process(&mut buf);
    buf.iter().map(|c| c.re / n as f64).collect()
}

/// `Σ part² / Σ whole²` over every channel (1 when `whole` has no energy): e.g. the fraction of
/// a target's energy that [`band_limit`] keeps — the part a rig controlled in that band can
/// reproduce at best.
pub fn energy_fraction(part: &[Vec<f64>], whole: &[Vec<f64>]) -> f64 {
    let energy = |c: &[Vec<f64>]| -> f64 { c.iter().flatten().map(|v| v * v).sum() };
    let total = energy(whole);
    if total > 0.0 {
        energy(part) / total
    } else {
        1.0
    }
}

/// Synthesises the target for `vehicle` (see the module documentation).
pub fn field_target(
    vehicle: &VehicleFile,
    s: &FieldTargetSettings,
) -> Result<FieldTarget, RigError> {
    let bad = |name: &'static str, msg: String| Err(RigError::Setting { name, msg });
    if !(s.cutoff_hz.is_finite() && s.cutoff_hz > 1.0 && s.cutoff_hz < 0.5 * s.rate) {
        return bad(
            "cutoff",
            format!("must be in (1, rate/2) Hz, got {}", s.cutoff_hz),
        );
    }
    if !(s.taper.is_finite() && s.taper >= 0.0 && 2.0 * s.taper < s.duration) {
        return bad(
            "taper",
            format!("must be in [0, duration/2) s, got {}", s.taper),
        );
    }
    let model = TerrainModel::new(vehicle)?;
    let wheelbase = model
        .distances_behind_front()
        .into_iter()
        .fold(0.0, f64::max);
    let mut settings = TerrainSettings::new(s.speed, s.rate)?;
    settings.duration = Some(s.duration);
    let length = s.speed * s.duration + wheelbase + 5.0;
    let road = generate(&RoadSettings::new(s.class, length, 0.05, s.seed))?;
    let rec = model.traverse(&road, &settings)?;
    let band = (0.5, 0.8 * s.cutoff_hz);
    let len = rec.t.len();
    let nt = (s.taper * s.rate).round() as usize;
    let acceleration = rec
        .a
        .iter()
        .map(|a| {
            let mut y = band_limit(a, s.rate, band);
            for k in 0..nt.min(len) {
                let w = 0.5 - 0.5 * (std::f64::consts::PI * k as f64 / nt as f64).cos();
                y[k] *= w;
                y[len - 1 - k] *= w;
            }
            y
        })
        .collect();
    Ok(FieldTarget {
        names: rec.names,
        t: rec.t,
        acceleration,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Periodic sines in and out of the band: band-limiting keeps the one and removes the
    /// other exactly, and the energy fraction of equal amplitudes is one half.
    #[test]
    fn band_limit_and_energy_fraction_of_periodic_sines() {
        let (rate, n) = (500.0, 5000);
        let w = |f: f64, k: usize| (2.0 * std::f64::consts::PI * f * k as f64 / rate).sin();
        let x: Vec<f64> = (0..n).map(|k| w(10.0, k) + w(120.0, k)).collect();
        let y = band_limit(&x, rate, (0.5, 50.0));
        for (k, v) in y.iter().enumerate() {
            assert!((v - w(10.0, k)).abs() < 1e-10, "{k}: {v}");
        }
        let frac = energy_fraction(&[y.clone(), y], &[x.clone(), x]);
        assert!((frac - 0.5).abs() < 1e-12, "{frac}");
        assert_eq!(energy_fraction(&[vec![0.0; 8]], &[vec![0.0; 8]]), 1.0);
    }
}
