//! Importing published weights from safetensors files, by the original variable names:
//! DeepLagrangianFluids' PyTorch state dict (`conv0_fluid.kernel`, `dense1.weight`, …) into the
//! `cconv` variant, and DMCF's TensorFlow variables (`model/convs/a/j/k/l/kernel`, …) into the
//! hierarchical `ascc` network. The mapping is code; every tensor's shape is checked, and every
//! tensor in the file must be used.

use std::collections::BTreeSet;
use std::path::Path;

use burn::module::{Param, ParamId};
use burn::nn::Linear;
use burn::prelude::*;
use burn::tensor::TensorData;
use safetensors::SafeTensors;

use crate::ascc::Ascc;
use crate::cconv::CConv;
use crate::network::config::{NetworkConfig, Variant};
use crate::network::hierarchy::{conv_slots, dense_slots, ConvSlot};
use crate::network::Network;

/// Why an import failed: the file and the tensor.
#[derive(Debug, thiserror::Error)]
pub enum ImportError {
    #[error("{file}: {message}")]
    File { file: String, message: String },
    #[error("{file}: tensor `{name}`: {message}")]
    Tensor { file: String, name: String, message: String },
}

/// The tensors of one safetensors file, as f32 host arrays, with the names not yet used.
struct Store<'a> {
    file: String,
    st: SafeTensors<'a>,
    unused: BTreeSet<String>,
}

impl<'a> Store<'a> {
    fn new(file: &Path, bytes: &'a [u8]) -> Result<Self, ImportError> {
        let file = file.display().to_string();
        let st = SafeTensors::deserialize(bytes)
            .map_err(|e| ImportError::File { file: file.clone(), message: format!("not a safetensors file: {e}") })?;
        let unused = st.names().into_iter().map(|s| s.to_string()).collect();
        Ok(Store { file, st, unused })
    }

    fn err(&self, name: &str, message: impl Into<String>) -> ImportError {
        ImportError::Tensor { file: self.file.clone(), name: name.into(), message: message.into() }
    }

    /// The tensor `name` as f32 values with its shape, checked against `shape`.
    fn take(&mut self, name: &str, shape: &[usize]) -> Result<Vec<f32>, ImportError> {
        let view = self.st.tensor(name).map_err(|_| self.err(name, "missing"))?;
        if view.dtype() != safetensors::Dtype::F32 {
            return Err(self.err(name, format!("dtype {:?}, expected F32", view.dtype())));
        }
        if view.shape() != shape {
            return Err(self.err(name, format!("shape {:?}, expected {shape:?}", view.shape())));
        }
        let v: Vec<f32> = view.data().chunks_exact(4).map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]])).collect();
        if let Some(i) = v.iter().position(|x| !x.is_finite()) {
            return Err(self.err(name, format!("element {i} is not finite")));
        }
        self.unused.remove(name);
        Ok(v)
    }

    fn finish(self, allowed_unused: &[&str]) -> Result<(), ImportError> {
        let left: Vec<_> = self.unused.iter().filter(|n| !allowed_unused.contains(&n.as_str())).cloned().collect();
        if left.is_empty() {
            Ok(())
        } else {
            Err(ImportError::File { file: self.file, message: format!("tensors not used by the network: {left:?}") })
        }
    }
}

fn tensor<const D: usize>(v: Vec<f32>, shape: [usize; D], device: &Device) -> Tensor<D> {
    Tensor::from_data(TensorData::new(v, shape), device)
}

fn load_conv(s: &mut Store, conv: &CConv, kernel: &str, bias: &str, device: &Device) -> Result<CConv, ImportError> {
    let c = &conv.config;
    let [kz, ky, kx] = c.kernel_size;
    let shape = [kz, ky, kx, c.in_channels, c.out_channels];
    let k = tensor(s.take(kernel, &shape)?, shape, device);
    let b = if c.bias { Some(tensor(s.take(bias, &[c.out_channels])?, [c.out_channels], device)) } else { None };
    CConv::from_tensors(c.clone(), k, b).map_err(|e| s.err(kernel, e.to_string()))
}

/// A dense layer from `[in, out]` (TF) or `[out, in]` (torch, `transposed`) weights.
fn load_dense(
    s: &mut Store,
    like: &Linear,
    weight: &str,
    bias: &str,
    transposed: bool,
    device: &Device,
) -> Result<Linear, ImportError> {
    let [cin, cout] = like.weight.val().dims();
    let w = if transposed {
        tensor(s.take(weight, &[cout, cin])?, [cout, cin], device).transpose()
    } else {
        tensor(s.take(weight, &[cin, cout])?, [cin, cout], device)
    };
    let b = tensor(s.take(bias, &[cout])?, [cout], device);
    Ok(Linear { weight: Param::from_tensor(w), bias: Some(Param::from_tensor(b)) })
}

fn read(path: &Path) -> Result<Vec<u8>, ImportError> {
    std::fs::read(path).map_err(|e| ImportError::File { file: path.display().to_string(), message: e.to_string() })
}

/// Loads DeepLagrangianFluids' `pretrained_model_weights` (PyTorch state dict as safetensors)
/// into a `cconv` network of `config` (e.g. the `dlf` preset). The buffers `gravity` and
/// `convX.offset` must be the config's gravity and zero.
pub fn import_dlf(path: &Path, config: &NetworkConfig, device: &Device) -> Result<Network, ImportError> {
    let bytes = read(path)?;
    let mut s = Store::new(path, &bytes)?;
    if config.variant != Variant::Cconv {
        return Err(ImportError::File { file: s.file, message: "DLF weights need model.variant = \"cconv\"".into() });
    }
    let mut net = Network::init(config, device);
    let dlf = net.dlf.as_mut().expect("cconv variant");
    dlf.conv0_fluid = load_conv(&mut s, &dlf.conv0_fluid, "conv0_fluid.kernel", "conv0_fluid.bias", device)?;
    dlf.conv0_obstacle =
        load_conv(&mut s, &dlf.conv0_obstacle, "conv0_obstacle.kernel", "conv0_obstacle.bias", device)?;
    dlf.dense0_fluid = load_dense(&mut s, &dlf.dense0_fluid, "dense0_fluid.weight", "dense0_fluid.bias", true, device)?;
    for i in 0..dlf.convs.len() {
        let k = i + 1;
        dlf.convs[i] = load_conv(&mut s, &dlf.convs[i], &format!("conv{k}.kernel"), &format!("conv{k}.bias"), device)?;
        dlf.denses[i] =
            load_dense(&mut s, &dlf.denses[i], &format!("dense{k}.weight"), &format!("dense{k}.bias"), true, device)?;
    }
    let g = s.take("gravity", &[3])?;
    if g.iter().zip(&config.gravity).any(|(a, b)| (a - b).abs() > 1e-6) {
        return Err(s.err("gravity", format!("{g:?} differs from model.gravity {:?}", config.gravity)));
    }
    for name in ["conv0_fluid", "conv0_obstacle"]
        .into_iter()
        .map(String::from)
        .chain((1..=dlf.convs.len()).map(|k| format!("conv{k}")))
    {
        let key = format!("{name}.offset");
        if s.st.tensor(&key).is_ok() {
            let o = s.take(&key, &[3])?;
            if o.iter().any(|&v| v != 0.0) {
                return Err(s.err(&key, format!("non-zero filter offset {o:?} is not supported")));
            }
        }
    }
    s.finish(&[])?;
    Ok(net)
}

/// Loads DMCF's TensorFlow variables (safetensors with the TF attribute paths, as
/// `liquid3d_weights.safetensors`) into an `ascc` network of `config` (e.g. `liquid3d`).
pub fn import_dmcf(path: &Path, config: &NetworkConfig, device: &Device) -> Result<Network, ImportError> {
    let bytes = read(path)?;
    let mut s = Store::new(path, &bytes)?;
    if config.variant != Variant::Ascc {
        return Err(ImportError::File { file: s.file, message: "DMCF weights need model.variant = \"ascc\"".into() });
    }
    let mut net = Network::init(config, device);
    let h = net.hier.as_mut().expect("ascc variant");
    h.fluid_conv = load_conv(&mut s, &h.fluid_conv, "model/fluid_convs/kernel", "model/fluid_convs/bias", device)?;
    h.obs_conv = load_conv(&mut s, &h.obs_conv, "model/obs_convs/kernel", "model/obs_convs/bias", device)?;
    h.fluid_dense =
        load_dense(&mut s, &h.fluid_dense, "model/fluid_dense/kernel", "model/fluid_dense/bias", false, device)?;
    h.obs_dense = load_dense(&mut s, &h.obs_dense, "model/obs_dense/kernel", "model/obs_dense/bias", false, device)?;
    for (k, slot) in conv_slots(config).iter().enumerate() {
        let p = dmcf_conv_prefix(slot);
        h.convs[k] = load_conv(&mut s, &h.convs[k], &format!("{p}/kernel"), &format!("{p}/bias"), device)?;
    }
    for (k, &(layer, level)) in dense_slots(config).iter().enumerate() {
        let p = dmcf_dense_prefix(layer, level);
        h.denses[k] = load_dense(&mut s, &h.denses[k], &format!("{p}/kernel"), &format!("{p}/bias"), false, device)?;
    }
    let ascc = h.ascc.as_ref().expect("ascc variant");
    let shape = ascc.config.half_kernel_shape();
    let half = tensor(s.take(DMCF_ASCC_KERNEL, &shape)?, shape, device);
    h.ascc =
        Some(Ascc::from_half_kernel(ascc.config.clone(), half).map_err(|e| s.err(DMCF_ASCC_KERNEL, e.to_string()))?);
    s.finish(&[])?;
    Ok(net)
}

/// DMCF's name of the ASCC's trainable half kernel.
const DMCF_ASCC_KERNEL: &str = "model/sym_convs/0/kernel";

/// DMCF's variable path of a hidden CConv (HRNet layer i = a + 1, output level j, sub-conv 0,
/// input level l: `model/convs/a/j/0/l`).
fn dmcf_conv_prefix(slot: &ConvSlot) -> String {
    format!("model/convs/{}/{}/0/{}", slot.layer - 1, slot.out_level, slot.in_level)
}

/// DMCF's variable path of a same-level dense of `layer` at `level`.
fn dmcf_dense_prefix(layer: usize, level: usize) -> String {
    format!("model/denses/{}/{}/0/{}", layer - 1, level, level)
}

/// A trainable tensor of the hierarchical `ascc` network under DMCF's variable name, as
/// [`import_dmcf`] reads it (the tensor itself is in the same layout as the file's).
#[derive(Debug, Clone)]
pub struct DmcfVariable {
    pub name: String,
    pub id: ParamId,
    pub shape: Vec<usize>,
}

fn variable<const D: usize>(name: String, p: &Param<Tensor<D>>) -> DmcfVariable {
    DmcfVariable { name, id: p.id, shape: p.val().dims().to_vec() }
}

fn conv_variables(v: &mut Vec<DmcfVariable>, c: &CConv, prefix: &str) {
    v.push(variable(format!("{prefix}/kernel"), &c.kernel));
    v.extend(c.bias.as_ref().map(|b| variable(format!("{prefix}/bias"), b)));
}

fn dense_variables(v: &mut Vec<DmcfVariable>, d: &Linear, prefix: &str) {
    v.push(variable(format!("{prefix}/kernel"), &d.weight));
    v.extend(d.bias.as_ref().map(|b| variable(format!("{prefix}/bias"), b)));
}

/// Every trainable tensor of an `ascc` network by its DMCF name, in the file's key order of
/// [`import_dmcf`] (input stage, hidden convs and denses, ASCC): what maps our parameters and
/// their gradients onto the original's variables. `None` for the other variants, which have no
/// DMCF counterpart.
pub fn dmcf_variables(net: &Network) -> Option<Vec<DmcfVariable>> {
    let h = net.hier.as_ref()?;
    let ascc = h.ascc.as_ref()?;
    let mut v = Vec::new();
    conv_variables(&mut v, &h.fluid_conv, "model/fluid_convs");
    conv_variables(&mut v, &h.obs_conv, "model/obs_convs");
    dense_variables(&mut v, &h.fluid_dense, "model/fluid_dense");
    dense_variables(&mut v, &h.obs_dense, "model/obs_dense");
    for (c, slot) in h.convs.iter().zip(conv_slots(&net.config)) {
        conv_variables(&mut v, c, &dmcf_conv_prefix(&slot));
    }
    for (d, (layer, level)) in h.denses.iter().zip(dense_slots(&net.config)) {
        dense_variables(&mut v, d, &dmcf_dense_prefix(layer, level));
    }
    v.push(variable(DMCF_ASCC_KERNEL.to_string(), &ascc.half_kernel));
    Some(v)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::network::Preset;

    /// The exported names and shapes are exactly the published file's tensors, and each
    /// names the parameter that was loaded from it.
    #[test]
    fn dmcf_variables_name_every_tensor_of_the_published_file() {
        #[allow(deprecated)]
        let dev = Device::ndarray();
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../tests/fixtures/dmcf/liquid3d_weights.safetensors");
        let cfg = NetworkConfig::preset(Preset::Liquid3d);
        let net = import_dmcf(&path, &cfg, &dev).unwrap();
        let vars = dmcf_variables(&net).unwrap();
        let bytes = std::fs::read(&path).unwrap();
        let st = SafeTensors::deserialize(&bytes).unwrap();
        let mut file: Vec<String> = st.names().into_iter().map(String::from).collect();
        file.sort();
        let mut ours: Vec<String> = vars.iter().map(|v| v.name.clone()).collect();
        ours.sort();
        assert_eq!(ours, file);
        for v in &vars {
            assert_eq!(st.tensor(&v.name).unwrap().shape(), v.shape.as_slice(), "{}", v.name);
        }
        // The ASCC's id is its half kernel's, whose values are the file's.
        let half = &net.hier.as_ref().unwrap().ascc.as_ref().unwrap().half_kernel;
        let var = vars.iter().find(|v| v.name == DMCF_ASCC_KERNEL).unwrap();
        assert_eq!(var.id, half.id);
        let want: Vec<f32> = st
            .tensor(DMCF_ASCC_KERNEL)
            .unwrap()
            .data()
            .chunks_exact(4)
            .map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]]))
            .collect();
        assert_eq!(crate::device::host_f32(half.val()), want);
        let nosym = Network::init(&NetworkConfig { variant: Variant::Nosym, ..cfg }, &dev);
        assert!(dmcf_variables(&nosym).is_none(), "No-Sym has no DMCF counterpart");
    }
}
