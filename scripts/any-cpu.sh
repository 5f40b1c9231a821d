#!/usr/bin/env bash
# Checks that the workspace runs on CPUs other than this one, outside .ci/run:
#  1. x86-64 without AVX: the release binary under `qemu-x86_64 -cpu Nehalem` picks the
#     plain-Rust kernels and writes the same trajectory (4 frames of KITTI 07's street world)
#     as natively, to 1e-6 (our kernels give the same bits at every level, see
#     tensor/tests/simd.rs; faer's GEMM and glibc's libm pick their own paths per CPU);
#  2. aarch64: the tests of tensor, vio-data, vio-model and vio-tta, cross-compiled, under
#     qemu-aarch64: the NEON kernels against the plain-Rust level bit for bit
#     (tensor/tests/simd.rs), the crate's own GEMM (tensor/tests/gemm_*.rs), and no
#     allocation per warm frame or adaptation step.
# Needs: apt-get install qemu-user gcc-aarch64-linux-gnu libc6-dev-arm64-cross;
#        rustup target add aarch64-unknown-linux-gnu. Usage: scripts/any-cpu.sh [x86|arm|all]
set -euo pipefail
cd "$(dirname "$0")/.."
WHAT=${1:-all}
KITTI=${KITTI:-../shared/data/kitti}

if [ "$WHAT" != arm ]; then
  cargo build --release -p ulvio-cli
  BIN=target/release/ulvio
  echo "native: $($BIN env | tail -1)"
  echo "qemu Nehalem: $(qemu-x86_64 -cpu Nehalem $BIN env | tail -1)"
  tmp=$(mktemp -d)
  $BIN run --data "$KITTI" --seq 07 --world street --frames 0..4 --out "$tmp/native.txt" >/dev/null
  qemu-x86_64 -cpu Nehalem $BIN run --data "$KITTI" --seq 07 --world street --frames 0..4 \
    --out "$tmp/nehalem.txt" >/dev/null
  paste -d' ' "$tmp/native.txt" "$tmp/nehalem.txt" | awk '{
      for (i = 1; i <= 12; i++) { d = $i - $(i + 12); if (d < 0) d = -d; if (d > m) m = d }
    } END { printf "largest difference of the trajectories: %.3g\n", m; exit (m > 1e-6) }'
  rm -rf "$tmp"
fi

if [ "$WHAT" != x86 ]; then
  export CARGO_TARGET_AARCH64_UNKNOWN_LINUX_GNU_LINKER=aarch64-linux-gnu-gcc
  export CARGO_TARGET_AARCH64_UNKNOWN_LINUX_GNU_RUNNER="qemu-aarch64 -L /usr/aarch64-linux-gnu"
  export CARGO_TARGET_DIR=${ARM_TARGET_DIR:-target/aarch64-check}
  cargo test --no-fail-fast --release --target aarch64-unknown-linux-gnu -p ulvio-tensor -p ulvio-data -p ulvio-model -p ulvio-tta
fi
