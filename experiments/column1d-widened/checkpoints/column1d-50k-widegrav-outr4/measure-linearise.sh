#!/bin/bash
# The session-43 linear stability figures in the README (*Stress results*, "Every column model's
# rest state is linearly unstable"): `dmcf linearise` at gravity x1 and x3 on the 40-particle
# test column, at every late checkpoint of the four 4 r0 runs (trained as in measure.sh, with
# keep_checkpoints). Run from configs/ (DMCF = the dmcf binary, OUT = where the reports go).
B=${DMCF:-dmcf}; O=${OUT:-../runs/column1d-s43-linearise}; mkdir -p $O
S=../data/column1d-eval/test/sim_0002_00.msgpack.zst
for g in 3 1; do
  for r in column1d-50k-widegrav-outr4 column1d-20k-widegrav-more-outr4 \
           column1d-20k-widegrav-outr4-warm40 column1d-20k-widegrav-outr4-jitter2x; do
    case $r in *50k*) steps=$(seq 25000 1000 50000);; *) steps=$(seq 10000 1000 20000);; esac
    for s in $steps; do
      ck=../runs/$r/step$s.ckpt; [ -f $ck ] || continue
      $B linearise $r.toml --checkpoint $ck --scene $S --gravity-scale $g --json $O/g$g-$r-step$s.json > $O/g$g-$r-step$s.log
    done
  done
done
# The second training seed (screens-seed1.txt): train it, then linearise at x3 and stress every
# checkpoint of its last half.
#   dmcf train column1d-50k-widegrav-outr4.toml --set train.seed=1 --set train.out=../runs/column1d-50k-widegrav-outr4-seed1
R=../runs/column1d-50k-widegrav-outr4-seed1
for s in $(seq 25000 1000 50000); do
  ck=$R/step$s.ckpt; [ -f $ck ] || continue
  $B linearise column1d-50k-widegrav-outr4.toml --checkpoint $ck --scene $S --gravity-scale 3 --json $O/seed1-lin-step$s.json > $O/seed1-lin-step$s.log
  $B stress column1d-50k-widegrav-outr4.toml --checkpoint $ck --scene $S --json $O/seed1-stress-step$s/stress.json --out $O/seed1-stress-step$s > $O/seed1-stress-step$s.log
done
