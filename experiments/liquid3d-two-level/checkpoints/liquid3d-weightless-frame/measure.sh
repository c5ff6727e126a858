#!/bin/bash
# The weightless-frame measurements of the README (*3D liquid, `-small`*): run from configs/
# (DMCF = the dmcf binary, OUT = where the reports go).
B=${DMCF:-dmcf}; O=${OUT:-../runs/weightless-frame}; mkdir -p $O; CFG=../experiments/liquid3d-two-level/liquid3d-2levels-ft-fast-lowgrav.toml
M=../experiments/liquid3d-two-level/checkpoints/liquid3d-2levels-ft-fast-lowgrav
V="model.weightless_frame='velocity'"
$B generate data/liquid3d-small-zerograv-eval.toml
ZG=../data/liquid3d-small-zerograv-eval
( $B eval $CFG --checkpoint $M/step800.ckpt --set eval.dataset=$ZG --set eval.generate=data/liquid3d-small-zerograv-eval.toml --json $O/zg-eval-world.json > $O/zg-eval-world.log 2>&1 ) &
( $B eval $CFG --checkpoint $M/step800.ckpt --set eval.dataset=$ZG --set eval.generate=data/liquid3d-small-zerograv-eval.toml --set "$V" --json $O/zg-eval-velocity.json > $O/zg-eval-velocity.log 2>&1 ) &
wait
S=../data/liquid3d-small-eval/test/sim_0001_00.msgpack.zst
for step in 800 1000; do
  for f in world velocity; do
    set_arg=(); [ $f = velocity ] && set_arg=(--set "$V")
    $B stress $CFG --checkpoint $M/step$step.ckpt --scene $S --cases gravity-x0 "${set_arg[@]}" --json $O/x0-$step-$f.json --out $O/x0-$step-$f > $O/x0-$step-$f.log 2>&1 &
  done
  wait
done
for i in 0 1 2 3 4 5; do
  for f in world velocity; do
    set_arg=(); [ $f = velocity ] && set_arg=(--set "$V")
    $B stress $CFG --checkpoint $M/step800.ckpt --scene $ZG/test/sim_000${i}_00.msgpack.zst --cases gravity-x0 "${set_arg[@]}" --json $O/zg$i-$f.json --out $O/zg$i-$f > $O/zg$i-$f.log 2>&1 &
  done
  wait
done
# The bound checked on our solver (the physics itself).
for s in $S $ZG/test/sim_0000_00.msgpack.zst $ZG/test/sim_0004_00.msgpack.zst; do
  n=$(basename $s .msgpack.zst); [ $s = $S ] && n=eval1
  $B stress $CFG --baseline sph --scene $s --cases gravity-x0 --json $O/sph-$n.json --out $O/sph-$n > $O/sph-$n.log 2>&1
done
