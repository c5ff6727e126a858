//! The `dmcf` command line.

pub mod average;
pub mod bench;
pub mod compare;
pub mod curves;
pub mod demo;
pub mod eval;
pub mod generate;
pub mod inspect;
pub mod linearise;
pub mod rollout;
pub mod stress;
pub mod train;
pub mod vtk;

use anyhow::Result;
use clap::{Parser, Subcommand};

static VERSION: std::sync::LazyLock<String> = std::sync::LazyLock::new(crate::provenance::version);

const ABOUT: &str = "Learned particle fluids with guaranteed momentum conservation: DMCF's antisymmetric \
continuous convolutions (Prantl, Ummenhofer, Koltun, Thuerey, NeurIPS 2022) in Rust. It generates SPH \
training data with its own solver, trains, evaluates, stress-tests and benchmarks learned simulators, \
and runs the published DMCF and DeepLagrangianFluids models; no TensorFlow, Open3D or SPlisHSPlasH needed.";

const AFTER: &str = "Start with:
  dmcf train configs/quickstart.toml     generate a small dataset, train, evaluate
  dmcf <command> --help                  each command's options and examples";

/// Learned particle fluids with guaranteed momentum conservation (DMCF, Prantl et al. 2022).
#[derive(Parser, Debug)]
#[command(name = "dmcf", version = VERSION.as_str(), about = ABOUT, after_help = AFTER)]
pub struct Cli {
    #[command(subcommand)]
    pub command: Command,
}

#[derive(Subcommand, Debug)]
pub enum Command {
    /// Run CConv + ASCC on a fluid block and show that the ASCC conserves momentum.
    #[command(after_help = "Examples:\n  dmcf demo --n 2000")]
    Demo(demo::DemoArgs),
    /// Generate a dataset with the built-in SPH solver from a config (`configs/data/*.toml`).
    #[command(after_help = "Examples:\n  dmcf generate configs/data/column1d-quick.toml")]
    Generate(generate::GenerateArgs),
    /// Summarise a dataset file or directory (frames, particles, fields, dt, bounding box).
    #[command(
        after_help = "Examples:\n  dmcf inspect data/column1d/test\n  dmcf inspect data/column1d/test/sim_0040_00.msgpack.zst --json -"
    )]
    Inspect(inspect::InspectArgs),
    /// Export a dataset file's frames as VTK XML (`.vtp`) for ParaView.
    #[command(
        after_help = "Examples:\n  dmcf vtk runs/quickstart/rollout/sim_0000_00_pred.msgpack.zst --out runs/quickstart/vtk"
    )]
    Vtk(vtk::VtkArgs),
    /// Compute every metric between a predicted and a ground-truth rollout file.
    #[command(
        after_help = "Examples:\n  dmcf compare pred.msgpack.zst data/column1d/test/sim_0040_00.msgpack.zst\n  dmcf compare pred.msgpack.zst truth.msgpack.zst --gravity=0,-9.81,0 --json report.json"
    )]
    Compare(compare::CompareArgs),
    /// Train a network from a config (`configs/*.toml`); generates the dataset when missing.
    #[command(
        after_help = "Examples:\n  dmcf train configs/quickstart.toml\n  dmcf train configs/column1d.toml --set train.steps=2000 --set train.out=runs/short\n  dmcf train configs/column1d.toml --resume"
    )]
    Train(train::TrainArgs),
    /// Roll out the test split with a trained model and report every metric.
    #[command(
        after_help = "Examples:\n  dmcf eval configs/quickstart.toml\n  dmcf eval configs/column1d.toml --checkpoint runs/column1d/step5000.ckpt --json -\n  dmcf eval configs/column1d.toml --baseline sph"
    )]
    Eval(eval::EvalArgs),
    /// Roll out one scene file with a model; writes the frames as `*.msgpack.zst`.
    #[command(
        after_help = "Examples:\n  dmcf rollout configs/dmcf-liquid3d-pretrained.toml --scene scene.msgpack.zst --steps 200 --out out --vtk"
    )]
    Rollout(rollout::RolloutArgs),
    /// Stress-test a model's numerical stability (long rollouts, perturbations, extreme and
    /// adversarial scenes); exits non-zero when a case breaks its bound.
    #[command(
        after_help = "Examples:\n  dmcf stress configs/quickstart.toml\n  dmcf stress configs/column1d.toml --cases long,free-fall,weightless --frames 1000"
    )]
    Stress(crate::diagnostics::stress::StressArgs),
    /// Linear stability at rest: the model's rest state of a scene (Newton), the eigenvalues of
    /// its step's Jacobian there and the jitter the growing modes settle into; with
    /// `--max-amplitude`, exits non-zero when that jitter is larger.
    #[command(alias = "linearize")]
    #[command(after_help = "Examples:\n  dmcf linearise configs/column1d.toml --max-amplitude 0.1")]
    Linearise(crate::diagnostics::linear::LineariseArgs),
    /// Run time against error: our SPH at several steps and each network, vs a fine SPH
    /// reference, on one scene; table, CSV/JSON and a Pareto plot.
    #[command(after_help = "Examples:\n  dmcf bench configs/quickstart.toml=runs/quickstart/best.ckpt --frames 200")]
    Bench(crate::diagnostics::bench::BenchArgs),
    /// Learning curves of training runs (validation and training loss against the step) as
    /// one PNG.
    #[command(
        after_help = "Examples:\n  dmcf curves runs/quickstart --out curves.png\n  dmcf curves experiments/equal-budget/runs/*-seed0 --out curves.png --loss-window 200"
    )]
    Curves(curves::CurvesArgs),
    /// Average the parameters of several checkpoints of one model into one checkpoint.
    #[command(
        after_help = "Examples:\n  dmcf average configs/column1d.toml runs/column1d/step9000.ckpt runs/column1d/step10000.ckpt --out avg.ckpt"
    )]
    Average(average::AverageArgs),
}

/// Parses the arguments and runs the subcommand.
pub fn main() -> Result<()> {
    let cli = Cli::parse();
    // Training runs data-parallel workers on the cores: matrixmultiply's own threads would make
    // them wait on each other, so its products run on the calling thread and the kernel splits
    // them over each worker's pool (`dmcf_core::threads`). Before any thread or product exists.
    if matches!(cli.command, Command::Train(_)) {
        dmcf_core::threads::single_threaded_gemm();
    }
    // The commands that stop cleanly on Ctrl-C (the others are ended by it as usual).
    if matches!(cli.command, Command::Train(_) | Command::Rollout(_)) {
        crate::interrupt::install();
    }
    // Under `mpirun` (feature `mpi`), train, generate and rollout run as one rank of the job.
    #[cfg(feature = "mpi")]
    let mpi = matches!(cli.command, Command::Train(_) | Command::Generate(_) | Command::Rollout(_))
        .then(crate::cluster::mpi_world::init)
        .flatten();
    #[cfg(feature = "mpi")]
    let group: Option<std::sync::Arc<dyn crate::cluster::Collective>> =
        mpi.as_ref().map(|(_, w)| std::sync::Arc::new(*w) as std::sync::Arc<dyn crate::cluster::Collective>);
    #[cfg(not(feature = "mpi"))]
    let group: Option<std::sync::Arc<dyn crate::cluster::Collective>> = None;
    let result = run_command(cli.command, group.clone());
    if let (Err(e), Some(g)) = (&result, &group) {
        if g.size() > 1 {
            // The other ranks may wait in a collective for this one: end the whole job.
            eprintln!("error on rank {} of {}: {e:#}", g.rank(), g.size());
            g.abort(1);
        }
    }
    result
}

fn run_command(command: Command, group: Option<std::sync::Arc<dyn crate::cluster::Collective>>) -> Result<()> {
    match command {
        Command::Demo(args) => demo::run(&args),
        Command::Generate(args) => generate::run(&args, group.as_deref()),
        Command::Inspect(args) => inspect::run(&args),
        Command::Compare(args) => compare::run(&args),
        Command::Vtk(args) => vtk::run(&args),
        Command::Train(args) => train::run(&args, group),
        Command::Eval(args) => eval::run(&args),
        Command::Rollout(args) => rollout::run(&args, group.as_deref()),
        Command::Stress(args) => stress::run(&args),
        Command::Linearise(args) => linearise::run(&args),
        Command::Bench(args) => bench::run(&args),
        Command::Average(args) => average::run(&args),
        Command::Curves(args) => curves::run(&args),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::CommandFactory;

    /// Every argument of every command says what it is, every command has examples, and the
    /// version names the commit and the backends.
    #[test]
    fn every_argument_is_described_and_every_command_has_examples() {
        let cli = Cli::command();
        assert!(cli.get_about().is_some_and(|a| a.to_string().contains("momentum")));
        for sub in cli.get_subcommands().filter(|s| s.get_name() != "help") {
            let name = sub.get_name();
            assert!(sub.get_about().is_some(), "{name}: no description");
            let after = sub.get_after_help().map(|h| h.to_string()).unwrap_or_default();
            assert!(after.contains("Examples:") && after.contains(&format!("dmcf {name}")), "{name}: no examples");
            for arg in sub.get_arguments().filter(|a| a.get_id() != "help") {
                let help = arg.get_help().map(|h| h.to_string()).unwrap_or_default();
                assert!(!help.trim().is_empty(), "{name}: argument `{}` has no description", arg.get_id());
            }
        }
        let v = crate::provenance::version();
        assert!(v.contains("commit ") && v.contains("backends: ndarray"), "{v}");
    }
}
