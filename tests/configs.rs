//! Every shipped config parses, and every `-quick` data config generates its dataset.

use std::path::Path;

use dmcf_data::generate::{generate, GenerateConfig};

/// The `*.toml` files of `configs/<sub>` (sorted).
fn toml_files(sub: &str) -> Vec<std::path::PathBuf> {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("configs").join(sub);
    let mut v: Vec<_> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "toml"))
        .collect();
    v.sort();
    v
}

#[test]
fn data_configs_parse() {
    let files = data_configs();
    assert!(files.len() >= 10, "{files:?}");
    for f in files {
        GenerateConfig::from_file(&f).unwrap_or_else(|e| panic!("{e}"));
    }
}

#[test]
fn quick_data_configs_generate() {
    for f in data_configs().into_iter().filter(|f| f.to_string_lossy().ends_with("-quick.toml")) {
        let mut cfg = GenerateConfig::from_file(&f).unwrap();
        let dir = tempfile::tempdir().unwrap();
        cfg.dataset.out = dir.path().join("ds");
        let s = &cfg.dataset.splits;
        assert_eq!(generate(&cfg, false).unwrap(), s.train + s.valid + s.test, "{}", f.display());
        assert!(cfg.dataset.out.join("manifest.json").exists());
    }
}

fn data_configs() -> Vec<std::path::PathBuf> {
    toml_files("data")
}

fn train_configs() -> Vec<std::path::PathBuf> {
    toml_files("")
}

/// Every training config parses (unknown keys would be errors), its model validates, and the
/// generation configs it names exist and parse.
#[test]
fn train_configs_parse_and_name_existing_generators() {
    let files = train_configs();
    assert!(files.len() >= 15, "{files:?}");
    for f in &files {
        let cfg = dmcf_train::config::TrainConfig::from_file(f, &[]).unwrap_or_else(|e| panic!("{e}"));
        cfg.model.validate().unwrap_or_else(|e| panic!("{}: {e}", f.display()));
        let gens = cfg.data.iter().filter_map(|d| d.generate.clone()).chain(cfg.eval.generate.clone());
        for g in gens {
            GenerateConfig::from_file(&g).unwrap_or_else(|e| panic!("{}: {e}", f.display()));
        }
    }
}

/// A `-small` variant keeps the full config's model, loss and schedule shape: every schedule
/// boundary at the same fraction of the run, the same windows and warm-up lengths.
#[test]
fn small_variants_have_the_full_schedule_shape() {
    let files = train_configs();
    let mut pairs = 0;
    for f in files.iter().filter(|f| f.to_string_lossy().contains("-small")) {
        let full_name = f.file_name().unwrap().to_string_lossy().replace("-small", "");
        let full = f.with_file_name(full_name);
        let (s, l) = (
            dmcf_train::config::TrainConfig::from_file(f, &[]).unwrap(),
            dmcf_train::config::TrainConfig::from_file(&full, &[]).unwrap(),
        );
        assert_eq!(s.model, l.model, "{}", f.display());
        let (a, b) = (&s.train, &l.train);
        let frac = |v: &[usize], n: usize| v.iter().map(|&x| x as f64 / n as f64).collect::<Vec<_>>();
        assert_eq!(frac(&a.lr_halve_at, a.steps), frac(&b.lr_halve_at, b.steps), "{}", f.display());
        assert_eq!(frac(&a.window_bounds, a.steps), frac(&b.window_bounds, b.steps), "{}", f.display());
        assert_eq!(frac(&a.warmup_bounds, a.steps), frac(&b.warmup_bounds, b.steps), "{}", f.display());
        assert_eq!((&a.windows, &a.warmup_max), (&b.windows, &b.warmup_max), "{}", f.display());
        assert_eq!(
            (a.lr, a.loss_factor, a.neighbor_scale, a.max_density_error, a.jitter, a.rotate),
            (b.lr, b.loss_factor, b.neighbor_scale, b.max_density_error, b.jitter, b.rotate),
            "{}",
            f.display()
        );
        pairs += 1;
    }
    assert!(pairs >= 5, "{pairs} -small variants");
}
