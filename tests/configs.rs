//! Every shipped config parses (the canonical ones in `configs/` and every experiment's in
//! `experiments/<name>/`), and every `-quick` data config generates its dataset.

use std::path::Path;

use dmcf_data::generate::{generate, GenerateConfig};
use dmcf_train::train::config::TrainSection;

fn root() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR"))
}

/// The `*.toml` files of `dir` (sorted).
fn toml_files(dir: &Path) -> Vec<std::path::PathBuf> {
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
    toml_files(&root().join("configs/data"))
}

/// The canonical training configs of `configs/`.
fn canonical_configs() -> Vec<std::path::PathBuf> {
    toml_files(&root().join("configs"))
}

/// Every training config: `configs/` and each `experiments/<name>/`.
fn train_configs() -> Vec<std::path::PathBuf> {
    let mut v = canonical_configs();
    let mut dirs: Vec<_> = std::fs::read_dir(root().join("experiments"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.is_dir())
        .collect();
    dirs.sort();
    for d in dirs {
        v.extend(toml_files(&d));
    }
    v
}

/// `configs/` holds what users run: the quick start, each paper family with its baselines (No-Sym,
/// CConv, GNS) and `-small` variants, the published models and the released models' configs.
#[test]
fn configs_holds_at_most_twenty_two_canonical_configs() {
    let n = canonical_configs().len();
    assert!((15..=22).contains(&n), "{n} configs in configs/: research runs belong in experiments/<name>/");
}

/// Every training config parses (unknown keys would be errors), its model validates, the
/// generation configs it names exist and parse, and its `train.init` checkpoint loads.
#[test]
fn train_configs_parse_and_name_existing_generators() {
    let files = train_configs();
    assert!(files.len() >= 60, "{files:?}");
    for f in &files {
        let cfg = dmcf_train::train::config::TrainConfig::from_file(f, &[]).unwrap_or_else(|e| panic!("{e}"));
        cfg.model.validate().unwrap_or_else(|e| panic!("{}: {e}", f.display()));
        let extra = cfg.data.iter().flat_map(|d| d.extra.iter().filter_map(|x| x.generate.clone()));
        let gens = cfg.data.iter().filter_map(|d| d.generate.clone()).chain(extra).chain(cfg.eval.generate.clone());
        for g in gens {
            GenerateConfig::from_file(&g).unwrap_or_else(|e| panic!("{}: {e}", f.display()));
        }
        // A fine-tuning run starts from a committed checkpoint of the same model (but for what
        // `train.init` may change, e.g. rotation normalisation).
        if let Some(init) = &cfg.train.init {
            let ck = dmcf_train::train::checkpoint::load(init)
                .unwrap_or_else(|e| panic!("{}: train.init: {e:#}", f.display()));
            dmcf_train::train::trainer::check_init(&ck, &cfg, init)
                .unwrap_or_else(|e| panic!("{}: {e:#}", f.display()));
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
            dmcf_train::train::config::TrainConfig::from_file(f, &[]).unwrap(),
            dmcf_train::train::config::TrainConfig::from_file(&full, &[]).unwrap(),
        );
        assert_eq!(s.model, l.model, "{}", f.display());
        assert_same_schedule_shape(&s.train, &l.train, &f.display().to_string());
        pairs += 1;
    }
    assert!(pairs >= 5, "{pairs} -small variants");
}

/// Both runs have the same schedule shape: every boundary at the same fraction of the run, the
/// same windows and warm-up lengths, and the same optimiser and loss settings.
fn assert_same_schedule_shape(a: &TrainSection, b: &TrainSection, what: &str) {
    let frac = |v: &[usize], n: usize| v.iter().map(|&x| x as f64 / n as f64).collect::<Vec<_>>();
    assert_eq!(frac(&a.lr_halve_at, a.steps), frac(&b.lr_halve_at, b.steps), "{what}");
    assert_eq!(frac(&a.window_bounds, a.steps), frac(&b.window_bounds, b.steps), "{what}");
    assert_eq!(frac(&a.warmup_bounds, a.steps), frac(&b.warmup_bounds, b.steps), "{what}");
    assert_eq!((&a.windows, &a.warmup_max), (&b.windows, &b.warmup_max), "{what}");
    assert_eq!(
        (a.lr, a.loss_factor, a.neighbor_scale, a.max_density_error, a.jitter, a.rotation),
        (b.lr, b.loss_factor, b.neighbor_scale, b.max_density_error, b.jitter, b.rotation),
        "{what}"
    );
}

/// The name of `f` with its step-count token (`-5k-`, `-18k-`, or a final `-6k`) replaced by
/// `-#k`, or `None` if it has none.
fn step_family(f: &Path) -> Option<String> {
    let name = f.file_stem()?.to_string_lossy().into_owned();
    let mut parts: Vec<&str> = name.split('-').collect();
    let i = parts
        .iter()
        .position(|p| p.len() > 1 && p.ends_with('k') && p[..p.len() - 1].bytes().all(|b| b.is_ascii_digit()))?;
    parts[i] = "#k";
    Some(parts.join("-"))
}

/// Configs that differ only in their step count (`obstacles2d-2levels-5k-…`, `-15k-…`) train
/// the same model on the same data with the schedule stretched: the README's "three times the
/// steps, every bound at the same fraction" comparisons rest on this.
#[test]
fn step_count_variants_stretch_the_same_schedule() {
    let mut families: std::collections::BTreeMap<String, Vec<std::path::PathBuf>> = Default::default();
    for f in train_configs() {
        if let Some(k) = step_family(&f) {
            families.entry(k).or_default().push(f);
        }
    }
    families.retain(|_, v| v.len() > 1);
    assert!(families.contains_key("liquid3d-2levels-#k-widegrav"), "{families:?}");
    assert!(families.len() >= 4, "{families:?}");
    for files in families.values() {
        let first = dmcf_train::train::config::TrainConfig::from_file(&files[0], &[]).unwrap();
        for f in &files[1..] {
            let other = dmcf_train::train::config::TrainConfig::from_file(f, &[]).unwrap();
            let what = format!("{} against {}", f.display(), files[0].display());
            assert_eq!(first.model, other.model, "{what}");
            assert_eq!(first.data.as_ref().map(|d| &d.dataset), other.data.as_ref().map(|d| &d.dataset), "{what}");
            let (a, b) = (&first.train, &other.train);
            assert_ne!(a.steps, b.steps, "{what}");
            assert_eq!(a.window_blend as f64 / a.steps as f64, b.window_blend as f64 / b.steps as f64, "{what}");
            assert_eq!((a.batch, a.seed), (b.batch, b.seed), "{what}");
            assert_same_schedule_shape(a, b, &what);
        }
    }
}

#[test]
fn step_family_names() {
    let fam = |s: &str| step_family(Path::new(s));
    assert_eq!(
        fam("experiments/liquid3d-two-level/liquid3d-2levels-18k-widegrav.toml").as_deref(),
        Some("liquid3d-2levels-#k-widegrav")
    );
    assert_eq!(fam("obstacles2d-2levels-5k.toml").as_deref(), Some("obstacles2d-2levels-#k"));
    assert_eq!(fam("liquid3d-small.toml"), None);
    assert_eq!(fam("obstacles2d-k-x.toml"), None);
}
