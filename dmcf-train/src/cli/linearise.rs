//! `dmcf linearise`: the rest state of a scene under a model, the spectrum of its step there and
//! the jitter its growing modes settle into, printed and written as JSON.

use anyhow::Result;

use crate::diagnostics::linear::{linearise, LinearReport, LineariseArgs};
use crate::diagnostics::stress::{base_scene_file, load_model};
use crate::train::config::TrainConfig;
use crate::train::dataset::SceneData;

/// `dmcf linearise`.
pub fn run(args: &LineariseArgs) -> Result<()> {
    let cfg = TrainConfig::from_command_line(&args.config, &args.overrides.set)?;
    let file = base_scene_file(&cfg, args.scene.as_deref())?;
    let scene = SceneData::read(&file, cfg.model.gravity)?;
    // Networks only: our SPH solver's pressure iterations stop at a tolerance, so its step is
    // not differentiable at the scale of a finite-difference step.
    let (loaded, what) = load_model(&cfg, &file, args.checkpoint.checkpoint.as_deref(), None, None)?;
    println!("linearising {what} at rest on {} (gravity × {})", file.display(), args.gravity_scale);
    let mut report = linearise(&loaded.model(), &cfg, &scene, args)?;
    report.model = what;
    print_report(&report);
    let json = args.json.clone().unwrap_or_else(|| cfg.train.out.join("linearise.json"));
    if let Some(dir) = json.parent() {
        std::fs::create_dir_all(dir)?;
    }
    let p = crate::provenance::Provenance::new(&cfg, args.checkpoint.checkpoint.as_deref(), None)?;
    crate::provenance::write_report(&json, &report, &p)?;
    println!("report: {}", json.display());
    if let Some(bound) = args.max_amplitude {
        report.saturation.within(bound, report.spacing).map_err(anyhow::Error::msg)?;
    }
    Ok(())
}

fn print_report(r: &LinearReport) {
    println!(
        "rest state: {} Newton step(s), residual {:.1e} m ({}); particles moved ≤ {:.2e} m from frame 0",
        r.newton_iterations,
        r.residual,
        if r.converged { "converged" } else { "NOT converged: linearised at the last iterate" },
        r.max_shift
    );
    println!(
        "Jacobian {0}×{0} by central differences (ε = {1:.1e} m; {2} non-smooth column(s)): spectral radius {3:.4} (ε/2: {4:.4})",
        r.dimension, r.eps, r.non_smooth_columns, r.spectral_radius, r.spectral_radius_half_eps
    );
    let axis =
        r.gravity.iter().map(|g| g.abs()).enumerate().fold((1, 0.0), |b, (k, g)| if g > b.1 { (k, g) } else { b }).0;
    println!("largest |λ|, cycles per step, mode centre along gravity's axis (m):");
    for m in &r.top {
        let c = m.centre.map(|c| format!("{:.4}", c[axis])).unwrap_or_default();
        println!("  {:>8.4}  {:.3}  {c}", m.modulus, m.cycles_per_step);
    }
    println!(
        "{} growing eigenvalue(s) (|λ| > 1 + {}): {}",
        r.growing,
        r.tolerance,
        if r.stable { "linearly stable at rest" } else { "linearly UNSTABLE at rest" }
    );
    let sat = &r.saturation;
    match (sat.amplitude_max, sat.amplitude_rms, sat.speed_rms, &sat.error) {
        (Some(max), Some(rms), Some(speed), _) => println!(
            "the growing modes seeded at {:.1e} m, after {} frames: ≤ {:.2e} m = {:.3} spacings from rest (rms {:.2e} m), moving at {:.2e} m/s rms, over the last half",
            sat.seed,
            sat.frames,
            max,
            max / r.spacing,
            rms,
            speed
        ),
        (.., e) => {
            println!("the growing modes seeded at {:.1e} m: their rollout failed: {}", sat.seed, e.as_deref().unwrap_or("?"))
        }
    }
}
