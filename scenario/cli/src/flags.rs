//! Library errors about a setting, reported by the command-line flag that set it: the
//! science crates name their settings (`f_n`, `noise_var`), the user typed `--fn`.

use driftfleet_session::{scenario_key, setting_of};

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
