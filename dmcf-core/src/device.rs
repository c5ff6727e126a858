//! Backend selection. Burn 0.22 picks the backend from the `Device` at run time; the backends
//! that exist are chosen by cargo features (`ndarray` always, `wgpu` with `--features wgpu`).
//! We never use `Device::default()`, which prefers wgpu when it is compiled in.

use burn::tensor::Device;

/// Which backend to run on.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum BackendKind {
    /// The CPU NdArray backend (default).
    #[default]
    Ndarray,
    /// The wgpu GPU backend (needs `--features wgpu`).
    Wgpu,
}

impl std::str::FromStr for BackendKind {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "ndarray" | "cpu" => Ok(BackendKind::Ndarray),
            "wgpu" | "gpu" => Ok(BackendKind::Wgpu),
            other => Err(format!("unknown backend '{other}' (expected ndarray or wgpu)")),
        }
    }
}

// NdArray is deprecated in Burn 0.22 in favour of Flex; the design card keeps it the default.
/// The device of a backend, or an error naming the missing cargo feature.
#[allow(deprecated)]
pub fn device(kind: BackendKind) -> Result<Device, String> {
    match kind {
        BackendKind::Ndarray => Ok(Device::ndarray()),
        #[cfg(feature = "wgpu")]
        BackendKind::Wgpu => Ok(Device::wgpu(Default::default())),
        #[cfg(not(feature = "wgpu"))]
        BackendKind::Wgpu => Err("the wgpu backend is not compiled in: rebuild with `--features wgpu`".into()),
    }
}

/// Whether `device` (with or without autodiff) is the NdArray CPU device.
#[allow(deprecated)]
pub fn is_ndarray(device: &Device) -> bool {
    device.clone().inner() == Device::ndarray()
}

/// Reads a float tensor back to the host as `f32` values (row-major), whatever its dtype.
pub fn host_f32<const D: usize>(t: burn::tensor::Tensor<D>) -> Vec<f32> {
    t.into_data().convert::<f32>().try_into_vec::<f32>().expect("a float tensor converted to f32 reads back as f32")
}
