#!/usr/bin/env bash
# The paper's FT baseline (`ulvio experiment stationary --ft DIR`): the default weights
# fine-tuned on each of the seven corruptions (severity 3) of the training drives, a short
# schedule: stage 1 (with the inertial decoder's loss, as the default weights were trained),
# 100 steps of batch 16 (1,600 pairs, a twelfth of an epoch) at lr 3e-5, Adam from fresh
# moments. Writes $OUT/KIND.safetensors (f32, not committed: this script remakes them).
# Usage: training/finetune.sh [KIND ...]   (OUT=dir, default target/finetune)
set -euo pipefail
cd "$(dirname "$0")/.."
OUT=${OUT:-target/finetune}
BIN=${BIN:-target/release/ulvio}
THREADS=${THREADS:-2}
DRIVES=kitti:00,kitti:01,kitti:02,kitti:04,kitti:06,kitti:08,kitti:09,procedural:101,procedural:102,procedural:103
KINDS=("$@")
[ ${#KINDS[@]} -gt 0 ] || KINDS=(multiplicative blur rain snow shadow brightness contrast)
mkdir -p training/logs "$OUT"
[ -x "$BIN" ] || cargo build --release -p ulvio-cli
for k in "${KINDS[@]}"; do
  echo "== $k" | tee -a training/logs/finetune.log
  "$BIN" --threads "$THREADS" train --stage 1 --drives "$DRIVES" --corrupt "$k:3" \
    --init vio-model/weights/ulvio-source.safetensors --lr 3e-5 --inertial-weight 1 \
    --epochs 1 --max-steps 100 --keep-frames-gb 0 --seed 11 --out "$OUT/ft-$k" \
    | tee -a training/logs/finetune.log
  cp "$OUT/ft-$k/model.safetensors" "$OUT/$k.safetensors"
done
