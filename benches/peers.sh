#!/usr/bin/env bash
# Interleaved rounds of `ulvio bench` and the peers of ../shared/peers on the same weights, for
# the speed tables (README.md, docs/performance.md): ONNX Runtime and PyTorch, each as it is
# and with its denormal remedy. Needs the peers' venv (.peers/, see ../shared/peers/README.md)
# and a release build.
# Usage: benches/peers.sh [ROUNDS] [HxW] [WEIGHTS]; one line per measurement on stdout, then
# each round's ratio of our inference time to the faster of ONNX Runtime's two modes, and the
# medians, with the CPU and kernel level. SIMD=avx2 (or baseline, avx512) caps our kernels.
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
SIMD_ARG=()
[ -n "${SIMD:-}" ] && SIMD_ARG=(--simd "$SIMD")
LOG=$(mktemp)
trap 'rm -f "$LOG"' EXIT
for r in $(seq "$ROUNDS"); do
  echo "round $r ours $("$BIN" --threads 2 "${SIMD_ARG[@]}" bench --size "$SIZE" --train-steps "$TRAIN" --json --weights "$W")"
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
done | tee "$LOG"
# Per round: ours / min(ONNX Runtime, ONNX Runtime denormal-as-zero); then the medians.
awk -v size="$SIZE" '
  function med(a, n,   i, j, t) {
    for (i = 1; i <= n; i++) for (j = i + 1; j <= n; j++) if (a[j] < a[i]) { t = a[i]; a[i] = a[j]; a[j] = t }
    return n % 2 ? a[(n + 1) / 2] : (a[n / 2] + a[n / 2 + 1]) / 2
  }
  / ours \{/ {
    r = $2; match($0, /"infer_ms": [0-9.]+/); ours[r] = substr($0, RSTART + 12, RLENGTH - 12) + 0
    match($0, /"tta_step_ms": [0-9.]+/); tta[r] = substr($0, RSTART + 15, RLENGTH - 15) + 0
    match($0, /"kernels": "[a-z0-9]+"/); kern = substr($0, RSTART + 12, RLENGTH - 13)
    match($0, /"cpu": "[^"]*"/); cpu = substr($0, RSTART + 8, RLENGTH - 9)
  }
  /onnxruntime .*infer_ms median=/ {
    r = $2; match($0, /median=[0-9.]+/); v = substr($0, RSTART + 7, RLENGTH - 7) + 0
    if (!(r in ort) || v < ort[r]) ort[r] = v
  }
  END {
    n = 0
    for (r in ours) if (r in ort) {
      n++; q[n] = ours[r] / ort[r]; o[n] = ours[r]; p[n] = ort[r]; s[n] = tta[r] / ours[r]
      printf "round %s ratio %.3f (ours %.3f ms, faster ONNX Runtime mode %.3f ms)\n", r, q[n], ours[r], ort[r]
    }
    if (n) printf "%s on %s, kernels %s, %d rounds: ours %.3f ms, ONNX Runtime %.3f ms (medians); ratio median %.3f; adaptation step / inference %.2f\n", size, cpu, kern, n, med(o, n), med(p, n), med(q, n), med(s, n)
  }' "$LOG"
