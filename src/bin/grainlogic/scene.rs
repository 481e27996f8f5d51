//! `grainlogic scene`: the embedded presets.

use anyhow::Result;
use grainlogic::Scene;
use std::process::ExitCode;

#[derive(clap::Subcommand)]
pub enum Action {
    /// List the presets.
    List,
    /// Print a preset (or scene file) as TOML that can be passed back with --scene.
    Show {
        /// Preset name or file.
        name: String,
    },
}

pub fn run(action: Action) -> Result<ExitCode> {
    match action {
        Action::List => {
            for (name, text) in grainlogic::scene::PRESETS {
                let s = Scene::from_toml(text, name)?;
                println!("{name:<15} {}", s.description);
            }
        }
        Action::Show { name } => print!("{}", Scene::load(&name)?.scene.to_toml()),
    }
    Ok(ExitCode::SUCCESS)
}
