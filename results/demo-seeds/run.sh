#!/bin/bash
# The demo on procedural drives (default 1-20; calibration drive: the seed + 100), with the
# library's defaults and with no distance scale learnt (--fixed-scale), each with FLAGS added
# (e.g. --fixed-noise): one summary line per run, two runs at a time on one thread each.
# Usage: FLAGS="..." results/demo-seeds/run.sh [ULVIO_BINARY] [SEEDS...] > results/demo-seeds/runs.txt
ulvio=${1:-target/release/ulvio}
shift || true
seeds=${*:-$(seq 1 20)}
out=$(mktemp -d)
one() {
  local s=$1 v=$2 flag=
  [ "$v" = fixed ] && flag=--fixed-scale
  # shellcheck disable=SC2086 # FLAGS and flag are lists of words
  line=$("$ulvio" --threads 1 experiment demo --seed "$s" --calib-seed $((s + 100)) $flag ${FLAGS:-} --out "$out/$s-$v" |
    grep -E "^(corrupted-source|corrupted-tta|TTA against|The adaptation)" | tr '\n' '|')
  echo "seed $s $v | $line" > "$out/$s-$v.line"
}
for s in $seeds; do
  for v in default fixed; do
    one "$s" "$v" &
    while [ "$(jobs -r | wc -l)" -ge 2 ]; do sleep 1; done
  done
done
wait
for s in $seeds; do cat "$out/$s-default.line" "$out/$s-fixed.line"; done
rm -rf "$out"
