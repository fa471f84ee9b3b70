//! Library errors about a setting, reported by the command-line flag that set it: the
//! science crates name their settings (`f_n`, `noise_var`), the user typed `--fn`.

use driftfleet_estimate::{GpError, SampleError};
use driftfleet_mission::MissionError;
use driftfleet_ocean::OceanError;

/// The command-line flag of a setting the library names.
fn flag(setting: &str) -> Option<&'static str> {
    Some(match setting {
        "f_n" => "--fn",
        "b_n" => "--bn",
        "drifters" => "--drifters",
        "asv_time_s" => "--asv-time",
        "fleet.asvs" => "--asvs",
        "drifter_life_s" => "--drifter-life",
        "diffusivity_m2ps" => "--diffusivity",
        "noise_var" => "--noise-var",
        "noise.floor_mps" => "--noise-floor",
        "noise.asv_sd_mps" => "--assumed-asv-noise",
        "noise.diffusivity_m2ps" => "--assumed-diffusivity",
        "noise.gps_sd_m" => "--assumed-gps-noise",
        "sample_window_s" => "--sample-window",
        "asv_noise_mps" => "--asv-noise",
        "gps_noise_m" => "--gps-noise",
        "omega_l" => "--omega-l",
        "kernel.variance" => "--kernel-variance",
        "kernel.length_scale_m" => "--length-scale-cells",
        "dt_s" => "--dt",
        "vi.gamma" => "--gamma",
        "duration_s" => "--duration",
        _ => return None,
    })
}

/// The setting an error is about: (name, value, expected).
fn setting_of(e: &(dyn std::error::Error + 'static)) -> Option<(String, String, String)> {
    if let Some(e) = e.downcast_ref::<MissionError>() {
        return match e {
            MissionError::Config { name, value, expected } => Some((name.clone(), value.clone(), expected.clone())),
            MissionError::Gp(e) => setting_of(e),
            MissionError::Ocean(e) => setting_of(e),
            MissionError::Noise(SampleError::NoiseModel { name, value, expected }) => {
                Some((name.to_string(), value.to_string(), expected.to_string()))
            }
            _ => None,
        };
    }
    if let Some(GpError::Config { name, value, expected }) = e.downcast_ref::<GpError>() {
        return Some((name.to_string(), value.to_string(), expected.to_string()));
    }
    if let Some(OceanError::Setting { name, value, expected }) = e.downcast_ref::<OceanError>() {
        return Some((name.to_string(), value.clone(), expected.to_string()));
    }
    None
}

/// `e`, with a setting the command line exposes reported as `--flag value: expected …`.
pub fn by_flag<E: std::error::Error + Send + Sync + 'static>(e: E) -> anyhow::Error {
    match setting_of(&e).and_then(|(name, value, expected)| Some((flag(&name)?, name, value, expected))) {
        Some((flag, name, value, expected)) => {
            let unit = if name.ends_with("_s") && !value.contains(' ') {
                " s"
            } else {
                ""
            };
            anyhow::anyhow!("{flag} {value}{unit}: expected {expected}")
        }
        None => e.into(),
    }
}

/// The scenario key of a setting the library names.
fn scenario_key(setting: &str) -> Option<&'static str> {
    Some(match setting {
        "f_n" => "strategy.f_n",
        "b_n" => "strategy.b_n",
        "vi.gamma" => "strategy.gamma",
        "drifters" => "fleet.drifters",
        "fleet.asvs" => "fleet.asvs",
        "asv_time_s" => "fleet.asv_time",
        "drifter_life_s" => "fleet.drifter_life",
        "diffusivity_m2ps" => "fleet.diffusivity_m2ps",
        "asv_noise_mps" => "fleet.asv_noise_mps",
        "gps_noise_m" => "fleet.gps_noise_m",
        "noise.floor_mps" => "estimate.noise_floor_mps",
        "noise.asv_sd_mps" => "estimate.assumed_asv_noise_mps",
        "noise.diffusivity_m2ps" => "estimate.assumed_diffusivity_m2ps",
        "noise.gps_sd_m" => "estimate.assumed_gps_noise_m",
        "sample_window_s" => "estimate.sample_window",
        "omega_l" => "estimate.omega_l",
        "pad_l" => "estimate.pad_l",
        "path_min_l" => "estimate.path_min_l",
        "kernel.variance" => "estimate.kernel_variance",
        "kernel.length_scale_m" => "estimate.length_scale_cells",
        "asv_speed_mps" => "fleet.asv_speed_mps",
        "fix_period_s" => "fleet.fix_period",
        "coverage.seeds" => "strategy.n_f",
        "coverage.radius_m" => "strategy.seed_radius_m",
        _ => return None,
    })
}

/// `e` reported by the scenario file's line and key when the file set the setting, else
/// by its flag ([`by_flag`]).
pub fn by_key_or_flag<E: std::error::Error + Send + Sync + 'static>(
    e: E,
    scenario: &driftfleet_scenario::Scenario,
) -> anyhow::Error {
    if let Some((name, value, expected)) = setting_of(&e)
        && let Some(key) = scenario_key(&name)
    {
        let origin = scenario.origin(key);
        if !origin.is_empty() {
            return anyhow::anyhow!("{origin}`{key}` ({name} = {value}): expected {expected}");
        }
    }
    by_flag(e)
}
