//! Checkpoints: the model's parameters, the optimiser state and the trainer's position in one
//! file, written to a temp file and renamed (a crash never leaves a half-written checkpoint).
//!
//! Layout: `DMCFCKPT1\n`, then three length-prefixed (u64 LE) blocks: JSON [`CheckpointMeta`],
//! the Burn module record (burnpack bytes), the Burn optimiser record (burnpack bytes; may be
//! empty for an inference-only export).

use std::path::Path;

use anyhow::{bail, Context, Result};
use burn::module::Module;
use burn::optim::ModuleOptimizer;
use burn::store::ModuleRecord;
use burn::tensor::Bytes;
use dmcf_core::Network;
use serde::{Deserialize, Serialize};

const MAGIC: &[u8] = b"DMCFCKPT1\n";

/// What the trainer needs to continue.
#[derive(Debug, Clone, Default, Serialize, Deserialize)]
pub struct CheckpointMeta {
    /// Optimiser steps done.
    pub step: usize,
    /// Best validation error so far (mean distance, metres).
    pub best_valid: Option<f64>,
    /// The `[model]` table the network was built from.
    pub model: toml::Table,
    /// The checkpoints this one is the parameter average of (`dmcf average`); empty for a
    /// trained checkpoint.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub averaged_from: Vec<String>,
}

/// Writes a checkpoint atomically.
pub fn save(path: &Path, meta: &CheckpointMeta, model: &Network, optim: Option<&ModuleOptimizer>) -> Result<()> {
    let m = model.clone().into_record().into_bytes().map_err(|e| anyhow::anyhow!("{e:?}"))?;
    let o = match optim {
        Some(o) => o.into_bytes().map_err(|e| anyhow::anyhow!("{e:?}"))?.to_vec(),
        None => Vec::new(),
    };
    let json = serde_json::to_vec(meta)?;
    let mut bytes = Vec::with_capacity(MAGIC.len() + 24 + json.len() + m.len() + o.len());
    bytes.extend_from_slice(MAGIC);
    for block in [&json[..], &m[..], &o[..]] {
        bytes.extend_from_slice(&(block.len() as u64).to_le_bytes());
        bytes.extend_from_slice(block);
    }
    // Written as every other output is: atomically, with the same permissions.
    dmcf_data::io::write_atomic(path, &bytes)?;
    Ok(())
}

/// A checkpoint read back: metadata and the raw records.
pub struct Loaded {
    pub meta: CheckpointMeta,
    model: Vec<u8>,
    optim: Vec<u8>,
}

/// Whether `path` starts like a `dmcf` checkpoint (for telling a checkpoint given where a
/// dataset file is expected from a corrupt dataset file).
pub fn is_checkpoint(path: &Path) -> bool {
    use std::io::Read;
    let mut head = [0u8; MAGIC.len()];
    std::fs::File::open(path).and_then(|mut f| f.read_exact(&mut head)).is_ok() && head == MAGIC
}

/// Reads a checkpoint; errors name the file and the block.
pub fn load(path: &Path) -> Result<Loaded> {
    let bytes = std::fs::read(path).with_context(|| format!("reading {}", path.display()))?;
    if !bytes.starts_with(MAGIC) {
        bail!("{}: not a dmcf checkpoint", path.display());
    }
    let mut at = MAGIC.len();
    let mut blocks = Vec::new();
    for name in ["metadata", "model", "optimizer"] {
        let len = bytes
            .get(at..at + 8)
            .map(|b| u64::from_le_bytes(b.try_into().unwrap()) as usize)
            .with_context(|| format!("{}: truncated before the {name} block", path.display()))?;
        at += 8;
        let block = bytes.get(at..at + len).with_context(|| format!("{}: truncated {name} block", path.display()))?;
        blocks.push(block.to_vec());
        at += len;
    }
    let meta: CheckpointMeta =
        serde_json::from_slice(&blocks[0]).with_context(|| format!("{}: bad metadata", path.display()))?;
    Ok(Loaded { meta, optim: blocks.pop().unwrap(), model: blocks.pop().unwrap() })
}

impl Loaded {
    /// Loads the parameters into `model` (built from the same config).
    pub fn model(&self, model: Network) -> Result<Network> {
        let rec = ModuleRecord::from_bytes(Bytes::from_bytes_vec(self.model.clone()))
            .map_err(|e| anyhow::anyhow!("checkpoint model record: {e:?}"))?;
        model.try_load_record(rec).map_err(|e| anyhow::anyhow!("checkpoint does not fit the model: {e:?}"))
    }

    /// The optimiser state loaded into `optim` (None when the checkpoint has none).
    pub fn optimizer(&self, optim: ModuleOptimizer) -> Result<ModuleOptimizer> {
        if self.optim.is_empty() {
            return Ok(optim);
        }
        optim
            .from_bytes(Bytes::from_bytes_vec(self.optim.clone()))
            .map_err(|e| anyhow::anyhow!("checkpoint optimizer record: {e:?}"))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use dmcf_core::network::{NetworkConfig, Preset};

    /// A checkpoint gets the permissions every other output gets (the umask's), not a
    /// temporary file's owner-only ones, and reads back.
    #[cfg(unix)]
    #[test]
    fn checkpoints_have_the_permissions_of_other_outputs() {
        use std::os::unix::fs::PermissionsExt;
        let d = tempfile::tempdir().unwrap();
        #[allow(deprecated)]
        let net = Network::init_seeded(&NetworkConfig::preset(Preset::Column1d), &burn::tensor::Device::ndarray(), 1);
        let ck = d.path().join("last.ckpt");
        save(&ck, &CheckpointMeta { step: 7, ..Default::default() }, &net, None).unwrap();
        dmcf_data::io::write_atomic(&d.path().join("eval.json"), b"{}").unwrap();
        let mode = |p: &Path| std::fs::metadata(p).unwrap().permissions().mode() & 0o777;
        assert_eq!(mode(&ck), mode(&d.path().join("eval.json")));
        assert_eq!(load(&ck).unwrap().meta.step, 7);
    }
}
