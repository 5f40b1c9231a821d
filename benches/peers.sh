#!/usr/bin/env bash
# Interleaved rounds of `ulvio bench` and the peers of ../shared/peers on the same weights, for
# the speed tables (README.md, docs/performance.md): ONNX Runtime and PyTorch, each as it is
# and with its denormal remedy. Needs the peers' venv (.peers/, see ../shared/peers/README.md)
# and a release build.
# Usage: benches/peers.sh [ROUNDS] [HxW] [WEIGHTS]; one line per measurement on stdout.
# Nothing else may run meanwhile (pause a training with kill -STOP, resume with kill -CONT).
set -euo pipefail
cd "$(dirname "$0")/.."
ROUNDS=${1:-5}
SIZE=${2:-256x512}
W=${3:-../shared/weights/ulvio_v1.safetensors}
H=${SIZE%x*}; WD=${SIZE#*x}
PY=$PWD/.peers/bin/python
BIN=$PWD/target/release/ulvio
W=$(realpath "$W")
TRAIN=${TRAIN:-0}
for r in $(seq "$ROUNDS"); do
  echo "round $r ours $("$BIN" --threads 2 bench --size "$SIZE" --train-steps "$TRAIN" --json --weights "$W")"
  (cd ../shared/peers
   echo "round $r $("$PY" bench_ort.py "$H" "$WD" --weights "$W" 2>/dev/null | tail -1)"
   echo "round $r $("$PY" bench_ort.py "$H" "$WD" --weights "$W" --flush-denormal 2>/dev/null | tail -1)"
   if [ "${TORCH:-1}" = 1 ]; then
     echo "round $r $("$PY" bench_torch.py "$H" "$WD" --weights "$W" 2>/dev/null | tr '\n' ' ')"
     echo "round $r $("$PY" bench_torch.py "$H" "$WD" --weights "$W" --flush-denormal 2>/dev/null | tr '\n' ' ')"
   fi
   if [ "$TRAIN" != 0 ]; then
     echo "round $r $("$PY" bench_torch_train.py "$H" "$WD" --batch 16 --weights "$W" 2>/dev/null | tail -1)"
     echo "round $r $("$PY" bench_torch_train.py "$H" "$WD" --batch 16 --weights "$W" --flush-denormal 2>/dev/null | tail -1)"
   fi)
done
