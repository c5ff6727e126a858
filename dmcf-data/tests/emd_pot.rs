//! Our exact EMD equals POT's `ot.emd2` (network simplex) to 1e-6 relative on the committed
//! random sets (N = 100, 1000, 5000; 2D and 3D).

#[path = "support/emd_fixture.rs"]
mod emd_fixture;

use std::time::Instant;

use dmcf_data::emd::emd_squared;

#[test]
fn equals_pot_emd2() {
    for c in emd_fixture::emd_cases() {
        let t = Instant::now();
        let ours = emd_squared(&c.x, &c.y);
        let secs = t.elapsed().as_secs_f64();
        let rel = (ours - c.pot_emd2).abs() / c.pot_emd2;
        eprintln!(
            "{}: ours {ours:.12e} ({secs:.3} s), POT {:.12e} ({:.3} s), rel {rel:.1e}",
            c.name, c.pot_emd2, c.pot_seconds
        );
        assert!(rel <= 1e-6, "{}: ours {ours} vs POT {} (rel {rel:e})", c.name, c.pot_emd2);
    }
}
