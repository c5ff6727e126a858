//! What a convolution computes per tap and how its taps move channels: the small vocabulary
//! that the host stencil, the fused kernel and the generic path share. It depends on nothing
//! else in the crate, so every part of `conv` can use it without importing each other.

/// Largest `[M, K·Cout]` intermediate the fused kernel's transposed layout may allocate
/// (1 GiB of f32).
pub const TRANSPOSED_MAX_ELEMS: usize = 1 << 28;

/// What the kernel computes per tap.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum ConvKind {
    /// `w · W[k]ᵀ f_j`.
    Plain,
    /// `w · W[k]ᵀ (f_i + f_j)` (the ASCC pair term; the stencil's points are one set).
    Ascc,
}

/// How the taps move channels.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TapLayout {
    /// `[M, C] → [N·K, C]`: `A[i·K + k] += w · f[j]`.
    Im2col,
    /// `[M·K, C] → [N, C]`: `out[i] += w · H[j·K + k]`.
    Transposed,
}

/// The cheaper layout for `cin → cout` channels: the per-tap work scales with the channels of
/// the tensor the taps move (`cin` for im2col, `cout` for transposed).
pub fn layout_for(cin: usize, cout: usize) -> TapLayout {
    if cin <= cout {
        TapLayout::Im2col
    } else {
        TapLayout::Transposed
    }
}

/// Largest `[M, K·Cout]` intermediate whose scattered reads the transposed layout takes at the
/// cost of cached ones (16 MiB of f32, half a server core complex's last-level cache).
pub const TRANSPOSED_CACHED_ELEMS: usize = 1 << 22;

/// The layout the fused kernel uses for `cin → cout` channels over `num_sources` data points and
/// `kernel_volume` cells: transposed when it moves fewer channels per tap (`cout < cin`) and its
/// `[M, K·Cout]` intermediate fits [`TRANSPOSED_MAX_ELEMS`] — and, where that intermediate
/// outgrows the cache ([`TRANSPOSED_CACHED_ELEMS`]), only for `cin ≥ 4·cout`: each tap then
/// reads its `cout` values from memory, which costs more than im2col's `cin` multiply-adds into
/// a cached row until `cin` is several times `cout` (docs/performance.md, *The two layouts*).
pub fn fused_layout(num_sources: usize, kernel_volume: usize, cin: usize, cout: usize) -> TapLayout {
    let h = num_sources * kernel_volume * cout;
    if cin > cout && h <= TRANSPOSED_MAX_ELEMS && (h <= TRANSPOSED_CACHED_ELEMS || cin >= 4 * cout) {
        TapLayout::Transposed
    } else {
        TapLayout::Im2col
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_layout_moves_the_fewer_channels() {
        assert_eq!(layout_for(4, 32), TapLayout::Im2col);
        assert_eq!(layout_for(32, 32), TapLayout::Im2col);
        assert_eq!(layout_for(32, 3), TapLayout::Transposed);
        assert_eq!(fused_layout(1000, 216, 32, 3), TapLayout::Transposed);
        assert_eq!(fused_layout(1 << 20, 1 << 10, 32, 3), TapLayout::Im2col, "an intermediate over the bound");
        assert_eq!(fused_layout(10, 8, 3, 32), TapLayout::Im2col);
        // Beyond the cache only where cin ≥ 4·cout.
        assert_eq!(fused_layout(30_000, 64, 24, 4), TapLayout::Transposed);
        assert_eq!(fused_layout(30_000, 64, 24, 8), TapLayout::Im2col);
        assert_eq!(fused_layout(30_000, 64, 16, 8), TapLayout::Im2col);
        assert_eq!(fused_layout(3_000, 64, 16, 8), TapLayout::Transposed, "an intermediate in the cache");
    }
}
