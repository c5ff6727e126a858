#!/usr/bin/env bash
# Issue 47, part 2: the stress suite's wall-free momentum cases (free-fall, weightless) on the
# committed models, ASCC and No-Sym, 200 frames each; reports in this directory.
#   DMCF=target/release/dmcf bash experiments/stress-momentum/measure.sh
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
root="$here/../.."
dmcf="${DMCF:-$root/target/release/dmcf}"
run() { # name config checkpoint-under-models/ (or "" for the config's [weights]) [scene]
  local extra=()
  [ -n "$3" ] && extra+=(--checkpoint "$root/models/$3")
  [ -n "${4:-}" ] && extra+=(--scene "$4")
  "$dmcf" stress "$root/configs/$2" "${extra[@]}" --cases free-fall,weightless \
    --json "$here/$1.json" --out "$here/$1" || true
}
run column1d-ascc column1d-20k-widegrav.toml column1d-20k-widegrav/best.ckpt
run column1d-nosym column1d-10k-widegrav-nosym.toml column1d-10k-widegrav-nosym/best.ckpt
run liquid3d-2levels-ascc liquid3d-2levels-18k-widegrav.toml liquid3d-2levels-18k-widegrav/best.ckpt
run dmcf-liquid3d-published dmcf-liquid3d-pretrained.toml "" "$root/data/liquid3d-small-eval/test/sim_0001_00.msgpack.zst"
