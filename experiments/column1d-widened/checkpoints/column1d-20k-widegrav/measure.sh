#!/bin/bash
# The measurements of the widened 1D columns in the README (*Stress results*, "Columns trained
# over the suite's range"), run from configs/ (DMCF = the dmcf binary, OUT = where the reports
# go). Training, one config at a time or two at once on 2 cores (15-45 min each):
#   dmcf train ../experiments/column1d-widened/column1d-10k-widegrav.toml       (and -10k-widegrav-nosym, -20k-widegrav,
#   -20k-widegrav-rest; then ../experiments/column1d-widened/column1d-ft-tall.toml, which starts from ../experiments/column1d-widened/checkpoints/column1d-20k-widegrav/best.ckpt)
#   dmcf train ../experiments/column1d-widened/column1d-10k-widegrav-nosym.toml --set train.seed=1 --set "train.out='../runs/column1d-10k-widegrav-nosym-seed1'"
# Each run evaluates its best checkpoint on the test columns (eval.json) and, with
# keep_checkpoints, leaves stepN.ckpt, which the screens below stress.
B=${DMCF:-dmcf}; O=${OUT:-../runs/column1d-widegrav-reports}; mkdir -p $O
S=../data/column1d-eval/test/sim_0002_00.msgpack.zst
FF="--set eval.dataset=../data/column1d-freefall --set eval.generate=data/column1d-freefall.toml"
$B generate data/column1d-eval.toml; $B generate data/column1d-freefall.toml
$B stress ../experiments/column1d-widened/column1d-10k-widegrav.toml --baseline sph --scene $S --json $O/sph.json --out $O/sph
for r in column1d-10k-widegrav column1d-20k-widegrav column1d-20k-widegrav-rest column1d-10k-widegrav-nosym \
         column1d-10k-widegrav-nosym-seed1 column1d-10k-widegrav-nosym-seed2 column1d-ft-tall; do
  c=${r%-seed[0-9]}.toml; R=../runs/$r; [ -f $R/best.ckpt ] || continue
  $B stress $c --checkpoint $R/best.ckpt --scene $S --json $O/$r-best.json --out $O/$r-best
  $B eval $c --checkpoint $R/best.ckpt $FF --json $O/$r-freefall.json
  for ck in $R/step*.ckpt; do   # the screens (every kept checkpoint, whole suite)
    s=$(basename $ck .ckpt); $B stress $c --checkpoint $ck --scene $S --json $O/$r-$s.json --out $O/$r-$s
  done
done
M=../experiments/column1d-widened/checkpoints/column1d-10k-widegrav-nosym
$B eval ../experiments/column1d-widened/column1d-10k-widegrav-nosym.toml --checkpoint $M/step5500.ckpt --json $O/nosym-step5500-eval.json
$B eval ../experiments/column1d-widened/column1d-10k-widegrav-nosym.toml --checkpoint $M/step5500.ckpt $FF --json $O/nosym-step5500-freefall.json
