#!/bin/bash
# The demo on procedural drives 1-10 (calibration drive: the seed + 100), with the learnt
# distance scale (the default) and without (--fixed-scale): one summary line per run.
# Usage: results/demo-seeds/run.sh [ULVIO_BINARY] > results/demo-seeds/runs.txt
ulvio=${1:-target/release/ulvio}
out=$(mktemp -d)
for s in 1 2 3 4 5 6 7 8 9 10; do
  for v in learnt fixed; do
    flag=; [ $v = fixed ] && flag=--fixed-scale
    line=$("$ulvio" --threads 1 experiment demo --seed $s --calib-seed $((s + 100)) $flag --out "$out/$s-$v" |
      grep -E "^(corrupted-source|corrupted-tta|TTA against|The adaptation)" | tr '\n' '|')
    echo "seed $s $v | $line"
  done
done
rm -rf "$out"
