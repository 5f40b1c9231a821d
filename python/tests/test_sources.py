"""`ulvio.open` (layouts, events in time order), `ulvio.corrupt` and `ulvio.synth`."""

from __future__ import annotations

import errno
from pathlib import Path

import numpy as np
import pytest

import ulvio
from conftest import FRAMES, SHARED, run_cli


def test_open_kitti_layout(drive: Path) -> None:
    src = ulvio.open(drive)
    assert src.kind == "kitti" and src.name == "00" and len(src) == FRAMES
    assert src.path == drive
    assert src.times.shape == (FRAMES,) and np.all(np.diff(src.times) > 0)
    assert src.poses.shape == (FRAMES, 4, 4)
    np.testing.assert_allclose(src.poses[0], np.eye(4), atol=1e-12)
    imu = src.imu
    assert imu is not None and imu.shape == (10 * (FRAMES - 1) + 1, 7)
    assert imu[0, 0] == src.times[0] and imu[-1, 0] == src.times[-1]
    # At rest or driving on a level road, gravity is on +z of the body.
    assert 8.0 < imu[:, 3].mean() < 11.0
    f = src.frame(0)
    assert f.shape == (256, 512, 3) and f.dtype == np.uint8 and f.flags.c_contiguous
    calib = src.calib
    assert calib is not None and calib["P2"].shape == (3, 4) and calib["Tr"].shape == (4, 4)
    seq_dir = ulvio.open(drive / "sequences" / "00")
    assert seq_dir.kind == "kitti" and len(seq_dir) == FRAMES
    assert ulvio.open(drive, seq="00").name == "00"


def test_events_come_in_time_order(drive: Path) -> None:
    src = ulvio.open(drive)
    events = list(src)
    frames = [e for e in events if isinstance(e, ulvio.FrameEvent)]
    imus = [e for e in events if isinstance(e, ulvio.ImuEvent)]
    assert [f.index for f in frames] == list(range(FRAMES))
    assert len(imus) == 10 * (FRAMES - 1) + 1
    times = [e.t for e in events]
    assert times == sorted(times)
    # A sample at a frame's time comes before the frame.
    assert isinstance(events[0], ulvio.ImuEvent) and events[0].t == frames[0].t
    assert events[0].kind == "imu" and frames[0].kind == "frame"
    assert events[0].accel.shape == (3,) and events[0].gyro.shape == (3,)
    np.testing.assert_array_equal(frames[7].image, src.frame(7))
    # A range starts at the last sample at or before its first frame.
    part = list(src.events(5, 8))
    assert isinstance(part[0], ulvio.ImuEvent) and part[0].t == src.times[5]
    assert [e.index for e in part if isinstance(e, ulvio.FrameEvent)] == [5, 6, 7]
    assert len(part) == 3 + 21


def test_open_errors(drive: Path, tmp_path: Path) -> None:
    with pytest.raises(ulvio.FileError) as e:
        ulvio.open(tmp_path / "nowhere")
    assert isinstance(e.value, OSError) and e.value.errno == errno.ENOENT
    with pytest.raises(ulvio.InputError):
        ulvio.open(tmp_path)  # a folder of no known layout
    with pytest.raises(ulvio.FileError):
        ulvio.open(drive, seq="99")
    bag = tmp_path / "rec.mcap"
    bag.write_bytes(b"")
    with pytest.raises(ulvio.Error):
        ulvio.open(bag)
    with pytest.raises(ulvio.InputError):
        ulvio.open(drive).frame(FRAMES)
    with pytest.raises(ulvio.InputError):
        ulvio.open(drive).events(4, 4)
    with pytest.raises(ulvio.InputError):
        ulvio.open(drive, world="moon")
    calib = tmp_path / "calib.txt"
    calib.write_text("P0: 1 2 3\n")
    with pytest.raises(ulvio.FileError):
        ulvio.open(drive, calib)


def test_open_with_calibration(drive: Path, tmp_path: Path) -> None:
    c = tmp_path / "calib.txt"
    rows = ["P0", "P1", "P2", "P3", "Tr"]
    c.write_text("".join(f"{k}: " + " ".join(["2"] * 12) + "\n" for k in rows))
    src = ulvio.open(drive, c)
    cal = src.calib
    assert cal is not None and np.all(cal["P1"] == 2.0)


def test_rendered_kitti_drive() -> None:
    root = SHARED / "data" / "kitti"
    if not (root / "poses" / "07.txt").exists():
        pytest.skip(f"{root} is absent")
    src = ulvio.open(root, seq="07", world="street")
    assert src.kind == "rendered" and len(src) == 1101
    assert src.frame(0).shape == (256, 512, 3)
    with pytest.raises(ulvio.InputError):
        ulvio.open(root, seq="07")  # no images there: only a rendered world has frames


def test_corrupt() -> None:
    rng = np.random.default_rng(0)
    img = rng.integers(0, 256, (48, 64, 3), dtype=np.uint8)
    assert set(ulvio.CORRUPTIONS) >= {"blur", "rain", "snow", "contrast"}
    for kind in ulvio.CORRUPTIONS:
        out = ulvio.corrupt(img, kind, 3, seed=1)
        assert out.shape == img.shape and out.dtype == np.uint8
        np.testing.assert_array_equal(out, ulvio.corrupt(img, kind, 3, seed=1))
    blurred = ulvio.corrupt(img, "blur", 5)
    assert blurred.std() < img.std()
    assert not np.array_equal(ulvio.corrupt(img, "rain", 3, frame=0), ulvio.corrupt(img, "rain", 3, frame=1))
    np.testing.assert_array_equal(
        ulvio.corrupt(img, "rain", 3, frame=0, fixed=True),
        ulvio.corrupt(img, "rain", 3, frame=1, fixed=True),
    )
    grey = img[:, :, 0].copy()
    assert ulvio.corrupt(grey, "contrast", 2).shape == grey.shape
    np.testing.assert_array_equal(ulvio.corrupt(img[:, ::-1], "blur", 2), ulvio.corrupt(img[:, ::-1].copy(), "blur", 2))
    for bad in (("fog", 3), ("blur", 0), ("blur", 6)):
        with pytest.raises(ulvio.InputError):
            ulvio.corrupt(img, *bad)
    with pytest.raises(ulvio.InputError):
        ulvio.corrupt(img.astype(float), "blur", 3)


def test_synth(tmp_path: Path) -> None:
    out = ulvio.synth(tmp_path / "d", drive="procedural:5", frames=4, height=64, width=128)
    assert out == tmp_path / "d"
    src = ulvio.open(out)
    assert len(src) == 4 and src.frame(3).shape == (64, 128, 3)
    grey = ulvio.synth(tmp_path / "g", drive="procedural:1", world="drone", frames=3, height=48, width=64, seq="fly")
    g = ulvio.open(grey)
    assert g.name == "fly" and g.frame(0).shape[:2] == (48, 64)
    with pytest.raises(ulvio.InputError):
        ulvio.synth(tmp_path / "x", drive="somewhere")
    with pytest.raises(ulvio.InputError):
        ulvio.synth(tmp_path / "x", world="sea")


def quaternion(r: np.ndarray) -> np.ndarray:
    """A rotation matrix as a unit quaternion (w, x, y, z)."""
    t = np.trace(r)
    if t > 0:
        s = 2.0 * np.sqrt(1.0 + t)
        return np.array([s / 4, (r[2, 1] - r[1, 2]) / s, (r[0, 2] - r[2, 0]) / s, (r[1, 0] - r[0, 1]) / s])
    i = int(np.argmax(np.diag(r)))
    j, k = (i + 1) % 3, (i + 2) % 3
    s = 2.0 * np.sqrt(1.0 + r[i, i] - r[j, j] - r[k, k])
    q = np.zeros(4)
    q[0] = (r[k, j] - r[j, k]) / s
    q[1 + i] = s / 4
    q[1 + j] = (r[j, i] + r[i, j]) / s
    q[1 + k] = (r[k, i] + r[i, k]) / s
    return q


def sensor_yaml(t: np.ndarray) -> str:
    return "T_BS:\n  cols: 4\n  rows: 4\n  data: [" + ", ".join(repr(float(v)) for v in t.ravel()) + "]\n"


def test_open_euroc_layout(drive: Path, tmp_path: Path) -> None:
    import shutil

    src = ulvio.open(drive)
    mav = tmp_path / "MH_00_synthetic" / "mav0"
    (mav / "cam0" / "data").mkdir(parents=True)
    (mav / "imu0").mkdir()
    (mav / "state_groundtruth_estimate0").mkdir()
    ns = (10**9 + np.round(src.times * 1e9)).astype(np.int64)
    lines = ["#timestamp [ns],filename"]
    for i, p in enumerate(sorted((drive / "sequences" / "00" / "image_2").glob("*.png"))):
        shutil.copy(p, mav / "cam0" / "data" / f"{ns[i]}.png")
        lines.append(f"{ns[i]},{ns[i]}.png")
    (mav / "cam0" / "data.csv").write_text("\n".join(lines) + "\n")
    (mav / "cam0" / "sensor.yaml").write_text(sensor_yaml(np.eye(4)))
    imu = src.imu
    assert imu is not None
    rows = [
        f"{10**9 + round(r[0] * 1e9)}," + ",".join(repr(float(r[k])) for k in (4, 5, 6, 1, 2, 3))
        for r in imu
    ]
    (mav / "imu0" / "data.csv").write_text("#timestamp,w,a\n" + "\n".join(rows) + "\n")
    gt = [
        f"{ns[i]}," + ",".join(repr(float(v)) for v in [*p[:3, 3], *quaternion(p[:3, :3])])
        for i, p in enumerate(src.poses)
    ]
    (mav / "state_groundtruth_estimate0" / "data.csv").write_text("#t,p,q\n" + "\n".join(gt) + "\n")

    e = ulvio.open(mav.parent)
    assert e.kind == "euroc" and e.name == "MH_00_synthetic" and len(e) == len(src)
    np.testing.assert_allclose(e.poses, src.poses, atol=1e-9)
    np.testing.assert_allclose(e.times, src.times - src.times[0], atol=1e-9)
    e_imu = e.imu
    assert e_imu is not None and e_imu.shape == imu.shape
    np.testing.assert_allclose(e_imu[:, 1:], imu[:, 1:], atol=1e-5)
    np.testing.assert_array_equal(e.frame(3), src.frame(3))
    # Another camera-to-body extrinsic: the camera poses follow from the body's.
    t = np.eye(4)
    t[:3, :3] = [[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]]
    t[:3, 3] = [0.1, 0.0, -0.2]
    other = tmp_path / "sensor.yaml"
    other.write_text(sensor_yaml(t))
    moved = ulvio.open(mav, other)
    np.testing.assert_allclose(moved.poses, src.poses @ t, atol=1e-9)

def test_euroc_folder_runs_as_the_command_line_replays_it(
    cli: Path, drive: Path, tmp_path: Path
) -> None:
    test_open_euroc_layout(drive, tmp_path)
    mav = tmp_path / "MH_00_synthetic"
    out = tmp_path / "est.txt"
    run_cli(cli, "run", "--data", mav, "--format", "kitti", "--out", out)
    want = np.loadtxt(out, ndmin=2)
    traj = ulvio.run(mav)
    assert traj.shape[0] == want.shape[0]
    np.testing.assert_allclose(traj[:, :3, :].reshape(len(traj), 12), want, rtol=0, atol=1e-6)
