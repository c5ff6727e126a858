//! `dmcf stress`: the suite's bounds hold on the reference solver's own data, an untrained
//! network breaks them (it lets the fluid fall through the floor) and the command says so with
//! the bound and a non-zero exit, and adversarial scenes give defined results, never a panic.
//! `dmcf bench`: every row against the reference, skips exact, CSV/JSON/plot written.

mod common;

use std::process::Command;

use common::train_data::{config, dataset};
use dmcf_core::Network;
use dmcf_data::generate::{generate, GenerateConfig};
use dmcf_data::stability::{energy_budget, extent_along, kinetic_energy, total_mass, Walls};
use dmcf_train::diagnostics::stress::{stress, StressArgs};
use dmcf_train::train::dataset::{split_files, SceneData};

/// A random (untrained) column network saved as `dir/random.ckpt`, with the tiny dataset and
/// config `dir/c.toml`.
fn random_model(dir: &std::path::Path) -> dmcf_train::train::config::TrainConfig {
    let (cfg, net, _) = random_network_on_a_test_scene(dir);
    let meta = dmcf_train::train::checkpoint::CheckpointMeta::default();
    dmcf_train::train::checkpoint::save(&dir.join("random.ckpt"), &meta, &net, None).unwrap();
    cfg
}

/// The tiny column dataset and config in `dir`, a random (untrained) network of that config and
/// the first test scene.
fn random_network_on_a_test_scene(
    dir: &std::path::Path,
) -> (dmcf_train::train::config::TrainConfig, Network, SceneData) {
    dataset(dir);
    let cfg = config(dir, "c", &[]);
    #[allow(deprecated)]
    let dev = burn::tensor::Device::ndarray();
    let net = Network::init_seeded(&cfg.model, &dev, 0);
    let file = &split_files(&dir.join("ds"), "test").unwrap()[0];
    let scene = SceneData::read(file, cfg.model.gravity).unwrap();
    (cfg, net, scene)
}

fn args(config: &std::path::Path, cases: &[&str]) -> StressArgs {
    StressArgs {
        config: config.to_path_buf(),
        checkpoint: Default::default(),
        scene: None,
        frames: Some(60),
        short_frames: 20,
        cases: cases.iter().map(|s| s.to_string()).collect(),
        seed: 0,
        json: None,
        out: None,
        overrides: Default::default(),
        baseline: None,
        sph_dt: None,
    }
}

/// Ground truth of a 2D obstacle scene (walls, obstacles, tilted gravity): no particle escapes
/// or tunnels in any frame, and the kinetic energy stays within the budget — the bounds
/// `dmcf stress` applies do not flag the reference physics.
#[test]
fn reference_data_meets_the_stability_bounds() {
    let tmp = tempfile::tempdir().unwrap();
    let gen = tmp.path().join("gen.toml");
    std::fs::write(
        &gen,
        "[dataset]\nout = 'ds'\nframes = 120\nsplits = { test = 2 }\n\
         [obstacles2d]\nspacing = 0.01\nbox_size = 0.3\nmax_obstacles = 2\n",
    )
    .unwrap();
    generate(&GenerateConfig::from_file(&gen).unwrap(), false).unwrap();
    for file in split_files(&tmp.path().join("ds"), "test").unwrap() {
        let sd = SceneData::read(&file, [0.0, -9.81, 0.0]).unwrap();
        let f0 = &sd.frames[0];
        let walls = Walls::new(&sd.scene.boundary, &sd.scene.normals).include(&f0.pos);
        assert!(!walls.is_empty());
        let g = sd.scene.gravity;
        let gn = g.iter().map(|c| c * c).sum::<f32>().sqrt();
        let up = g.map(|c| -c / gn);
        let (ke0, mass) = (kinetic_energy(&f0.vel, &f0.m), total_mass(&f0.m));
        let drop = extent_along(walls.bbox.unwrap(), g);
        for (k, f) in sd.frames.iter().enumerate() {
            assert_eq!(walls.escaped(&f.pos, 0.01, up), 0, "{}: frame {k}", file.display());
            assert_eq!(walls.tunnelled(&f.pos, 0.01, 0.01), 0, "{}: frame {k}", file.display());
            let budget = energy_budget(ke0, mass, g, k as f64 * 0.0025, 0.0, Some(drop), 0.0);
            assert!(kinetic_energy(&f.vel, &f.m) <= budget, "{}: frame {k}", file.display());
        }
    }
}

#[test]
fn an_untrained_network_breaks_the_bounds_and_adversarial_scenes_are_defined() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path();
    let (cfg, net, scene) = random_network_on_a_test_scene(dir);
    let cases = ["long", "tiled-x10", "gravity-rotated", "coincident", "single", "empty"];
    let report = stress(
        &dmcf_train::diagnostics::stress::Model::Network(&net),
        &cfg,
        &scene,
        &args(&dir.join("c.toml"), &cases),
        &dir.join("pics"),
    )
    .unwrap();
    let names: Vec<&str> = report.cases.iter().map(|c| c.case.as_str()).collect();
    assert_eq!(names, cases);
    let case = |n: &str| report.cases.iter().find(|c| c.case == n).unwrap();
    // Δx ≈ 0: the column falls through its two-particle floor.
    let long = case("long");
    assert!(!long.passed() && long.max_escaped + long.max_tunnelled > 0, "{long:?}");
    assert!(long.failures.iter().any(|f| f.contains("tunnelled particles > 0")), "{:?}", long.failures);
    assert!(dir.join("pics/long.png").exists());
    assert_eq!(case("tiled-x10").particles, 10 * long.particles);
    assert!(case("gravity-rotated").skipped.is_some(), "1D has one gravity direction");
    for n in ["coincident", "single", "empty"] {
        let c = case(n);
        assert!(c.adversarial && c.passed(), "{n}: {c:?}");
    }
    assert!(case("empty").error.as_deref().unwrap_or("").contains("no fluid particles"));
    assert_eq!(case("single").frames_done, 20);
}

/// A perturbed case draws the same perturbation however the cases are chosen: `kick` run alone
/// reports what it reports after `long` and `noise` (random network, every field but the time).
#[test]
fn a_case_run_alone_reproduces_its_full_suite_result() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path();
    let (cfg, net, scene) = random_network_on_a_test_scene(dir);
    let kick = |cases: &[&str]| {
        let model = dmcf_train::diagnostics::stress::Model::Network(&net);
        let report = stress(&model, &cfg, &scene, &args(&dir.join("c.toml"), cases), &dir.join("pics")).unwrap();
        let mut v = serde_json::to_value(report.cases.iter().find(|c| c.case == "kick").unwrap()).unwrap();
        v.as_object_mut().unwrap().remove("seconds");
        v
    };
    let alone = kick(&["kick"]);
    assert!(alone["max_density_error"].as_f64().unwrap() > 0.0, "{alone}");
    assert_eq!(alone, kick(&["long", "noise", "kick"]));
}

#[test]
fn the_command_prints_the_broken_bound_and_exits_non_zero() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path();
    random_model(dir);
    let json = dir.join("stress.json");
    let run = |cases: &str| {
        Command::new(env!("CARGO_BIN_EXE_dmcf"))
            .args(["stress", "c.toml", "--checkpoint", "random.ckpt", "--frames", "60", "--short-frames", "10"])
            .args(["--cases", cases, "--json", json.to_str().unwrap()])
            .current_dir(dir)
            .output()
            .unwrap()
    };
    let out = run("long,empty");
    let (stdout, stderr) = (String::from_utf8_lossy(&out.stdout), String::from_utf8_lossy(&out.stderr));
    assert!(!out.status.success(), "{stdout}");
    assert!(stdout.contains("bound broken") && stdout.contains("> 0"), "{stdout}");
    assert!(stderr.contains("1 of 2 cases broke a bound: long"), "{stderr}");
    let report: serde_json::Value = serde_json::from_slice(&std::fs::read(&json).unwrap()).unwrap();
    assert_eq!(report["cases"].as_array().unwrap().len(), 2);
    // Only defined-result cases: success.
    let out = run("single,empty");
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stdout));
    let out = run("sideways");
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success() && err.contains("sideways") && err.contains("possible values: long"), "{err}");
}

/// The bench on a tiny column scene: the reference row has zero error, every SPH row and the
/// network a finite positive one; the network rows with skips off have exactly the error of the
/// row with skips on, the one with the coarse levels dropped another; step shares add up to the whole step; CSV, JSON and plot are written.
#[test]
fn bench_measures_every_row_against_the_reference() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path();
    random_model(dir);
    let model = format!("{}={}", dir.join("c.toml").display(), dir.join("random.ckpt").display());
    let args = dmcf_train::diagnostics::bench::BenchArgs {
        configs: vec![model],
        scene: None,
        frames: 10,
        sph_dt: vec![0.0025, 0.00125],
        reference_dt: None,
        skips: true,
        drop_levels: vec![1_000_000],
        repeat: 1,
        out: Some(dir.join("bench")),
        overrides: Default::default(),
    };
    let r = dmcf_train::diagnostics::bench::bench(&args).unwrap();
    let kinds: Vec<&str> = r.rows.iter().map(|r| r.kind.as_str()).collect();
    // All skips, none, each of the four alone off, the levels dropped.
    let mut want = vec!["reference", "sph", "sph"];
    want.extend(["network"; 7]);
    assert_eq!(kinds, want);
    assert_eq!(r.rows[0].mean_distance, 0.0);
    for row in &r.rows[1..] {
        assert!(row.mean_distance > 0.0 && row.mean_distance.is_finite(), "{row:?}");
        assert!(
            row.seconds_per_frame > 0.0 && (row.seconds_per_sim_second - row.seconds_per_frame / 0.0025).abs() < 1e-9
        );
    }
    let net = &r.rows[3];
    // Every coarse level dropped: an approximation, so another error.
    let dropped = r.rows.last().unwrap();
    assert!(dropped.name.ends_with("(drop levels < 1000000)"), "{}", dropped.name);
    assert_ne!(dropped.mean_distance, net.mean_distance);
    let (all, one) = (net.levels.as_ref().unwrap(), dropped.levels.as_ref().unwrap());
    assert!(all.first_counts.len() > 1 && (all.mean_used - all.first_counts.len() as f64).abs() < 1e-9, "{all:?}");
    assert!((one.mean_used - 1.0).abs() < 1e-9, "{one:?}");
    for row in &r.rows[4..r.rows.len() - 1] {
        assert!(row.name.contains("(no "), "{}", row.name);
        assert_eq!(row.mean_distance, net.mean_distance, "{} is not exact", row.name);
        let s = row.shares.as_ref().unwrap();
        let sum = s.search + s.stencils + s.network + s.integrate + s.host;
        assert!((sum - 1.0).abs() < 1e-6, "shares add to {sum}");
    }
    dmcf_train::cli::bench::run(&args).unwrap();
    let csv = std::fs::read_to_string(dir.join("bench/bench.csv")).unwrap();
    assert_eq!(csv.lines().count(), 1 + r.rows.len());
    assert!(dir.join("bench/bench.json").exists());
    let png = image::open(dir.join("bench/pareto.png")).unwrap();
    assert_eq!((png.width(), png.height()), (960, 640));
}

/// Our SPH solver meets every bound of the suite on a column (the bounds are physical, not
/// tuned to a model), and coincident particles are a clear error.
#[test]
fn the_reference_solver_passes_its_stress_suite() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path();
    dataset(dir);
    let cfg = config(dir, "c", &[]);
    let m = dmcf_train::eval::baseline::manifest(&dir.join("ds")).unwrap();
    let init = m.config.family.scene(m.seed, 0);
    let model = dmcf_train::diagnostics::stress::Model::Sph { solver: init.solver.clone(), frame_dt: init.frame_dt };
    let files = split_files(&dir.join("ds"), "test").unwrap();
    let scene = SceneData::read(&files[0], cfg.model.gravity).unwrap();
    let cases = [
        "long",
        "noise",
        "kick",
        "gravity-x0",
        "gravity-x3",
        "tiled-x10",
        "wall-impact",
        "free-fall",
        "weightless",
        "coincident",
    ];
    // Long enough (0.3 s) for the perturbations to settle before the last 10 % of the frames.
    let mut a = args(&dir.join("c.toml"), &cases);
    a.short_frames = 120;
    let report = stress(&model, &cfg, &scene, &a, &dir.join("pics")).unwrap();
    for c in &report.cases {
        assert!(c.passed(), "{}: {:?}", c.case, c.failures);
        assert!(c.error.is_none() || c.case == "coincident", "{}: {:?}", c.case, c.error);
    }
    let co = report.cases.iter().find(|c| c.case == "coincident").unwrap();
    assert!(co.error.as_deref().unwrap_or("").contains("coincide"), "{co:?}");
    // A 1D case's picture is the rollout in space and time: one pixel column per frame (60 and
    // the start) spread over the whole width (a last-frame picture would be one vertical line of
    // dots at the centre), and nothing left the frame.
    let png = image::open(dir.join("pics/long.png")).unwrap().to_rgb8();
    let (pred, outside) = (dmcf_train::eval::picture::PRED, dmcf_train::eval::picture::OUTSIDE);
    let cols: Vec<u32> =
        (0..png.width()).filter(|&x| (0..png.height()).any(|y| png.get_pixel(x, y).0 == pred)).collect();
    assert_eq!(cols.len(), 61, "{cols:?}");
    let span = cols[cols.len() - 1] - cols[0] + 1;
    assert!(span >= png.width() * 9 / 10, "the rollout spans {span} of {} pixel columns", png.width());
    assert!(!png.pixels().any(|p| p.0 == outside), "no particle left the picture");
}

/// The wall-free cases check momentum on every family: on a 1D column and on a 2D obstacle
/// scene, an ASCC network (corrections 100× the preset's, so that the network matters) keeps
/// the momentum of a free fall and of a kicked weightless fluid to f32 round-off (below a tenth
/// of the bound), and passes; the same network with a plain CConv output layer (No-Sym) drifts
/// and fails the momentum bound.
#[test]
fn the_wall_free_cases_hold_an_ascc_networks_momentum_and_catch_a_nosym_one() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path();
    dataset(dir);
    std::fs::write(
        dir.join("gen2d.toml"),
        "[dataset]\nout = 'ds2d'\nframes = 3\nsplits = { test = 1 }\n\
         [obstacles2d]\nspacing = 0.005\nbox_size = 0.2\nmax_obstacles = 1\n",
    )
    .unwrap();
    generate(&GenerateConfig::from_file(&dir.join("gen2d.toml")).unwrap(), false).unwrap();
    let families = [("column1d", "ds", "[0.0, 6.25e-4, 0.0]"), ("obstacles2d", "ds2d", "[6.25e-4, 6.25e-4, 0.0]")];
    for (preset, ds, out_scale) in families {
        let (mut drift, mut bound) = (Vec::new(), 0.0);
        for variant in ["ascc", "nosym"] {
            let name = format!("{preset}-{variant}");
            let cfg = config(
                dir,
                &name,
                &[
                    &format!("model.preset='{preset}'"),
                    &format!("model.variant='{variant}'"),
                    &format!("model.out_scale={out_scale}"),
                    &format!("data.dataset='{ds}'"),
                ],
            );
            #[allow(deprecated)]
            let dev = burn::tensor::Device::ndarray();
            let net = Network::init_seeded(&cfg.model, &dev, 3);
            let file = &split_files(&dir.join(ds), "test").unwrap()[0];
            let scene = SceneData::read(file, cfg.model.gravity).unwrap();
            let cases = ["free-fall", "weightless"];
            let model = dmcf_train::diagnostics::stress::Model::Network(&net);
            let report =
                stress(&model, &cfg, &scene, &args(&dir.join(format!("{name}.toml")), &cases), &dir.join(&name))
                    .unwrap();
            bound = report.bounds.momentum_drift;
            for c in &report.cases {
                assert!(c.wall_free && c.error.is_none(), "{name} {}: {c:?}", c.case);
                let d = c.max_momentum_drift.expect("no walls: momentum is checked");
                eprintln!("{name} {}: momentum drift {d:.2e} over {} frames", c.case, c.frames_done);
                let momentum_failed = c.failures.iter().any(|f| f.contains("momentum drift"));
                assert_eq!(momentum_failed, d > report.bounds.momentum_drift, "{name} {}: {:?}", c.case, c.failures);
                drift.push(d);
            }
        }
        // The kicked weightless fluid interacts on every family (a free fall of a lattice at
        // the radius's spacing need not).
        let (ascc, nosym) = (drift[0].max(drift[1]), drift[3]);
        // f32 round-off of corrections of a few mm per step: far below the bound.
        assert!(ascc < bound / 10.0, "{preset}: the ASCC network's momentum drifts by {ascc:.2e}");
        assert!(nosym > bound, "{preset}: No-Sym's weightless momentum drifts by only {nosym:.2e} (bound {bound:.0e})");
    }
}

/// The linearised step carries the momentum guarantee: without walls an ASCC network's
/// corrections sum to zero for every input, so summed over the particles the Jacobian moves the
/// new positions by a position perturbation itself and by dt times a velocity perturbation, and
/// the new velocities by 0 and by the velocity perturbation: `[1ᵀ 0] J = [1ᵀ dt·1ᵀ]`,
/// `[0 1ᵀ] J = [0 1ᵀ]`, to the finite differences' f32 rounding. The same network with a plain
/// CConv output layer (No-Sym) breaks both by orders of magnitude more.
#[test]
fn the_linearised_ascc_step_conserves_momentum_and_a_nosym_one_does_not() {
    use dmcf_train::diagnostics::linear::{jacobian, step_map, StateLayout};
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path();
    dataset(dir);
    let file = &split_files(&dir.join("ds"), "test").unwrap()[0];
    let mut worst = Vec::new();
    for variant in ["ascc", "nosym"] {
        // Corrections large enough (out_scale 100× the preset's) that the network matters.
        let cfg = config(dir, variant, &[&format!("model.variant='{variant}'"), "model.out_scale=[0.0, 6.25e-4, 0.0]"]);
        #[allow(deprecated)]
        let dev = burn::tensor::Device::ndarray();
        let net = Network::init_seeded(&cfg.model, &dev, 3);
        let sd = SceneData::read(file, cfg.model.gravity).unwrap();
        let f0 = &sd.frames[0];
        let scene = dmcf_core::simulator::Scene { boundary: Vec::new(), normals: Vec::new(), ..sd.scene.clone() };
        let model = dmcf_train::diagnostics::stress::Model::Network(&net);
        let layout = StateLayout { axes: cfg.model.active_axes(), template: f0.pos.clone() };
        let mut f = step_map(&model, &scene, &layout);
        let s = layout.flatten(&f0.pos, &f0.vel);
        let n = f0.pos.len();
        assert!(n >= 4, "{n} particles");
        let dt = cfg.model.dt as f64;
        let eps = 2.5e-5;
        let h: Vec<f64> = (0..2 * n).map(|k| if k < n { eps } else { eps / dt }).collect();
        let j = jacobian(&mut f, &s, &h).unwrap().matrix;
        let mut err = 0.0f64;
        for k in 0..2 * n {
            let x: f64 = (0..n).map(|i| j[(i, k)]).sum();
            let v: f64 = (n..2 * n).map(|i| j[(i, k)]).sum();
            let (want_x, want_v) = if k < n { (1.0, 0.0) } else { (dt, 1.0) };
            // Velocity rows per unit of position (v' = (x' − x)/dt).
            err = err.max((x - want_x).abs()).max((v - want_v).abs() * dt);
        }
        // The network does move the particles: a correction depends on its neighbours.
        let off: f64 = (0..n)
            .flat_map(|i| (0..n).filter(move |&k| k != i).map(move |k| (i, k)))
            .map(|(i, k)| j[(i, k)].abs())
            .fold(0.0, f64::max);
        assert!(off > 1e-2, "{variant}: largest off-diagonal ∂x'_i/∂x_k {off}");
        worst.push(err);
    }
    eprintln!("momentum rows off by: ASCC {:.1e}, No-Sym {:.1e}", worst[0], worst[1]);
    assert!(worst[0] < 1e-3, "ASCC: momentum rows off by {}", worst[0]);
    assert!(
        worst[1] > 30.0 * worst[0] && worst[1] > 5e-3,
        "No-Sym: momentum rows off by {} (ASCC {})",
        worst[1],
        worst[0]
    );
}

/// `linearise` on a network: a report of the right shape, and bad settings are errors naming
/// the option.
#[test]
fn linearise_reports_the_rest_state_and_rejects_bad_settings() {
    use dmcf_train::diagnostics::linear::{linearise, LineariseArgs};
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path();
    let (cfg, net, scene) = random_network_on_a_test_scene(dir);
    let args = |max_dim: usize, eps: f64| LineariseArgs {
        config: dir.join("c.toml"),
        checkpoint: Default::default(),
        scene: None,
        gravity_scale: 1.0,
        eps,
        newton: 3,
        seed_amplitude: 0.001,
        grow_frames: 10,
        tolerance: 0.01,
        max_dim,
        json: None,
        max_amplitude: None,
        overrides: Default::default(),
    };
    let model = dmcf_train::diagnostics::stress::Model::Network(&net);
    let n = scene.frames[0].pos.len();
    let err = linearise(&model, &cfg, &scene, &args(2 * n - 1, 0.005)).unwrap_err().to_string();
    assert!(err.contains("--max-dim") && err.contains(&format!("{}", 2 * n)), "{err}");
    let err = linearise(&model, &cfg, &scene, &args(2000, 0.0)).unwrap_err().to_string();
    assert!(err.contains("--eps"), "{err}");
    let r = linearise(&model, &cfg, &scene, &args(2000, 0.005)).unwrap();
    assert_eq!((r.particles, r.dimension, r.rest_positions.len()), (n, 2 * n, n));
    assert!(!r.top.is_empty() && r.top.len() <= 10 && r.top.windows(2).all(|w| w[0].modulus >= w[1].modulus));
    assert!((r.top[0].modulus - r.spectral_radius).abs() < 1e-12);
    assert_eq!(r.dominant_amplitude.len(), n);
    assert!(r.dominant_amplitude.iter().any(|a| *a == 1.0));
    assert_eq!(r.stable, r.growing == 0);
    assert!(r.saturation.amplitude_max.is_some() || r.saturation.error.is_some());
}
