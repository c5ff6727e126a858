//! The `dmcf` command line.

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
    Demo(crate::demo::DemoArgs),
    /// Generate a dataset with the built-in SPH solver from a config (`configs/data/*.toml`).
    #[command(after_help = "Examples:\n  dmcf generate configs/data/column1d-quick.toml")]
    Generate(crate::data_cmds::GenerateArgs),
    /// Summarise a dataset file or directory (frames, particles, fields, dt, bounding box).
    #[command(
        after_help = "Examples:\n  dmcf inspect data/column1d/test\n  dmcf inspect data/column1d/test/sim_0040_00.msgpack.zst --json -"
    )]
    Inspect(crate::data_cmds::InspectArgs),
    /// Export a dataset file's frames as VTK XML (`.vtp`) for ParaView.
    #[command(
        after_help = "Examples:\n  dmcf vtk runs/quickstart/rollout/sim_0000_00_pred.msgpack.zst --out runs/quickstart/vtk"
    )]
    Vtk(crate::data_cmds::VtkArgs),
    /// Compute every metric between a predicted and a ground-truth rollout file.
    #[command(
        after_help = "Examples:\n  dmcf compare pred.msgpack.zst data/column1d/test/sim_0040_00.msgpack.zst\n  dmcf compare pred.msgpack.zst truth.msgpack.zst --gravity=0,-9.81,0 --json report.json"
    )]
    Compare(crate::data_cmds::CompareArgs),
    /// Train a network from a config (`configs/*.toml`); generates the dataset when missing.
    #[command(
        after_help = "Examples:\n  dmcf train configs/quickstart.toml\n  dmcf train configs/column1d.toml --set train.steps=2000 --set train.out=runs/short\n  dmcf train configs/column1d.toml --resume"
    )]
    Train(crate::train_cmds::TrainArgs),
    /// Roll out the test split with a trained model and report every metric.
    #[command(
        after_help = "Examples:\n  dmcf eval configs/quickstart.toml\n  dmcf eval configs/column1d.toml --checkpoint runs/column1d/step5000.ckpt --json -\n  dmcf eval configs/column1d.toml --baseline sph"
    )]
    Eval(crate::train_cmds::EvalArgs),
    /// Roll out one scene file with a model; writes the frames as `*.msgpack.zst`.
    #[command(
        after_help = "Examples:\n  dmcf rollout configs/dmcf-liquid3d-pretrained.toml --scene scene.msgpack.zst --steps 200 --out out --vtk"
    )]
    Rollout(crate::train_cmds::RolloutArgs),
    /// Stress-test a model's numerical stability (long rollouts, perturbations, extreme and
    /// adversarial scenes); exits non-zero when a case breaks its bound.
    #[command(
        after_help = "Examples:\n  dmcf stress configs/quickstart.toml\n  dmcf stress configs/column1d.toml --cases long,free-fall,weightless --frames 1000"
    )]
    Stress(crate::stress::StressArgs),
    /// Linear stability at rest: the model's rest state of a scene (Newton), the eigenvalues of
    /// its step's Jacobian there and the jitter the growing modes settle into; with
    /// `--max-amplitude`, exits non-zero when that jitter is larger.
    #[command(alias = "linearize")]
    #[command(after_help = "Examples:\n  dmcf linearise configs/column1d.toml --max-amplitude 0.1")]
    Linearise(crate::linear::LineariseArgs),
    /// Run time against error: our SPH at several steps and each network, vs a fine SPH
    /// reference, on one scene; table, CSV/JSON and a Pareto plot.
    #[command(after_help = "Examples:\n  dmcf bench configs/quickstart.toml=runs/quickstart/best.ckpt --frames 200")]
    Bench(crate::bench::BenchArgs),
    /// Average the parameters of several checkpoints of one model into one checkpoint.
    #[command(
        after_help = "Examples:\n  dmcf average configs/column1d.toml runs/column1d/step9000.ckpt runs/column1d/step10000.ckpt --out avg.ckpt"
    )]
    Average(crate::average::AverageArgs),
}

/// Parses the arguments and runs the subcommand.
pub fn main() -> Result<()> {
    let cli = Cli::parse();
    // The commands that stop cleanly on Ctrl-C (the others are ended by it as usual).
    if matches!(cli.command, Command::Train(_) | Command::Rollout(_)) {
        crate::interrupt::install();
    }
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
