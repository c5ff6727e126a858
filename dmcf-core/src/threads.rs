//! One thread pool for the numerics. The fused kernel, the neighbour search and the trainer's
//! data-parallel workers run their parallel loops in rayon, so each follows the pool it is
//! called in (the trainer gives every worker its own). matrixmultiply, the GEMM under the fused
//! kernel's products and Burn NdArray's matmul, has a thread pool of its own, one per process:
//! two workers' products then wait on each other's helper threads, and its threads compete with
//! rayon's for the same cores (docs/performance.md, *One thread pool*). So where several
//! workers share the cores (`dmcf train`), the products run on the calling thread
//! ([`single_threaded_gemm`]) and the kernel splits them over rayon itself (`gemm::matmul`);
//! elsewhere matrixmultiply keeps its threads, which a single process's dense products (a GNS
//! rollout's MLPs) use.

/// The environment variable matrixmultiply reads, once, at its first product.
pub const GEMM_THREADS_VAR: &str = "MATMUL_NUM_THREADS";

/// Makes matrixmultiply run each product on its calling thread, unless the user has set
/// [`GEMM_THREADS_VAR`]. Call it first thing in `main`, before any other thread exists and
/// before any matrix product (matrixmultiply reads the variable once). Returns whether it set
/// the variable.
pub fn single_threaded_gemm() -> bool {
    if std::env::var_os(GEMM_THREADS_VAR).is_some() {
        return false;
    }
    // Sound here: the caller runs this before any other thread could read the environment.
    std::env::set_var(GEMM_THREADS_VAR, "1");
    true
}

/// Whether matrixmultiply runs each product on its calling thread ([`GEMM_THREADS_VAR`] is 1,
/// read once like matrixmultiply does): then the kernel splits its products over rayon.
pub fn gemm_on_calling_thread() -> bool {
    static ONE: std::sync::OnceLock<bool> = std::sync::OnceLock::new();
    *ONE.get_or_init(|| std::env::var(GEMM_THREADS_VAR).is_ok_and(|v| v.trim() == "1"))
}
