#!/bin/sh
# Soak run of the streaming API (not in CI): 20,000 frames through one adapting odometry with
# domains cycling, resident memory every 1,000 frames, clean-domain error at the end against
# the source model's. Usage: training/soak.sh [FRAMES] [HxW]   (from the repository root)
set -e
FRAMES=${1:-20000}
SIZE=${2:-128x256}
mkdir -p target/soak
nice -n 19 cargo run --release -p ulvio-cli --example soak -- "$FRAMES" "$SIZE" \
    | tee "target/soak/soak-$FRAMES-$SIZE.log"
