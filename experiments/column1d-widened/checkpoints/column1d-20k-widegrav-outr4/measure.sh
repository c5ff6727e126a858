#!/bin/bash
# The measurements of the wider output layer in the README (*Stress results*, "A wider output
# layer shares the floor's load"), run from configs/ (DMCF = the dmcf binary, OUT = where the
# reports go). Training, two runs at a time on 2 cores (18-43 min each):
#   dmcf train ../experiments/column1d-widened/column1d-10k-widegrav-outr2.toml   (and -outr4, -outr8, column1d-20k-widegrav-outr4)
#   dmcf train ../experiments/column1d-widened/column1d-ft-tall-outr4.toml        (starts from ../experiments/column1d-widened/checkpoints/column1d-20k-widegrav-outr4/best.ckpt)
#   dmcf train ../experiments/column1d-widened/column1d-ft-tall-outr4.toml --set train.seed=1 --set "train.out='../runs/column1d-ft-tall-outr4-seed1'"
#   dmcf train ../experiments/column1d-widened/column1d-10k-widegrav-outr4.toml --set train.seed=1 --set "train.out='../runs/column1d-10k-widegrav-outr4-seed1'"
#   dmcf train ../experiments/column1d-widened/column1d-10k-widegrav40-outr4.toml
# Each run evaluates its best checkpoint on the test columns (eval.json) and, with
# keep_checkpoints, leaves stepN.ckpt, which the screens below stress.
B=${DMCF:-dmcf}; O=${OUT:-../runs/column1d-outr-reports}; mkdir -p $O
S=../data/column1d-eval/test/sim_0002_00.msgpack.zst
FF="--set eval.dataset=../data/column1d-freefall --set eval.generate=data/column1d-freefall.toml"
$B generate data/column1d-eval.toml; $B generate data/column1d-freefall.toml
for r in column1d-10k-widegrav-outr2 column1d-10k-widegrav-outr4 column1d-10k-widegrav-outr8 \
         column1d-20k-widegrav-outr4 column1d-ft-tall-outr4 column1d-ft-tall-outr4-seed1 \
         column1d-10k-widegrav-outr4-seed1 column1d-10k-widegrav40-outr4; do
  c=${r%-seed[0-9]}.toml; R=../runs/$r; [ -f $R/best.ckpt ] || continue
  $B stress $c --checkpoint $R/best.ckpt --scene $S --json $O/$r-best.json --out $O/$r-best
  for ck in $R/step*.ckpt; do   # the screens (every kept checkpoint, whole suite)
    s=$(basename $ck .ckpt); $B stress $c --checkpoint $ck --scene $S --json $O/$r-$s.json --out $O/$r-$s
  done
done
R=../runs/column1d-20k-widegrav-outr4
$B eval ../experiments/column1d-widened/column1d-20k-widegrav-outr4.toml --checkpoint $R/best.ckpt $FF --json $O/outr4-20k-freefall.json
for i in 0 1; do   # the 5- and 20-particle test columns
  $B stress ../experiments/column1d-widened/column1d-20k-widegrav-outr4.toml --checkpoint $R/best.ckpt \
    --scene ../data/column1d-eval/test/sim_000${i}_00.msgpack.zst --json $O/outr4-20k-column$i.json --out $O/outr4-20k-column$i
done
# The load table: each run's best on the 40 validation columns, grouped by N·|g|
# (a Python venv with zstandard, msgpack and numpy: see experiments/column1d-widened/column_load.py).
PY=${PYTHON:-python3}
for r in column1d-10k-widegrav column1d-20k-widegrav column1d-20k-widegrav-outr4 column1d-10k-widegrav-nosym; do
  [ -f ../runs/$r/best.ckpt ] || continue
  $B eval $r.toml --checkpoint ../runs/$r/best.ckpt --set eval.dataset=../data/column1d-widegrav \
    --set eval.split=valid --set eval.frames=99 --json $O/valid-$r.json
  $PY ../experiments/column1d-widened/column_load.py $O/valid-$r.json ../data/column1d-widegrav/valid
done
