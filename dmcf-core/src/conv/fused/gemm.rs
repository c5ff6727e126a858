//! The dense part of the fused kernel: the float types it runs in ([`Real`], GEMMs by
//! `matrixmultiply`), row-major matrix views, per-thread scratch buffers, and the row updates
//! `dst += w · src`.

use std::ops::{Add, AddAssign, Mul};

/// Float element types the kernel runs in.
pub trait Real:
    Copy + Default + PartialEq + Send + Sync + Add<Output = Self> + AddAssign + Mul<Output = Self> + 'static
{
    fn from_f32(w: f32) -> Self;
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
    /// Rows and columns of the stored (untransposed) matrix.
    rows: usize,
    cols: usize,
    transposed: bool,
}

impl<'a, T> Mat<'a, T> {
    pub(super) fn new(data: &'a [T], rows: usize, cols: usize) -> Self {
        assert!(data.len() >= rows * cols, "matrix {rows}×{cols} over {} elements", data.len());
        Mat { data, rows, cols, transposed: false }
    }
    pub(super) fn t(self) -> Self {
        Mat { transposed: !self.transposed, ..self }
    }
    /// (rows, cols, row stride, col stride) as read.
    fn view(&self) -> (usize, usize, isize, isize) {
        if self.transposed {
            (self.cols, self.rows, 1, self.cols as isize)
        } else {
            (self.rows, self.cols, self.cols as isize, 1)
        }
    }
}

/// `c = a·b` (or `c += a·b` with `accumulate`), `c` row-major `[rows(a), cols(b)]`.
pub(super) fn matmul<T: Real>(a: Mat<T>, b: Mat<T>, c: &mut [T], accumulate: bool) {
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
    // SAFETY: the views were checked against their slices' lengths above.
    unsafe {
        T::gemm_raw(m, k, n, a.data.as_ptr(), rsa, csa, b.data.as_ptr(), rsb, csb, beta, c.as_mut_ptr(), n as isize, 1)
    }
}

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
