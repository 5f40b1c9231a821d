#!/usr/bin/env bash
# Reproduces the default embedded weights from a clean clone, with ../shared beside it:
#   stage 1 from the released checkpoint on the synthetic street world along the real KITTI
#   training drives (with their real IMU) and three procedural drives (synthesised IMU),
#   validated on 05, 07, 10 each epoch; then stage 2 (the inertial decoder alone); then a
#   continuation of stage 1 at a low learning rate whose weights are averaged, stage 2 again,
#   and one least-squares scale of the fused translation over the training drives.
# Each stage resumes from its checkpoint folder when one is there, so the run can span sittings
# (resuming from a full checkpoint is exact). Logs go to training/logs/; `export` writes the
# embedded default weights.
# Usage: training/source.sh [stage1|stage2 [FROM NAME]|swa [FROM]|scale [FROM]|export [MODEL]|all]   (OUT=dir to move the checkpoints)
set -euo pipefail
cd "$(dirname "$0")/.."
OUT=${OUT:-target/source-model}
BIN=${BIN:-target/release/ulvio}
THREADS=${THREADS:-2}
DRIVES=kitti:00,kitti:01,kitti:02,kitti:04,kitti:06,kitti:08,kitti:09,procedural:101,procedural:102,procedural:103
VAL=kitti:05,kitti:07,kitti:10
mkdir -p training/logs "$OUT"
[ -x "$BIN" ] || cargo build --release -p ulvio-cli

resume() { [ -f "$1/trainer.safetensors" ] && echo --resume || true; }

# Epochs 0-2 as the spec's stage 1; epochs 3-5 add the inertial decoder's loss ([ours]: over
# an inertial encoder trained for the fused pose alone, a stage-2 decoder cannot tell speed);
# then the mean of the weights after epochs 3, 4 and 5.
stage1() {
  local common=(--threads "$THREADS" train --stage 1 --drives "$DRIVES" --val "$VAL"
    --init ../shared/weights/ulvio_v1.safetensors --lr 1e-4 --lr-steps 2:3e-5,4:1e-5
    --keep-frames-gb 9 --out "$OUT/stage1")
  "$BIN" "${common[@]}" --epochs 3 $(resume "$OUT/stage1") | tee -a training/logs/stage1.log
  # Epochs 3, 4, 5 one at a time (an exact resume each), keeping each one's weights, and their
  # mean: the model stage 2 starts from (held-out drift swings from epoch to epoch; the mean
  # of the three smooths it).
  for e in 4 5 6; do
    "$BIN" "${common[@]}" --epochs $e --inertial-weight 1 --resume | tee -a training/logs/stage1.log
    cp "$OUT/stage1/model.safetensors" "$OUT/stage1/epoch$e.safetensors"
  done
  "$BIN" average "$OUT"/stage1/epoch{4,5,6}.safetensors --out "$OUT/stage1/average.safetensors"
}

# Stage 2 from $1 (default the stage-1 mean) into $OUT/$2 (default stage2), log training/logs/$2.log.
stage2() {
  local from=${1:-$OUT/stage1/average.safetensors} name=${2:-stage2}
  "$BIN" --threads "$THREADS" train --stage 2 --drives "$DRIVES" --val "$VAL" \
    --init "$from" --epochs 20 --lr 1e-3 --lr-steps 10:3e-4,16:1e-4 \
    --keep-frames-gb 9 --out "$OUT/$name" $(resume "$OUT/$name") | tee -a "training/logs/$name.log"
}

# The continuation: from the first stage-2 model in f16 ($1, default
# $OUT/first.safetensors: the first model that was embedded), 4 more stage-1 epochs at a
# constant lr 1e-5 with the inertial loss, each epoch's weights kept, then the mean of the
# starting weights and epochs 0-2 (stochastic weight averaging; epoch 3 drifted, see
# training/README.md), in f16 as training/candidates/swa-e012.safetensors. Adam starts afresh:
# the f16 file holds no moments.
swa() {
  local from=${1:-$OUT/first.safetensors}
  "$BIN" --threads "$THREADS" train --stage 1 --drives "$DRIVES" --val "$VAL" \
    --init "$from" --lr 1e-5 --inertial-weight 1 --keep-epochs --epochs 4 --seed 7 \
    --keep-frames-gb 9 --out "$OUT/swa" $(resume "$OUT/swa") | tee -a training/logs/swa.log
  "$BIN" average "$from" "$OUT"/swa/epoch{0,1,2}.safetensors --out "$OUT/swa/average.safetensors"
  mkdir -p training/candidates
  "$BIN" convert "$OUT/swa/average.safetensors" training/candidates/swa-e012.safetensors --dtype f16
}

# The translation scale: the fused distances came out 2-3 % long on the
# training drives as on the held-out ones (path length 06 +2.0 %, 09 +3.0 %, 01 +1.8 %,
# 04 -1.3 %), so one least-squares scale over every training pair is applied to D_f's last
# layer (`ulvio train --fit-scale`; it reads no validation number to choose anything).
# From $1 (default the second stage 2's model) into $OUT/scaled.
scale() {
  local from=${1:-$OUT/stage2-swa/model.safetensors}
  "$BIN" --threads "$THREADS" train --fit-scale --drives "$DRIVES" --val "$VAL" --init "$from" \
    --keep-frames-gb 9 --out "$OUT/scaled" | tee training/logs/scale.log
}

# A stage-2 model ($1) as the embedded default weights: f16, with a metadata record of how it
# was made and the check numbers (computed on the f16 values) that vio-cli/tests/embedded.rs
# reproduces. The embedded weights are the second stage 2's (on the weight average of `swa`),
# their translation scaled (`scale`).
export_weights() {
  local model=${1:-$OUT/scaled/model.safetensors}
  local dst=vio-model/weights/ulvio-source.safetensors tmp
  tmp=$(mktemp -d)
  "$BIN" convert "$model" "$tmp/f16.safetensors" --dtype f16 >/dev/null
  local meta=()
  while IFS= read -r l; do meta+=(--meta "$l"); done < <(
    cargo run --release -q -p ulvio-cli --example window_metrics -- "$tmp/f16.safetensors")
  local epochs="" log
  for log in stage1 stage2 swa stage2-swa; do
    epochs+="$log: $(grep -c '^epoch' "training/logs/$log.log"), "
  done
  "$BIN" convert "$tmp/f16.safetensors" "$dst" --dtype f16 "${meta[@]}" \
    --meta "command=training/source.sh all" \
    --meta "commit=$(git rev-parse --short HEAD)" \
    --meta "epochs=${epochs%, }" \
    --meta "swa_last=$(grep '^epoch' training/logs/swa.log | tail -1)" \
    --meta "stage2_last=$(grep '^epoch' training/logs/stage2-swa.log | tail -1)" \
    --meta "scale=$(grep '^scale' training/logs/scale.log)" \
    --meta "data=street world along KITTI $DRIVES (real IMU for kitti drives); validation $VAL"
  rm -r "$tmp"
  ls -l "$dst"
}

# The whole sequence from the released checkpoint: stage 1, stage 2, their f16 export (the
# first model that was embedded), the weight-averaged continuation from it, stage 2 again
# on that average, and the export.
all() {
  stage1
  stage2
  "$BIN" convert "$OUT/stage2/model.safetensors" "$OUT/first.safetensors" --dtype f16 >/dev/null
  swa "$OUT/first.safetensors"
  stage2 training/candidates/swa-e012.safetensors stage2-swa
  scale
  export_weights
}

case "${1:-all}" in
  stage1) stage1 ;;
  stage2) stage2 "${2:-}" "${3:-}" ;;
  export) export_weights "${2:-}" ;;
  swa) swa "${2:-}" ;;
  scale) scale "${2:-}" ;;
  all) all ;;
  *) echo "usage: $0 [stage1|stage2|export|all|swa [FROM]|scale [FROM]]" >&2; exit 2 ;;
esac
