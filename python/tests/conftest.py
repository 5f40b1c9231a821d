"""Fixtures: the Rust command line (built on demand), a short synthetic drive it renders, and
its own trajectory of that drive, for comparing the package with it."""

from __future__ import annotations

import os
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

REPO = Path(__file__).resolve().parents[2]
SHARED = REPO.parent / "shared"
FRAMES = 30


def _cli_path() -> Path | None:
    """The `ulvio` binary: $ULVIO_CLI, else built with cargo (release) in the repository."""
    env = os.environ.get("ULVIO_CLI")
    if env:
        return Path(env)
    if shutil.which("cargo") is None or not (REPO / "vio-cli").is_dir():
        return None
    subprocess.run(
        ["cargo", "build", "--release", "--quiet", "-p", "ulvio-cli"],
        cwd=REPO,
        check=True,
    )
    target = Path(os.environ.get("CARGO_TARGET_DIR", REPO / "target"))
    if not target.is_absolute():
        target = REPO / target
    return target / "release" / "ulvio"


@pytest.fixture(scope="session")
def cli() -> Path:
    """The `ulvio` command-line binary."""
    p = _cli_path()
    if p is None or not p.exists():
        pytest.skip("the ulvio command line is not available (set ULVIO_CLI)")
    return p


def run_cli(cli: Path, *args: str) -> str:
    """Runs the command line; returns its standard output."""
    r = subprocess.run(
        [str(cli), *map(str, args)], check=True, capture_output=True, text=True
    )
    return r.stdout


@pytest.fixture(scope="session")
def drive(cli: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A 30-frame procedural street drive rendered by `ulvio synth` (KITTI layout, seq 00)."""
    out = tmp_path_factory.mktemp("drive")
    run_cli(cli, "synth", "--drive", "procedural:3", "--frames", str(FRAMES), "--out", out)
    return out


@pytest.fixture(scope="session")
def cli_trajectory(cli: Path, drive: Path) -> Path:
    """`ulvio run --format kitti` on the drive: the pose file it writes."""
    out = drive / "cli_est.txt"
    run_cli(cli, "run", "--data", drive, "--seq", "00", "--format", "kitti", "--out", out)
    return out


def read_kitti(path: Path) -> np.ndarray:
    """A KITTI pose file as (N, 4, 4)."""
    rows = np.loadtxt(path, ndmin=2)
    n = rows.shape[0]
    m = np.zeros((n, 4, 4))
    m[:, :3, :] = rows.reshape(n, 3, 4)
    m[:, 3, 3] = 1.0
    return m
