//! The arithmetic of a network step — edges visited and multiply-adds — so that the layers'
//! time can be read as a rate against what the machine's GEMM reaches (the floor no kernel
//! beats).

use crate::ascc::AsccConfig;
use crate::cconv::CConvConfig;
use crate::conv::DeviceStencil;

/// Work of the convolutions of one step (denses, activations and the search not counted).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Work {
    /// Edges the convolutions visit (a list shared by two convolutions counts twice; a chunked
    /// stencil's edges, which exist one chunk at a time, are not counted).
    pub edges: u64,
    /// GEMM multiply-adds, Σ rows · K · Cin · Cout (K = kernel cells).
    pub gemm_macs: u64,
    /// Per-edge multiply-adds of the interpolation, Σ E · 2^D · min(Cin, Cout) (2^D corners:
    /// 8 in 3D), and for the ASCC also E · 2^D for its kernel sum.
    pub edge_macs: u64,
}

/// Cells of a kernel and the interpolation corners per tap (2 per axis longer than 1).
fn cells_and_corners(kernel: [usize; 3]) -> (u64, u64) {
    let cells = kernel.iter().product::<usize>() as u64;
    let corners = kernel.iter().map(|&k| k.min(2) as u64).product();
    (cells, corners)
}

impl Work {
    /// A CConv of `cfg` over `stencil` with `rows` output rows.
    pub fn cconv(&mut self, cfg: &CConvConfig, stencil: &DeviceStencil, rows: usize) {
        let (cells, corners) = cells_and_corners(cfg.kernel_size);
        let (cin, cout) = (cfg.in_channels as u64, cfg.out_channels as u64);
        let e = stencil.num_edges() as u64;
        self.edges += e;
        self.gemm_macs += rows as u64 * cells * cin * cout;
        self.edge_macs += e * corners * cin.min(cout);
    }

    /// An ASCC of `cfg` over `stencil` with `rows` output rows: `Σ_j a f_jᵀG` (a CConv) and
    /// `f_iᵀ Σ_j a G` (the kernel summed per query, then a second GEMM) on one list.
    pub fn ascc(&mut self, cfg: &AsccConfig, stencil: &DeviceStencil, rows: usize) {
        let (cells, corners) = cells_and_corners(cfg.kernel_size);
        let (cin, cout) = (cfg.in_channels as u64, cfg.out_channels as u64);
        let e = stencil.num_edges() as u64;
        self.edges += e;
        self.gemm_macs += 2 * rows as u64 * cells * cin * cout;
        self.edge_macs += e * corners * (cin.min(cout) + 1);
    }

    /// All multiply-adds.
    pub fn macs(&self) -> u64 {
        self.gemm_macs + self.edge_macs
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn corners_follow_the_active_axes() {
        assert_eq!(cells_and_corners([4, 4, 4]), (64, 8));
        assert_eq!(cells_and_corners([1, 8, 8]), (64, 4));
        assert_eq!(cells_and_corners([1, 8, 1]), (8, 2));
    }
}
