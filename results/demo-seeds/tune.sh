#!/bin/bash
# The demo on the tuning drives 21-30 (calibration drive: the seed + 100; never used for
# reporting), one variant of the teacher per NAME:FLAGS argument, two runs at a time on one
# thread each: one line per run.
# Usage: results/demo-seeds/tune.sh ULVIO_BINARY "learnt:" "fixed:--fixed-scale" ... > tune.txt
ulvio=$1
shift
out=$(mktemp -d)
one() {
  local name=$1 s=$2
  shift 2
  line=$("$ulvio" --threads 1 experiment demo --seed "$s" --calib-seed $((s + 100)) "$@" --out "$out/$name-$s" |
    grep -E "^TTA against" | tr '\n' '|')
  echo "seed $s $name | $line" > "$out/$name-$s.line"
}
for cfg in "$@"; do
  name=${cfg%%:*}
  read -r -a flags <<< "${cfg#*:}"
  for s in $(seq 21 30); do
    one "$name" "$s" "${flags[@]}" &
    while [ "$(jobs -r | wc -l)" -ge 2 ]; do sleep 1; done
  done
done
wait
for cfg in "$@"; do for s in $(seq 21 30); do cat "$out/${cfg%%:*}-$s.line"; done; done
rm -rf "$out"
