#!/usr/bin/env bash
# The drone-world source model of `ulvio experiment drone` (the EuRoC-style protocol in the
# synthetic drone world; the paper trains a separate model on EuRoC): transfer from the embedded street model to procedural flights in
# the drone world (synthesised IMU, 20 Hz), a short schedule. Stage 1 with the inertial
# decoder's loss (its decoder must learn the drone's motion too), each epoch kept; the mean of
# the last two; stage 2 (the inertial decoder alone) on that mean; f16 export.
# Each step resumes from its checkpoint folder (exact at epoch boundaries).
# Usage: training/drone.sh [stage1|stage2|export|all]   (OUT=dir for the checkpoints)
set -euo pipefail
cd "$(dirname "$0")/.."
OUT=${OUT:-target/drone-model}
BIN=${BIN:-target/release/ulvio}
THREADS=${THREADS:-2}
# Ten training flights of 60 s; flight 104 (a test flight of `experiment drone`) validates.
DRIVES=$(seq -s, -f 'procedural:%g' 1 10)
VAL=procedural:104
COMMON=(--threads "$THREADS" train --world drone --frames 1200 --drives "$DRIVES" --val "$VAL"
  --keep-frames-gb 8)
mkdir -p training/logs "$OUT"
[ -x "$BIN" ] || cargo build --release -p ulvio-cli

resume() { [ -f "$1/trainer.safetensors" ] && echo --resume || true; }

stage1() {
  "$BIN" "${COMMON[@]}" --stage 1 --init vio-model/weights/ulvio-source.safetensors \
    --inertial-weight 1 --lr 1e-4 --lr-steps 2:3e-5 --epochs 4 --keep-epochs \
    --out "$OUT/stage1" $(resume "$OUT/stage1") | tee -a training/logs/drone-stage1.log
  "$BIN" average "$OUT"/stage1/epoch{2,3}.safetensors --out "$OUT/stage1/average.safetensors"
}

stage2() {
  "$BIN" "${COMMON[@]}" --stage 2 --init "$OUT/stage1/average.safetensors" \
    --epochs 20 --lr 1e-3 --lr-steps 10:3e-4,16:1e-4 \
    --out "$OUT/stage2" $(resume "$OUT/stage2") | tee -a training/logs/drone-stage2.log
}

export_weights() {
  mkdir -p training/candidates
  "$BIN" convert "$OUT/stage2/model.safetensors" training/candidates/drone.safetensors \
    --dtype f16 --meta "command=training/drone.sh all" \
    --meta "commit=$(git rev-parse --short HEAD)" \
    --meta "drives=$DRIVES (drone world, 1200 frames each); validation $VAL" \
    --meta "epochs=stage1: $(grep -c '^epoch' training/logs/drone-stage1.log), stage2: $(grep -c '^epoch' training/logs/drone-stage2.log)" \
    --meta "stage1_last=$(grep '^epoch' training/logs/drone-stage1.log | tail -1)" \
    --meta "stage2_last=$(grep '^epoch' training/logs/drone-stage2.log | tail -1)"
}

case "${1:-all}" in
  stage1) stage1 ;;
  stage2) stage2 ;;
  export) export_weights ;;
  all) stage1; stage2; export_weights ;;
  *) echo "usage: $0 [stage1|stage2|export|all]" >&2; exit 2 ;;
esac
