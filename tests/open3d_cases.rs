//! Every Open3D `ContinuousConv` / DMCF ASCC case of `tests/fixtures/cconv` (01–07b): our
//! neighbour counts equal Open3D's exactly and our outputs equal `expected` within
//! `|out − expected| ≤ 1e-5·max|expected| + 1e-4·|expected|`. On the CPU (the fused host
//! kernel) and, with `--features wgpu`, on wgpu (the CubeCL kernels; `mod on_wgpu`).

mod common;

use burn::tensor::{DType, Device, Tensor, TensorData};
use common::{worst_ratio, Fixture};
use dmcf_core::{
    fixed_radius_search, Ascc, AsccConfig, CConv, CConvConfig, CoordinateMapping, DeviceStencil, Interpolation, Window,
};
use serde_json::Value;

struct Case {
    name: &'static str,
    fx: Fixture,
    json: Value,
}

fn case(name: &'static str) -> Case {
    let fx = Fixture::open(&format!("cconv/case_{name}.safetensors"));
    let path = common::fixture(&format!("cconv/case_{name}.json"));
    let json = serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap();
    Case { name, fx, json }
}

fn tensor<const D: usize>(fx: &Fixture, name: &str, device: &Device) -> Tensor<D> {
    let (shape, v) = fx.f32(name);
    Tensor::from_data(TensorData::new(v, shape), device)
}

fn enum_of<T: serde::de::DeserializeOwned>(v: &Value) -> T {
    serde_json::from_value(v.clone()).unwrap()
}

/// Runs one case on `device` and returns the worst error/bound ratio.
fn run(c: &Case, device: &Device) -> f64 {
    let device = device.clone();
    let j = &c.json;
    let (_, extent) = c.fx.f32("extent");
    let radius = extent[0] * 0.5;
    let inp = c.fx.points("inp_positions");
    let out_pos = c.fx.points("out_positions");
    let ignore = j["ignore_query_points"].as_bool().unwrap();
    let nl = fixed_radius_search(&inp, &out_pos, radius, ignore).unwrap();
    let counts: Vec<i64> = nl.counts().iter().map(|&n| n as i64).collect();
    assert_eq!(counts, c.fx.i64("neighbors_count"), "case {}: neighbour counts differ from Open3D's", c.name);

    let ks: Vec<usize> = serde_json::from_value(j["kernel_size"].clone()).unwrap();
    let kernel_size = [ks[0], ks[1], ks[2]];
    let window: Window = match j["window"].as_str().unwrap() {
        "none" => Window::None,
        w => enum_of(&Value::String(w.into())),
    };
    let mapping: CoordinateMapping = enum_of(&j["coordinate_mapping"]);
    let interpolation: Interpolation = enum_of(&j["interpolation"]);
    let align_corners = j["align_corners"].as_bool().unwrap();
    let feats = tensor::<2>(&c.fx, "inp_features", &device);
    let cin = j["Cin"].as_u64().unwrap() as usize;
    let cout = j["Cout"].as_u64().unwrap() as usize;

    let result = if j.get("ascc").is_some() {
        let sym_axis = j["ascc"]["sym_axis"].as_u64().unwrap() as usize;
        let cfg = AsccConfig {
            in_channels: cin,
            out_channels: cout,
            kernel_size,
            radius,
            sym_axis,
            coordinate_mapping: mapping,
            interpolation,
            align_corners,
            window,
        };
        let layer = Ascc::from_half_kernel(cfg.clone(), tensor(&c.fx, "half_kernel", &device)).unwrap();
        // The full kernel we build equals the one the reference built from the same half.
        let full: Vec<f32> = layer.kernel().into_data().convert::<f32>().try_into_vec::<f32>().unwrap();
        assert_eq!(full, c.fx.f32("kernel").1, "case {}: antisymmetric kernel construction", c.name);
        let st = DeviceStencil::new(cfg.stencil(&nl), &device, DType::F32);
        layer.forward(feats, &st)
    } else {
        let cfg = CConvConfig {
            in_channels: cin,
            out_channels: cout,
            kernel_size,
            radius,
            coordinate_mapping: mapping,
            interpolation,
            align_corners,
            normalize: j["normalize"].as_bool().unwrap(),
            window,
            ignore_query_point: ignore,
            bias: j["use_bias"].as_bool().unwrap(),
            offset: [0.0; 3],
        };
        let bias = cfg.bias.then(|| tensor::<1>(&c.fx, "bias", &device));
        let layer = CConv::from_tensors(cfg.clone(), tensor(&c.fx, "kernel", &device), bias).unwrap();
        let st = DeviceStencil::new(cfg.stencil(&nl), &device, DType::F32);
        layer.forward(feats, &st)
    };
    let got: Vec<f32> = result.into_data().convert::<f32>().try_into_vec::<f32>().unwrap();
    let ratio = worst_ratio(&got, &c.fx.f32("expected").1);
    eprintln!("case {} on {device:?}: worst |err|/bound = {ratio:.4}", c.name);
    ratio
}

/// One test per case on the CPU, and the same in `on_wgpu` with `--features wgpu`.
macro_rules! cases {
    ($($test:ident => $name:literal),* $(,)?) => {
        $(
            #[test]
            fn $test() {
                #[allow(deprecated)]
                check($name, &Device::ndarray());
            }
        )*

        #[cfg(feature = "wgpu")]
        mod on_wgpu {
            $(
                #[test]
                fn $test() {
                    let device = dmcf_core::device::device(dmcf_core::device::BackendKind::Wgpu).unwrap();
                    super::check($name, &device);
                }
            )*
        }
    };
}

fn check(name: &'static str, device: &Device) {
    let c = case(name);
    let r = run(&c, device);
    assert!(r <= 1.0, "case {}: error exceeds the tolerance by {r:.3}×", c.name);
}

cases! {
    case_01_3d_volume_preserving => "01",
    case_02_3d_separate_sets => "02",
    case_03_2d => "03",
    case_04_1d => "04",
    case_05_radial_nearest_normalize => "05",
    case_06_identity_linear_border => "06",
    case_06b_identity_linear_border_no_align => "06b",
    case_07a_ascc_3d => "07a",
    case_07b_ascc_2d => "07b",
}
