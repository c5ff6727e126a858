//! The committed POT EMD fixture (`tests/fixtures/emd`), shared by the EMD test and benchmark.

use std::path::{Path, PathBuf};

/// One fixture case: two point sets and POT's value and time.
pub struct EmdCase {
    pub name: String,
    pub x: Vec<[f32; 3]>,
    pub y: Vec<[f32; 3]>,
    pub pot_emd2: f64,
    pub pot_seconds: f64,
}

fn dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../tests/fixtures/emd")
}

/// Every case of the fixture.
pub fn emd_cases() -> Vec<EmdCase> {
    let bytes = std::fs::read(dir().join("emd_pot.safetensors")).unwrap();
    let st = safetensors::SafeTensors::deserialize(&bytes).unwrap();
    let meta: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir().join("emd_pot.json")).unwrap()).unwrap();
    let points = |name: &str| -> Vec<[f32; 3]> {
        st.tensor(name)
            .unwrap()
            .data()
            .chunks_exact(12)
            .map(|c| {
                let f = |k: usize| f32::from_le_bytes(c[4 * k..4 * k + 4].try_into().unwrap());
                [f(0), f(1), f(2)]
            })
            .collect()
    };
    meta["cases"]
        .as_array()
        .unwrap()
        .iter()
        .map(|case| {
            let name = case["name"].as_str().unwrap().to_string();
            EmdCase {
                x: points(&format!("{name}_x")),
                y: points(&format!("{name}_y")),
                pot_emd2: case["emd2"].as_f64().unwrap(),
                pot_seconds: case["pot_seconds"].as_f64().unwrap(),
                name,
            }
        })
        .collect()
}
