# Sourced by the equal-budget experiments' run.sh: `train_arms DIR CONFIG ARM…` trains each arm
# with `$dmcf train DIR/CONFIG`, the seed from the arm's name (`…-seed<k>`), its output in
# DIR/runs/ARM and the `--set`s the caller's `arm_sets ARM` prints; an arm with a
# DIR/runs/ARM/last.ckpt resumes (bit-exactly).
train_arms() {
  local here="$1" config="$2"
  shift 2
  local arm seed s
  for arm in "$@"; do
    seed="${arm##*-seed}"
    local sets=(--set "train.seed=$seed" --set "train.out=$here/runs/$arm")
    for s in $(arm_sets "$arm"); do sets+=(--set "$s"); done
    local resume=()
    [ -f "$here/runs/$arm/last.ckpt" ] && resume=(--resume)
    echo "== $arm: ${sets[*]} ${resume[*]}"
    "$dmcf" train "$here/$config" "${sets[@]}" "${resume[@]}"
  done
}
