//! Our exact EMD equals POT's `ot.emd2` (network simplex) to 1e-6 relative on the committed
//! random sets (N = 100, 1000, 5000; 2D and 3D).

use std::path::Path;
use std::time::Instant;

use dmcf_data::emd::emd_squared;
use safetensors::SafeTensors;

#[test]
fn equals_pot_emd2() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../tests/fixtures/emd");
    let bytes = std::fs::read(dir.join("emd_pot.safetensors")).unwrap();
    let st = SafeTensors::deserialize(&bytes).unwrap();
    let meta: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("emd_pot.json")).unwrap()).unwrap();
    let points = |name: &str| -> Vec<[f32; 3]> {
        let t = st.tensor(name).unwrap();
        t.data()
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
        let ours = emd_squared(&x, &y);
        let secs = t.elapsed().as_secs_f64();
        let pot = case["emd2"].as_f64().unwrap();
        let rel = (ours - pot).abs() / pot;
        eprintln!(
            "{name}: ours {ours:.12e} ({secs:.3} s), POT {pot:.12e} ({:.3} s), rel {rel:.1e}",
            case["pot_seconds"].as_f64().unwrap()
        );
        assert!(rel <= 1e-6, "{name}: ours {ours} vs POT {pot} (rel {rel:e})");
    }
}
