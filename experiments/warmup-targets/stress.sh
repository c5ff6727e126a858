#!/usr/bin/env bash
# The stress suite on each run's best checkpoint, on the first and the largest (40-particle)
# column test scene; reports beside each run (runs/<run>/stress-<scene>.json).
#   DMCF=target/release/dmcf bash experiments/warmup-targets/stress.sh
set -uo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
root="$here/../.."
dmcf="${DMCF:-$root/target/release/dmcf}"
for run in "$here"/runs/*/; do
  run="${run%/}"
  [ -f "$run/best.ckpt" ] || continue
  for scene in "$root"/data/column1d-eval/test/sim_0000_00.msgpack.zst "$root"/data/column1d-eval/test/sim_0002_00.msgpack.zst; do
    name="$(basename "$scene" .msgpack.zst)"
    "$dmcf" stress "$root/configs/column1d-10k-widegrav-outr4.toml" --checkpoint "$run/best.ckpt" --scene "$scene" \
      --json "$run/stress-$name.json" --out "$run/stress-$name" > "$run/stress-$name.txt" 2>&1
    echo "$(basename "$run") $name: exit $?"
  done
done
