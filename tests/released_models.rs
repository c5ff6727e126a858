//! Every released model in `models/` has a card naming its checkpoint, sha256, training config,
//! step and seed, and the checkpoint is the model that config builds.

use std::path::{Path, PathBuf};

/// The value of the card's table row `| name | value |`, backticks removed.
fn field(card: &str, name: &str) -> Option<String> {
    card.lines().find_map(|l| {
        let cells: Vec<&str> = l.split('|').map(str::trim).collect();
        (cells.len() >= 3 && cells[1] == name).then(|| cells[2].to_string())
    })
}

fn quoted(v: &str) -> String {
    v.split('`').nth(1).unwrap_or(v).to_string()
}

/// The released model folders (sorted).
fn released() -> Vec<PathBuf> {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("models");
    let mut v: Vec<_> = std::fs::read_dir(dir).unwrap().map(|e| e.unwrap().path()).filter(|p| p.is_dir()).collect();
    v.sort();
    v
}

#[test]
fn every_released_model_matches_its_card_and_config() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let models = released();
    assert!(!models.is_empty());
    let index = std::fs::read_to_string(root.join("models/README.md")).unwrap();
    for dir in models {
        let name = dir.file_name().unwrap().to_string_lossy().into_owned();
        assert!(index.contains(&format!("[`{name}`]")), "models/README.md does not list {name}");
        let card = std::fs::read_to_string(dir.join("README.md")).unwrap_or_else(|e| panic!("{name}: card: {e}"));
        let get = |k: &str| field(&card, k).unwrap_or_else(|| panic!("{name}: the card has no `{k}` row"));
        let ckpt = dir.join(quoted(&get("checkpoint")));
        let bytes = std::fs::read(&ckpt).unwrap_or_else(|e| panic!("{}: {e}", ckpt.display()));
        assert_eq!(dmcf_train::provenance::sha256_hex(&bytes), quoted(&get("sha256")), "{name}: sha256");

        let config = root.join(quoted(&get("training config")));
        let cfg =
            dmcf_train::train::config::TrainConfig::from_file(&config, &[]).unwrap_or_else(|e| panic!("{name}: {e}"));
        let ck = dmcf_train::train::checkpoint::load(&ckpt).unwrap_or_else(|e| panic!("{name}: {e:#}"));
        assert_eq!(ck.meta.model, cfg.model_table, "{name}: the checkpoint's [model] is not its config's");
        // `| step, seed | 400 of 800 …, training seed 0 …`
        let ss = get("step, seed");
        let step: usize = ss.split_whitespace().next().unwrap().parse().unwrap();
        let seed: u64 = ss
            .split("training seed ")
            .nth(1)
            .unwrap()
            .split(|c: char| !c.is_ascii_digit())
            .next()
            .unwrap()
            .parse()
            .unwrap();
        assert_eq!(ck.meta.step, step, "{name}: step");
        assert_eq!(cfg.train.seed, seed, "{name}: seed");
        dmcf_train::eval::load_network(&cfg, Some(&ckpt)).unwrap_or_else(|e| panic!("{name}: {e:#}"));
    }
}

#[test]
fn card_fields_are_read_from_the_table() {
    let card =
        "| field | value |\n| --- | --- |\n| checkpoint | `a.ckpt` |\n| step, seed | 5 of 9, training seed 2 |\n";
    assert_eq!(field(card, "checkpoint").map(|v| quoted(&v)).as_deref(), Some("a.ckpt"));
    assert_eq!(field(card, "step, seed").as_deref(), Some("5 of 9, training seed 2"));
    assert_eq!(field(card, "sha256"), None);
}
