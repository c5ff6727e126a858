//! Helpers shared by the workspace-level integration tests.
#![allow(dead_code)]

pub mod layer;
pub mod train_data;

use std::path::{Path, PathBuf};

use safetensors::{Dtype, SafeTensors};

/// max |a − b| over all coordinates of two point lists.
pub fn max_abs_diff(a: &[[f32; 3]], b: &[[f32; 3]]) -> f32 {
    a.iter().flatten().zip(b.iter().flatten()).map(|(x, y)| (x - y).abs()).fold(0.0, f32::max)
}

/// `tests/fixtures/<rel>` of this repository.
pub fn fixture(rel: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures").join(rel)
}

/// A safetensors file held in memory.
pub struct Fixture {
    bytes: Vec<u8>,
    pub path: PathBuf,
}

impl Fixture {
    pub fn open(rel: &str) -> Self {
        let path = fixture(rel);
        let bytes = std::fs::read(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
        Fixture { bytes, path }
    }

    fn view(&self) -> SafeTensors<'_> {
        SafeTensors::deserialize(&self.bytes).unwrap_or_else(|e| panic!("{}: {e}", self.path.display()))
    }

    pub fn has(&self, name: &str) -> bool {
        self.view().tensor(name).is_ok()
    }

    /// `(shape, values)` of an F32 tensor.
    pub fn f32(&self, name: &str) -> (Vec<usize>, Vec<f32>) {
        let st = self.view();
        let t = st.tensor(name).unwrap_or_else(|e| panic!("{}: {name}: {e}", self.path.display()));
        assert_eq!(t.dtype(), Dtype::F32, "{name}");
        let v = t.data().chunks_exact(4).map(|c| f32::from_le_bytes(c.try_into().unwrap())).collect();
        (t.shape().to_vec(), v)
    }

    /// Values of an I64 tensor.
    pub fn i64(&self, name: &str) -> Vec<i64> {
        let st = self.view();
        let t = st.tensor(name).unwrap_or_else(|e| panic!("{}: {name}: {e}", self.path.display()));
        assert_eq!(t.dtype(), Dtype::I64, "{name}");
        t.data().chunks_exact(8).map(|c| i64::from_le_bytes(c.try_into().unwrap())).collect()
    }

    /// The names of every tensor in the file.
    pub fn names(&self) -> Vec<String> {
        self.view().names().into_iter().map(String::from).collect()
    }

    /// A `[3]` F32 tensor as a point.
    pub fn points_flat(&self, name: &str) -> [f32; 3] {
        let (shape, v) = self.f32(name);
        assert_eq!(shape, [3], "{name}");
        [v[0], v[1], v[2]]
    }

    /// An `[N, 3]` F32 tensor as points.
    pub fn points(&self, name: &str) -> Vec<[f32; 3]> {
        let (shape, v) = self.f32(name);
        assert_eq!(shape[1], 3, "{name}");
        v.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect()
    }
}

/// The fixtures' tolerance: `|out − expected| ≤ 1e-5·max|expected| + 1e-4·|expected|`.
/// Returns the worst ratio of error to bound (≤ 1 passes).
pub fn worst_ratio(out: &[f32], expected: &[f32]) -> f64 {
    assert_eq!(out.len(), expected.len());
    let max = expected.iter().fold(0.0f64, |m, &e| m.max((e as f64).abs()));
    out.iter()
        .zip(expected)
        .map(|(&o, &e)| {
            let bound = 1e-5 * max + 1e-4 * (e as f64).abs();
            ((o as f64) - (e as f64)).abs() / bound.max(f64::MIN_POSITIVE)
        })
        .fold(0.0, f64::max)
}
