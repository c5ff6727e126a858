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
}

/// Parses the arguments and runs the subcommand.
pub fn main() -> Result<()> {
    let cli = Cli::parse();
    match cli.command {
        Command::Demo(args) => crate::demo::run(&args),
    }
}
