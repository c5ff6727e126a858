//! The fused CConv / ASCC as CubeCL kernels: one thread per output element, each summing its
//! own taps in a fixed order (no atomics, so a run is deterministic on every device).
//!
//! Inputs are row-major and contiguous: features `f` `[M, Cin]`, kernel `W` `[K·Cin, Cout]`
//! (row `k·Cin + c`), output gradient `g` `[N, Cout]`, and the taps of
//! [`TapOrders`](crate::conv::tap_orders::TapOrders) (`I`: the device's integer type). With
//! `ascc`, a tap `(i, j, k, w)` carries `f_i + f_j` instead of `f_j` (one point set; `qoff` is
//! the first query's row, non-zero for one chunk of a chunked stencil).

use cubecl::prelude::*;

/// Part `p` of the range `start..end` cut into pieces of `len`: `(a, b)`, empty past the end.
#[cube]
fn part_range(start: usize, end: usize, p: usize, len: usize) -> (usize, usize) {
    let mut a = start + p * len;
    if a > end {
        a = end;
    }
    let mut b = a + len;
    if b > end {
        b = end;
    }
    (a, b)
}

/// `out[i, o] = Σ_{taps t of i} w_t · Σ_c f̃_t[c] · W[k_t·Cin + c, o]`, in parts: thread
/// `p·N·Cout + i·Cout + o` sums taps `p·len .. (p + 1)·len` of query `i` into `output`
/// `[parts, N·Cout]` (summed over parts afterwards), so that no thread runs a long loop.
#[cube(launch)]
#[allow(clippy::too_many_arguments)]
pub fn forward_kernel<F: Float, I: Int>(
    query_offsets: &Tensor<I>,
    source: &Tensor<I>,
    cell: &Tensor<I>,
    weight: &Tensor<F>,
    features: &Tensor<F>,
    kernel: &Tensor<F>,
    output: &mut Tensor<F>,
    cin: usize,
    cout: usize,
    qoff: usize,
    len: usize,
    rows: usize,
    #[comptime] ascc: bool,
    #[define(F, I)] _dtypes: [ElemType; 2],
) {
    if ABSOLUTE_POS >= output.len() {
        terminate!();
    }
    let p = ABSOLUTE_POS / (rows * cout);
    let io = ABSOLUTE_POS % (rows * cout);
    let i = io / cout;
    let o = io % cout;
    let own = (qoff + i) * cin;
    let (t0, t1) = part_range(usize::cast_from(query_offsets[i]), usize::cast_from(query_offsets[i + 1]), p, len);
    let mut acc = F::new(0.0);
    for t in t0..t1 {
        let j = usize::cast_from(source[t]) * cin;
        let k = usize::cast_from(cell[t]) * cin;
        let mut s = F::new(0.0);
        for c in 0..cin {
            let mut x = features[j + c];
            if ascc {
                x += features[own + c];
            }
            s += x * kernel[(k + c) * cout + o];
        }
        acc += weight[t] * s;
    }
    output[ABSOLUTE_POS] = acc;
}

/// `∂f[p, c] = Σ_{taps t reading p} w_t · Σ_o g[i_t, o] · W[k_t·Cin + c, o]` (ASCC: plus the
/// same over the taps of query `p`, with `g[p]`), in parts as the forward: thread
/// `s·M·Cin + p·Cin + c` sums the `s`-th `len` taps of each range into `output` `[parts, M·Cin]`.
#[cube(launch)]
#[allow(clippy::too_many_arguments)]
pub fn grad_features_kernel<F: Float, I: Int>(
    query_offsets: &Tensor<I>,
    query: &Tensor<I>,
    cell: &Tensor<I>,
    weight: &Tensor<F>,
    source_offsets: &Tensor<I>,
    source_taps: &Tensor<I>,
    kernel: &Tensor<F>,
    grad: &Tensor<F>,
    output: &mut Tensor<F>,
    cin: usize,
    cout: usize,
    len: usize,
    rows: usize,
    #[comptime] ascc: bool,
    #[define(F, I)] _dtypes: [ElemType; 2],
) {
    if ABSOLUTE_POS >= output.len() {
        terminate!();
    }
    let part = ABSOLUTE_POS / (rows * cin);
    let pc = ABSOLUTE_POS % (rows * cin);
    let p = pc / cin;
    let c = pc % cin;
    let mut acc = F::new(0.0);
    let (r0, r1) = part_range(usize::cast_from(source_offsets[p]), usize::cast_from(source_offsets[p + 1]), part, len);
    for r in r0..r1 {
        let t = usize::cast_from(source_taps[r]);
        let gi = usize::cast_from(query[t]) * cout;
        let w = (usize::cast_from(cell[t]) * cin + c) * cout;
        let mut s = F::new(0.0);
        for o in 0..cout {
            s += grad[gi + o] * kernel[w + o];
        }
        acc += weight[t] * s;
    }
    if ascc {
        let (t0, t1) =
            part_range(usize::cast_from(query_offsets[p]), usize::cast_from(query_offsets[p + 1]), part, len);
        let gp = p * cout;
        for t in t0..t1 {
            let w = (usize::cast_from(cell[t]) * cin + c) * cout;
            let mut s = F::new(0.0);
            for o in 0..cout {
                s += grad[gp + o] * kernel[w + o];
            }
            acc += weight[t] * s;
        }
    }
    output[ABSOLUTE_POS] = acc;
}

/// Part `s` of `parts` of `∂W[k·Cin + c, o] = Σ_{taps t of cell k} w_t · f̃_t[c] · g[i_t, o]`:
/// thread `s·(K·Cin·Cout) + (k·Cin + c)·Cout + o` sums the `s`-th share of cell `k`'s taps into
/// `output` `[parts, K·Cin·Cout]` (summed over parts afterwards), so that a cell's many taps
/// are spread over `parts` threads. (Gradients need a whole stencil: no chunk offset.)
#[cube(launch)]
#[allow(clippy::too_many_arguments)]
pub fn grad_kernel_kernel<F: Float, I: Int>(
    query: &Tensor<I>,
    source: &Tensor<I>,
    weight: &Tensor<F>,
    cell_offsets: &Tensor<I>,
    cell_taps: &Tensor<I>,
    features: &Tensor<F>,
    grad: &Tensor<F>,
    output: &mut Tensor<F>,
    cin: usize,
    cout: usize,
    parts: usize,
    #[comptime] ascc: bool,
    #[define(F, I)] _dtypes: [ElemType; 2],
) {
    if ABSOLUTE_POS >= output.len() {
        terminate!();
    }
    let per_part = output.len() / parts;
    let s = ABSOLUTE_POS / per_part;
    let kco = ABSOLUTE_POS % per_part;
    let o = kco % cout;
    let kc = kco / cout;
    let c = kc % cin;
    let k = kc / cin;
    let a = usize::cast_from(cell_offsets[k]);
    let len = usize::cast_from(cell_offsets[k + 1]) - a;
    let r0 = a + len * s / parts;
    let r1 = a + len * (s + 1) / parts;
    let mut acc = F::new(0.0);
    for r in r0..r1 {
        let t = usize::cast_from(cell_taps[r]);
        let i = usize::cast_from(query[t]);
        let mut x = features[usize::cast_from(source[t]) * cin + c];
        if ascc {
            x += features[i * cin + c];
        }
        acc += weight[t] * x * grad[i * cout + o];
    }
    output[ABSOLUTE_POS] = acc;
}
