#!/usr/bin/env bash
# Issue 47, part 1: which frames should the unrolled steps after a warm-up be compared with?
# `after` (ours: the frames the state has reached) or `dmcf` (the original's: one frame behind
# after a full warm-up, and the warm-up's density test one frame behind too). The same 1D
# training (experiments/column1d-widened/column1d-10k-widegrav-outr4.toml: 10k steps, warm-up up to 5/10/20 frames
# from step 2000/4000/6000) is run under each rule with training seeds 0 and 1, each evaluated
# by `dmcf train` on the column test scenes. Runs go to experiments/warmup-targets/runs/
# (not committed); results.md holds the figures.
#   DMCF=target/release/dmcf bash experiments/warmup-targets/run.sh
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
root="$here/../.."
dmcf="${DMCF:-$root/target/release/dmcf}"
for seed in ${SEEDS:-0 1}; do
  for rule in ${RULES:-after dmcf}; do
    out="$here/runs/$rule-seed$seed"
    resume=()
    [ -f "$out/last.ckpt" ] && resume=(--resume)
    "$dmcf" train "$root/configs/column1d-10k-widegrav-outr4.toml" "${resume[@]}" \
      --set "train.seed=$seed" --set "train.warmup_targets=$rule" \
      --set train.keep_checkpoints=false --set "train.out=$out"
  done
done
