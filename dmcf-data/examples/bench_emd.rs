//! Exact EMD timing on the committed POT fixture sets (POT's own times are in its JSON).
//!
//! ```text
//! cargo run --release -p dmcf-data --example bench_emd
//! ```
#[path = "../tests/support/emd_fixture.rs"]
mod emd_fixture;

use std::time::Instant;

fn main() {
    for c in emd_fixture::emd_cases() {
        let t = Instant::now();
        let e = dmcf_data::emd::emd_squared(&c.x, &c.y);
        let ours = t.elapsed().as_secs_f64();
        let rel = (e - c.pot_emd2).abs() / c.pot_emd2;
        println!(
            "{}: emd {e:.6e} (POT {:.6e}, rel {rel:.1e}), ours {ours:.3} s, POT {:.3} s, ratio {:.2}",
            c.name,
            c.pot_emd2,
            c.pot_seconds,
            ours / c.pot_seconds
        );
    }
}
