#!/usr/bin/env bash
# Reproduces the default weights (issue 10) from a clean clone, with ../shared beside it:
#   stage 1 from the released checkpoint on the synthetic street world along the real KITTI
#   training drives (with their real IMU) and three procedural drives (synthesised IMU),
#   validated on 05, 07, 10 each epoch; then stage 2 (the inertial decoder alone).
# Each stage resumes from its checkpoint folder when one is there, so the run can span sittings
# (resuming from a full checkpoint is exact). Logs go to training/logs/.
# Usage: training/source.sh [stage1|stage2|export|all]   (OUT=dir to move the checkpoints)
set -euo pipefail
cd "$(dirname "$0")/.."
OUT=${OUT:-target/source-model}
BIN=${BIN:-target/release/ulvio}
THREADS=${THREADS:-2}
DRIVES=kitti:00,kitti:01,kitti:02,kitti:04,kitti:06,kitti:08,kitti:09,procedural:101,procedural:102,procedural:103
VAL=kitti:05,kitti:07,kitti:10
mkdir -p training/logs "$OUT"
[ -x "$BIN" ] || cargo build --release -p vio-cli

resume() { [ -f "$1/trainer.safetensors" ] && echo --resume || true; }

stage1() {
  "$BIN" --threads "$THREADS" train --stage 1 --drives "$DRIVES" --val "$VAL" \
    --init ../shared/weights/ulvio_v1.safetensors --epochs 12 --lr 1e-4 --lr-steps 6:3e-5,9:1e-5 \
    --keep-frames-gb 9 --out "$OUT/stage1" $(resume "$OUT/stage1") | tee -a training/logs/stage1.log
}

stage2() {
  "$BIN" --threads "$THREADS" train --stage 2 --drives "$DRIVES" --val "$VAL" \
    --init "$OUT/stage1/model.safetensors" --epochs 30 --lr 1e-3 --lr-steps 15:3e-4,25:1e-4 \
    --keep-frames-gb 9 --out "$OUT/stage2" $(resume "$OUT/stage2") | tee -a training/logs/stage2.log
}

case "${1:-all}" in
  stage1) stage1 ;;
  stage2) stage2 ;;
  all) stage1; stage2 ;;
  *) echo "usage: $0 [stage1|stage2|all]" >&2; exit 2 ;;
esac
