#!/usr/bin/env bash
# The Python package's CI: a fresh virtual environment in a temporary folder, `pip install
# ./python` (pip fetches maturin, which builds the Rust stack in release mode), pytest and
# numpy, then the tests, which compare the package with the `ulvio` command line. Prints the
# build time.
#
# Environment:
#   PYTHON            the interpreter to make the environment with (default python3)
#   CARGO_TARGET_DIR  where cargo builds; default a cache folder outside the clone,
#                     ${XDG_CACHE_HOME:-~/.cache}/ulvio/python-target, which keeps the
#                     registry crates (faer, gemm, pyo3, ...) compiled from one run to the
#                     next on the same machine. The workspace's own target/ would not help:
#                     pyo3 and numpy turn on features of crates under faer (once_cell,
#                     num-complex), so the whole stack is compiled anew for the extension.
#   ULVIO_CLI         the `ulvio` binary to compare with (default: built here, release)
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
repo="$(dirname "$here")"
python="${PYTHON:-python3}"
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-${XDG_CACHE_HOME:-$HOME/.cache}/ulvio/python-target}"
mkdir -p "$CARGO_TARGET_DIR"
# Cargo keys this repository's crates by their path: another clone's builds of them are of no
# use here, and are dropped so that the cache stays the size of one build.
stamp="$CARGO_TARGET_DIR/.ulvio-source"
if [ -f "$stamp" ] && [ "$(cat "$stamp")" != "$repo" ]; then
    (cd "$here" && cargo clean --release --quiet -p ulvio-python -p ulvio -p ulvio-tensor \
        -p ulvio-autograd -p ulvio-model -p ulvio-tta -p ulvio-data -p ulvio-datasets) || true
fi
echo "$repo" >"$stamp"

tmp="$(mktemp -d)"
trap 'rm -rf "$tmp"' EXIT
"$python" --version
"$python" -m venv "$tmp/venv"
pip="$tmp/venv/bin/pip"
"$pip" install --quiet --disable-pip-version-check --upgrade pip

echo "==> pip install ./python (CARGO_TARGET_DIR=$CARGO_TARGET_DIR)"
t0=$SECONDS
if ! "$pip" install --disable-pip-version-check -v "$here" >"$tmp/build.log" 2>&1; then
    tail -n 60 "$tmp/build.log" >&2
    echo "python/ci.sh: pip install ./python failed" >&2
    exit 1
fi
build=$((SECONDS - t0))
grep -E "^ *Finished|Built wheel" "$tmp/build.log" || true
echo "==> pip install ./python: ${build} s"

"$pip" install --quiet --disable-pip-version-check pytest numpy

if [ -z "${ULVIO_CLI:-}" ]; then
    echo "==> cargo build --release -p ulvio-cli (the command line the tests compare with)"
    t0=$SECONDS
    # The workspace's own target folder, not the package's: the command line is the one the
    # workspace builds.
    (cd "$repo" && CARGO_TARGET_DIR="$repo/target" cargo build --release --quiet -p ulvio-cli)
    echo "==> cargo build -p ulvio-cli: $((SECONDS - t0)) s"
    export ULVIO_CLI="$repo/target/release/ulvio"
fi

echo "==> pytest python/tests"
t0=$SECONDS
# From the temporary folder, so that `import ulvio` is the installed package, not the source.
(cd "$tmp" && "$tmp/venv/bin/python" -m pytest -q -p no:cacheprovider "$here/tests")
echo "==> pytest: $((SECONDS - t0)) s; pip install ./python took ${build} s"
