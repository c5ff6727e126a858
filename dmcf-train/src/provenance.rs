//! What a report was made from: the tool (version, commit, backends), the config and a hash of
//! its resolved settings, and the model (checkpoint and its step, published weights, or the SPH
//! baseline). Every JSON report of `eval`, `stress`, `linearise` and `bench` carries it under
//! `provenance`, so a figure can be traced to what made it.

use std::path::{Path, PathBuf};

use anyhow::Result;
use serde::Serialize;
use sha2::{Digest, Sha256};

use crate::train::config::TrainConfig;

/// The compiled-in backends.
#[cfg(all(feature = "wgpu", feature = "flex"))]
const BACKENDS: &str = "ndarray, wgpu, flex";
#[cfg(all(feature = "wgpu", not(feature = "flex")))]
const BACKENDS: &str = "ndarray, wgpu";
#[cfg(all(not(feature = "wgpu"), feature = "flex"))]
const BACKENDS: &str = "ndarray, flex";
#[cfg(not(any(feature = "wgpu", feature = "flex")))]
const BACKENDS: &str = "ndarray";

/// `dmcf --version`: the version, the commit built and the backends compiled in.
pub fn version() -> String {
    format!("{} (commit {}; backends: {BACKENDS})", env!("CARGO_PKG_VERSION"), env!("DMCF_COMMIT"))
}

#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct Provenance {
    /// `dmcf --version`.
    pub tool: String,
    pub config: PathBuf,
    /// SHA-256 of the resolved config (the file with its `--set` overrides, as the command
    /// ran it; JSON of every section).
    pub config_sha256: String,
    /// `checkpoint <path>`, `weights <path>`, `baseline sph`.
    pub model: String,
    /// The checkpoint's optimiser step.
    pub checkpoint_step: Option<usize>,
}

/// SHA-256 of `bytes`, hex.
pub fn sha256_hex(bytes: &[u8]) -> String {
    Sha256::digest(bytes).iter().map(|b| format!("{b:02x}")).collect()
}

impl Provenance {
    /// The provenance of a report on `cfg`'s model as the command loads it (`checkpoint`, else
    /// the config's weights, else the run's `best.ckpt`), or of a baseline.
    pub fn new(cfg: &TrainConfig, checkpoint: Option<&Path>, baseline: Option<&str>) -> Result<Self> {
        let settings = serde_json::to_vec(cfg)?;
        let best = cfg.train.out.join("best.ckpt");
        let (model, checkpoint_step) = match (baseline, checkpoint, &cfg.weights) {
            (Some(b), _, _) => (format!("baseline {b}"), None),
            (None, Some(ck), _) => {
                (format!("checkpoint {}", ck.display()), Some(crate::train::checkpoint::load(ck)?.meta.step))
            }
            (None, None, Some(w)) => (format!("weights {}", w.file.display()), None),
            (None, None, None) => (
                format!("checkpoint {}", best.display()),
                crate::train::checkpoint::load(&best).ok().map(|c| c.meta.step),
            ),
        };
        Ok(Provenance {
            tool: format!("dmcf {}", version()),
            config: cfg.file.clone(),
            config_sha256: sha256_hex(&settings),
            model,
            checkpoint_step,
        })
    }
}

/// Writes `report` (a JSON object) with `provenance` added (one [`Provenance`], or one per
/// model), through `write_atomic`.
pub fn write_report(path: &Path, report: &impl Serialize, provenance: &impl Serialize) -> Result<()> {
    let mut v = serde_json::to_value(report)?;
    if let Some(o) = v.as_object_mut() {
        o.insert("provenance".into(), serde_json::to_value(provenance)?);
    }
    dmcf_data::io::write_atomic(path, format!("{}\n", serde_json::to_string_pretty(&v)?).as_bytes())?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sha256_of_a_known_string() {
        assert_eq!(sha256_hex(b"abc"), "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad");
    }
}
