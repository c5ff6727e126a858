#!/usr/bin/env bash
# Domain-decomposed rollouts on this machine: the released 2D model
# (models/obstacles2d-2levels-15k-outx1250-widegrav) on a fluid layer COLS × ROWS at 5 mm in a
# box, STEPS steps each: one process on 1 and on 2 threads, one process in 2 slabs (`--slabs 2`:
# two threads of one core each), 2 MPI ranks of 1 thread, and 4 ranks of 1 thread
# (oversubscribed: 4 ranks on 2 cores show the halo, not a speed-up). Any
# background `dmcf train` is paused meanwhile (SIGSTOP/SIGCONT).
#   DMCF=<dmcf built with --features mpi> LAYER=<the layer_scene example> bash scripts/domain_scaling.sh [COLS ROWS STEPS]
set -euo pipefail
D="${DMCF:-target/release/dmcf}"
L="${LAYER:-target/release/examples/layer_scene}"
cols="${1:-2000}"
rows="${2:-20}"
steps="${3:-20}"
tmp="$(mktemp -d)"
pid=$(pgrep -f "dmcf[^ ]* train" || true)
trap '[ -n "$pid" ] && kill -CONT $pid; rm -rf "$tmp"' EXIT
[ -n "$pid" ] && kill -STOP $pid
export OMPI_ALLOW_RUN_AS_ROOT=1 OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1
"$L" "$tmp/layer.msgpack.zst" "$cols" "$rows" 0.005
model=models/obstacles2d-2levels-15k-outx1250-widegrav
args=(rollout configs/obstacles2d-2levels-15k-outx1250-widegrav.toml --checkpoint "$model/best.ckpt"
  --scene "$tmp/layer.msgpack.zst" --steps "$steps")
mpi=(mpirun --oversubscribe --mca btl self,tcp --mca btl_tcp_if_include lo --mca oob_tcp_if_include lo -x RAYON_NUM_THREADS=1)
echo "== 1 process, 1 thread"
RAYON_NUM_THREADS=1 "$D" "${args[@]}" --out "$tmp/one1" 2>/dev/null | tail -1
echo "== 1 process, 2 threads"
RAYON_NUM_THREADS=2 "$D" "${args[@]}" --out "$tmp/one2" 2>/dev/null | tail -1
echo "== 1 process, 2 slabs (--slabs 2)"
"$D" "${args[@]}" --slabs 2 --out "$tmp/slabs2" 2>/dev/null | grep -E "ranks,"
echo "== 1 process, 2 threads (again)"
RAYON_NUM_THREADS=2 "$D" "${args[@]}" --out "$tmp/one2b" 2>/dev/null | tail -1
echo "== 1 process, 2 slabs (again)"
"$D" "${args[@]}" --slabs 2 --out "$tmp/slabs2b" 2>/dev/null | grep -E "ranks,"
for r in 2 4; do
  echo "== $r ranks, 1 thread each"
  "${mpi[@]}" -np "$r" "$D" "${args[@]}" --out "$tmp/r$r" 2>/dev/null | grep -E "^rank|ranks,"
done
