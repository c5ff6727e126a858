//! A run's directory (`train.out`): what belongs to a run, the previous run moved aside when a
//! fresh one starts there, the log cut back to a checkpoint on resume, checkpoint names.

use anyhow::{Context, Result};

/// The per-step log in a run's `train.out`: one JSON record per line.
pub(crate) const LOG_FILE: &str = "train.jsonl";

/// What a run leaves in its `train.out`: checkpoints, log, `dmcf train`'s test report, and
/// `dmcf eval`'s outputs (`eval-[sph-]<dataset>-<split>[.json]`, scored beside those weights).
pub(crate) fn is_run_output(name: &str) -> bool {
    matches!(name, "last.ckpt" | "best.ckpt" | LOG_FILE | "eval.json" | "eval")
        || name.starts_with("eval-")
        || name
            .strip_prefix("step")
            .and_then(|n| n.strip_suffix(".ckpt"))
            .and_then(|n| n.parse::<usize>().ok())
            .is_some_and(|step| step_checkpoint_name(step) == name)
}

/// The file name of the checkpoint kept for `step` (`train.keep_checkpoints`).
pub fn step_checkpoint_name(step: usize) -> String {
    format!("step{step}.ckpt")
}

/// A fresh run in a directory that holds an earlier run moves the earlier run's files into
/// `previous-N/` (nothing written is lost, and no stale checkpoint is taken for this run's).
pub(crate) fn archive_previous_run(out: &std::path::Path) -> Result<()> {
    // A missing directory holds nothing to move.
    let Ok(dir) = std::fs::read_dir(out) else { return Ok(()) };
    let names: Vec<String> = dir
        .filter_map(|e| e.ok())
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .filter(|n| is_run_output(n))
        .collect();
    if names.is_empty() {
        return Ok(());
    }
    let dest = (1..).map(|k| out.join(format!("previous-{k}"))).find(|d| !d.exists()).expect("a free name");
    std::fs::create_dir_all(&dest).with_context(|| format!("creating {}", dest.display()))?;
    for n in &names {
        let p = out.join(n);
        std::fs::rename(&p, dest.join(n)).with_context(|| format!("moving {} to {}", p.display(), dest.display()))?;
    }
    eprintln!("{} held an earlier run: moved to {} (use --resume to continue a run)", out.display(), dest.display());
    Ok(())
}

/// On resume, `train.jsonl` keeps only the records of the steps the checkpoint holds: a run
/// stopped after its last checkpoint has logged steps that the resumed run does again (the
/// same, as each step's randomness is seeded by its index), which would otherwise be logged
/// twice. Rewritten through a temporary file; a missing log is left missing.
pub(crate) fn trim_log(path: &std::path::Path, step: usize) -> Result<()> {
    let text = match std::fs::read_to_string(path) {
        Ok(text) => text,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(()),
        Err(e) => return Err(e).with_context(|| format!("reading {}", path.display())),
    };
    let kept = log_records_up_to(&text, step)
        .map_err(|(line, why)| anyhow::anyhow!("{}: line {line}: {why}; cannot resume its log", path.display()))?;
    if kept.len() != text.len() {
        dmcf_data::io::write_atomic(path, kept.as_bytes())?;
    }
    Ok(())
}

/// The lines of a training log (one JSON record with a `step` per line) up to and including
/// `step`. A last line without its newline is a record torn by a killed process and is dropped;
/// any other line that is not a record is an error `(line number, why)`.
pub(crate) fn log_records_up_to(text: &str, step: usize) -> std::result::Result<String, (usize, String)> {
    let mut kept = String::with_capacity(text.len());
    for (i, line) in text.split_inclusive('\n').enumerate() {
        if !line.ends_with('\n') {
            break;
        }
        let record: serde_json::Value = serde_json::from_str(line).map_err(|e| (i + 1, e.to_string()))?;
        let s = record.get("step").and_then(|s| s.as_u64()).ok_or((i + 1, "no `step`".to_string()))?;
        if s as usize <= step {
            kept.push_str(line);
        }
    }
    Ok(kept)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_resumed_log_keeps_the_checkpointed_steps_only() {
        let log = "{\"step\":1}\n{\"step\":2,\"loss\":0.5}\n{\"step\":3}\n{\"step\":4}\n";
        assert_eq!(log_records_up_to(log, 2).unwrap(), "{\"step\":1}\n{\"step\":2,\"loss\":0.5}\n");
        assert_eq!(log_records_up_to(log, 9).unwrap(), log, "nothing past the checkpoint: unchanged");
        let torn = "{\"step\":1}\n{\"step\":2}\n{\"st";
        assert_eq!(log_records_up_to(torn, 9).unwrap(), "{\"step\":1}\n{\"step\":2}\n");
        assert_eq!(log_records_up_to("{\"step\":1}\ngarbage\n{\"step\":2}\n", 9).unwrap_err().0, 2);
        let e = log_records_up_to("{\"loss\":1}\n", 9).unwrap_err();
        assert_eq!(e, (1, "no `step`".to_string()));
    }

    #[test]
    fn trimming_a_log_names_the_file_and_line() {
        let d = tempfile::tempdir().unwrap();
        let p = d.path().join("train.jsonl");
        trim_log(&p, 3).unwrap();
        assert!(!p.exists(), "a missing log stays missing");
        std::fs::write(&p, "{\"step\":3}\n{\"step\":4}\n").unwrap();
        trim_log(&p, 3).unwrap();
        assert_eq!(std::fs::read_to_string(&p).unwrap(), "{\"step\":3}\n");
        std::fs::write(&p, b"{\"step\":3}\n\xff\n").unwrap();
        let e = format!("{:#}", trim_log(&p, 3).unwrap_err());
        assert!(e.contains("reading") && e.contains("train.jsonl"), "a log that is not text: {e}");
        std::fs::write(&p, "{\"step\":3}\n[1]\n").unwrap();
        let e = trim_log(&p, 3).unwrap_err().to_string();
        assert!(e.contains("train.jsonl: line 2"), "{e}");
    }

    #[test]
    fn a_fresh_run_moves_the_previous_runs_files_aside() {
        let d = tempfile::tempdir().unwrap();
        archive_previous_run(d.path()).unwrap();
        assert!(!d.path().join("previous-1").exists(), "nothing to move in an empty directory");
        std::fs::write(d.path().join("last.ckpt"), b"old").unwrap();
        std::fs::write(d.path().join("train.jsonl"), b"{}").unwrap();
        archive_previous_run(d.path()).unwrap();
        assert_eq!(std::fs::read(d.path().join("previous-1/last.ckpt")).unwrap(), b"old");
        assert!(d.path().join("previous-1/train.jsonl").exists());
        assert!(!d.path().join("last.ckpt").exists());
        std::fs::write(d.path().join("best.ckpt"), b"older").unwrap();
        std::fs::write(d.path().join("eval-droplets2d-test.json"), b"{}").unwrap();
        std::fs::create_dir(d.path().join("eval-droplets2d-test")).unwrap();
        std::fs::write(d.path().join("evaluation-notes.txt"), b"mine").unwrap();
        std::fs::write(d.path().join(step_checkpoint_name(100)), b"kept").unwrap();
        std::fs::write(d.path().join("step-notes.ckpt"), b"mine").unwrap();
        archive_previous_run(d.path()).unwrap();
        assert!(d.path().join("previous-2/step100.ckpt").exists(), "kept step checkpoints move too");
        assert!(d.path().join("step-notes.ckpt").exists(), "a file the trainer does not write stays");
        assert!(d.path().join("previous-2/best.ckpt").exists(), "earlier archives are kept");
        assert!(d.path().join("previous-2/eval-droplets2d-test.json").exists(), "dmcf eval's reports move too");
        assert!(d.path().join("previous-2/eval-droplets2d-test").is_dir());
        assert!(d.path().join("evaluation-notes.txt").exists(), "files that are not the run's stay");
        assert!(d.path().join("previous-1/last.ckpt").exists(), "no archive moves into another");
    }
}
