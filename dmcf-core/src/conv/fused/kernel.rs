//! The fused CConv / ASCC kernel on the host: per-edge interpolation taps computed on the fly,
//! accumulated into a block of im2col rows, one GEMM per block (or, for `Cin > Cout`, one GEMM
//! before a per-edge gather), and the two gradients. No tap arrays and no per-tap intermediate
//! are stored; memory per call is bounded by [`BLOCK_ELEMS`] plus the layer's inputs/outputs.
//!
//! For a stencil with N queries, M sources, K kernel cells and a kernel `W` `[K·Cin, Cout]`
//! (row `k·Cin + c`), with taps `(i, j, k, w)` of the stencil's edges:
//! - plain CConv: `out_i = Σ_taps w · W[k]ᵀ f_j`;
//! - ASCC (one point set): `out_i = Σ_taps w · W[k]ᵀ (f_i + f_j)` (docs/method.md §4: the pair term
//!   `(f_i + f_j)ᵀ G(d_ij)` with an antisymmetric `G`).
//!
//! Two layouts do the same GEMM flops ([`layout`]):
//! - *im2col* (`Cin ≤ Cout`): rows `A[i, k·Cin + c] = Σ w · f_j[c]` per block of queries, then
//!   `out_block = A_block · W`;
//! - *transposed* (`Cin > Cout`): `H = f · W'` with `W'` `[Cin, K·Cout]`, then
//!   `out_i = Σ w · H[j, k·Cout ..]`. `H` is `[M, K·Cout]`, so this layout is used only while
//!   that fits [`TRANSPOSED_MAX_ELEMS`].
//!
//! Gradients (for `g = ∂L/∂out` `[N, Cout]`):
//! - im2col: `∂W = Σ_blocks A_blockᵀ g_block` (rows rebuilt), `∂f_j += w · (g_i Wᵀ)[k·Cin ..]`
//!   scattered into one accumulator per thread (no atomics), summed at the end;
//! - transposed: `∂H[j, k·Cout ..] = Σ w · g_i` gathered per source over the reversed edge list
//!   ([`Stencil::reverse`]), then `∂f = ∂H · W'ᵀ` and `∂W' = fᵀ ∂H`.
//!
//! The forward takes im2col also where `Cin ≤ 2·Cout` when its product runs without packing
//! ([`forward_layout`]). Generic over `f32` / `f64` ([`Real`]); the forward im2col product for
//! `Cout` of 4, 8, 16 or 32 is the kernel's own (rows in registers, `gemm::matmul_rows`), every
//! other GEMM `matrixmultiply`'s.

use rayon::prelude::*;

pub use super::gemm::Real;
use super::gemm::{
    axpy, axpy_sum, give_scratch, has_row_product, matmul, matmul_rows, take_scratch, zeroed_scratch, Mat,
};
use crate::conv::layout::TapLayout;
use crate::conv::stencil::Stencil;

/// Elements of one im2col block (rows × K·Cin): 4 Mi (16 MiB of f32).
pub const BLOCK_ELEMS: usize = 1 << 22;
pub use crate::conv::layout::{ConvKind, TRANSPOSED_MAX_ELEMS};

/// Calls `$f::<T, C>(args)` with `C` the channel count `$c` for the common counts (loops over
/// channels unrolled at compile time), `C = 0` (count at run time) otherwise.
macro_rules! with_channels {
    ($c:expr, $f:ident::<$t:ty>($($arg:expr),*)) => {
        match $c {
            1 => $f::<$t, 1>($($arg),*),
            2 => $f::<$t, 2>($($arg),*),
            3 => $f::<$t, 3>($($arg),*),
            4 => $f::<$t, 4>($($arg),*),
            8 => $f::<$t, 8>($($arg),*),
            16 => $f::<$t, 16>($($arg),*),
            // The hierarchical networks' input stage: 3 × 8 channels.
            24 => $f::<$t, 24>($($arg),*),
            32 => $f::<$t, 32>($($arg),*),
            _ => $f::<$t, 0>($($arg),*),
        }
    };
}

/// Defines `$name` (portable) and `$avx2` (the same code compiled with AVX2: wider vectors for
/// the lane-parallel taps and the channel loops; Rust never contracts `a * b + c` into FMA, so
/// both give bit-identical results), each dispatching on the channel count to `$body`.
macro_rules! row_kernel {
    ($name:ident, $avx2:ident, ($($arg:ident: $ty:ty),*), $c:expr, $body:ident) => {
        #[inline(always)]
        fn $name<T: Real>($($arg: $ty),*) {
            with_channels!($c, $body::<T>($($arg),*))
        }

        #[cfg(target_arch = "x86_64")]
        #[target_feature(enable = "avx2")]
        unsafe fn $avx2<T: Real>($($arg: $ty),*) {
            $name::<T>($($arg),*)
        }
    };
}

/// Runs a row kernel, with AVX2 where the CPU has it (`$avx`: [`simd::has_avx2`]).
macro_rules! run_row {
    ($avx:expr, $name:ident, $avx2:ident($($arg:expr),*)) => {{
        #[cfg(target_arch = "x86_64")]
        if $avx {
            // SAFETY: the CPU has AVX2 (checked by `simd::has_avx2`).
            unsafe { $avx2($($arg),*) }
        } else {
            $name($($arg),*)
        }
        #[cfg(not(target_arch = "x86_64"))]
        {
            let _ = $avx;
            $name($($arg),*)
        }
    }};
}

/// The layout the fused kernel uses for `cin → cout` channels on `stencil`: transposed when
/// it moves fewer channels per tap (`cout < cin`) and its `[M, K·Cout]` intermediate fits.
pub fn layout(stencil: &Stencil, cin: usize, cout: usize) -> TapLayout {
    crate::conv::layout::fused_layout(stencil.num_sources, stencil.kernel_volume, cin, cout)
}

/// Elements of one forward im2col tile, filled and multiplied by one thread: 256 Ki (1 MiB of
/// f32, a core's L2 here), so that the fill, the GEMM's packing and its kernel find it in the
/// core's cache while the packing of the kernel `W`, repeated per tile, stays a small share.
pub const TILE_ELEMS: usize = 1 << 18;

/// Query rows per forward im2col tile for `kc = K·Cin` columns.
fn tile_rows(kc: usize) -> usize {
    (TILE_ELEMS / kc.max(1)).clamp(4, 1024)
}

/// Query rows per im2col block for `kc = K·Cin` columns.
fn block_rows(kc: usize, n: usize) -> usize {
    (BLOCK_ELEMS / kc.max(1)).clamp(16, n.max(16))
}

fn check(stencil: &Stencil, f_len: usize, w_len: usize, cin: usize, cout: usize, kind: ConvKind) {
    assert_eq!(f_len, stencil.num_sources * cin, "features: {f_len} values for {} × {cin}", stencil.num_sources);
    assert_eq!(
        w_len,
        stencil.kernel_volume * cin * cout,
        "kernel: {w_len} values for {} × {cin} × {cout}",
        stencil.kernel_volume
    );
    if kind == ConvKind::Ascc {
        assert_eq!(stencil.num_queries, stencil.num_sources, "an ASCC runs on one point set");
    }
}

/// Fills `a` `[rows, K·Cin]` with the im2col rows of queries `start..start + rows`.
fn fill_im2col<T: Real>(
    stencil: &Stencil,
    f: &[T],
    cin: usize,
    kind: ConvKind,
    start: usize,
    rows: usize,
    a: &mut Vec<T>,
) {
    let kc = stencil.kernel_volume * cin;
    a.clear();
    a.resize(rows * kc, T::default());
    let avx2 = simd::has_avx2();
    a.par_chunks_mut(kc)
        .enumerate()
        .with_min_len(8)
        .for_each(|(li, row)| run_row!(avx2, fill_row, fill_row_avx2(stencil, f, cin, kind, start + li, row)));
}

row_kernel!(fill_row, fill_row_avx2, (stencil: &Stencil, f: &[T], cin: usize, kind: ConvKind, i: usize, row: &mut [T]), cin, fill_row_c);

/// The im2col row of query `i`: `row[k·Cin + c] = Σ_taps w · f_j[c]` (ASCC: `f_i + f_j`), with
/// `C` channels (`C = 0`: `cin` at run time).
#[inline(always)]
fn fill_row_c<T: Real, const C: usize>(
    stencil: &Stencil,
    f: &[T],
    cin: usize,
    kind: ConvKind,
    i: usize,
    row: &mut [T],
) {
    let c = if C == 0 { cin } else { C };
    let nl = &*stencil.neighbors;
    // The query's own features (ASCC only: one point set, so row i of f exists).
    let own = stencil.query_offset + i;
    let fi = if kind == ConvKind::Ascc { &f[own * c..(own + 1) * c] } else { &f[..0] };
    for (e0, n, b) in stencil.tap_batches(i) {
        for l in 0..n {
            let j = nl.indices[e0 + l] as usize;
            let fj = &f[j * c..(j + 1) * c];
            for t in 0..b.corners {
                let w = b.weight[t][l];
                if w == 0.0 {
                    continue;
                }
                let dst = &mut row[b.cell[t][l] as usize * c..][..c];
                match kind {
                    ConvKind::Plain => axpy(dst, T::from_f32(w), fj),
                    ConvKind::Ascc => axpy_sum(dst, T::from_f32(w), fi, fj),
                }
            }
        }
    }
}

row_kernel!(gather_row, gather_row_avx2, (stencil: &Stencil, h: &[T], cout: usize, kind: ConvKind, i: usize, o: &mut [T]), cout, gather_row_c);

/// Transposed forward of query `i`: `o = Σ_taps w · H[j, k·Cout ..]` (ASCC: `+ H[i, k·Cout ..]`).
#[inline(always)]
fn gather_row_c<T: Real, const C: usize>(
    stencil: &Stencil,
    h: &[T],
    cout: usize,
    kind: ConvKind,
    i: usize,
    o: &mut [T],
) {
    let c = if C == 0 { cout } else { C };
    let kco = stencil.kernel_volume * c;
    let nl = &*stencil.neighbors;
    // The ASCC's own term (one point set, so row i of H exists).
    let hi = (kind == ConvKind::Ascc).then(|| &h[(stencil.query_offset + i) * kco..][..kco]);
    let o = &mut o[..c];
    for (e0, n, b) in stencil.tap_batches(i) {
        for l in 0..n {
            let hj = &h[nl.indices[e0 + l] as usize * kco..][..kco];
            for t in 0..b.corners {
                let w = b.weight[t][l];
                if w == 0.0 {
                    continue;
                }
                let at = b.cell[t][l] as usize * c;
                match hi {
                    None => axpy(o, T::from_f32(w), &hj[at..at + c]),
                    Some(hi) => axpy_sum(o, T::from_f32(w), &hi[at..at + c], &hj[at..at + c]),
                }
            }
        }
    }
}

row_kernel!(scatter_row, scatter_row_avx2, (stencil: &Stencil, da: &[T], cin: usize, kind: ConvKind, i: usize, df: &mut [T]), cin, scatter_row_c);

/// im2col feature gradient of query `i`'s row `da` `[K·Cin]`: `df_j += w · da[k·Cin ..]` (ASCC:
/// `df_i` too).
#[inline(always)]
fn scatter_row_c<T: Real, const C: usize>(
    stencil: &Stencil,
    da: &[T],
    cin: usize,
    kind: ConvKind,
    i: usize,
    df: &mut [T],
) {
    let c = if C == 0 { cin } else { C };
    let nl = &*stencil.neighbors;
    for (e0, n, b) in stencil.tap_batches(i) {
        for l in 0..n {
            let j = nl.indices[e0 + l] as usize;
            for t in 0..b.corners {
                let w = b.weight[t][l];
                if w == 0.0 {
                    continue;
                }
                let src = &da[b.cell[t][l] as usize * c..][..c];
                let w = T::from_f32(w);
                axpy(&mut df[j * c..(j + 1) * c], w, src);
                if kind == ConvKind::Ascc {
                    axpy(&mut df[i * c..(i + 1) * c], w, src);
                }
            }
        }
    }
}

row_kernel!(grad_h_row, grad_h_row_avx2, (stencil: &Stencil, g: &[T], cout: usize, kind: ConvKind, j: usize, dhj: &mut [T]), cout, grad_h_row_c);

/// Row `j` of `∂H`: `Σ w · g_i` over the edges `(i, j)` (ASCC: also over `j`'s own edges, with
/// `g_j`).
#[inline(always)]
fn grad_h_row_c<T: Real, const C: usize>(
    stencil: &Stencil,
    g: &[T],
    cout: usize,
    kind: ConvKind,
    j: usize,
    dhj: &mut [T],
) {
    let c = if C == 0 { cout } else { C };
    stencil.for_each_tap_into(j, |i, cell, w| {
        axpy(&mut dhj[cell as usize * c..][..c], T::from_f32(w), &g[i * c..(i + 1) * c]);
    });
    if kind == ConvKind::Ascc {
        let gj = &g[j * c..(j + 1) * c];
        for (_, n, b) in stencil.tap_batches(j) {
            for l in 0..n {
                for t in 0..b.corners {
                    let w = b.weight[t][l];
                    if w != 0.0 {
                        axpy(&mut dhj[b.cell[t][l] as usize * c..][..c], T::from_f32(w), gj);
                    }
                }
            }
        }
    }
}

mod simd {
    /// Whether the CPU has AVX2 (cached by std after the first call).
    #[inline]
    pub fn has_avx2() -> bool {
        #[cfg(target_arch = "x86_64")]
        return std::is_x86_feature_detected!("avx2");
        #[cfg(not(target_arch = "x86_64"))]
        false
    }
}

/// `W` `[K·Cin, Cout]` ↔ `W'` `[Cin, K·Cout]` (`W'[c, k·Cout + o] = W[k·Cin + c, o]`).
fn to_transposed_kernel<T: Real>(w: &[T], kv: usize, cin: usize, cout: usize) -> Vec<T> {
    let mut out = vec![T::default(); w.len()];
    for k in 0..kv {
        for c in 0..cin {
            out[c * kv * cout + k * cout..][..cout].copy_from_slice(&w[(k * cin + c) * cout..][..cout]);
        }
    }
    out
}

fn from_transposed_kernel<T: Real>(wt: &[T], kv: usize, cin: usize, cout: usize) -> Vec<T> {
    let mut out = vec![T::default(); wt.len()];
    for k in 0..kv {
        for c in 0..cin {
            out[(k * cin + c) * cout..][..cout].copy_from_slice(&wt[c * kv * cout + k * cout..][..cout]);
        }
    }
    out
}

/// The layout of the forward pass: [`layout`], but im2col where `Cin ≤ 2·Cout` and its product
/// runs without packing (`gemm::matmul_rows`: then its forward was as fast as the transposed
/// one or faster, docs/performance.md, *Row products*). The gradients keep [`layout`].
pub fn forward_layout(stencil: &Stencil, cin: usize, cout: usize) -> TapLayout {
    match layout(stencil, cin, cout) {
        TapLayout::Transposed if cin <= 2 * cout && has_row_product(cout) => TapLayout::Im2col,
        l => l,
    }
}

/// The layer: `f` `[M, Cin]`, `w` `[K·Cin, Cout]` → `[N, Cout]` (row-major).
pub fn forward<T: Real>(stencil: &Stencil, f: &[T], w: &[T], cin: usize, cout: usize, kind: ConvKind) -> Vec<T> {
    forward_in(forward_layout(stencil, cin, cout), stencil, f, w, cin, cout, kind)
}

/// [`forward`] in the given layout (both give the same result up to float rounding; the
/// layouts' benchmark, `examples/layout_ab.rs`, compares their times).
pub fn forward_in<T: Real>(
    layout: TapLayout,
    stencil: &Stencil,
    f: &[T],
    w: &[T],
    cin: usize,
    cout: usize,
    kind: ConvKind,
) -> Vec<T> {
    check(stencil, f.len(), w.len(), cin, cout, kind);
    let (n, m, kv) = (stencil.num_queries, stencil.num_sources, stencil.kernel_volume);
    let mut out = vec![T::default(); n * cout];
    if n == 0 || !stencil.has_edges() {
        return out;
    }
    match layout {
        TapLayout::Im2col => {
            let kc = kv * cin;
            let tile = tile_rows(kc);
            let avx2 = simd::has_avx2();
            stencil.for_each_part(|part| {
                let (off, np) = (part.query_offset, part.num_queries);
                let rows_out = &mut out[off * cout..(off + np) * cout];
                // Each tile of rows is filled and multiplied by one thread, in its cache.
                rows_out.par_chunks_mut(tile * cout).enumerate().for_each(|(b, ob)| {
                    let (start, r) = (b * tile, ob.len() / cout);
                    let mut a = take_scratch();
                    a.clear();
                    a.resize(r * kc, T::default());
                    for (li, row) in a.chunks_exact_mut(kc).enumerate() {
                        run_row!(avx2, fill_row, fill_row_avx2(part, f, cin, kind, start + li, row));
                    }
                    matmul_rows(&a, r, kc, w, cout, ob);
                    give_scratch(a);
                });
            });
        }
        TapLayout::Transposed => {
            let kco = kv * cout;
            let wt = to_transposed_kernel(w, kv, cin, cout);
            let mut h = zeroed_scratch(m * kco);
            matmul(Mat::new(f, m, cin), Mat::new(&wt, cin, kco), &mut h, false);
            let avx2 = simd::has_avx2();
            stencil.for_each_part(|part| {
                let rows_out = &mut out[part.query_offset * cout..(part.query_offset + part.num_queries) * cout];
                rows_out
                    .par_chunks_mut(cout)
                    .enumerate()
                    .with_min_len(64)
                    .for_each(|(i, o)| run_row!(avx2, gather_row, gather_row_avx2(part, &h, cout, kind, i, o)));
            });
            give_scratch(h);
        }
    }
    out
}

/// `∂L/∂f` `[M, Cin]` from `g = ∂L/∂out` `[N, Cout]` (the kernel `w` `[K·Cin, Cout]` fixed).
pub fn grad_features<T: Real>(stencil: &Stencil, w: &[T], g: &[T], cin: usize, cout: usize, kind: ConvKind) -> Vec<T> {
    grad_features_in(layout(stencil, cin, cout), stencil, w, g, cin, cout, kind)
}

/// [`grad_features`] in the given layout.
pub fn grad_features_in<T: Real>(
    layout: TapLayout,
    stencil: &Stencil,
    w: &[T],
    g: &[T],
    cin: usize,
    cout: usize,
    kind: ConvKind,
) -> Vec<T> {
    let (n, m, kv) = (stencil.num_queries, stencil.num_sources, stencil.kernel_volume);
    check(stencil, m * cin, w.len(), cin, cout, kind);
    assert_eq!(g.len(), n * cout, "gradient: {} values for {n} × {cout}", g.len());
    let mut df = vec![T::default(); m * cin];
    assert!(!stencil.is_chunked(), "gradients need every edge at once: a chunked stencil is inference-only");
    if n == 0 || m == 0 || !stencil.has_edges() {
        return df;
    }
    match layout {
        TapLayout::Im2col => {
            let kc = kv * cin;
            let rows = block_rows(kc, n);
            let parts = rayon::current_num_threads().clamp(1, n);
            // One accumulator per part; part 0 is the result.
            let mut acc: Vec<Vec<T>> = (0..parts).map(|_| vec![T::default(); m * cin]).collect();
            let mut da = take_scratch();
            for start in (0..n).step_by(rows) {
                let r = rows.min(n - start);
                da.clear();
                da.resize(r * kc, T::default());
                // dA = g · Wᵀ: [r, Cout] · [Cout, K·Cin].
                matmul(Mat::new(&g[start * cout..], r, cout), Mat::new(w, kc, cout).t(), &mut da, false);
                let per = r.div_ceil(parts);
                let avx2 = simd::has_avx2();
                acc.par_iter_mut().enumerate().for_each(|(p, df)| {
                    for li in p * per..((p + 1) * per).min(r) {
                        let row = &da[li * kc..(li + 1) * kc];
                        run_row!(avx2, scatter_row, scatter_row_avx2(stencil, row, cin, kind, start + li, df));
                    }
                });
            }
            let (first, rest) = acc.split_first_mut().expect("at least one part");
            first.par_chunks_mut(4096).enumerate().for_each(|(b, chunk)| {
                for other in rest.iter() {
                    for (d, &s) in chunk.iter_mut().zip(&other[b * 4096..]) {
                        *d += s;
                    }
                }
            });
            df = std::mem::take(first);
            give_scratch(da);
        }
        TapLayout::Transposed => {
            let dh = grad_h(stencil, g, cout, kind);
            let kco = kv * cout;
            let wt = to_transposed_kernel(w, kv, cin, cout);
            // ∂f = ∂H · W'ᵀ: [M, K·Cout] · [K·Cout, Cin].
            matmul(Mat::new(&dh, m, kco), Mat::new(&wt, cin, kco).t(), &mut df, false);
            give_scratch(dh);
        }
    }
    df
}

/// `∂L/∂W` `[K·Cin, Cout]` from `g = ∂L/∂out` `[N, Cout]` (the features `f` `[M, Cin]` fixed).
pub fn grad_kernel<T: Real>(stencil: &Stencil, f: &[T], g: &[T], cin: usize, cout: usize, kind: ConvKind) -> Vec<T> {
    grad_kernel_in(layout(stencil, cin, cout), stencil, f, g, cin, cout, kind)
}

/// [`grad_kernel`] in the given layout.
pub fn grad_kernel_in<T: Real>(
    layout: TapLayout,
    stencil: &Stencil,
    f: &[T],
    g: &[T],
    cin: usize,
    cout: usize,
    kind: ConvKind,
) -> Vec<T> {
    let (n, m, kv) = (stencil.num_queries, stencil.num_sources, stencil.kernel_volume);
    check(stencil, f.len(), kv * cin * cout, cin, cout, kind);
    assert_eq!(g.len(), n * cout, "gradient: {} values for {n} × {cout}", g.len());
    let mut dw = vec![T::default(); kv * cin * cout];
    assert!(!stencil.is_chunked(), "gradients need every edge at once: a chunked stencil is inference-only");
    if n == 0 || m == 0 || !stencil.has_edges() {
        return dw;
    }
    match layout {
        TapLayout::Im2col => {
            let kc = kv * cin;
            let rows = block_rows(kc, n);
            let mut a = take_scratch();
            for start in (0..n).step_by(rows) {
                let r = rows.min(n - start);
                fill_im2col(stencil, f, cin, kind, start, r, &mut a);
                // ∂W += Aᵀ g: [K·Cin, r] · [r, Cout].
                matmul(Mat::new(&a, r, kc).t(), Mat::new(&g[start * cout..], r, cout), &mut dw, true);
            }
            give_scratch(a);
        }
        TapLayout::Transposed => {
            let dh = grad_h(stencil, g, cout, kind);
            let kco = kv * cout;
            let mut dwt = vec![T::default(); cin * kco];
            // ∂W' = fᵀ ∂H: [Cin, M] · [M, K·Cout].
            matmul(Mat::new(f, m, cin).t(), Mat::new(&dh, m, kco), &mut dwt, false);
            give_scratch(dh);
            dw = from_transposed_kernel(&dwt, kv, cin, cout);
        }
    }
    dw
}

/// `∂L/∂H` `[M, K·Cout]` of the transposed layout, gathered per source row.
fn grad_h<T: Real>(stencil: &Stencil, g: &[T], cout: usize, kind: ConvKind) -> Vec<T> {
    let (m, kv) = (stencil.num_sources, stencil.kernel_volume);
    let kco = kv * cout;
    stencil.reverse();
    let mut dh = zeroed_scratch(m * kco);
    let avx2 = simd::has_avx2();
    dh.par_chunks_mut(kco)
        .enumerate()
        .with_min_len(16)
        .for_each(|(j, dhj)| run_row!(avx2, grad_h_row, grad_h_row_avx2(stencil, g, cout, kind, j, dhj)));
    dh
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::filter::{CoordinateMapping, FilterGeometry, Interpolation, Window};
    use crate::neighbors::fixed_radius_search;
    use crate::testing::{rng, side_for, uniform};
    use rand::Rng;

    fn geometry(k: [usize; 3], r: f32) -> FilterGeometry {
        FilterGeometry::of_ball(
            k,
            r,
            CoordinateMapping::BallToCubeVolumePreserving,
            Interpolation::Linear,
            true,
            [0.0; 3],
        )
    }

    /// The layer as a direct loop over the materialised taps, in f64.
    fn direct(st: &Stencil, f: &[f64], w: &[f64], cin: usize, cout: usize, kind: ConvKind) -> Vec<f64> {
        let t = st.tap_list();
        let mut out = vec![0.0; st.num_queries * cout];
        for x in 0..t.weight.len() {
            let (i, j, k, wt) = (t.query[x] as usize, t.source[x] as usize, t.cell[x] as usize, t.weight[x] as f64);
            for o in 0..cout {
                for c in 0..cin {
                    let fin = match kind {
                        ConvKind::Plain => f[j * cin + c],
                        ConvKind::Ascc => f[i * cin + c] + f[j * cin + c],
                    };
                    out[i * cout + o] += wt * w[(k * cin + c) * cout + o] * fin;
                }
            }
        }
        out
    }

    fn max_rel(a: &[f64], b: &[f64]) -> f64 {
        let scale = b.iter().fold(1e-30f64, |m, v| m.max(v.abs()));
        a.iter().zip(b).fold(0.0f64, |m, (x, y)| m.max((x - y).abs())) / scale
    }

    /// Forward equals the direct tap sum, and both gradients satisfy the adjoint identity
    /// `<g, L(f, W)> = <∂f, f> = <∂W, W>` (the layer is bilinear), for both layouts, both kinds,
    /// several block sizes' worth of queries, in 1D/2D/3D.
    #[test]
    fn fused_kernel_is_the_tap_sum_and_its_gradients_are_adjoints() {
        let mut r = rng(21);
        for dims in 1..=3 {
            let k = match dims {
                1 => [1, 8, 1],
                2 => [1, 8, 8],
                _ => [4, 4, 4],
            };
            // 4 → 8 and 16 → 8: widths the row product unrolls (the second one's forward takes
            // im2col, its gradients the transposed layout).
            for &(cin, cout) in &[(3usize, 5usize), (6, 2), (4, 8), (16, 8)] {
                for kind in [ConvKind::Plain, ConvKind::Ascc] {
                    let n = 300;
                    let rad = 0.1;
                    let pts = uniform(&mut r, n, dims, side_for(n, dims, rad, 14.0));
                    // More queries than sources: rows of `f` are not rows of the output.
                    let queries = uniform(&mut r, 400, dims, side_for(n, dims, rad, 14.0));
                    let st = match kind {
                        ConvKind::Plain => Stencil::new(
                            fixed_radius_search(&pts, &queries, rad, false).unwrap(),
                            &geometry(k, rad),
                            Window::Poly6,
                        ),
                        ConvKind::Ascc => Stencil::new_mirrored(
                            fixed_radius_search(&pts, &pts, rad, true).unwrap(),
                            &geometry(k, rad),
                            Window::Peak,
                        ),
                    };
                    let kv = st.kernel_volume;
                    let f: Vec<f64> = (0..n * cin).map(|_| r.gen_range(-1.0..1.0)).collect();
                    let w: Vec<f64> = (0..kv * cin * cout).map(|_| r.gen_range(-1.0..1.0)).collect();
                    let g: Vec<f64> = (0..st.num_queries * cout).map(|_| r.gen_range(-1.0..1.0)).collect();
                    let out = forward(&st, &f, &w, cin, cout, kind);
                    let want = direct(&st, &f, &w, cin, cout, kind);
                    let err = max_rel(&out, &want);
                    assert!(
                        err < 1e-12,
                        "{dims}D {cin}->{cout} {kind:?} {:?}: forward {err:e}",
                        layout(&st, cin, cout)
                    );
                    let gl: f64 = g.iter().zip(&out).map(|(a, b)| a * b).sum();
                    let df = grad_features(&st, &w, &g, cin, cout, kind);
                    let dw = grad_kernel(&st, &f, &g, cin, cout, kind);
                    // Bilinear: out(f, W) is linear in f for fixed W, and in W for fixed f.
                    let via_f: f64 = df.iter().zip(&f).map(|(a, b)| a * b).sum();
                    let via_w: f64 = dw.iter().zip(&w).map(|(a, b)| a * b).sum();
                    for (name, v) in [("features", via_f), ("kernel", via_w)] {
                        assert!(
                            (v - gl).abs() < 1e-10 * gl.abs().max(1.0),
                            "{dims}D {cin}->{cout} {kind:?}: {name} {v} vs {gl}"
                        );
                    }
                    // And f32 agrees with f64 to float round-off.
                    let f32v = |v: &[f64]| v.iter().map(|&x| x as f32).collect::<Vec<f32>>();
                    let out32 = forward(&st, &f32v(&f), &f32v(&w), cin, cout, kind);
                    let out32: Vec<f64> = out32.iter().map(|&x| x as f64).collect();
                    assert!(max_rel(&out32, &want) < 1e-5, "{dims}D {kind:?}: f32 forward");
                }
            }
        }
    }

    /// A chunked stencil (edges searched 97 queries at a time) gives the full stencil's output
    /// and window sums, for both kinds and both layouts.
    #[test]
    fn chunked_stencil_gives_the_full_result() {
        use crate::conv::stencil::Chunks;
        use crate::neighbors::{flat_axes, NeighborSearch};
        use std::sync::Arc;
        let mut r = rng(23);
        let rad = 0.1;
        let data = Arc::new(uniform(&mut r, 600, 3, side_for(600, 3, rad, 20.0)));
        let other = Arc::new(uniform(&mut r, 700, 3, side_for(600, 3, rad, 20.0)));
        for kind in [ConvKind::Plain, ConvKind::Ascc] {
            let (queries, ignore, mirrored, window) = match kind {
                ConvKind::Plain => (other.clone(), false, false, Window::Poly6),
                ConvKind::Ascc => (data.clone(), true, true, Window::Peak),
            };
            let geom = geometry([4, 4, 4], rad);
            let nl = fixed_radius_search(&data, &queries, rad, ignore).unwrap();
            let full =
                if mirrored { Stencil::new_mirrored(nl, &geom, window) } else { Stencil::new(nl, &geom, window) };
            let search = Arc::new(NeighborSearch::with_flat_axes(&data, flat_axes(&data, &queries)).unwrap());
            let chunks = Chunks {
                search,
                data: data.clone(),
                queries: queries.clone(),
                radius: rad,
                ignore_query_point: ignore,
                rows: 97,
            };
            let chunked = Stencil::chunked(chunks, &geom, window, mirrored);
            assert!(chunked.is_chunked() && chunked.num_edges() == 0);
            assert_eq!(chunked.importance_sum(), full.importance_sum());
            for &(cin, cout) in &[(3usize, 5usize), (6, 2)] {
                let f: Vec<f64> = (0..600 * cin).map(|_| r.gen_range(-1.0..1.0)).collect();
                let w: Vec<f64> = (0..64 * cin * cout).map(|_| r.gen_range(-1.0..1.0)).collect();
                let a = forward(&chunked, &f, &w, cin, cout, kind);
                let b = forward(&full, &f, &w, cin, cout, kind);
                let err = max_rel(&a, &b);
                assert!(err < 1e-12, "{kind:?} {cin}->{cout}: chunked differs by {err:e}");
            }
        }
    }

    /// The forward takes im2col for `Cin ≤ 2·Cout` where the row product runs, while the
    /// gradients keep the transposed layout; with `Cin > 2·Cout` both stay transposed.
    #[test]
    fn forward_takes_im2col_where_the_row_product_runs() {
        let mut r = rng(24);
        let pts = uniform(&mut r, 300, 2, side_for(300, 2, 0.1, 14.0));
        let st = Stencil::new(
            fixed_radius_search(&pts, &pts, 0.1, false).unwrap(),
            &geometry([1, 8, 8], 0.1),
            Window::Poly6,
        );
        assert_eq!(layout(&st, 16, 8), TapLayout::Transposed);
        let want = if has_row_product(8) { TapLayout::Im2col } else { TapLayout::Transposed };
        assert_eq!(forward_layout(&st, 16, 8), want);
        assert_eq!(forward_layout(&st, 24, 8), TapLayout::Transposed, "Cin > 2·Cout");
        assert_eq!(forward_layout(&st, 12, 5), TapLayout::Transposed, "a width the row product does not unroll");
    }

    /// An ASCC through the fused kernel sums to zero over the point set, for both layouts.
    #[test]
    fn fused_ascc_conserves_the_sum() {
        let mut r = rng(22);
        let n = 500;
        let pts = uniform(&mut r, n, 3, side_for(n, 3, 0.1, 20.0));
        let st = Stencil::new_mirrored(
            fixed_radius_search(&pts, &pts, 0.1, true).unwrap(),
            &geometry([6, 6, 6], 0.1),
            Window::Peak,
        );
        for &(cin, cout) in &[(2usize, 3usize), (8, 3)] {
            let f: Vec<f32> = (0..n * cin).map(|_| r.gen_range(-1.0..1.0)).collect();
            // Antisymmetric G from a random half: G[K−1−k] = −G[k].
            let kv = 216;
            let mut w = vec![0.0f32; kv * cin * cout];
            for k in 0..kv / 2 {
                for x in 0..cin * cout {
                    let v: f32 = r.gen_range(-1.0..1.0);
                    w[k * cin * cout + x] = v;
                    w[(kv - 1 - k) * cin * cout + x] = -v;
                }
            }
            let out = forward(&st, &f, &w, cin, cout, ConvKind::Ascc);
            let scale = out.iter().fold(0.0f32, |m, v| m.max(v.abs()));
            for o in 0..cout {
                let s: f64 = (0..n).map(|i| out[i * cout + o] as f64).sum();
                assert!(
                    s.abs() < 1e-4 * scale as f64 * (n as f64).sqrt(),
                    "{cin}->{cout} channel {o}: sum {s} (max {scale})"
                );
            }
        }
    }
}
