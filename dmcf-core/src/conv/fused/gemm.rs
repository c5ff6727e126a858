//! The dense part of the fused kernel: the float types it runs in ([`Real`], GEMMs by
//! `matrixmultiply`), row-major matrix views, per-thread scratch buffers, and the row updates
//! `dst += w · src`.

use std::ops::{Add, AddAssign, Mul};

use rayon::prelude::*;

/// Float element types the kernel runs in.
pub trait Real:
    Copy + Default + PartialEq + Send + Sync + Add<Output = Self> + AddAssign + Mul<Output = Self> + 'static
{
    fn from_f32(w: f32) -> Self;
    /// `self · a + b` rounded once (one instruction where the caller is compiled with FMA).
    fn mul_add(self, a: Self, b: Self) -> Self;
    /// `C = A·B + beta·C` with matrixmultiply's strided layout.
    ///
    /// # Safety
    /// The pointers and strides must address valid `m×k`, `k×n` and `m×n` matrices.
    #[allow(clippy::too_many_arguments)]
    unsafe fn gemm_raw(
        m: usize,
        k: usize,
        n: usize,
        a: *const Self,
        rsa: isize,
        csa: isize,
        b: *const Self,
        rsb: isize,
        csb: isize,
        beta: Self,
        c: *mut Self,
        rsc: isize,
        csc: isize,
    );
    /// Runs `f` on this thread's pool of scratch buffers of this type (see [`take_scratch`]).
    fn scratch_pool<R>(f: impl FnOnce(&mut Vec<Vec<Self>>) -> R) -> R;
}

thread_local! {
    static SCRATCH_F32: std::cell::RefCell<Vec<Vec<f32>>> = const { std::cell::RefCell::new(Vec::new()) };
    static SCRATCH_F64: std::cell::RefCell<Vec<Vec<f64>>> = const { std::cell::RefCell::new(Vec::new()) };
}

/// Largest scratch buffer kept for reuse, bytes (a chunked million-particle scene's products
/// are larger and are freed, so they do not raise its peak memory).
const SCRATCH_KEEP_BYTES: usize = 64 << 20;

/// An empty buffer from this thread's pool (with the capacity of an earlier call's). The im2col
/// blocks and transposed products of a layer are 10–100 MB; allocated fresh they come as zero
/// pages the kernel faults in and clears on first touch (docs/performance.md, *Why the code is
/// shaped so*).
pub(super) fn take_scratch<T: Real>() -> Vec<T> {
    T::scratch_pool(|p| p.pop()).unwrap_or_default()
}

/// Returns a buffer from [`take_scratch`] to this thread's pool (at most 4 are kept).
pub(super) fn give_scratch<T: Real>(mut v: Vec<T>) {
    if v.capacity() * std::mem::size_of::<T>() <= SCRATCH_KEEP_BYTES {
        v.clear();
        T::scratch_pool(|p| {
            if p.len() < 4 {
                p.push(v)
            }
        });
    }
}

/// A zeroed scratch buffer of `len` values.
pub(super) fn zeroed_scratch<T: Real>(len: usize) -> Vec<T> {
    let mut v = take_scratch();
    // A product too large for the pool is a fresh allocation each call (see `huge_pages`).
    crate::huge_pages::fill_fresh(&mut v, len, T::default());
    v
}

impl Real for f32 {
    #[inline]
    fn from_f32(w: f32) -> Self {
        w
    }
    #[inline(always)]
    fn mul_add(self, a: f32, b: f32) -> f32 {
        f32::mul_add(self, a, b)
    }
    unsafe fn gemm_raw(
        m: usize,
        k: usize,
        n: usize,
        a: *const f32,
        rsa: isize,
        csa: isize,
        b: *const f32,
        rsb: isize,
        csb: isize,
        beta: f32,
        c: *mut f32,
        rsc: isize,
        csc: isize,
    ) {
        matrixmultiply::sgemm(m, k, n, 1.0, a, rsa, csa, b, rsb, csb, beta, c, rsc, csc)
    }
    fn scratch_pool<R>(f: impl FnOnce(&mut Vec<Vec<Self>>) -> R) -> R {
        SCRATCH_F32.with(|p| f(&mut p.borrow_mut()))
    }
}

impl Real for f64 {
    #[inline]
    fn from_f32(w: f32) -> Self {
        w as f64
    }
    #[inline(always)]
    fn mul_add(self, a: f64, b: f64) -> f64 {
        f64::mul_add(self, a, b)
    }
    unsafe fn gemm_raw(
        m: usize,
        k: usize,
        n: usize,
        a: *const f64,
        rsa: isize,
        csa: isize,
        b: *const f64,
        rsb: isize,
        csb: isize,
        beta: f64,
        c: *mut f64,
        rsc: isize,
        csc: isize,
    ) {
        matrixmultiply::dgemm(m, k, n, 1.0, a, rsa, csa, b, rsb, csb, beta, c, rsc, csc)
    }
    fn scratch_pool<R>(f: impl FnOnce(&mut Vec<Vec<Self>>) -> R) -> R {
        SCRATCH_F64.with(|p| f(&mut p.borrow_mut()))
    }
}

/// A row-major matrix view: `rows × cols`, optionally read transposed.
#[derive(Clone, Copy)]
pub(super) struct Mat<'a, T> {
    pub(super) data: &'a [T],
    /// Rows and columns of the stored (untransposed) matrix, and its row stride.
    rows: usize,
    cols: usize,
    stride: usize,
    transposed: bool,
}

impl<'a, T> Mat<'a, T> {
    pub(super) fn new(data: &'a [T], rows: usize, cols: usize) -> Self {
        assert!(data.len() >= rows * cols, "matrix {rows}×{cols} over {} elements", data.len());
        Mat { data, rows, cols, stride: cols, transposed: false }
    }
    pub(super) fn t(self) -> Self {
        Mat { transposed: !self.transposed, ..self }
    }
    /// Rows `first..first + count` as read (stored columns where transposed).
    fn rows_as_read(self, first: usize, count: usize) -> Self {
        if self.transposed {
            assert!(first + count <= self.cols, "columns {first}+{count} of {}", self.cols);
            Mat { data: &self.data[first..], cols: count, ..self }
        } else {
            assert!(first + count <= self.rows, "rows {first}+{count} of {}", self.rows);
            Mat { data: &self.data[first * self.stride..], rows: count, ..self }
        }
    }
    /// (rows, cols, row stride, col stride) as read.
    fn view(&self) -> (usize, usize, isize, isize) {
        if self.transposed {
            (self.cols, self.rows, 1, self.stride as isize)
        } else {
            (self.rows, self.cols, self.stride as isize, 1)
        }
    }
}

/// `c = a·b` (or `c += a·b` with `accumulate`), `c` row-major `[rows(a), cols(b)]`: split over
/// rayon ([`matmul_split`]) where matrixmultiply runs on the calling thread
/// (`crate::threads::gemm_on_calling_thread`), else one product on matrixmultiply's threads.
pub(super) fn matmul<T: Real>(a: Mat<T>, b: Mat<T>, c: &mut [T], accumulate: bool) {
    if crate::threads::gemm_on_calling_thread() {
        matmul_split(a, b, c, accumulate)
    } else {
        matmul_here(a, b, c, accumulate)
    }
}

/// [`matmul`] in row blocks over the current rayon pool, each of at least [`GEMM_TASK_MACS`]
/// multiply-adds, each block on the thread that takes it.
fn matmul_split<T: Real>(a: Mat<T>, b: Mat<T>, c: &mut [T], accumulate: bool) {
    let (m, k, _, _) = a.view();
    let n = b.view().1;
    let rows = GEMM_TASK_MACS.div_ceil((k * n).max(1)).max(8);
    let tasks = m.div_ceil(rows).min(4 * rayon::current_num_threads());
    if tasks <= 1 || rayon::current_num_threads() == 1 {
        return matmul_here(a, b, c, accumulate);
    }
    assert!(c.len() >= m * n, "output {m}×{n} over {} elements", c.len());
    let rows = m.div_ceil(tasks);
    c[..m * n].par_chunks_mut(rows * n).enumerate().for_each(|(t, cb)| {
        let r = cb.len() / n;
        matmul_here(a.rows_as_read(t * rows, r), b, cb, accumulate);
    });
}

/// [`matmul`] on the calling thread only: for products inside a parallel loop's task.
pub(super) fn matmul_here<T: Real>(a: Mat<T>, b: Mat<T>, c: &mut [T], accumulate: bool) {
    let (m, k, rsa, csa) = a.view();
    let (kb, n, rsb, csb) = b.view();
    assert_eq!(k, kb, "inner dimensions {k} and {kb} differ");
    assert!(c.len() >= m * n, "output {m}×{n} over {} elements", c.len());
    if m == 0 || n == 0 {
        return;
    }
    if k == 0 {
        if !accumulate {
            c[..m * n].fill(T::default());
        }
        return;
    }
    let beta = if accumulate { T::from_f32(1.0) } else { T::default() };
    // SAFETY: the views were checked against their slices' lengths (`Mat::new`, `rows_as_read`).
    unsafe {
        T::gemm_raw(m, k, n, a.data.as_ptr(), rsa, csa, b.data.as_ptr(), rsb, csb, beta, c.as_mut_ptr(), n as isize, 1)
    }
}

/// Multiply-adds per rayon task of [`matmul`]: enough that a task's packing of `b` and its
/// scheduling are a small share.
const GEMM_TASK_MACS: usize = 1 << 21;

/// `dst += w · src`.
#[inline(always)]
pub(super) fn axpy<T: Real>(dst: &mut [T], w: T, src: &[T]) {
    for (d, &s) in dst.iter_mut().zip(src) {
        *d += w * s;
    }
}

/// `dst += w · (a + b)`.
#[inline(always)]
pub(super) fn axpy_sum<T: Real>(dst: &mut [T], w: T, a: &[T], b: &[T]) {
    for ((d, &x), &y) in dst.iter_mut().zip(a).zip(b) {
        *d += w * (x + y);
    }
}

/// `c = a·b` for row-major `a` `[m, k]`, `b` `[k, N]` and `c` `[m, N]`, with `N` small, read where
/// they lie: `R` rows of `c` accumulate in registers over the whole `k` while `b`'s rows stream
/// from cache, one fused multiply-add per term in `k` order (so every instruction set gives the
/// same bits). It replaces a GEMM that packs `a` again before multiplying it, which for the
/// im2col tiles cost as much as the multiply (docs/performance.md, *Row products*).
#[inline(always)]
fn rows_product<T: Real, const N: usize, const R: usize>(a: &[T], m: usize, k: usize, b: &[T], c: &mut [T]) {
    let b = &b[..k * N];
    let full = m / R * R;
    for r0 in (0..full).step_by(R) {
        let mut acc = [[T::default(); N]; R];
        for (kk, brow) in b.chunks_exact(N).enumerate() {
            for (r, accr) in acc.iter_mut().enumerate() {
                let x = a[(r0 + r) * k + kk];
                for (s, &w) in accr.iter_mut().zip(brow) {
                    *s = x.mul_add(w, *s);
                }
            }
        }
        for (r, accr) in acc.iter().enumerate() {
            c[(r0 + r) * N..][..N].copy_from_slice(accr);
        }
    }
    for r in full..m {
        let mut acc = [T::default(); N];
        let ar = &a[r * k..][..k];
        for (&x, brow) in ar.iter().zip(b.chunks_exact(N)) {
            for (s, &w) in acc.iter_mut().zip(brow) {
                *s = x.mul_add(w, *s);
            }
        }
        c[r * N..][..N].copy_from_slice(&acc);
    }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f,avx2,fma")]
unsafe fn rows_product_avx512<T: Real, const N: usize>(a: &[T], m: usize, k: usize, b: &[T], c: &mut [T]) {
    // 32 vector registers: 8 rows of up to two 16-wide accumulators each.
    rows_product::<T, N, 8>(a, m, k, b, c)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn rows_product_avx2<T: Real, const N: usize>(a: &[T], m: usize, k: usize, b: &[T], c: &mut [T]) {
    // 16 vector registers: 3 rows of up to four 8-wide accumulators each.
    rows_product::<T, N, 3>(a, m, k, b, c)
}

/// Whether [`matmul_rows`] takes its row product for `n` columns (not the packed GEMM).
pub(super) fn has_row_product(n: usize) -> bool {
    #[cfg(target_arch = "x86_64")]
    return matches!(n, 4 | 8 | 16 | 32)
        && std::is_x86_feature_detected!("avx2")
        && std::is_x86_feature_detected!("fma");
    #[cfg(not(target_arch = "x86_64"))]
    {
        let _ = n;
        false
    }
}

/// `c = a·b` as [`matmul`] for row-major `a` `[m, k]` and `b` `[k, n]`, through [`rows_product`]
/// where the CPU has FMA and `n` is one of 4, 8, 16 or 32 (the convolutions' output channels);
/// through the packed GEMM otherwise.
pub(super) fn matmul_rows<T: Real>(a: &[T], m: usize, k: usize, b: &[T], n: usize, c: &mut [T]) {
    #[cfg(target_arch = "x86_64")]
    {
        if has_row_product(n) && a.len() >= m * k && b.len() >= k * n && c.len() >= m * n {
            let avx512 = std::is_x86_feature_detected!("avx512f");
            macro_rules! go {
                ($n:literal) => {{
                    // SAFETY: the CPU has the features each variant is compiled with (AVX2 and
                    // FMA by `has_row_product`, AVX-512 above), and the slices' lengths were
                    // checked against m, k and n.
                    unsafe {
                        if avx512 {
                            rows_product_avx512::<T, $n>(a, m, k, b, c)
                        } else {
                            rows_product_avx2::<T, $n>(a, m, k, b, c)
                        }
                    }
                    return;
                }};
            }
            match n {
                4 => go!(4),
                8 => go!(8),
                16 => go!(16),
                32 => go!(32),
                _ => {}
            }
        }
    }
    matmul(Mat::new(a, m, k), Mat::new(b, k, n), c, false)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::testing::{normwise, rng};
    use rand::Rng;

    fn random<T: Real>(r: &mut impl Rng, n: usize) -> Vec<T> {
        (0..n).map(|_| T::from_f32(r.gen_range(-1.0f32..1.0))).collect()
    }

    /// The row product equals the packed GEMM (f64, to round-off) for every unrolled width, with
    /// remainder rows, and for a width it does not unroll (the GEMM itself).
    #[test]
    fn row_products_equal_the_gemm() {
        let mut r = rng(31);
        for n in [4, 8, 16, 32, 5] {
            for (m, k) in [(1, 1), (5, 7), (13, 64), (40, 300)] {
                let a: Vec<f64> = random(&mut r, m * k);
                let b: Vec<f64> = random(&mut r, k * n);
                let mut want = vec![0.0; m * n];
                matmul(Mat::new(&a, m, k), Mat::new(&b, k, n), &mut want, false);
                let mut got = vec![0.0; m * n];
                matmul_rows(&a, m, k, &b, n, &mut got);
                assert!(normwise(&got, &want) < 1e-13, "n {n}, m {m}, k {k}: forward");
            }
        }
    }

    /// A product split over rayon's threads (row blocks of `c`, as `dmcf train` runs them) gives
    /// the bits of one product on one thread, plain, with `a` read transposed (the kernel gradient's `Aᵀ g`) and
    /// accumulating; and it is split (more than one task for these shapes).
    #[test]
    fn split_products_equal_one_product() {
        let mut r = rng(32);
        let pool = |t| rayon::ThreadPoolBuilder::new().num_threads(t).build().unwrap();
        let (one, four) = (pool(1), pool(4));
        for (m, k, n, transposed) in [(1000usize, 300usize, 16usize, false), (2048, 500, 8, true), (3, 5, 2, false)] {
            let a: Vec<f32> = random(&mut r, m * k);
            let b: Vec<f32> = random(&mut r, k * n);
            let c0: Vec<f32> = random(&mut r, m * n);
            let run = |p: &rayon::ThreadPool, accumulate: bool| {
                let mut c = c0.clone();
                let am = if transposed { Mat::new(&a, k, m).t() } else { Mat::new(&a, m, k) };
                p.install(|| matmul_split(am, Mat::new(&b, k, n), &mut c, accumulate));
                c
            };
            for accumulate in [false, true] {
                assert_eq!(run(&one, accumulate), run(&four, accumulate), "{m}×{k}×{n}, accumulate {accumulate}");
            }
            let tasks = m.div_ceil(GEMM_TASK_MACS.div_ceil(k * n).max(8));
            assert_eq!(tasks > 1, m > 3, "{m}×{k}×{n}: {tasks} tasks");
        }
    }

    /// Rows in groups of 8 (AVX-512) and of 3 (AVX2) sum every output in the same order: the
    /// same bits, so a result does not depend on the machine's vector width.
    #[test]
    fn row_groups_do_not_change_the_bits() {
        let mut r = rng(32);
        let (m, k) = (29, 130);
        let a: Vec<f32> = random(&mut r, m * k);
        let b: Vec<f32> = random(&mut r, k * 16);
        let (mut c8, mut c3) = (vec![0.0f32; m * 16], vec![0.0f32; m * 16]);
        rows_product::<f32, 16, 8>(&a, m, k, &b, &mut c8);
        rows_product::<f32, 16, 3>(&a, m, k, &b, &mut c3);
        assert!(c8.iter().zip(&c3).all(|(x, y)| x.to_bits() == y.to_bits()));
    }
}
