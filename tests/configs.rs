//! Every shipped config parses, and every `-quick` data config generates its dataset.

use std::path::Path;

use dmcf_data::generate::{generate, GenerateConfig};

fn data_configs() -> Vec<std::path::PathBuf> {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("configs/data");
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
