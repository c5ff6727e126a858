#!/usr/bin/env bash
# Two `dmcf` binaries' training steps, alternately in rounds on the same machine: the paper's 2D
# network (experiments/equal-budget/obstacles2d.toml, `model.preset=obstacles2d`) in the late
# phase of its schedule (T = 5, warm-up up to 20 frames, batch 2 on 2 workers), STEPS fresh steps
# per run, median seconds per step over steps 4..STEPS. A background `dmcf … train` is paused
# (SIGSTOP) while it runs and continued after (it resumes exactly where it was).
#   bash scripts/train_ab.sh ROUNDS STEPS BIN_A BIN_B
# Needs the data set of that config (`dmcf train` generates it on first use).
set -euo pipefail
rounds="$1"; steps="$2"; bins=("$3" "$4")
cfg="$(cd "$(dirname "$0")/.." && pwd)/experiments/equal-budget/obstacles2d.toml"
tmp="$(mktemp -d)"
pid=$(pgrep -f "dmcf[^ ]* train" || true)
trap '[ -n "$pid" ] && kill -CONT $pid; rm -rf "$tmp"' EXIT
[ -n "$pid" ] && kill -STOP $pid
for r in $(seq "$rounds"); do
  for b in 0 1; do
    out="$tmp/run$b"
    rm -rf "$out"
    "${bins[$b]}" train "$cfg" --set model.preset=obstacles2d --set "train.out=$out" --set "train.steps=$steps" \
      --set 'train.windows=[5]' --set 'train.window_bounds=[]' --set 'train.warmup_max=[20]' \
      --set 'train.warmup_bounds=[]' --set train.validate_every=100000 --set train.checkpoint_every=100000 \
      --no-eval > "$tmp/log$b" 2>&1
    python3 - "$out/train.jsonl" "$r" "${bins[$b]}" <<'PY'
import json, statistics, sys
rows = [json.loads(l) for l in open(sys.argv[1])][3:]
s = [x["seconds"] for x in rows]
print(f"round {sys.argv[2]} {sys.argv[3]}: median {statistics.median(s):.3f} s/step, last loss {rows[-1]['loss']:.6f}")
PY
  done
done
