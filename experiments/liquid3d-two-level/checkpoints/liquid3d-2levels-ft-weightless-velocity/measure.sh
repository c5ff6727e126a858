#!/bin/bash
# The measurements of liquid3d-2levels-ft-weightless-velocity in the README (*3D liquid,
# `-small`*), run from configs/ (DMCF = the dmcf binary, OUT = where the reports go).
# Training (about 47 min on 2 cores): `dmcf train liquid3d-2levels-ft-weightless-velocity.toml`,
# which evaluates its best checkpoint on the test scenes (eval.json); the seed-1 replicate:
# `dmcf train liquid3d-2levels-ft-weightless-velocity.toml --set train.seed=1 --set train.steps=400
#  --set "train.out='../runs/liquid3d-2levels-ft-weightless-velocity-seed1'"`.
# The step-N screens below read $RUN/stepN.ckpt, which the config now keeps itself
# (`keep_checkpoints = true`); the runs reported predate that key and used copies of last.ckpt
# taken after each checkpoint (every 100 steps), the same parameters.
B=${DMCF:-dmcf}; O=${OUT:-../runs/weightless-velocity-reports}; mkdir -p $O
C=liquid3d-2levels-ft-weightless-velocity.toml; M=../models/liquid3d-2levels-ft-weightless-velocity
RUN=${RUN:-../runs/liquid3d-2levels-ft-weightless-velocity}
S=../data/liquid3d-small-eval/test/sim_0001_00.msgpack.zst; ZG=../data/liquid3d-small-zerograv-eval
$B generate data/liquid3d-small-eval.toml; $B generate data/liquid3d-small-zerograv-eval.toml
# The whole stress suite of the best checkpoint (step 400).
$B stress $C --checkpoint $M/best.ckpt --scene $S --json $O/stress.json --out $O/stress-step400
# Gravity x0 at every checkpoint of the run.
for s in 100 200 300 400 500 600 700 800; do
  [ -f $RUN/step$s.ckpt ] && $B stress $C --checkpoint $RUN/step$s.ckpt --scene $S --cases gravity-x0 --json $O/x0-step$s.json --out $O/x0-step$s
done
# The initial checkpoint on the test scenes (the run's own evaluation is eval.json).
$B eval ../experiments/liquid3d-two-level/liquid3d-2levels-ft-fast-lowgrav.toml --checkpoint ../experiments/liquid3d-two-level/checkpoints/liquid3d-2levels-ft-fast-lowgrav/step800.ckpt --json $O/eval-init-lowgrav-step800.json
# The 6 held-out weightless scenes: evaluation and gravity x0 on each.
$B eval $C --checkpoint $M/best.ckpt --set eval.dataset=$ZG --set eval.generate=data/liquid3d-small-zerograv-eval.toml --json $O/zg-eval-step400.json
for i in 0 1 2 3 4 5; do
  $B stress $C --checkpoint $M/best.ckpt --scene $ZG/test/sim_000${i}_00.msgpack.zst --cases gravity-x0 --json $O/zg$i-x0-step400.json --out $O/zg$i-x0-step400
done
# The second seed's best checkpoint (step 400), whole suite.
[ -f $RUN-seed1/best.ckpt ] && $B stress $C --checkpoint $RUN-seed1/best.ckpt --scene $S --json $O/seed1-stress.json --out $O/seed1-stress-step400
# The second seed resumed to 800 steps (`--resume --set train.seed=1 --set train.steps=800 --set
# "train.out='…-seed1'"`): gravity x0 and x3 at its later checkpoints (copies of last.ckpt).
for s in 500 600 700 800; do
  [ -f $RUN-seed1/step$s.ckpt ] && $B stress $C --checkpoint $RUN-seed1/step$s.ckpt --scene $S --cases gravity-x0,gravity-x3 --json $O/seed1-x0-x3-step$s.json --out $O/seed1-x0-x3-step$s
done
# The third seed (`dmcf train $C --set train.seed=2 --set train.steps=400 --set
# "train.out='…-seed2'"`, then resumed to 800 like seed 1): the whole suite of its step 400
# (the best of the first 400 steps), step 100 and best.ckpt (step 800, the best of the 800),
# and gravity x0 and x3 at every checkpoint.
[ -f $RUN-seed2/best.ckpt ] && $B stress $C --checkpoint $RUN-seed2/best.ckpt --scene $S --json $O/seed2-stress-step800.json --out $O/seed2-stress-step800
[ -f $RUN-seed2/step400.ckpt ] && $B stress $C --checkpoint $RUN-seed2/step400.ckpt --scene $S --json $O/seed2-stress.json --out $O/seed2-stress-step400
[ -f $RUN-seed2/step100.ckpt ] && $B stress $C --checkpoint $RUN-seed2/step100.ckpt --scene $S --json $O/seed2-stress-step100.json --out $O/seed2-stress-step100
for s in 100 200 300 400 500 600 700 800; do
  [ -f $RUN-seed2/step$s.ckpt ] && $B stress $C --checkpoint $RUN-seed2/step$s.ckpt --scene $S --cases gravity-x0,gravity-x3 --json $O/seed2-x0-x3-step$s.json --out $O/seed2-x0-x3-step$s
done
# Parameter averages of steps 400 ... 800 (`dmcf average`) of seeds 0 and 1: gravity x0 and x3.
for r in $RUN $RUN-seed1; do
  n=$(basename $r)
  $B average $C $r/step{400,500,600,700,800}.ckpt --out $r/swa400-800.ckpt
  $B stress $C --checkpoint $r/swa400-800.ckpt --scene $S --cases gravity-x0,gravity-x3 --json $O/$n-swa-x0-x3.json --out $O/$n-swa-x0-x3
done
# The fourth seed, 800 steps in one go (`dmcf train $C --set train.seed=3 --set
# "train.out='…-seed3'"`; the config keeps step<N>.ckpt): whole suite of best.ckpt (step 200),
# gravity x0 and x3 at every checkpoint.
[ -f $RUN-seed3/best.ckpt ] && $B stress $C --checkpoint $RUN-seed3/best.ckpt --scene $S --json $O/seed3-stress.json --out $O/seed3-stress-step200
for s in 100 200 300 400 500 600 700 800; do
  [ -f $RUN-seed3/step$s.ckpt ] && $B stress $C --checkpoint $RUN-seed3/step$s.ckpt --scene $S --cases gravity-x0,gravity-x3 --json $O/seed3-x0-x3-step$s.json --out $O/seed3-x0-x3-step$s
done
