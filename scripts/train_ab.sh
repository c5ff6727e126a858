#!/usr/bin/env bash
# Two `dmcf` binaries' training steps, alternately in rounds on the same machine, late in the
# schedule (T = 5 in 2D and 3 in 3D, warm-up up to 20 frames, batch 2 on 2 workers), STEPS fresh
# steps per run, median seconds per step over steps 4..STEPS. A background `dmcf … train` is
# paused (SIGSTOP) while it runs and continued after (it resumes exactly where it was).
#   [CONFIG=paper|2d-2lvl|3d-2lvl] bash scripts/train_ab.sh ROUNDS STEPS BIN_A BIN_B
# CONFIG (default `paper`): the paper's 2D network (experiments/equal-budget/obstacles2d.toml,
# `model.preset=obstacles2d`); the released 2D two-level config
# (configs/obstacles2d-2levels-15k-outx1250-widegrav.toml); or the 3D two-level config
# (experiments/liquid3d-two-level/liquid3d-2levels-2k.toml). Needs the config's data set
# (`dmcf train` generates it on first use).
set -euo pipefail
rounds="$1"; steps="$2"; bins=("$3" "$4")
root="$(cd "$(dirname "$0")/.." && pwd)"
case "${CONFIG:-paper}" in
  paper) cfg="$root/experiments/equal-budget/obstacles2d.toml"; sets=(--set model.preset=obstacles2d); t=5 ;;
  2d-2lvl) cfg="$root/configs/obstacles2d-2levels-15k-outx1250-widegrav.toml"; sets=(); t=5 ;;
  3d-2lvl) cfg="$root/experiments/liquid3d-two-level/liquid3d-2levels-2k.toml"; sets=(); t=3 ;;
  *) echo "CONFIG must be paper, 2d-2lvl or 3d-2lvl" >&2; exit 2 ;;
esac
tmp="$(mktemp -d)"
pid=$(pgrep -f "dmcf[^ ]* (train|stress)" || true)
trap '[ -n "$pid" ] && kill -CONT $pid; rm -rf "$tmp"' EXIT
[ -n "$pid" ] && kill -STOP $pid
for r in $(seq "$rounds"); do
  for b in 0 1; do
    out="$tmp/run$b"
    rm -rf "$out"
    "${bins[$b]}" train "$cfg" "${sets[@]}" --set "train.out=$out" --set "train.steps=$steps" \
      --set "train.windows=[$t]" --set 'train.window_bounds=[]' --set 'train.warmup_max=[20]' \
      --set 'train.warmup_bounds=[]' --set train.validate_every=100000 --set train.checkpoint_every=100000 \
      --no-eval > "$tmp/log$b" 2>&1 || { cat "$tmp/log$b" >&2; exit 1; }
    python3 - "$out/train.jsonl" "$r" "${bins[$b]}" <<'PY'
import json, statistics, sys
rows = [json.loads(l) for l in open(sys.argv[1])][3:]
s = [x["seconds"] for x in rows]
print(f"round {sys.argv[2]} {sys.argv[3]}: median {statistics.median(s):.3f} s/step, last loss {rows[-1]['loss']:.6f}")
PY
  done
done
