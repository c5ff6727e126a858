//! Backend selection. Burn 0.22 picks the backend from the `Device` at run time; the backends
//! that exist are chosen by cargo features (`ndarray` always, `wgpu` with `--features wgpu`,
//! Burn's pure-Rust CPU backend Flex with `--features flex`).
//! We never use `Device::default()`, which prefers wgpu when it is compiled in.

use burn::tensor::Device;

/// Why a backend or device spec gives no device.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum DeviceError {
    #[error("unknown backend '{0}' (expected ndarray, wgpu or flex)")]
    UnknownBackend(String),
    #[error("the {backend} backend is not compiled in: rebuild with `--features {backend}`")]
    NotCompiled { backend: &'static str },
    #[error("device `{spec}`: {why}")]
    Spec { spec: String, why: String },
}

impl DeviceError {
    /// The error about device spec `spec`: `why`, or the error `e` it comes from.
    fn spec(spec: &str, why: impl std::fmt::Display) -> Self {
        DeviceError::Spec { spec: spec.to_string(), why: why.to_string() }
    }
}

/// Which backend to run on.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum BackendKind {
    /// The CPU NdArray backend (default).
    #[default]
    Ndarray,
    /// The wgpu GPU backend (needs `--features wgpu`).
    Wgpu,
    /// Burn's Flex CPU backend (needs `--features flex`); the convolutions run the same fused
    /// kernel as on NdArray.
    Flex,
}

impl std::str::FromStr for BackendKind {
    type Err = DeviceError;
    fn from_str(s: &str) -> Result<Self, DeviceError> {
        match s {
            "ndarray" | "cpu" => Ok(BackendKind::Ndarray),
            "wgpu" | "gpu" => Ok(BackendKind::Wgpu),
            "flex" => Ok(BackendKind::Flex),
            other => Err(DeviceError::UnknownBackend(other.to_string())),
        }
    }
}

// NdArray is deprecated in Burn 0.22 in favour of Flex; the design card keeps it the default.
/// The device of a backend, or an error naming the missing cargo feature.
#[allow(deprecated)]
pub fn device(kind: BackendKind) -> Result<Device, DeviceError> {
    match kind {
        BackendKind::Ndarray => Ok(Device::ndarray()),
        #[cfg(feature = "wgpu")]
        BackendKind::Wgpu => Ok(Device::wgpu(Default::default())),
        #[cfg(not(feature = "wgpu"))]
        BackendKind::Wgpu => Err(DeviceError::NotCompiled { backend: "wgpu" }),
        #[cfg(feature = "flex")]
        BackendKind::Flex => Ok(Device::flex()),
        #[cfg(not(feature = "flex"))]
        BackendKind::Flex => Err(DeviceError::NotCompiled { backend: "flex" }),
    }
}

/// The device a spec names: `ndarray` (or `cpu`): the CPU; `wgpu`: wgpu's default adapter;
/// `wgpu:N`: the N-th discrete GPU; `wgpu:integrated:N`, `wgpu:virtual:N`; `wgpu:cpu`: a
/// software adapter (Mesa's lavapipe). An error names the spec (and the missing feature).
pub fn device_from_spec(spec: &str) -> Result<Device, DeviceError> {
    let spec = spec.trim();
    let (backend, rest) = spec.split_once(':').map_or((spec, None), |(b, r)| (b, Some(r)));
    let kind: BackendKind = backend.parse().map_err(|e| DeviceError::spec(spec, e))?;
    match (kind, rest) {
        (BackendKind::Ndarray, None) => device(kind),
        (BackendKind::Ndarray | BackendKind::Flex, Some(_)) => {
            Err(DeviceError::spec(spec, format!("{backend} takes no index")))
        }
        (BackendKind::Flex, None) => device(kind).map_err(|e| DeviceError::spec(spec, e)),
        (BackendKind::Wgpu, rest) => wgpu_device(spec, rest),
    }
}

#[cfg(feature = "wgpu")]
fn wgpu_device(spec: &str, rest: Option<&str>) -> Result<Device, DeviceError> {
    use burn::tensor::DeviceKind;
    let index = |s: &str| s.parse::<usize>().map_err(|_| DeviceError::spec(spec, format!("`{s}` is not an index")));
    let kind = match rest.map(|r| r.split_once(':').map_or((r, None), |(a, b)| (a, Some(b)))) {
        None => DeviceKind::DefaultDevice,
        Some(("cpu", None)) => DeviceKind::Cpu,
        Some(("integrated", Some(i))) => DeviceKind::IntegratedGpu(index(i)?),
        Some(("virtual", Some(i))) => DeviceKind::VirtualGpu(index(i)?),
        Some((i, None)) => DeviceKind::DiscreteGpu(index(i)?),
        Some(_) => {
            return Err(DeviceError::spec(spec, "expected wgpu, wgpu:N, wgpu:integrated:N, wgpu:virtual:N or wgpu:cpu"))
        }
    };
    Ok(Device::wgpu(kind))
}

#[cfg(not(feature = "wgpu"))]
fn wgpu_device(spec: &str, _rest: Option<&str>) -> Result<Device, DeviceError> {
    device(BackendKind::Wgpu).map_err(|e| DeviceError::spec(spec, e))
}

/// Whether `device` (with or without autodiff) is the NdArray CPU device.
#[allow(deprecated)]
pub fn is_ndarray(device: &Device) -> bool {
    device.clone().inner() == Device::ndarray()
}

/// Whether `device` (with or without autodiff) is a host CPU backend that has the fused
/// convolution kernel ([`crate::conv::fused`]): NdArray, and Flex where it is compiled in.
pub fn is_host_cpu(device: &Device) -> bool {
    #[cfg(feature = "flex")]
    if device.clone().inner() == Device::flex() {
        return true;
    }
    is_ndarray(device)
}

/// Whether `device` (with or without autodiff) is on Burn's CubeCL backend (wgpu), which runs
/// the fused convolution as CubeCL kernels (`--features wgpu`).
pub fn is_cube(device: &Device) -> bool {
    #[cfg(feature = "wgpu")]
    return matches!(device.clone().inner().as_dispatch(), burn::backend::DispatchDevice::Cube(_));
    #[cfg(not(feature = "wgpu"))]
    {
        let _ = device;
        false
    }
}

/// Whether the fused convolution runs on `device`: the host CPU backends and the CubeCL one.
pub fn has_fused_kernel(device: &Device) -> bool {
    is_host_cpu(device) || is_cube(device)
}

/// Reads a float tensor back to the host as `f32` values (row-major), whatever its dtype.
pub fn host_f32<const D: usize>(t: burn::tensor::Tensor<D>) -> Vec<f32> {
    t.into_data().convert::<f32>().try_into_vec::<f32>().expect("a float tensor converted to f32 reads back as f32")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn device_specs_parse_or_name_the_problem() {
        assert!(is_ndarray(&device_from_spec("ndarray").unwrap()));
        assert!(is_ndarray(&device_from_spec(" cpu ").unwrap()));
        for (bad, says) in [("cuda", "unknown backend"), ("ndarray:1", "no index"), ("wgpu:x", "wgpu")] {
            let e = device_from_spec(bad).unwrap_err().to_string();
            assert!(e.contains(bad) && e.contains(says), "{bad}: {e}");
        }
        let e = device_from_spec("wgpu:integrated:z");
        assert!(e.is_err());
        #[cfg(not(feature = "wgpu"))]
        assert!(device_from_spec("wgpu:0").unwrap_err().to_string().contains("--features wgpu"));
        assert!(device_from_spec("flex:0").unwrap_err().to_string().contains("no index"));
        #[cfg(not(feature = "flex"))]
        assert!(device_from_spec("flex").unwrap_err().to_string().contains("--features flex"));
        #[cfg(feature = "flex")]
        {
            let flex = device_from_spec("flex").unwrap();
            assert!(is_host_cpu(&flex) && !is_ndarray(&flex));
        }
        assert!(is_host_cpu(&device_from_spec("cpu").unwrap()));
    }
}
