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
    /// Train a network from a config (`configs/*.toml`); generates the dataset when missing.
    Train(crate::train_cmds::TrainArgs),
    /// Roll out the test split with a trained model and report every metric.
    Eval(crate::train_cmds::EvalArgs),
    /// Roll out one scene file with a model; writes the frames as `*.msgpack.zst`.
    Rollout(crate::train_cmds::RolloutArgs),
    /// Stress-test a model's numerical stability (long rollouts, perturbations, extreme and
    /// adversarial scenes); exits non-zero when a case breaks its bound.
    Stress(crate::stress::StressArgs),
    /// Linear stability at rest: the model's rest state of a scene (Newton), the eigenvalues of
    /// its step's Jacobian there and the jitter the growing modes settle into; with
    /// `--max-amplitude`, exits non-zero when that jitter is larger.
    #[command(alias = "linearize")]
    Linearise(crate::linear::LineariseArgs),
    /// Run time against error: our SPH at several steps and each network, vs a fine SPH
    /// reference, on one scene; table, CSV/JSON and a Pareto plot.
    Bench(crate::bench::BenchArgs),
    /// Average the parameters of several checkpoints of one model into one checkpoint.
    Average(crate::average::AverageArgs),
}

/// Parses the arguments and runs the subcommand.
pub fn main() -> Result<()> {
    let cli = Cli::parse();
    crate::interrupt::install();
    match cli.command {
        Command::Demo(args) => crate::demo::run(&args),
        Command::Generate(args) => crate::data_cmds::generate(&args),
        Command::Inspect(args) => crate::data_cmds::inspect(&args),
        Command::Compare(args) => crate::data_cmds::compare_cmd(&args),
        Command::Vtk(args) => crate::data_cmds::vtk(&args),
        Command::Train(args) => crate::train_cmds::train(&args),
        Command::Eval(args) => crate::train_cmds::eval(&args),
        Command::Rollout(args) => crate::train_cmds::rollout(&args),
        Command::Stress(args) => crate::stress::stress_cmd(&args),
        Command::Linearise(args) => crate::linear::linearise_cmd(&args),
        Command::Bench(args) => crate::bench::bench_cmd(&args),
        Command::Average(args) => crate::average::average_cmd(&args),
    }
}
