//! The `dmcf` command line.

use anyhow::Result;
use clap::{Parser, Subcommand};

/// Learned particle fluids with guaranteed momentum conservation (DMCF, Prantl et al. 2022).
#[derive(Parser, Debug)]
#[command(name = "dmcf", version, about)]
pub struct Cli {
    #[command(subcommand)]
    pub command: Command,
}

#[derive(Subcommand, Debug)]
pub enum Command {
    /// Run CConv + ASCC on a fluid block and show that the ASCC conserves momentum.
    Demo(crate::demo::DemoArgs),
    /// Generate a dataset with the built-in SPH solver from a config (`configs/data/*.toml`).
    Generate(crate::data_cmds::GenerateArgs),
    /// Summarise a dataset file or directory (frames, particles, fields, dt, bounding box).
    Inspect(crate::data_cmds::InspectArgs),
    /// Export a dataset file's frames as VTK XML (`.vtp`) for ParaView.
    Vtk(crate::data_cmds::VtkArgs),
    /// Compute every metric between a predicted and a ground-truth rollout file.
    Compare(crate::data_cmds::CompareArgs),
}

/// Parses the arguments and runs the subcommand.
pub fn main() -> Result<()> {
    let cli = Cli::parse();
    match cli.command {
        Command::Demo(args) => crate::demo::run(&args),
        Command::Generate(args) => crate::data_cmds::generate(&args),
        Command::Inspect(args) => crate::data_cmds::inspect(&args),
        Command::Compare(args) => crate::data_cmds::compare_cmd(&args),
        Command::Vtk(args) => crate::data_cmds::vtk(&args),
    }
}
