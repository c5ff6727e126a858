#!/usr/bin/env bash
# Issue 47, part 3, 2D: every arm of the equal-budget comparison, resumable (a run with a
# last.ckpt continues bit-exactly; runs/ is not committed, see README.md for what is kept).
#   DMCF=target/release/dmcf bash experiments/equal-budget/run.sh [ARM…]
# ARM is <variant>-<configuration>-seed<k>: variants ascc, nosym; configurations `paper`
# (WBC-SPH: 4 levels, out_scale dt²) and `2lvl` (2 levels, out_scale 1/128); and `cconv-seed<k>`
# (DeepLagrangianFluids' network in 2D, its own configuration), and `gns-seed<k>` (the graph network
# simulator, GNS's architecture and velocity noise; issue 53). Default: all twelve.
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
dmcf="${DMCF:-$here/../../target/release/dmcf}"

# The `--set`s of an arm (`nosym-…` arms also get `model.variant=nosym`, train_arms.sh).
arm_sets() {
  case "$1" in
    *-paper-*) echo "model.preset=obstacles2d" ;;
    *-2lvl-*) echo "model.radii=[0.01,0.02] model.strides=[1,2] model.channels=[[8],[16,8],[32,16],[32]] model.out_scale=[0.0078125,0.0078125,0.0]" ;;
    cconv-*) echo "model.preset=dlf model.dims=2 model.kernel_size=[1,4,4] model.radii=[0.01125] model.out_scale=[1.2e-4,1.2e-4,0.0] model.dt=0.0025" ;;
    gns-*) echo "model.preset=gns2d train.velocity_noise=0.12" ;;
    *) echo "unknown arm $1" >&2; exit 2 ;;
  esac
}

# shellcheck source=../train_arms.sh
source "$here/../train_arms.sh"
train_arms "$here" obstacles2d.toml "ascc-paper nosym-paper ascc-2lvl nosym-2lvl cconv gns" "$@"
