#!/usr/bin/env bash
# What training on 2 MPI ranks costs against one process with 2 worker threads on this machine:
# 30 fresh steps of CONFIG each way (batch 2: one element per rank, or per thread), median
# seconds per step over steps 6-30, with any background `dmcf train` paused (SIGSTOP/SIGCONT).
#   DMCF=target/release/dmcf bash scripts/mpi_overhead.sh CONFIG [--set …]
# DMCF must be built with --features mpi.
set -euo pipefail
D="${DMCF:-target/release/dmcf}"
cfg="$1"
shift
tmp="$(mktemp -d)"
pid=$(pgrep -f "dmcf[^ ]* train" || true)
trap '[ -n "$pid" ] && kill -CONT $pid; rm -rf "$tmp"' EXIT
[ -n "$pid" ] && kill -STOP $pid
export OMPI_ALLOW_RUN_AS_ROOT=1 OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1
common=(--set train.steps=30 --set train.validate_every=1000 --set train.checkpoint_every=1000 --no-eval "$@")
"$D" train "$cfg" --set "train.out=\"$tmp/one\"" --set train.workers=2 "${common[@]}" > "$tmp/one.log" 2>&1
mpirun --oversubscribe -np 2 --mca btl self,tcp --mca btl_tcp_if_include lo --mca oob_tcp_if_include lo \
  "$D" train "$cfg" --set "train.out=\"$tmp/two\"" --set train.workers=1 "${common[@]}" > "$tmp/two.log" 2>&1
python3 - "$tmp" <<'PY'
import json, statistics, sys
for run, what in [("one", "1 process, 2 threads"), ("two", "2 ranks, 1 thread each")]:
    rows = [json.loads(l) for l in open(f"{sys.argv[1]}/{run}/train.jsonl")]
    s = [r["seconds"] for r in rows[5:]]
    print(f"{what}: median {statistics.median(s):.3f} s/step, min {min(s):.3f} (steps 6-30, T {rows[-1]['window']})")
PY
