#!/usr/bin/env bash
# The table of bad inputs in docs/bad-inputs.md: runs each bad command of issue 50 with the
# built `dmcf` (default target/release/dmcf) in a scratch directory and prints a Markdown row
# per command: what was run, the first line of what it said, and its exit code.
#   bash scripts/bad_inputs_table.sh [DMCF] > docs/bad-inputs.md
set -uo pipefail
root="$(cd "$(dirname "$0")/.." && pwd)"
dmcf="${1:-$root/target/release/dmcf}"
tmp="$(mktemp -d)"
trap 'rm -rf "$tmp"' EXIT
cd "$root"
file=tests/fixtures/msgpack/sim_0000_00.msgpack.zst
row() { # description, then the command
  local what="$1"; shift
  local out rc
  out="$("$@" 2>&1 < /dev/null)"; rc=$?
  local first
  first="$(printf '%s\n' "$out" | grep -E '^error' | head -n 1)"
  [ -n "$first" ] || first="$(printf '%s\n' "$out" | grep -E '^warning' | head -n 1)"
  [ -n "$first" ] || first="$(printf '%s\n' "$out" | grep -v '^\s*$' | tail -n 1)"
  first="${first//|/\\|}"
  first="${first//$tmp/TMP}"
  first="${first//$root\//}"
  [ -n "$first" ] || first="(no output)"
  printf '| %s | `%s` | %s |\n' "$what" "${first:0:220}" "$rc"
}
mkfifo "$tmp/fifo"; (cat "$tmp/fifo" > "$tmp/fifo.out" &)
ln -s "$tmp/real.json" "$tmp/link.json"; echo old > "$tmp/real.json"
echo '| input | what `dmcf` says (first line) | exit |'
echo '| --- | --- | --- |'
row '`compare --bins 0`' "$dmcf" compare $file $file --bins 0
row '`compare --density-radius 0`' "$dmcf" compare $file $file --density-radius 0
row '`compare --dt -1`' "$dmcf" compare $file $file --dt -1
row '`compare --dt nan`' "$dmcf" compare $file $file --dt nan
row '`compare --gravity 0,-9.81,0` (negative component)' "$dmcf" compare $file $file --gravity 0,-9.81,0
row '`compare --gravity 0,nan,0`' "$dmcf" compare $file $file --gravity 0,nan,0
row '`vtk --radius 0`' "$dmcf" vtk $file --out "$tmp/vtk" --radius 0
row '`vtk --radius inf`' "$dmcf" vtk $file --out "$tmp/vtk" --radius inf
row '`eval --set eval.frames=0`' "$dmcf" eval configs/dlf-pretrained.toml --set eval.frames=0
row '`train --set train.steps=0`' "$dmcf" train configs/quickstart.toml --set train.steps=0
row '`train --set train.jitter=-1`' "$dmcf" train configs/quickstart.toml --set train.jitter=-1
row '`stress --cases sideways`' "$dmcf" stress configs/quickstart.toml --cases sideways
row '`rollout --steps 0`' "$dmcf" rollout configs/dlf-pretrained.toml --scene $file --steps 0 --out "$tmp/r"
row '`rollout --slabs 0`' "$dmcf" rollout configs/dlf-pretrained.toml --scene $file --slabs 0 --out "$tmp/r"
row '`rollout --parts` without `mpirun` or `--slabs`' "$dmcf" rollout configs/dlf-pretrained.toml --scene $file --parts --out "$tmp/r"
row '`rollout` of a 1D model on a 2D scene' "$dmcf" rollout configs/column1d.toml --checkpoint experiments/column1d-widened/checkpoints/column1d-20k-widegrav/best.ckpt --scene $file --steps 5 --out "$tmp/r1"
row '`rollout` of the DLF model on a 2D scene (20 steps)' "$dmcf" rollout configs/dlf-pretrained.toml --scene $file --steps 20 --out "$tmp/r2"
row '`compare --json` to a FIFO' "$dmcf" compare $file $file --json "$tmp/fifo"
sleep 1
fifo_ok=$([ -p "$tmp/fifo" ] && grep -q '"frames"' "$tmp/fifo.out" && echo yes || echo NO)
printf '| … the FIFO is still a FIFO and received the report | %s | |\n' "$fifo_ok"
row '`compare --json` to a symlink' "$dmcf" compare $file $file --json "$tmp/link.json"
link_ok=$([ -L "$tmp/link.json" ] && grep -q '"frames"' "$tmp/real.json" && echo yes || echo NO)
printf '| … the link is still a link and its target holds the report | %s | |\n' "$link_ok"
row '`inspect` of a file that is not zstd' "$dmcf" inspect Cargo.toml
row '`train` of a config with a misspelt key' "$dmcf" train configs/quickstart.toml --set train.learning_rate=1
row '`curves --loss-window 0`' "$dmcf" curves experiments/equal-budget/runs/ascc-paper-seed0 --out "$tmp/c.png" --loss-window 0
row '`curves --size 100 600`' "$dmcf" curves experiments/equal-budget/runs/ascc-paper-seed0 --out "$tmp/c.png" --size 100 600
row '`curves` of a file that is not a training log' "$dmcf" curves Cargo.toml --out "$tmp/c.png"
echo old > "$tmp/kept.png"
row '`curves --out` an existing file' "$dmcf" curves experiments/equal-budget/runs/ascc-paper-seed0 --out "$tmp/kept.png"
