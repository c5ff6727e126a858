#!/bin/bash
# The session-42 measurements of the 1D column at output radius 4 r0 in the README (*Stress
# results*, "Under triple gravity the column jitters"), run from configs/ (DMCF = the dmcf
# binary, OUT = where the reports go, PYTHON = a Python with zstandard, msgpack and numpy).
# Training, two or three runs at a time on 2 cores (38-115 min each):
#   dmcf train column1d-50k-widegrav-outr4.toml            (the paper's 50k steps)
#   dmcf train ../experiments/column1d-widened/column1d-20k-widegrav-more-outr4.toml       (3x the training scenes)
#   dmcf train ../experiments/column1d-widened/column1d-20k-widegrav-outr4-warm40.toml     (warm-up up to 40 steps)
#   dmcf train ../experiments/column1d-widened/column1d-20k-widegrav-outr4-jitter2x.toml   (input jitter 1 mm)
# Each run evaluates its best checkpoint on the test columns (eval.json) and, with
# keep_checkpoints, leaves stepN.ckpt, which the screens below stress.
B=${DMCF:-dmcf}; O=${OUT:-../runs/column1d-s42-reports}; PY=${PYTHON:-python3}; mkdir -p $O
S=../data/column1d-eval/test/sim_0002_00.msgpack.zst
$B generate data/column1d-eval.toml
for r in column1d-50k-widegrav-outr4 column1d-20k-widegrav-more-outr4 \
         column1d-20k-widegrav-outr4-warm40 column1d-20k-widegrav-outr4-jitter2x; do
  R=../runs/$r; [ -f $R/best.ckpt ] || continue
  $B stress $r.toml --checkpoint $R/best.ckpt --scene $S --json $O/$r-best.json --out $O/$r-best
  for ck in $R/step*.ckpt; do   # the screens (every kept checkpoint, whole suite)
    s=$(basename $ck .ckpt); $B stress $r.toml --checkpoint $ck --scene $S --json $O/$r-$s.json --out $O/$r-$s
  done
done
# The two passing checkpoints of the 50k run: the 5- and 20-particle columns, two more
# perturbation seeds, the test columns and free fall.
R=../runs/column1d-50k-widegrav-outr4; FF="--set eval.dataset=../data/column1d-freefall --set eval.generate=data/column1d-freefall.toml"
$B generate data/column1d-freefall.toml
for s in 25000 29000; do
  c=column1d-50k-widegrav-outr4.toml; ck=$R/step$s.ckpt; [ -f $ck ] || continue
  for i in 0 1; do
    $B stress $c --checkpoint $ck --scene ../data/column1d-eval/test/sim_000${i}_00.msgpack.zst --json $O/step$s-col$i.json --out $O/step$s-col$i
  done
  for seed in 1 2; do $B stress $c --checkpoint $ck --scene $S --seed $seed --json $O/step$s-seed$seed.json --out $O/step$s-seed$seed; done
  $B eval $c --checkpoint $ck --json $O/eval-step$s.json
  $B eval $c --checkpoint $ck $FF --json $O/eval-ff-step$s.json
done
# Compression or jitter: the 40-particle test column at rest under gravity 10, 20 and 30 m/s²,
# rolled out 200 steps by each best (and the session-41 20k run), against our SPH at 30 m/s².
for g in 10 20 30; do
  $PY ../experiments/column1d-widened/column_jitter.py scene $S $O/c40-g$g.msgpack.zst --gravity $g
done
for r in column1d-20k-widegrav-outr4 column1d-50k-widegrav-outr4 column1d-20k-widegrav-more-outr4 \
         column1d-20k-widegrav-outr4-warm40 column1d-20k-widegrav-outr4-jitter2x; do
  ck=../runs/$r/best.ckpt; [ $r = column1d-20k-widegrav-outr4 ] && ck=../models/$r/best.ckpt
  [ -f $ck ] || continue
  for g in 10 20 30; do
    $B rollout $r.toml --checkpoint $ck --scene $O/c40-g$g.msgpack.zst --steps 200 --out $O/jitter-$r-g$g
  done
  $PY ../experiments/column1d-widened/column_jitter.py report $O/jitter-$r-g*/c40-g*_pred.msgpack.zst
done
for s in 25000 29000; do
  for g in 10 20 30; do
    $B rollout column1d-50k-widegrav-outr4.toml --checkpoint $R/step$s.ckpt --scene $O/c40-g$g.msgpack.zst --steps 200 --out $O/jitter-step$s-g$g
  done
  $PY ../experiments/column1d-widened/column_jitter.py report $O/jitter-step$s-g*/c40-g*_pred.msgpack.zst
done
cat > $O/sph-g30.toml <<TOML
[dataset]
out = "sph-g30"
seed = 0
frames = 200
splits = { train = 0, valid = 0, test = 1 }

[column1d]
min_particles = 40
max_particles = 40
spacing = 0.005
min_gravity = 30.0
max_gravity = 30.0
TOML
$B generate $O/sph-g30.toml
$PY ../experiments/column1d-widened/column_jitter.py report $S $O/sph-g30/test/sim_0000_00.msgpack.zst
