//! `dmcf bench`: run time against error for one scene of a family. Every row — our SPH solver
//! at several sub-step limits and each trained network (with and without the scene skips) —
//! is measured in this process on this machine, against a high-accuracy reference run of our
//! solver (a quarter of the ground truth's sub-step). Prints a table, writes the raw numbers
//! (`bench.csv`, `bench.json`) and a Pareto plot (`pareto.png`: seconds per simulated second,
//! log scale, against mean distance).

use std::path::{Path, PathBuf};

use anyhow::{bail, Context, Result};
use dmcf_core::network::Skips;
use dmcf_core::simulator::StepTimes;
use dmcf_data::compare::{compare, CompareOptions, MetricSet};
use dmcf_data::Frame;
use serde::Serialize;

use crate::eval::baseline::{manifest, sph_rollout};
use crate::eval::{load_network, predict_timed, LevelStats};
use crate::train::config::TrainConfig;
use crate::train::dataset::{split_files, SceneData};

/// Options of `dmcf bench`.
#[derive(clap::Args, Debug)]
pub struct BenchArgs {
    /// Model configs, each `CONFIG` (its run's best.ckpt or its [weights]) or
    /// `CONFIG=CHECKPOINT`; the first one's evaluation split gives the scene.
    #[arg(required = true)]
    pub configs: Vec<String>,
    /// Scene file of a generated dataset (default: the first scene of the evaluation split).
    #[arg(long)]
    pub scene: Option<PathBuf>,
    /// Frames to simulate.
    #[arg(long, default_value_t = 200, value_parser = crate::arg_values::at_least_one)]
    pub frames: usize,
    /// SPH sub-step limits to bench, seconds (default: one frame, half a frame, and the ground
    /// truth's own limit).
    #[arg(long, value_delimiter = ',', value_parser = crate::arg_values::positive_f64, allow_hyphen_values = true)]
    pub sph_dt: Vec<f64>,
    /// Sub-step limit of the reference run (default: a quarter of the ground truth's).
    #[arg(long, value_parser = crate::arg_values::positive_f64, allow_hyphen_values = true)]
    pub reference_dt: Option<f64>,
    /// Also time each network with every scene skip off (and each skip alone off).
    #[arg(long)]
    pub skips: bool,
    /// Also time each hierarchical network with its coarse levels dropped from the first one
    /// with fewer than N points on (`model.min_level_points`; an approximation), per N.
    #[arg(long, value_delimiter = ',', value_parser = crate::arg_values::at_least_one)]
    pub drop_levels: Vec<usize>,
    /// Time every network row this many times and keep the fastest (run-to-run noise).
    #[arg(long, default_value_t = 1, value_parser = crate::arg_values::at_least_one)]
    pub repeat: usize,
    /// Output directory (default `<train.out of the first config>/bench`).
    #[arg(long)]
    pub out: Option<PathBuf>,
    #[command(flatten)]
    pub overrides: crate::arg_values::Overrides,
}

/// Shares of a network step's time (fractions of the whole step).
#[derive(Debug, Clone, Serialize)]
pub struct Shares {
    pub search: f64,
    pub stencils: f64,
    pub network: f64,
    pub integrate: f64,
    pub host: f64,
}

impl Shares {
    fn of(times: &[StepTimes]) -> Self {
        let sum = |f: &dyn Fn(&StepTimes) -> f64| times.iter().map(f).sum::<f64>();
        let total = sum(&|t| t.total).max(1e-12);
        Shares {
            search: sum(&|t| t.search) / total,
            stencils: sum(&|t| t.stencils) / total,
            network: sum(&|t| t.network()) / total,
            integrate: sum(&|t| t.integrate) / total,
            host: sum(&|t| t.host) / total,
        }
    }
}

/// One row of the table.
#[derive(Debug, Clone, Serialize)]
pub struct BenchRow {
    pub name: String,
    /// `reference`, `sph` or `network`.
    pub kind: String,
    pub seconds_per_frame: f64,
    /// Wall time per simulated second.
    pub seconds_per_sim_second: f64,
    /// Mean over frames of the mean particle distance to the reference, metres.
    pub mean_distance: f64,
    /// Mean over frames of the exact EMD to the reference (when within `eval.emd_max_particles`).
    pub emd: Option<f64>,
    /// At the last frame.
    pub final_mean_distance: f64,
    pub shares: Option<Shares>,
    /// Networks: the hierarchy levels of the rollout.
    pub levels: Option<LevelStats>,
}

/// The whole bench.
#[derive(Debug, Serialize)]
pub struct BenchReport {
    pub scene: String,
    pub particles: usize,
    pub frames: usize,
    pub frame_dt: f64,
    pub threads: usize,
    pub rows: Vec<BenchRow>,
    /// Seconds to score the reference against itself with the asked metrics (distance, EMD)
    /// and with all metrics: what "metrics only when asked" saves per rollout.
    pub metric_seconds: (f64, f64),
}

fn row(
    name: String,
    kind: &str,
    spf: f64,
    frame_dt: f64,
    pred: &[Frame],
    reference: &[Frame],
    opt: &CompareOptions,
) -> Result<BenchRow> {
    let c = compare(pred, reference, opt)?;
    let last = c.frames.last().map(|f| f.mean_distance).unwrap_or(0.0);
    Ok(BenchRow {
        name,
        kind: kind.into(),
        seconds_per_frame: spf,
        seconds_per_sim_second: spf / frame_dt,
        mean_distance: c.mean.mean_distance,
        emd: c.mean.emd,
        final_mean_distance: last,
        shares: None,
        levels: None,
    })
}

/// The settings a network row is timed with: all skips on, all off, each one off (when
/// `all`), then coarse levels dropped below each threshold of `drop` (hierarchical networks
/// only; `None`: the config's own `min_level_points`).
fn skip_variants(all: bool, drop: &[usize], hierarchical: bool) -> Vec<(String, Skips, Option<usize>)> {
    let mut v = vec![(String::new(), Skips::default(), None)];
    if all {
        v.push((" (no skips)".into(), Skips::none(), None));
        for (name, s) in Skips::each_off() {
            v.push((format!(" (no {name} skip)"), s, None));
        }
    }
    if hierarchical {
        for &n in drop {
            v.push((format!(" (drop levels < {n})"), Skips::default(), Some(n)));
        }
    }
    v
}

/// `CONFIG` or `CONFIG=CHECKPOINT`.
pub fn split_model(s: &str) -> (PathBuf, Option<PathBuf>) {
    match s.split_once('=') {
        Some((c, k)) => (PathBuf::from(c), Some(PathBuf::from(k))),
        None => (PathBuf::from(s), None),
    }
}

/// Runs the bench.
pub fn bench(args: &BenchArgs) -> Result<BenchReport> {
    let models: Vec<(PathBuf, Option<PathBuf>)> = args.configs.iter().map(|s| split_model(s)).collect();
    let cfgs: Vec<TrainConfig> = models
        .iter()
        .map(|(c, _)| TrainConfig::from_command_line(c, &args.overrides.set).map_err(Into::into))
        .collect::<Result<_>>()?;
    let first = &cfgs[0];
    let file = match &args.scene {
        Some(f) => f.clone(),
        None => {
            let (dataset, _) = first.eval_dataset().context("the first config has no [data] or [eval] dataset")?;
            crate::train::dataset::ensure_eval_dataset(first)?;
            split_files(&dataset, &first.eval.split)?.into_iter().next().context("the evaluation split is empty")?
        }
    };
    let dataset = file.parent().and_then(Path::parent).context("the scene is not in <dataset>/<split>/")?;
    let m = manifest(dataset)?;
    let sd = SceneData::read(&file, first.model.gravity)?;
    let frames = args.frames.min(sd.frames.len().saturating_sub(1)).max(1);
    let init = m.config.family.scene(m.seed, 0);
    let truth_dt = init.solver.max_dt();
    let frame_dt = m.dt;
    let ref_dt = args.reference_dt.unwrap_or(truth_dt / 4.0);
    let mut sph_dts =
        if args.sph_dt.is_empty() { vec![frame_dt, frame_dt / 2.0, truth_dt] } else { args.sph_dt.clone() };
    sph_dts.sort_by(|a, b| b.total_cmp(a));
    sph_dts.dedup_by(|a, b| (*a - *b).abs() < 1e-12);
    for c in &cfgs {
        if (c.model.dt as f64 - frame_dt).abs() > 1e-6 * frame_dt {
            bail!("a model steps {} s but the scene's frames are {frame_dt} s apart", c.model.dt);
        }
    }
    let opt = CompareOptions {
        density_radius: first.model.radii[0],
        bins: 64,
        dt: Some(frame_dt),
        gravity: sd.scene.gravity,
        emd_max_particles: first.eval.emd_max_particles,
        // Metrics only when asked: the table shows distance and EMD.
        metrics: MetricSet::parse(&["distance", "emd"]).expect("known names"),
    };
    println!(
        "bench on {} ({} particles, {frames} frames of {frame_dt} s, {} threads); reference: our SPH with sub-steps ≤ {ref_dt:.2e} s",
        file.display(),
        sd.frames[0].len(),
        rayon::current_num_threads()
    );
    let (reference, ref_spf) = sph_rollout(&m, &sd, frames, ref_dt)?;
    let timed = |metrics: MetricSet| -> Result<f64> {
        let t0 = std::time::Instant::now();
        compare(&reference, &reference, &CompareOptions { metrics, ..opt.clone() })?;
        Ok(t0.elapsed().as_secs_f64())
    };
    let metric_seconds = (timed(opt.metrics)?, timed(MetricSet::all())?);
    println!(
        "metrics only when asked: distance + EMD {:.3} s per rollout, all metrics {:.3} s",
        metric_seconds.0, metric_seconds.1
    );
    let mut rows = vec![row("SPH reference".into(), "reference", ref_spf, frame_dt, &reference, &reference, &opt)?];
    print_row(&rows[0]);
    for dt in sph_dts {
        let (pred, spf) = sph_rollout(&m, &sd, frames, dt)?;
        rows.push(row(format!("SPH dt ≤ {dt:.2e} s"), "sph", spf, frame_dt, &pred, &reference, &opt)?);
        print_row(rows.last().expect("pushed"));
    }
    for ((path, ckpt), cfg) in models.iter().zip(&cfgs) {
        let mut net = load_network(cfg, ckpt.as_deref()).with_context(|| path.display().to_string())?;
        let stem = path.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default();
        let own_threshold = net.config.min_level_points;
        for (suffix, skips, drop) in skip_variants(args.skips, &args.drop_levels, net.hier.is_some()) {
            net.skips = skips;
            net.config.min_level_points = drop.unwrap_or(own_threshold);
            let (mut pred, mut times, levels) = predict_timed(&net, &sd, frames)?;
            let per_frame = |t: &[StepTimes]| t.iter().map(|t| t.total).sum::<f64>() / t.len().max(1) as f64;
            for _ in 1..args.repeat.max(1) {
                let (p, t, _) = predict_timed(&net, &sd, frames)?;
                if per_frame(&t) < per_frame(&times) {
                    (pred, times) = (p, t);
                }
            }
            let spf = per_frame(&times);
            let mut r = row(format!("{stem}{suffix}"), "network", spf, frame_dt, &pred, &reference, &opt)?;
            r.shares = Some(Shares::of(&times));
            r.levels = Some(levels);
            print_row(&r);
            rows.push(r);
        }
    }
    Ok(BenchReport {
        scene: file.display().to_string(),
        particles: sd.frames[0].len(),
        frames,
        frame_dt,
        threads: rayon::current_num_threads(),
        rows,
        metric_seconds,
    })
}

fn print_row(r: &BenchRow) {
    let shares = r
        .shares
        .as_ref()
        .map(|s| {
            format!(
                "search {:>4.1} %  stencils {:>4.1} %  layers {:>4.1} %  integrate {:>4.1} %  host {:>4.1} %",
                100.0 * s.search,
                100.0 * s.stencils,
                100.0 * s.network,
                100.0 * s.integrate,
                100.0 * s.host
            )
        })
        .unwrap_or_default();
    let levels = match &r.levels {
        Some(l) if l.first_counts.len() > 1 => format!("  levels {:?}, {:.2} used", l.first_counts, l.mean_used),
        _ => String::new(),
    };
    println!(
        "{:<36} {:>10.4} s/frame {:>10.2} s/sim-s  mean dist {:>9.3e}  EMD {:>9}  last {:>9.3e}  {shares}{levels}",
        r.name,
        r.seconds_per_frame,
        r.seconds_per_sim_second,
        r.mean_distance,
        r.emd.map(|e| format!("{e:.3e}")).unwrap_or("-".into()),
        r.final_mean_distance
    );
}

/// The rows as CSV.
pub fn csv(r: &BenchReport) -> String {
    let mut s = String::from(
        "name,kind,seconds_per_frame,seconds_per_sim_second,mean_distance,emd,final_mean_distance,search,stencils,network,integrate,host,levels_used\n",
    );
    for row in &r.rows {
        let sh = row.shares.as_ref();
        let f = |v: Option<f64>| v.map(|v| format!("{v:e}")).unwrap_or_default();
        s += &format!(
            "\"{}\",{},{:e},{:e},{:e},{},{:e},{},{},{},{},{},{}\n",
            row.name.replace('"', "'"),
            row.kind,
            row.seconds_per_frame,
            row.seconds_per_sim_second,
            row.mean_distance,
            f(row.emd),
            row.final_mean_distance,
            f(sh.map(|s| s.search)),
            f(sh.map(|s| s.stencils)),
            f(sh.map(|s| s.network)),
            f(sh.map(|s| s.integrate)),
            f(sh.map(|s| s.host)),
            f(row.levels.as_ref().map(|l| l.mean_used)),
        );
    }
    s
}
