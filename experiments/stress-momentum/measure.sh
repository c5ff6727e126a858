#!/usr/bin/env bash
# Issue 47, part 2: the stress suite's wall-free momentum cases (free-fall, weightless) on the
# committed models, ASCC and No-Sym, 200 frames each; reports in this directory.
#   DMCF=target/release/dmcf bash experiments/stress-momentum/measure.sh
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
root="$here/../.."
dmcf="${DMCF:-$root/target/release/dmcf}"
run() { # name config checkpoint (both from the repository root; "" for the config's [weights]) [scene]
  local extra=()
  [ -n "$3" ] && extra+=(--checkpoint "$root/$3")
  [ -n "${4:-}" ] && extra+=(--scene "$4")
  "$dmcf" stress "$root/$2" "${extra[@]}" --cases free-fall,weightless \
    --json "$here/$1.json" --out "$here/$1" || true
}
C=experiments/column1d-widened; L=experiments/liquid3d-two-level
run column1d-ascc $C/column1d-20k-widegrav.toml $C/checkpoints/column1d-20k-widegrav/best.ckpt
run column1d-nosym experiments/column1d-widened/column1d-10k-widegrav-nosym.toml $C/checkpoints/column1d-10k-widegrav-nosym/best.ckpt
run liquid3d-2levels-ascc $L/liquid3d-2levels-18k-widegrav.toml $L/checkpoints/liquid3d-2levels-18k-widegrav/best.ckpt
run dmcf-liquid3d-published configs/dmcf-liquid3d-pretrained.toml "" "$root/data/liquid3d-small-eval/test/sim_0001_00.msgpack.zst"
