"""Adapting under blur, notebook style.

A procedural street drive is rendered; from frame 40 on its camera is blurred. Two odometries
drive it with the same weights and the same clean calibration frames (of another drive): one
knows only the clean domain, so the blurred frames match it and nothing adapts; the other also
knows what blur looks like, so the blurred pairs go to their own BatchNorm row, which adapts
online with the inertial-only pose as the teacher. Their trajectories and per-pair errors are
plotted (matplotlib, Agg backend) into a PNG.

    python examples/adapt_blur.py [OUT.png] [FRAMES]
"""

from __future__ import annotations

import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import numpy.typing as npt  # noqa: E402

import ulvio  # noqa: E402

BLUR = "blur"
SEVERITY = 3
BLUR_FROM = 40
CALIBRATION_FRAMES = 17

Poses = npt.NDArray[np.float64]


@dataclass
class Drive:
    """What one odometry made of the drive."""

    name: str
    poses: list[Poses] = field(default_factory=list)
    domains: list[int] = field(default_factory=list)
    updates: list[str] = field(default_factory=list)
    ms: list[float] = field(default_factory=list)

    def trajectory(self) -> Poses:
        return np.stack([np.eye(4), *self.poses])


def render(root: Path, seed: int, frames: int) -> ulvio.Source:
    """A procedural street drive of `frames` frames (KITTI layout under `root`)."""
    return ulvio.open(ulvio.synth(root / f"drive-{seed}", drive=f"procedural:{seed}", frames=frames))


def camera(i: int, image: npt.NDArray[np.uint8]) -> npt.NDArray[np.uint8]:
    """The camera's view of frame `i`: blurred from BLUR_FROM on."""
    return ulvio.corrupt(image, BLUR, SEVERITY, frame=i) if i >= BLUR_FROM else image


def run(name: str, odo: ulvio.Odometry, src: ulvio.Source) -> Drive:
    """Streams the drive's IMU samples and (blurred) frames through `odo`."""
    d = Drive(name)
    for ev in src:
        if isinstance(ev, ulvio.ImuEvent):
            odo.push_imu(ev.t, ev.accel, ev.gyro)
            continue
        e = odo.push_frame(camera(ev.index, ev.image), ev.t)
        if e is not None:
            d.poses.append(e.pose)
            d.domains.append(e.domain)
            d.updates.append(e.update)
            d.ms.append(e.elapsed_ms)
    return d


def pair_errors(est: Poses, gt: Poses) -> npt.NDArray[np.float64]:
    """Per-pair translation error (m) of the relative motions."""

    def rel(p: Poses) -> npt.NDArray[np.float64]:
        d = np.einsum("nji,njk->nik", p[:-1, :3, :3], p[1:, :3, 3:] - p[:-1, :3, 3:])
        return np.asarray(d[..., 0], dtype=np.float64)

    return np.asarray(np.linalg.norm(rel(est) - rel(gt), axis=1), dtype=np.float64)


def main() -> None:
    out = Path(sys.argv[1]) if len(sys.argv) > 1 else Path("adapt_blur.png")
    frames = int(sys.argv[2]) if len(sys.argv) > 2 else 120
    with tempfile.TemporaryDirectory() as tmp:
        calib = render(Path(tmp), 8, CALIBRATION_FRAMES)
        test = render(Path(tmp), 7, frames)
        clean = [calib.frame(i) for i in range(CALIBRATION_FRAMES)]
        blurred = [ulvio.corrupt(f, BLUR, SEVERITY, frame=i) for i, f in enumerate(clean)]

        frozen = ulvio.Odometry(threads=1)
        frozen.calibrate_source(clean)
        adapting = ulvio.Odometry(threads=1)
        adapting.calibrate_source(clean)
        adapting.add_domain(blurred)

        t0 = time.perf_counter()
        drives = [run("source only", frozen, test), run("adapting", adapting, test)]
        wall = time.perf_counter() - t0
        gt = test.poses

    print(f"{frames} frames, {BLUR} {SEVERITY} from frame {BLUR_FROM}; {wall:.1f} s for both")
    print(f"{'':<12} {'t_rmse (m)':>11} {'ATE se3 (m)':>12} {'ms/frame':>9} {'steps':>6}")
    errors = {}
    for d in drives:
        traj = d.trajectory()
        e = ulvio.eval(gt, traj, align="se3")
        errors[d.name] = pair_errors(traj, gt)
        steps = sum(u == "applied" for u in d.updates)
        print(f"{d.name:<12} {e['t_rmse'] or 0:>11.4f} {e['ate'] or 0:>12.3f} {np.mean(d.ms):>9.1f} {steps:>6}")

    fig, (top, err) = plt.subplots(1, 2, figsize=(12, 4.5))
    top.plot(gt[:, 0, 3], gt[:, 2, 3], "k-", lw=2, label="ground truth")
    for d in drives:
        p = d.trajectory()
        top.plot(p[:, 0, 3], p[:, 2, 3], label=d.name)
    top.set_xlabel("x (m)")
    top.set_ylabel("z (m)")
    top.set_title("from above")
    top.axis("equal")
    top.legend()
    pairs = np.arange(1, frames)
    err.axvspan(BLUR_FROM, frames - 1, color="0.9", label=f"{BLUR} {SEVERITY}")
    for d in drives:
        err.plot(pairs, errors[d.name], label=d.name)
    err.set_xlabel("frame")
    err.set_ylabel("translation error per pair (m)")
    err.set_title("per-pair error")
    err.legend()
    fig.tight_layout()
    fig.savefig(out, dpi=100)
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
