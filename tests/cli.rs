//! The `dmcf` binary end to end: `inspect` and `compare` on the reference dataset file, and
//! clear failures on bad input.

use std::process::Command;

fn dmcf(args: &[&str]) -> (bool, String, String) {
    let out =
        Command::new(env!("CARGO_BIN_EXE_dmcf")).args(args).current_dir(env!("CARGO_MANIFEST_DIR")).output().unwrap();
    (out.status.success(), String::from_utf8_lossy(&out.stdout).into(), String::from_utf8_lossy(&out.stderr).into())
}

const FILE: &str = "tests/fixtures/msgpack/sim_0000_00.msgpack.zst";

#[test]
fn inspect_reports_the_reference_file() {
    let (ok, out, err) = dmcf(&["inspect", FILE, "--json"]);
    assert!(ok, "{err}");
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    let s = &v[0];
    assert_eq!(s["frames"], 3);
    assert_eq!(s["fluid_particles"], serde_json::json!([50, 50]));
    assert_eq!(s["boundary_particles"], 20);
    assert!((s["dt_estimate"].as_f64().unwrap() - 0.0025).abs() < 1e-6);
    assert_eq!(s["fields"].as_array().unwrap().len(), 9);
    // A directory is searched recursively.
    let (ok, out, _) = dmcf(&["inspect", "tests/fixtures"]);
    assert!(ok && out.contains("sim_0000"), "{out}");
}

#[test]
fn compare_of_a_file_with_itself_is_zero() {
    let (ok, out, err) = dmcf(&["compare", FILE, FILE, "--json"]);
    assert!(ok, "{err}");
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    assert_eq!(v["frames"].as_array().unwrap().len(), 3);
    for key in ["mean_distance", "rmse", "emd", "velocity_jsd", "max_density_deviation", "centre_of_mass_error"] {
        assert_eq!(v["mean"][key].as_f64().unwrap(), 0.0, "{key}");
    }
}

#[test]
fn bad_input_fails_with_a_message() {
    let dir = tempfile::tempdir().unwrap();
    let bad = dir.path().join("bad.msgpack.zst");
    std::fs::write(&bad, b"definitely not zstd").unwrap();
    let (ok, _, err) = dmcf(&["inspect", bad.to_str().unwrap()]);
    assert!(!ok);
    assert!(err.contains("bad.msgpack.zst") && err.contains("zstd"), "{err}");
    let (ok, _, err) = dmcf(&["compare", FILE, "/nonexistent.msgpack.zst"]);
    assert!(!ok && err.contains("/nonexistent.msgpack.zst"), "{err}");
}
