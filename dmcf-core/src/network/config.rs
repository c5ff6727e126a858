//! [`NetworkConfig`]: every setting of the networks, with the reference configurations of
//! docs/method.md §5 as presets (TOML files in `presets/`, compiled in).
//!
//! A user's `[model]` table names a `preset` and overrides any of its keys; the merged table
//! is deserialized with unknown keys rejected, so a misspelt key is an error naming it.

use serde::{Deserialize, Serialize};

use crate::filter::{CoordinateMapping, Interpolation, Window};
use crate::integrator::Integrator;
use crate::network::rotation::WeightlessFrame;

/// Which network.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Variant {
    /// The hierarchical network with the antisymmetric output layer (the paper's method).
    Ascc,
    /// The same network with a plain CConv output layer (the paper's "No Sym" / HRNet).
    Nosym,
    /// DeepLagrangianFluids' CConv network (single level).
    Cconv,
    /// The graph network simulator of Sanchez-Gonzalez et al. 2020 (no convolutions; settings
    /// in `[model.gns]`).
    Gns,
}

/// Settings of the `gns` variant (`[model.gns]`); the defaults are the GNS paper's.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct GnsConfig {
    /// Width of every latent vector and hidden layer (GNS: 128).
    pub latent: usize,
    /// Hidden layers of every MLP (GNS: 2).
    pub hidden_layers: usize,
    /// Message-passing steps M (GNS: 10).
    pub message_passing: usize,
    /// Velocities per fluid node C: the current one and the C − 1 before it (GNS: 5).
    pub velocities: usize,
    /// Width of the learned particle-type embedding (GNS: 16); the types are fluid and wall.
    pub type_embedding: usize,
}

impl Default for GnsConfig {
    fn default() -> Self {
        GnsConfig { latent: 128, hidden_layers: 2, message_passing: 10, velocities: 5, type_embedding: 16 }
    }
}

/// Features of boundary particles.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum BoundaryFeatures {
    /// `[1, n]` (DMCF).
    #[default]
    OnesNormals,
    /// `n` only (DLF).
    Normals,
}

/// The reference configurations (docs/method.md §5).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Preset {
    Liquid3d,
    Obstacles2d,
    Column1d,
    Dlf,
    /// GNS on the 2D obstacle scenes (connectivity radius 2.5 particle spacings).
    Gns2d,
    /// GNS on the 3D liquid scenes (connectivity radius 2 particle spacings).
    Gns3d,
}

impl Preset {
    /// The preset's TOML table.
    pub fn table(self) -> toml::Table {
        let text = match self {
            Preset::Liquid3d => include_str!("presets/liquid3d.toml"),
            Preset::Obstacles2d => include_str!("presets/obstacles2d.toml"),
            Preset::Column1d => include_str!("presets/column1d.toml"),
            Preset::Dlf => include_str!("presets/dlf.toml"),
            Preset::Gns2d => include_str!("presets/gns2d.toml"),
            Preset::Gns3d => include_str!("presets/gns3d.toml"),
        };
        text.parse().expect("compiled-in presets are valid TOML")
    }

    pub fn from_name(name: &str) -> Option<Preset> {
        toml::Value::String(name.into()).try_into().ok()
    }
}

/// Deserialises a TOML table; the error is `(key, message)`, the key being the dotted path of
/// the value that failed (an unknown key, an unknown variant, a wrong type: `radii[1]`).
pub fn from_toml_table<T: serde::de::DeserializeOwned>(table: toml::Table) -> Result<T, (String, String)> {
    serde_path_to_error::deserialize(toml::Value::Table(table)).map_err(|e| {
        let path = e.path().to_string();
        let msg = e.inner().message().to_string();
        // A failure at the top (no path) can only name its key in the message.
        let key = if path.is_empty() || path == "." { msg.split('`').nth(1).unwrap_or("?").to_string() } else { path };
        (key, msg)
    })
}

fn yes() -> bool {
    true
}
fn hysteresis() -> f32 {
    0.1
}
fn peak() -> Window {
    Window::Peak
}
fn out_kernel() -> [usize; 3] {
    [6, 6, 6]
}
fn hidden_kernel() -> [usize; 3] {
    [4, 4, 4]
}
fn one_level() -> Vec<usize> {
    vec![1]
}

/// All settings of a network (lengths metres, times seconds).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct NetworkConfig {
    /// `ascc`, `nosym`, `cconv` (DLF) or `gns`.
    pub variant: Variant,
    /// Spatial dimension 1, 2 or 3 (1D lives on y, 2D on x, y).
    pub dims: usize,
    /// Kernel of the hidden CConvs `[Kz, Ky, Kx]`.
    #[serde(default = "hidden_kernel")]
    pub kernel_size: [usize; 3],
    /// Kernel of the output layer (ASCC, or the No-Sym CConv).
    #[serde(default = "out_kernel")]
    pub output_kernel_size: [usize; 3],
    /// Search radius per level (`radii[0]` = r0, also the loss's radius and, unless
    /// `output_radius` is set, the output layer's; for `gns` the connectivity radius).
    pub radii: Vec<f32>,
    /// Radius of the output layer (ASCC or the No-Sym CConv), metres; default `radii[0]`
    /// (DMCF). A wider one gives every particle more pair partners, so that a load carried
    /// through pairs (a column's weight on its floor) is shared by more of them. Hierarchical
    /// variants only (an error for `cconv`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub output_radius: Option<f32>,
    /// Voxel stride per level (`strides[0]` = 1: the full point set).
    #[serde(default = "one_level")]
    pub strides: Vec<usize>,
    /// Base voxel size per axis (0 = axis collapsed); level s uses `voxel_size · strides[s]`.
    #[serde(default)]
    pub voxel_size: [f32; 3],
    /// Channels: `[[C0], layer 1 per level, …, last hierarchical layer (level 0 only)]`;
    /// for `cconv`, `[[C0], hidden…, [3]]` (single level); not used by `gns`.
    #[serde(default)]
    pub channels: Vec<Vec<usize>>,
    /// Voxel hysteresis in cells.
    #[serde(default = "hysteresis")]
    pub hysteresis: f32,
    /// Voxel lattice relative to the centroid.
    #[serde(default = "yes")]
    pub centralize: bool,
    /// Keep boundary particles within the fluid bbox ± this margin (default twice the widest
    /// radius).
    #[serde(default)]
    pub boundary_margin: Option<f32>,
    /// Drop boundary particles outside the fluid bbox ± margin (DMCF); DLF uses all.
    #[serde(default = "yes")]
    pub boundary_filter: bool,
    /// Per-axis output scale: `Δx = out_scale ⊙ out` (not used by `gns`, whose output is an
    /// acceleration de-normalised with the data's statistics).
    #[serde(default)]
    pub out_scale: [f32; 3],
    /// Rotate inputs so gravity points to −y, outputs back (scenes with varying gravity).
    #[serde(default)]
    pub rotation_normalisation: bool,
    /// The frame of the normalisation without gravity (below 1e-9 m/s²): `world` or `velocity`.
    #[serde(default)]
    pub weightless_frame: WeightlessFrame,
    /// Add the gravity vector to the fluid features.
    #[serde(default)]
    pub use_acc: bool,
    /// Position update around the network.
    #[serde(default)]
    pub integrator: Integrator,
    /// Time step, seconds.
    pub dt: f32,
    /// Gravity when a scene gives none, m/s².
    pub gravity: [f32; 3],
    #[serde(default)]
    pub coordinate_mapping: CoordinateMapping,
    #[serde(default)]
    pub interpolation: Interpolation,
    /// Window of the hidden CConvs.
    #[serde(default)]
    pub window: Window,
    /// Window of the output layer.
    #[serde(default = "peak")]
    pub output_window: Window,
    /// Whether the hidden CConvs drop the query point (DLF: yes; DMCF: no).
    #[serde(default)]
    pub fluid_ignore_query_point: bool,
    #[serde(default)]
    pub boundary_features: BoundaryFeatures,
    /// Drop every coarse level from the first one with fewer points than this on (its voxel
    /// sample of the scene), with all convolutions from and to it; 0 (the default) keeps
    /// every level. An approximation, not an exact skip: a level of even one point feeds every
    /// level-0 point within its radius, so the step changes. It saves the dropped levels'
    /// searches and layers; `dmcf bench --drop-levels N` measures both. Hierarchical
    /// variants only (an error for `cconv`).
    #[serde(default)]
    pub min_level_points: usize,
    /// Settings of the `gns` variant (GNS's defaults when absent; an error for the others).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub gns: Option<GnsConfig>,
}

/// A config problem, naming the key.
#[derive(Debug, Clone, thiserror::Error, PartialEq)]
#[error("model.{key}: {message}")]
pub struct NetworkConfigError {
    pub key: String,
    pub message: String,
}

fn err(key: &str, message: impl Into<String>) -> NetworkConfigError {
    NetworkConfigError { key: key.into(), message: message.into() }
}

impl NetworkConfig {
    /// A preset as is.
    pub fn preset(preset: Preset) -> Self {
        Self::from_table(preset.table()).expect("compiled-in presets are valid")
    }

    /// From a `[model]` table: `preset = "…"` (optional) supplies the defaults, every other key
    /// overrides it. Unknown keys are an error naming the key.
    pub fn from_table(table: toml::Table) -> Result<Self, NetworkConfigError> {
        let mut table = table;
        let mut merged = match table.remove("preset") {
            Some(toml::Value::String(name)) => Preset::from_name(&name)
                .ok_or_else(|| {
                    err(
                        "preset",
                        format!("unknown preset '{name}' (liquid3d, obstacles2d, column1d, dlf, gns2d, gns3d)"),
                    )
                })?
                .table(),
            Some(other) => return Err(err("preset", format!("must be a string, got {other}"))),
            None => toml::Table::new(),
        };
        for (k, v) in table {
            merged.insert(k, v);
        }
        let cfg: NetworkConfig = from_toml_table(merged).map_err(|(key, msg)| err(&key, msg))?;
        cfg.validate()?;
        Ok(cfg)
    }

    /// Checks consistency; the error names the key.
    pub fn validate(&self) -> Result<(), NetworkConfigError> {
        if !(1..=3).contains(&self.dims) {
            return Err(err("dims", format!("must be 1, 2 or 3, got {}", self.dims)));
        }
        let levels = self.radii.len();
        if levels == 0 {
            return Err(err("radii", "needs at least one radius"));
        }
        if self.radii.iter().any(|r| !(r.is_finite() && *r > 0.0)) {
            return Err(err("radii", format!("must be positive, got {:?}", self.radii)));
        }
        if self.variant == Variant::Gns {
            return self.validate_gns();
        }
        if self.strides.len() != levels || self.strides.first() != Some(&1) || self.strides.contains(&0) {
            return Err(err(
                "strides",
                format!("needs one stride per radius, starting with 1, got {:?}", self.strides),
            ));
        }
        if self.gns.is_some() {
            return Err(err("gns", "settings of the gns variant only"));
        }
        if self.out_scale.iter().all(|s| *s == 0.0) {
            return Err(err("out_scale", "must be set (non-zero on some axis)"));
        }
        if self.channels.len() < 2 || self.channels[0].len() != 1 {
            return Err(err("channels", "needs [[C0], …] with at least one more layer"));
        }
        if self.channels.iter().any(|l| l.is_empty() || l.len() > levels || l.contains(&0)) {
            return Err(err("channels", format!("each layer lists 1..={levels} positive widths (one per level)")));
        }
        if self.channels.last().map(|l| l.len()) != Some(1) {
            return Err(err("channels", "the last layer must have level 0 only"));
        }
        if self.variant == Variant::Cconv && self.channels.iter().any(|l| l.len() != 1) {
            return Err(err("channels", "the cconv (DLF) variant has one level per layer"));
        }
        if self.variant == Variant::Cconv && self.channels.last() != Some(&vec![3]) {
            return Err(err("channels", "the cconv (DLF) variant ends with [3]"));
        }
        if self.variant == Variant::Cconv && self.min_level_points > 0 {
            return Err(err("min_level_points", "the cconv (DLF) variant has one level: there is none to drop"));
        }
        if let Some(r) = self.output_radius {
            if self.variant == Variant::Cconv {
                return Err(err("output_radius", "the cconv (DLF) variant has no separate output layer"));
            }
            if !(r.is_finite() && r > 0.0) {
                return Err(err("output_radius", format!("must be positive, got {r}")));
            }
        }
        if !(self.dt.is_finite() && self.dt > 0.0) {
            return Err(err("dt", format!("must be positive, got {}", self.dt)));
        }
        if self.variant != Variant::Cconv && self.output_kernel_size[1] % 2 != 0 {
            return Err(err("output_kernel_size", "must be even along y (the ASCC's sym axis)"));
        }
        if self.voxel_size.iter().any(|v| !(v.is_finite() && *v >= 0.0)) {
            return Err(err("voxel_size", "must be ≥ 0"));
        }
        if levels > 1 && self.voxel_size.iter().all(|v| *v < crate::voxel::MIN_VOXEL) {
            return Err(err("voxel_size", "coarse levels need a positive voxel size on some axis"));
        }
        Ok(())
    }

    /// What the `gns` variant needs: one radius (the connectivity radius), its own settings
    /// positive, none of the hierarchical networks' options.
    fn validate_gns(&self) -> Result<(), NetworkConfigError> {
        if self.radii.len() != 1 || self.strides != [1] {
            return Err(err("radii", "gns has one connectivity radius (radii = [R], strides = [1])"));
        }
        let g = self.gns();
        for (key, v) in [
            ("gns.latent", g.latent),
            ("gns.hidden_layers", g.hidden_layers),
            ("gns.velocities", g.velocities),
            ("gns.type_embedding", g.type_embedding),
        ] {
            if v == 0 {
                return Err(err(key, "must be positive"));
            }
        }
        for (key, set) in [
            ("output_radius", self.output_radius.is_some()),
            ("min_level_points", self.min_level_points > 0),
            ("rotation_normalisation", self.rotation_normalisation),
        ] {
            if set {
                return Err(err(key, "not an option of the gns variant"));
            }
        }
        Ok(())
    }

    /// The `gns` settings (the defaults when not given).
    pub fn gns(&self) -> GnsConfig {
        self.gns.unwrap_or_default()
    }

    /// The axes the problem uses: 1D y, 2D x and y, 3D all.
    pub fn active_axes(&self) -> &'static [usize] {
        active_axes(self.dims)
    }

    /// The output layer's radius: `output_radius`, else r0.
    pub fn output_radius(&self) -> f32 {
        self.output_radius.unwrap_or(self.radii[0])
    }

    /// The widest radius of any layer (the levels' and the output layer's), metres.
    pub fn widest_radius(&self) -> f32 {
        self.radii.iter().copied().fold(self.output_radius(), f32::max)
    }

    /// How far the points one fluid row's correction depends on can lie from it along any axis,
    /// metres: the radii of the longest chain of layers its output reads through, plus, with
    /// coarse levels, the reach of a coarse node's existence ((1 + hysteresis) voxels of the
    /// coarsest level: the points that mark a node lie that close to it). A decomposed scene
    /// whose parts carry this much of their neighbours' particles computes every owned row as
    /// the whole scene does ([`crate::domain`]).
    pub fn receptive_field(&self) -> f32 {
        let r0 = self.radii[0];
        match self.variant {
            // Layer 0 and each further layer read within r0.
            Variant::Cconv => self.channels.len() as f32 * r0,
            // Each message-passing step reaches one edge (R = r0) further.
            Variant::Gns => self.gns().message_passing as f32 * r0,
            Variant::Ascc | Variant::Nosym => {
                let hidden: f32 = (1..self.channels.len())
                    .map(|layer| {
                        let levels = |l: usize| self.channels[l].len();
                        (0..levels(layer))
                            .flat_map(|o| (0..levels(layer - 1)).map(move |i| (o, i)))
                            .map(|(o, i)| self.radii[o.max(i)])
                            .fold(0.0, f32::max)
                    })
                    .sum();
                let coarse = self
                    .strides
                    .iter()
                    .skip(1)
                    .map(|&s| (1.0 + self.hysteresis) * s as f32 * self.voxel_size.iter().copied().fold(0.0, f32::max))
                    .fold(0.0, f32::max);
                r0 + hidden + self.output_radius() + coarse
            }
        }
    }

    /// Boundary margin around the fluid bbox (default `2 · widest_radius()`).
    pub fn margin(&self) -> f32 {
        self.boundary_margin.unwrap_or(2.0 * self.widest_radius())
    }

    /// Channels of the fluid features `[1, v (3)] (+ g (3))`.
    pub fn fluid_in_channels(&self) -> usize {
        4 + if self.use_acc { 3 } else { 0 }
    }

    /// Channels of the boundary features.
    pub fn boundary_in_channels(&self) -> usize {
        match self.boundary_features {
            BoundaryFeatures::OnesNormals => 4,
            BoundaryFeatures::Normals => 3,
        }
    }
}

/// The coordinates a `dims`-dimensional problem uses.
pub fn active_axes(dims: usize) -> &'static [usize] {
    match dims {
        1 => &[1],
        2 => &[0, 1],
        _ => &[0, 1, 2],
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The receptive fields, worked out by hand from the presets (metres): the chain of the
    /// widest radius per layer, plus (1 + h) coarsest voxels where there are coarse levels.
    #[test]
    fn receptive_fields_of_the_presets() {
        let cases = [
            // r0 + 4 layers at r3 + output r0 + 1.1 · 8 · 5 mm.
            (Preset::Obstacles2d, 0.01 + 4.0 * 0.08 + 0.01 + 1.1 * 8.0 * 0.005),
            // r0 + 3 layers at r2 + output r0 + 1.1 · 4 · 25 mm.
            (Preset::Liquid3d, 0.1 + 3.0 * 0.4 + 0.1 + 1.1 * 4.0 * 0.025),
            // Layer 0 and 3 further layers at r.
            (Preset::Dlf, 4.0 * 0.1125),
            // 10 message-passing steps of R.
            (Preset::Gns2d, 10.0 * 0.0125),
            (Preset::Gns3d, 10.0 * 0.1),
        ];
        for (p, want) in cases {
            let got = NetworkConfig::preset(p).receptive_field();
            assert!((got - want).abs() <= 1e-6, "{p:?}: {got} m, expected {want}");
        }
    }

    #[test]
    fn presets_parse_and_validate() {
        for p in [Preset::Liquid3d, Preset::Obstacles2d, Preset::Column1d, Preset::Dlf, Preset::Gns2d, Preset::Gns3d] {
            NetworkConfig::preset(p).validate().unwrap();
        }
    }

    #[test]
    fn overrides_and_unknown_keys() {
        let t: toml::Table = "preset = 'liquid3d'\nvariant = 'nosym'\ndt = 0.01".parse().unwrap();
        let c = NetworkConfig::from_table(t).unwrap();
        assert_eq!(c.variant, Variant::Nosym);
        assert_eq!(c.dt, 0.01);
        assert_eq!(c.radii, vec![0.1, 0.2, 0.4]);
        assert_eq!(c.min_level_points, 0, "every level is kept by default");
        let t: toml::Table = "preset = 'liquid3d'\nmin_level_points = 500".parse().unwrap();
        assert_eq!(NetworkConfig::from_table(t).unwrap().min_level_points, 500);
        let t: toml::Table = "preset = 'dlf'\nmin_level_points = 500".parse().unwrap();
        assert_eq!(NetworkConfig::from_table(t).unwrap_err().key, "min_level_points");
        let t: toml::Table = "preset = 'liquid3d'\nradius = 0.1".parse().unwrap();
        let e = NetworkConfig::from_table(t).unwrap_err();
        assert_eq!(e.key, "radius", "{e}");
        let t: toml::Table = "preset = 'liquid3d'\nstrides = [1, 2]".parse().unwrap();
        assert_eq!(NetworkConfig::from_table(t).unwrap_err().key, "strides");
        let t: toml::Table = "preset = 'liquid4d'".parse().unwrap();
        assert_eq!(NetworkConfig::from_table(t).unwrap_err().key, "preset");
        // A wrong value names its key, not the value (an unknown variant, a wrong type).
        let t: toml::Table = "preset = 'liquid3d'\nweightless_frame = 'sideways'".parse().unwrap();
        let e = NetworkConfig::from_table(t).unwrap_err();
        assert_eq!(e.key, "weightless_frame", "{e}");
        assert!(e.message.contains("sideways") && e.message.contains("velocity"), "{e}");
        let t: toml::Table = "preset = 'liquid3d'\ndt = 'fast'".parse().unwrap();
        assert_eq!(NetworkConfig::from_table(t).unwrap_err().key, "dt");
        let t: toml::Table = "preset = 'liquid3d'\nradii = [0.1, 'x']".parse().unwrap();
        assert_eq!(NetworkConfig::from_table(t).unwrap_err().key, "radii[1]");
        let t: toml::Table = "preset = 'liquid3d'\nweightless_frame = 'velocity'".parse().unwrap();
        assert_eq!(NetworkConfig::from_table(t).unwrap().weightless_frame, WeightlessFrame::Velocity);
    }

    #[test]
    fn gns_settings_are_checked_by_name() {
        let c = NetworkConfig::preset(Preset::Gns2d);
        assert_eq!((c.variant, c.gns()), (Variant::Gns, GnsConfig::default()));
        let t: toml::Table = "preset = 'gns2d'\ngns = { latent = 64, message_passing = 3 }".parse().unwrap();
        let g = NetworkConfig::from_table(t).unwrap().gns();
        assert_eq!((g.latent, g.message_passing, g.velocities), (64, 3, 5));
        for (table, key) in [
            ("preset = 'gns2d'\ngns = { latent = 0 }", "gns.latent"),
            ("preset = 'gns2d'\ngns = { layers = 2 }", "gns.layers"),
            ("preset = 'gns2d'\nradii = [0.01, 0.02]", "radii"),
            ("preset = 'gns2d'\nrotation_normalisation = true", "rotation_normalisation"),
            ("preset = 'obstacles2d'\ngns = { latent = 64 }", "gns"),
            ("preset = 'obstacles2d'\nout_scale = [0.0, 0.0, 0.0]", "out_scale"),
        ] {
            let e = NetworkConfig::from_table(table.parse().unwrap()).unwrap_err();
            assert_eq!(e.key, key, "{table}: {e}");
        }
    }

    #[test]
    fn output_radius_defaults_to_r0_and_is_checked() {
        let c = NetworkConfig::preset(Preset::Column1d);
        assert_eq!((c.output_radius, c.output_radius()), (None, 0.01));
        // Unset, it is not written either: saved configs read back unchanged.
        assert!(!toml::to_string(&c).unwrap().contains("output_radius"));
        let t: toml::Table = "preset = 'column1d'\noutput_radius = 0.04".parse().unwrap();
        let c = NetworkConfig::from_table(t).unwrap();
        assert_eq!((c.output_radius(), c.radii[0]), (0.04, 0.01), "r0 (the loss's radius) stays");
        // The walls kept around the fluid reach twice the widest layer, the output one too.
        assert_eq!((c.widest_radius(), c.margin()), (0.08, 0.16));
        let wider = NetworkConfig { output_radius: Some(0.2), ..c.clone() };
        assert_eq!((wider.widest_radius(), wider.margin()), (0.2, 0.4));
        for (table, words) in [
            ("preset = 'column1d'\noutput_radius = 0.0", "positive"),
            ("preset = 'column1d'\noutput_radius = nan", "positive"),
            ("preset = 'dlf'\noutput_radius = 0.1", "cconv"),
        ] {
            let e = NetworkConfig::from_table(table.parse().unwrap()).unwrap_err();
            assert_eq!(e.key, "output_radius", "{e}");
            assert!(e.message.contains(words), "{e}");
        }
    }
}
