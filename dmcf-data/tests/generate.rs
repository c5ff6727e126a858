//! Dataset generation: a quick config writes its splits and manifest, reruns skip finished
//! scenes, generation is deterministic, and config mistakes name the key and the file.

use dmcf_data::generate::{generate, GenerateConfig, GenerateError};
use dmcf_data::read_frames;

fn write_config(dir: &std::path::Path, text: &str) -> std::path::PathBuf {
    let p = dir.join("gen.toml");
    std::fs::write(&p, text).unwrap();
    p
}

const QUICK: &str = r#"
[dataset]
out = "ds"
seed = 3
frames = 8
splits = { train = 3, valid = 1, test = 1 }

[column1d]
max_particles = 6
"#;

#[test]
fn writes_splits_and_manifest_and_resumes() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = GenerateConfig::from_file(&write_config(dir.path(), QUICK)).unwrap();
    assert_eq!(generate(&cfg, false).unwrap(), 5);
    let ds = dir.path().join("ds");
    let manifest: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(ds.join("manifest.json")).unwrap()).unwrap();
    assert_eq!(manifest["dims"], 1);
    assert_eq!(manifest["dt"], 0.0025);
    let f = read_frames(&ds.join("train/sim_0001_00.msgpack.zst")).unwrap();
    assert_eq!(f.len(), 8);
    assert_eq!(f[0].len(), 2, "scene 1 has min_particles + 1 particles");
    assert!(f[0].boundary.is_some() && f[1].boundary.is_none());
    assert_eq!(f[3].grav, Some([0.0, -10.0, 0.0]));
    // Resting on the floor: the column stays above it and barely moves.
    for fr in &f {
        assert!(fr.pos.iter().all(|p| p[1] > 0.0 && p[0] == 0.0 && p[2] == 0.0));
    }
    assert!(ds.join("test/sim_0004_00.msgpack.zst").exists());
    // Resume: nothing left to do; delete one and it is regenerated identically.
    assert_eq!(generate(&cfg, false).unwrap(), 0);
    let again = ds.join("valid/sim_0003_00.msgpack.zst");
    let before = read_frames(&again).unwrap();
    std::fs::remove_file(&again).unwrap();
    assert_eq!(generate(&cfg, false).unwrap(), 1);
    assert_eq!(read_frames(&again).unwrap(), before);
}

#[test]
fn config_errors_name_key_and_file() {
    let dir = tempfile::tempdir().unwrap();
    let bad = QUICK.replace("max_particles", "max_particle");
    let e = GenerateConfig::from_file(&write_config(dir.path(), &bad)).unwrap_err();
    let msg = e.to_string();
    assert!(matches!(e, GenerateError::Config { .. }));
    assert!(msg.contains("gen.toml") && msg.contains("max_particle"), "{msg}");
    let none = "[dataset]\nout = \"x\"\nframes = 2\nsplits = { test = 1 }\n";
    let msg = GenerateConfig::from_file(&write_config(dir.path(), none)).unwrap_err().to_string();
    assert!(msg.contains("exactly one scene family"), "{msg}");
    // Values out of range are errors naming section and key, not panics in the generator.
    for (section, bad, key) in [
        ("[droplets2d]\nmin_radius = 0.1\nmax_radius = 0.05\n", "droplets2d", "min_radius"),
        ("[liquid3d]\nbox_size = [1.0, 0.0, 1.0]\n", "liquid3d", "box_size[1]"),
        ("[column1d]\nspacing = -0.005\n", "column1d", "spacing"),
        ("[block3d]\nparticles = 0\n", "block3d", "particles"),
        ("[block3d]\nparticle_radius = 0.02\n", "block3d", "particles"),
    ] {
        let text = format!("[dataset]\nout = \"x\"\nframes = 2\nsplits = {{ test = 1 }}\n{section}");
        let msg = GenerateConfig::from_file(&write_config(dir.path(), &text)).unwrap_err().to_string();
        assert!(msg.contains("gen.toml") && msg.contains(&format!("[{bad}] {key}")), "{msg}");
    }
}

/// Every family's quick scene builds and runs a few frames without error.
#[test]
fn every_family_runs() {
    use dmcf_data::generate::simulate_scene;
    use dmcf_data::scenes::*;
    let families = [
        Family::Droplets2d(toml::from_str("spacing = 0.02").unwrap()),
        Family::Obstacles2d(toml::from_str("spacing = 0.02\nbox_size = 0.3").unwrap()),
        Family::Liquid3d(toml::from_str("particle_radius = 0.05\nbox_size = [0.5, 0.6, 0.5]\nmax_bodies = 2").unwrap()),
        Family::Block3d(toml::from_str("particles = 300\nparticle_radius = 0.05").unwrap()),
        Family::Column1d(toml::from_str("free_fall = true\ncounts = [3]").unwrap()),
    ];
    for fam in families {
        let frames = simulate_scene(&fam, 0, 1, 3, "t").unwrap();
        assert_eq!(frames.len(), 3);
        assert!(!frames[0].pos.is_empty(), "{fam:?}");
    }
}

/// The manifest's gravity mode follows the config, and a drawn 3D gravity reaches the frames.
#[test]
fn gravity_mode_follows_the_config() {
    let dir = tempfile::tempdir().unwrap();
    let mode = |text: &str, out: &str| -> (String, Option<[f32; 3]>) {
        let cfg = GenerateConfig::from_file(&write_config(dir.path(), text)).unwrap();
        generate(&cfg, false).unwrap();
        let ds = dir.path().join(out);
        let m: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(ds.join("manifest.json")).unwrap()).unwrap();
        let f = read_frames(&ds.join("train/sim_0000_00.msgpack.zst")).unwrap();
        (m["gravity_mode"].as_str().unwrap().to_string(), f[0].grav)
    };
    let head = |out: &str| format!("[dataset]\nout = \"{out}\"\nframes = 2\nsplits = {{ train = 1 }}\n");
    let l3 = "[liquid3d]\nbox_size = [0.2, 0.25, 0.2]\nmax_bodies = 1\n";
    let (m, g) = mode(&format!("{}{l3}", head("fixed3d")), "fixed3d");
    assert_eq!((m.as_str(), g), ("fixed", Some([0.0, -9.81, 0.0])));
    let wide = format!("{}{l3}min_gravity = 20.0\nmax_gravity = 30.0\nmax_gravity_angle = 60.0\n", head("wide3d"));
    let (m, g) = mode(&wide, "wide3d");
    let g = g.unwrap();
    let norm = (g[0] * g[0] + g[1] * g[1] + g[2] * g[2]).sqrt();
    assert_eq!(m, "varied");
    assert!((20.0..=30.0).contains(&norm) && g[1] < 0.0 && (g[0] != 0.0 || g[2] != 0.0), "{g:?}");
    // Obstacle scenes with one strength and no tilt are fixed-gravity data.
    let o2 = "[obstacles2d]\nspacing = 0.02\nbox_size = 0.3\n\
              max_gravity_angle = 0.0\nmin_gravity = 9.81\nmax_gravity = 9.81\n";
    let (m, g) = mode(&format!("{}{o2}", head("fixed2d")), "fixed2d");
    assert_eq!((m.as_str(), g.map(|g| g[1])), ("fixed", Some(-9.81)));
}

/// Every file of a directory tree, relative path → bytes.
fn tree(dir: &std::path::Path) -> std::collections::BTreeMap<String, Vec<u8>> {
    let mut out = std::collections::BTreeMap::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                stack.push(p);
            } else {
                out.insert(p.strip_prefix(dir).unwrap().display().to_string(), std::fs::read(&p).unwrap());
            }
        }
    }
    out
}

/// Shards 0/2 and 1/2, run one after the other (as two array jobs would), give the dataset of one
/// run byte for byte; until the last scene exists there is only `manifest.partial.json`, and a
/// shard run again writes nothing.
#[test]
fn sharded_generation_gives_the_same_bytes() {
    use dmcf_data::generate::generate_shard;
    use dmcf_data::shard::Shard;
    let dir = tempfile::tempdir().unwrap();
    let cfg = GenerateConfig::from_file(&write_config(dir.path(), QUICK)).unwrap();
    generate(&cfg, false).unwrap();
    let whole = tree(&dir.path().join("ds"));
    assert_eq!(whole.len(), 6, "5 scenes and the manifest: {:?}", whole.keys());

    // The same config (its manifest records the output directory), generated again in shards.
    std::fs::remove_dir_all(&cfg.dataset.out).unwrap();
    let sharded = cfg.clone();
    let first = generate_shard(&sharded, "1/2".parse::<Shard>().unwrap(), false).unwrap();
    assert_eq!((first.written, first.present, first.missing), (2, 0, 3));
    assert!(!sharded.dataset.out.join("manifest.json").exists());
    assert!(sharded.dataset.out.join("manifest.partial.json").exists());
    let rerun = generate_shard(&sharded, "1/2".parse().unwrap(), false).unwrap();
    assert_eq!((rerun.written, rerun.present, rerun.missing), (0, 2, 3));
    let last = generate_shard(&sharded, "0/2".parse().unwrap(), false).unwrap();
    assert_eq!((last.written, last.missing), (3, 0));
    let again = tree(&sharded.dataset.out);
    assert_eq!(again.keys().collect::<Vec<_>>(), whole.keys().collect::<Vec<_>>());
    for (name, bytes) in &whole {
        assert!(&again[name] == bytes, "{name} differs");
    }

    // A shard of another config is refused while the dataset is partial, as when it is whole.
    let mut other = sharded.clone();
    other.dataset.out = dir.path().join("partial");
    generate_shard(&other, "0/3".parse().unwrap(), false).unwrap();
    other.dataset.seed += 1;
    let e = generate_shard(&other, "1/3".parse().unwrap(), false).unwrap_err();
    assert!(matches!(e, GenerateError::OtherConfig { .. }), "{e}");
}
