#!/usr/bin/env bash
# Issue 53: what a GNS step costs against the paper's 2D ASCC network on this machine, with any
# background training paused (SIGSTOP/SIGCONT: it resumes exactly where it was).
#   1. inference per frame: `dmcf bench` of both networks on the first test scene (289 fluid
#      particles, 614 walls), 50 frames, fastest of 3;
#   2. training: 30 fresh steps of each arm's `dmcf train` (this folder's schedule: T 3, no warm-up,
#      batch 2, 2 workers), median over steps 6-30.
#   DMCF=target/release/dmcf bash experiments/equal-budget/measure_gns_cost.sh ASCC_CKPT GNS_CKPT
# (any checkpoints of the `ascc-paper` and `gns` arms: the time does not depend on the weights).
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
D="${DMCF:-$here/../../target/release/dmcf}"
ascc_ckpt="$1"
gns_ckpt="$2"
tmp="$(mktemp -d)"
pid=$(pgrep -f "dmcf[^ ]* train" || true)
trap '[ -n "$pid" ] && kill -CONT $pid; rm -rf "$tmp" "$here/.gns-cost.toml"' EXIT
[ -n "$pid" ] && kill -STOP $pid
# The gns arm of run.sh as a config file (bench takes configs, not --set per network).
sed 's|^preset = "obstacles2d"|preset = "gns2d"|; s|^jitter = 5e-4|jitter = 5e-4\nvelocity_noise = 0.12|' \
  "$here/obstacles2d.toml" > "$here/.gns-cost.toml"
"$D" bench "$here/obstacles2d.toml=$ascc_ckpt" "$here/.gns-cost.toml=$gns_ckpt" --frames 50 --repeat 3 --out "$tmp/bench" 2>&1 | tail -7
for arm in ascc gns; do
  cfg="$here/obstacles2d.toml"
  [ $arm = gns ] && cfg="$here/.gns-cost.toml"
  "$D" train "$cfg" --set train.steps=30 --set "train.out=$tmp/$arm" --set train.validate_every=1000 \
    --set train.checkpoint_every=1000 --set eval.frames=1 > "$tmp/$arm.log" 2>&1
  python3 - "$tmp/$arm/train.jsonl" "$arm" <<'PY'
import json, statistics, sys
rows = [json.loads(l) for l in open(sys.argv[1])]
s = [r["seconds"] for r in rows[5:]]
print(f"{sys.argv[2]}: steps 6-30 (T {rows[-1]['window']}, W {rows[-1]['warmup']}): median {statistics.median(s):.3f} s/step, min {min(s):.3f}")
PY
done
