#!/usr/bin/env bash
# Issue 47, part 3, 3D: every arm of the equal-budget comparison, resumable (a run with a
# last.ckpt continues bit-exactly; see README.md for what is kept).
#   DMCF=target/release/dmcf bash experiments/equal-budget-3d/run.sh [ARM…]
# ARM is <variant>-seed<k>: `ascc` (the two-level 3D ASCC: radii 0.1 / 0.2 m, gravity-aligned
# frame and its acceleration as input, as in experiments/liquid3d-two-level), `nosym` (the same
# with a plain CConv output layer) and `cconv` (DeepLagrangianFluids' network, its own 3D
# configuration). Default: all six (seeds 0 and 1).
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
dmcf="${DMCF:-$here/../../target/release/dmcf}"

# The `--set`s of an arm (`nosym-…` arms also get `model.variant=nosym`, train_arms.sh).
arm_sets() {
  case "$1" in
    ascc-* | nosym-*) echo "model.radii=[0.1,0.2] model.strides=[1,2] model.channels=[[8],[16,8],[32,16],[32]] model.boundary_margin=0.8 model.rotation_normalisation=true model.use_acc=true" ;;
    cconv-*) echo "model.preset=dlf" ;;
    *) echo "unknown arm $1" >&2; exit 2 ;;
  esac
}

# shellcheck source=../train_arms.sh
source "$here/../train_arms.sh"
train_arms "$here" liquid3d.toml "ascc nosym cconv" "$@"
