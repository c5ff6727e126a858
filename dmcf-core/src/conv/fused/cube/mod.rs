//! The extension on Burn's CubeCL backend (`--features wgpu`): the fused CConv / ASCC and its
//! two gradients as CubeCL kernels ([`kernels`]) over the stencil's taps, uploaded once per
//! stencil and device ([`DeviceTaps`]) in the three orders of
//! [`TapOrders`](crate::conv::tap_orders::TapOrders). The autodiff rule is the host kernel's
//! (`backward.rs`), so training runs on it unchanged.
//!
//! A chunked stencil (inference over a scene whose edges do not fit at once) runs one chunk at a
//! time: its taps exist on the device only while that chunk runs.

mod kernels;

use std::sync::Arc;

use burn::backend::cubecl::dtype_to_storage_type;
use burn::backend::ops::{FloatTensorOps, IntTensorOps};
use burn::backend::tensor::FloatTensor;
use burn::backend::TensorMetadata;
use burn::tensor::{DType, Shape, TensorData};
use burn_cubecl::kernel::into_contiguous;
use burn_cubecl::ops::numeric::empty_device_contiguous_dtype;
use burn_cubecl::tensor::CubeTensor;
use burn_cubecl::{CubeBackend, CubeDevice};
use cubecl::{calculate_cube_count_elemwise, CubeDim};

use super::FusedConvBackend;
use crate::conv::layout::ConvKind;
use crate::conv::stencil::Stencil;
use crate::conv::tap_orders::TapOrders;

/// A stencil's taps on one device, in the three orders the kernels read (int tensors `I32`,
/// weights in the features' float dtype).
#[derive(Debug)]
struct DeviceTaps {
    device: CubeDevice,
    dtype: DType,
    taps: usize,
    /// Most taps of one query and of one source row (how many parts a sum over them needs).
    max_per_query: usize,
    max_per_source: usize,
    query_offsets: CubeTensor,
    query: CubeTensor,
    source: CubeTensor,
    cell: CubeTensor,
    weight: CubeTensor,
    source_offsets: CubeTensor,
    source_taps: CubeTensor,
    cell_offsets: CubeTensor,
    cell_taps: CubeTensor,
}

fn ints(v: &[u32], device: &CubeDevice) -> CubeTensor {
    // Every value fits: `TapOrders::new` bounds the tap and row counts by i32::MAX.
    let v: Vec<i32> = v.iter().map(|&x| x as i32).collect();
    let len = v.len();
    CubeBackend::int_from_data(TensorData::new(v, [len]), device)
}

impl DeviceTaps {
    /// Uploads the taps of `st` (a whole stencil, or one chunk of a chunked one).
    fn new(st: &Stencil, device: &CubeDevice, dtype: DType) -> Self {
        // Built for the upload and dropped after it: the host keeps no copy of the taps.
        let mut o = TapOrders::new(st.build_tap_list(), st.num_queries, st.num_sources, st.kernel_volume)
            .unwrap_or_else(|e| panic!("fused conv on the GPU: {e}"));
        let n = o.len();
        let max_run = |offsets: &[u32]| offsets.windows(2).map(|w| (w[1] - w[0]) as usize).max().unwrap_or(0);
        let (max_per_query, max_per_source) = (max_run(&o.query_offsets), max_run(&o.by_source.offsets));
        let weight = TensorData::new(std::mem::take(&mut o.weight), [n]).convert_dtype(dtype);
        DeviceTaps {
            device: device.clone(),
            dtype,
            taps: n,
            max_per_query,
            max_per_source,
            query_offsets: ints(&o.query_offsets, device),
            query: ints(&o.query, device),
            source: ints(&o.source, device),
            cell: ints(&o.cell, device),
            weight: CubeBackend::float_from_data(weight, device),
            source_offsets: ints(&o.by_source.offsets, device),
            source_taps: ints(&o.by_source.taps, device),
            cell_offsets: ints(&o.by_cell.offsets, device),
            cell_taps: ints(&o.by_cell.taps, device),
        }
    }

    /// The taps of a whole stencil on `device`, uploaded on first use and kept with the stencil.
    fn of(st: &Stencil, device: &CubeDevice, dtype: DType) -> Arc<DeviceTaps> {
        st.device_cache(|t: &DeviceTaps| t.device == *device && t.dtype == dtype, || Self::new(st, device, dtype))
    }

    fn int_type(&self) -> cubecl::ir::ElemType {
        dtype_to_storage_type(self.query.dtype)
    }
}

/// Uploads the taps of `st` for the kernels on `device` now (else on the first call), when
/// `device` is a CubeCL device and the stencil is whole.
pub(crate) fn upload_taps(st: &Stencil, device: &burn::tensor::Device, dtype: DType) {
    if let burn::backend::DispatchDevice::Cube(d) = device.clone().inner().as_dispatch() {
        if !st.is_chunked() {
            DeviceTaps::of(st, d, dtype);
        }
    }
}

/// A contiguous `[rows, cols]` tensor for a kernel's output.
fn empty(like: &CubeTensor, rows: usize, cols: usize) -> CubeTensor {
    empty_device_contiguous_dtype(like.client.clone(), like.device.clone(), Shape::new([rows, cols]), like.dtype)
}

fn zeros(like: &CubeTensor, rows: usize, cols: usize) -> CubeTensor {
    CubeBackend::float_zeros(Shape::new([rows, cols]), &like.device, like.dtype.into())
}

/// Cube dimension and count for `units` threads, one per output element.
fn grid(like: &CubeTensor, units: usize) -> (cubecl::CubeCount, CubeDim) {
    let dim = CubeDim::new(&like.client, units);
    (calculate_cube_count_elemwise(&like.client, units, dim), dim)
}

/// Taps one thread sums at most: a longer sum (a coarse level's query has thousands) is split
/// into parts summed afterwards. Long loops per thread are slow on a GPU, and on Mesa's
/// lavapipe sums of ~5000 taps × 8–24 channels per thread came out wrong (the DMCF model's
/// coarse levels; `long_tap_sums_on_wgpu_equal_the_cpu_kernel` covers sums of this size).
const TAPS_PER_THREAD: usize = 256;

/// The parts a sum over at most `max_taps` taps is split into.
fn parts_for(max_taps: usize) -> usize {
    max_taps.div_ceil(TAPS_PER_THREAD).max(1)
}

/// `out` `[parts, rows·cols]` summed over its parts, as `[rows, cols]`.
fn sum_parts(out: CubeTensor, parts: usize, rows: usize, cols: usize) -> CubeTensor {
    let summed = if parts == 1 { out } else { CubeBackend::float_sum_dim(out, 0) };
    CubeBackend::float_reshape(summed, Shape::new([rows, cols]))
}

/// `[M, Cin]`, `[K·Cin, Cout]` → `[N, Cout]`.
fn forward(f: CubeTensor, w: CubeTensor, st: &Stencil, kind: ConvKind) -> CubeTensor {
    let (f, w) = (into_contiguous(f), into_contiguous(w));
    let (cin, cout) = (f.shape()[1], w.shape()[1]);
    let mut pieces = Vec::new();
    st.for_each_part(|part| {
        let taps = if st.is_chunked() {
            Arc::new(DeviceTaps::new(part, &f.device, f.dtype))
        } else {
            DeviceTaps::of(part, &f.device, f.dtype)
        };
        let rows = part.num_queries;
        if taps.taps == 0 || rows * cout == 0 {
            pieces.push(zeros(&f, rows, cout));
            return;
        }
        let parts = parts_for(taps.max_per_query);
        let out = empty(&f, parts, rows * cout);
        let (count, dim) = grid(&f, parts * rows * cout);
        kernels::forward_kernel::launch(
            &f.client,
            count,
            dim,
            taps.query_offsets.clone().into_tensor_arg(),
            taps.source.clone().into_tensor_arg(),
            taps.cell.clone().into_tensor_arg(),
            taps.weight.clone().into_tensor_arg(),
            f.clone().into_tensor_arg(),
            w.clone().into_tensor_arg(),
            out.clone().into_tensor_arg(),
            cin,
            cout,
            part.query_offset,
            TAPS_PER_THREAD,
            rows,
            kind == ConvKind::Ascc,
            [dtype_to_storage_type(f.dtype), taps.int_type()],
        );
        pieces.push(sum_parts(out, parts, rows, cout));
    });
    if pieces.len() == 1 {
        pieces.pop().expect("one piece")
    } else {
        CubeBackend::float_cat(pieces, 0)
    }
}

/// `[K·Cin, Cout]`, `[N, Cout]` → `∂features` `[M, Cin]`.
fn grad_features(w: CubeTensor, g: CubeTensor, st: &Stencil, kind: ConvKind) -> CubeTensor {
    let (w, g) = (into_contiguous(w), into_contiguous(g));
    let cout = w.shape()[1];
    let cin = w.shape()[0] / st.kernel_volume;
    let rows = st.num_sources;
    let taps = DeviceTaps::of(st, &g.device, g.dtype);
    if taps.taps == 0 || rows * cin == 0 {
        return zeros(&g, rows, cin);
    }
    let ascc = kind == ConvKind::Ascc;
    let parts = parts_for(taps.max_per_source.max(if ascc { taps.max_per_query } else { 0 }));
    let out = empty(&g, parts, rows * cin);
    let (count, dim) = grid(&g, parts * rows * cin);
    kernels::grad_features_kernel::launch(
        &g.client,
        count,
        dim,
        taps.query_offsets.clone().into_tensor_arg(),
        taps.query.clone().into_tensor_arg(),
        taps.cell.clone().into_tensor_arg(),
        taps.weight.clone().into_tensor_arg(),
        taps.source_offsets.clone().into_tensor_arg(),
        taps.source_taps.clone().into_tensor_arg(),
        w.into_tensor_arg(),
        g.clone().into_tensor_arg(),
        out.clone().into_tensor_arg(),
        cin,
        cout,
        TAPS_PER_THREAD,
        rows,
        ascc,
        [dtype_to_storage_type(g.dtype), taps.int_type()],
    );
    sum_parts(out, parts, rows, cin)
}

/// Most parts of the kernel gradient's per-cell sums (a cell's taps are split into parts of
/// about [`TAPS_PER_THREAD`]).
const MAX_PARTS: usize = 1024;

/// `[M, Cin]`, `[N, Cout]` → `∂kernel` `[K·Cin, Cout]`.
fn grad_kernel(f: CubeTensor, g: CubeTensor, st: &Stencil, kind: ConvKind) -> CubeTensor {
    let (f, g) = (into_contiguous(f), into_contiguous(g));
    let (cin, cout) = (f.shape()[1], g.shape()[1]);
    let kc = st.kernel_volume * cin;
    let taps = DeviceTaps::of(st, &f.device, f.dtype);
    if taps.taps == 0 || kc * cout == 0 {
        return zeros(&f, kc, cout);
    }
    let parts = (taps.taps / st.kernel_volume / TAPS_PER_THREAD).clamp(1, MAX_PARTS);
    let out = empty(&f, parts, kc * cout);
    let (count, dim) = grid(&f, parts * kc * cout);
    kernels::grad_kernel_kernel::launch(
        &f.client,
        count,
        dim,
        taps.query.clone().into_tensor_arg(),
        taps.source.clone().into_tensor_arg(),
        taps.weight.clone().into_tensor_arg(),
        taps.cell_offsets.clone().into_tensor_arg(),
        taps.cell_taps.clone().into_tensor_arg(),
        f.clone().into_tensor_arg(),
        g.into_tensor_arg(),
        out.clone().into_tensor_arg(),
        cin,
        cout,
        parts,
        kind == ConvKind::Ascc,
        [dtype_to_storage_type(f.dtype), taps.int_type()],
    );
    sum_parts(out, parts, kc, cout)
}

impl FusedConvBackend for CubeBackend {
    fn fused_conv(f: FloatTensor<Self>, w: FloatTensor<Self>, st: Arc<Stencil>, kind: ConvKind) -> FloatTensor<Self> {
        forward(f, w, &st, kind)
    }

    fn fused_conv_grad_features(
        w: FloatTensor<Self>,
        g: FloatTensor<Self>,
        st: Arc<Stencil>,
        kind: ConvKind,
    ) -> FloatTensor<Self> {
        grad_features(w, g, &st, kind)
    }

    fn fused_conv_grad_kernel(
        f: FloatTensor<Self>,
        g: FloatTensor<Self>,
        st: Arc<Stencil>,
        kind: ConvKind,
    ) -> FloatTensor<Self> {
        grad_kernel(f, g, &st, kind)
    }
}
