# Sourced by the equal-budget experiments' run.sh:
#   train_arms DIR CONFIG "NAME…" [ARM…]
# trains each ARM (default: every NAME with seeds 0 and 1, `NAME-seed<k>`) with
# `$dmcf train DIR/CONFIG`: the seed from the arm's name, its output in DIR/runs/ARM, the
# `--set`s the caller's `arm_sets ARM` prints, and `model.variant=nosym` for a `nosym-…` arm.
# An arm with a DIR/runs/ARM/last.ckpt resumes (bit-exactly).
train_arms() {
  local here="$1" config="$2" names="$3"
  shift 3
  local arms=("$@") arm seed s name
  if [ ${#arms[@]} -eq 0 ]; then
    for seed in 0 1; do
      for name in $names; do arms+=("$name-seed$seed"); done
    done
  fi
  for arm in "${arms[@]}"; do
    seed="${arm##*-seed}"
    local sets=(--set "train.seed=$seed" --set "train.out=$here/runs/$arm")
    for s in $(arm_sets "$arm"); do sets+=(--set "$s"); done
    case "$arm" in nosym-*) sets+=(--set model.variant=nosym) ;; esac
    local resume=()
    [ -f "$here/runs/$arm/last.ckpt" ] && resume=(--resume)
    echo "== $arm: ${sets[*]} ${resume[*]}"
    "$dmcf" train "$here/$config" "${sets[@]}" "${resume[@]}"
  done
}
