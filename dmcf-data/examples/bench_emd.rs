//! Exact EMD timing on the committed POT fixture sets (POT's own times are in its JSON).
//!
//! ```text
//! cargo run --release -p dmcf-data --example bench_emd
//! ```
use std::time::Instant;

fn main() {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../tests/fixtures/emd");
    let bytes = std::fs::read(dir.join("emd_pot.safetensors")).unwrap();
    let st = safetensors::SafeTensors::deserialize(&bytes).unwrap();
    let meta: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("emd_pot.json")).unwrap()).unwrap();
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
    for case in meta["cases"].as_array().unwrap() {
        let name = case["name"].as_str().unwrap();
        let (x, y) = (points(&format!("{name}_x")), points(&format!("{name}_y")));
        let t = Instant::now();
        let e = dmcf_data::emd::emd_squared(&x, &y);
        let ours = t.elapsed().as_secs_f64();
        let pot = case["pot_seconds"].as_f64().unwrap();
        println!("{name}: emd {e:.6e}, ours {ours:.3} s, POT {pot:.3} s, ratio {:.2}", ours / pot);
    }
}
