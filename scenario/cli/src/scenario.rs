//! `driftfleet scenario show|check`: the resolved scenario, and a file's validation.

use std::path::PathBuf;

use clap::{Args, Subcommand};

use crate::load_scenario_field;
use crate::settings::{SettingsArgs, mission_config};

#[derive(Subcommand)]
pub enum ScenarioCommand {
    /// Print the scenario every key resolved (defaults, the file, then the flags), as TOML
    /// that `--scenario` reads back.
    Show(Box<ShowArgs>),
    /// Validate a scenario file: its shape, every value, and its mission against its field.
    Check {
        /// The scenario file.
        file: PathBuf,
    },
}

#[derive(Args)]
pub struct ShowArgs {
    #[command(flatten)]
    settings: SettingsArgs,
}

pub fn run(c: ScenarioCommand) -> anyhow::Result<()> {
    match c {
        ScenarioCommand::Show(a) => {
            let a = *a;
            let s = a.settings.scenario()?;
            print!("{}", s.to_toml());
        }
        ScenarioCommand::Check { file } => {
            let settings = SettingsArgs::file(file.clone());
            let s = settings.scenario()?;
            let truth = load_scenario_field(&s)
                .map_err(|e| anyhow::anyhow!("{}: field {:?}: {e:#}", file.display(), s.field_name()))?;
            let name = file.display().to_string();
            let cfg = mission_config(&s, &truth).map_err(|e| {
                let text = format!("{e:#}");
                // Errors about a key the file sets already say where.
                if text.starts_with(&name) {
                    e
                } else {
                    anyhow::anyhow!("{name}: {text}")
                }
            })?;
            println!(
                "{}: ok ({} on {}, {} drifters, F_n = {}, B_n = {}, links {}, seed {})",
                file.display(),
                cfg.strategy.name(),
                s.field_name(),
                cfg.drifters,
                cfg.f_n,
                cfg.b_n,
                s.comms.links,
                cfg.seed
            );
        }
    }
    Ok(())
}
