"""The streaming odometry: calibration, IMU and frames in, estimates out; bad inputs raise
typed exceptions and leave the odometry as it was; contiguous frames are read in place."""

from __future__ import annotations

import errno
from pathlib import Path

import numpy as np
import pytest

import ulvio
from ulvio import _ulvio

# A small network input keeps these tests quick; the models run at any size from 64 x 64.
H, W = 64, 128


def odometry(**kw: object) -> ulvio.Odometry:
    return ulvio.Odometry(height=H, width=W, threads=1, **kw)  # type: ignore[arg-type]


def calibrated(src: ulvio.Source) -> ulvio.Odometry:
    odo = odometry()
    odo.calibrate_source([src.frame(i) for i in range(9)])
    return odo


def stream(odo: ulvio.Odometry, src: ulvio.Source, end: int) -> list[ulvio.Estimate]:
    out = []
    for ev in src.events(0, end):
        if isinstance(ev, ulvio.ImuEvent):
            odo.push_imu(ev.t, ev.accel, ev.gyro)
        else:
            e = odo.push_frame(ev.image, ev.t)
            if ev.index == 0:
                assert e is None
            else:
                assert e is not None
                out.append(e)
    return out


def test_stream_gives_estimates(drive: Path) -> None:
    src = ulvio.open(drive)
    odo = calibrated(src)
    est = stream(odo, src, 6)
    assert len(est) == 5 and odo.frames == 6
    for e in est:
        assert e.relative.shape == (6,) and e.relative.dtype == np.float64
        assert e.inertial.shape == (6,) and e.label.shape == (6,)
        assert e.pose.shape == (4, 4) and e.pose.dtype == np.float64
        assert e.domain == 0 and e.update == "frozen"
        assert e.elapsed_ms > 0 and np.isfinite(e.loss)
        assert e.ddf.shape == (32,)
    np.testing.assert_array_equal([e.time for e in est], src.times[1:6])
    np.testing.assert_allclose(odo.pose, est[-1].pose)
    # Forward, along the camera's z axis.
    assert est[-1].pose[2, 3] > 0.5


def test_push_imu_many_equals_one_by_one(drive: Path) -> None:
    src = ulvio.open(drive)
    imu = src.imu
    assert imu is not None and imu.shape == (10 * (len(src) - 1) + 1, 7)
    a, b = calibrated(src), calibrated(src)
    ta = stream(a, src, 4)
    b.push_imu_many(imu[imu[:, 0] <= src.times[3]])
    tb = [b.push_frame(src.frame(i), float(src.times[i])) for i in range(4)]
    assert tb[0] is None
    for x, y in zip(ta, tb[1:]):
        assert y is not None
        np.testing.assert_array_equal(x.relative, y.relative)
    # float32 rows are fine too.
    c = calibrated(src)
    c.push_imu_many(imu[:11].astype(np.float32))


def test_adaptation_steps_on_a_known_domain(drive: Path) -> None:
    src = ulvio.open(drive)
    odo = calibrated(src)
    blurred = [ulvio.corrupt(src.frame(i), "blur", 5) for i in range(9)]
    assert odo.add_domain(blurred) == 1 and odo.domains == 2
    imu = src.imu
    assert imu is not None
    odo.push_imu_many(imu[imu[:, 0] <= src.times[6]])
    ests = []
    for i in range(6):
        e = odo.push_frame(ulvio.corrupt(src.frame(i), "blur", 5), float(src.times[i]))
        if e is not None:
            ests.append(e)
    assert {e.domain for e in ests} == {1}
    assert {e.update for e in ests} <= {"applied", "skipped"} and "applied" in {
        e.update for e in ests
    }


def test_stacked_frames_calibrate_like_a_list(drive: Path) -> None:
    src = ulvio.open(drive)
    frames = [src.frame(i) for i in range(5)]
    a, b = odometry(), odometry()
    a.calibrate_source(frames)
    b.calibrate_source(np.stack(frames))
    ea, eb = stream(a, src, 3), stream(b, src, 3)
    for x, y in zip(ea, eb):
        assert x.domain_distance == y.domain_distance
        np.testing.assert_array_equal(x.relative, y.relative)


def test_dictionary_round_trip(drive: Path, tmp_path: Path) -> None:
    src = ulvio.open(drive)
    odo = calibrated(src)
    odo.add_domain([ulvio.corrupt(src.frame(i), "rain", 3) for i in range(5)])
    p = tmp_path / "dict.safetensors"
    odo.save_dictionary(p)
    other = odometry()
    other.load_dictionary(p)
    assert other.domains == 2
    with pytest.raises(ulvio.FileError) as e:
        other.load_dictionary(tmp_path / "absent.safetensors")
    assert isinstance(e.value, OSError) and e.value.errno == errno.ENOENT
    junk = tmp_path / "junk.safetensors"
    junk.write_bytes(b"not a dictionary")
    with pytest.raises(ulvio.FileError):
        other.load_dictionary(junk)
    assert other.domains == 2


def test_grey_frames(drive: Path) -> None:
    src = ulvio.open(drive)
    grey = [src.frame(i).mean(axis=2).astype(np.uint8) for i in range(4)]
    odo = odometry()
    odo.calibrate_source(grey)
    imu = src.imu
    assert imu is not None
    odo.push_imu_many(imu[imu[:, 0] <= src.times[3]])
    assert odo.push_frame(grey[0], float(src.times[0])) is None
    assert odo.push_frame(grey[1][:, :, None], float(src.times[1])) is not None


def test_contiguous_frames_are_read_in_place() -> None:
    a = np.zeros((40, 60, 3), np.uint8)
    addr, copied = _ulvio._frame_buffer(a)
    assert addr == a.ctypes.data and not copied
    g = np.zeros((40, 60), np.uint8)
    assert _ulvio._frame_buffer(g) == (g.ctypes.data, False)
    # A view into the middle of a bigger array, still C-contiguous: in place too.
    big = np.zeros((10, 40, 60, 3), np.uint8)
    assert _ulvio._frame_buffer(big[3]) == (big[3].ctypes.data, False)
    for view in (a[:, ::-1], a[::2], a.transpose(1, 0, 2), np.asfortranarray(a)):
        assert not view.flags.c_contiguous
        assert _ulvio._frame_buffer(view)[1]


def test_non_contiguous_frames_are_copied_and_give_the_same_poses(drive: Path) -> None:
    src = ulvio.open(drive)
    frames = [src.frame(i) for i in range(4)]
    padded = [np.pad(f, ((0, 0), (0, 7), (0, 0)))[:, : f.shape[1]] for f in frames]
    assert not padded[0].flags.c_contiguous
    imu = src.imu
    assert imu is not None
    out = []
    for fs in (frames, padded):
        odo = odometry()
        odo.calibrate_source(fs)
        odo.push_imu_many(imu[imu[:, 0] <= src.times[3]])
        ests = [odo.push_frame(f, float(src.times[i])) for i, f in enumerate(fs)]
        out.append(np.array([e.relative for e in ests[1:] if e is not None]))
    np.testing.assert_array_equal(out[0], out[1])


def test_bad_frames_raise_and_change_nothing(drive: Path) -> None:
    src = ulvio.open(drive)
    odo = calibrated(src)
    imu = src.imu
    assert imu is not None
    odo.push_imu_many(imu[:21])
    good = src.frame(0)
    bad = [
        good.astype(np.float32),  # dtype
        good.astype(np.uint16),
        good[:, :, :2],  # 2 channels
        np.zeros((4, 40, 60, 3), np.uint8),  # 4-D
        np.zeros(100, np.uint8),  # 1-D
        np.zeros((0, 10, 3), np.uint8),  # empty
        good.tolist(),  # not an array
        "frame",
    ]
    for b in bad:
        with pytest.raises(ulvio.InputError):
            odo.push_frame(b, 0.0)  # type: ignore[arg-type]
        with pytest.raises(ValueError):
            odo.push_frame(b, 0.0)  # type: ignore[arg-type]
    assert odo.frames == 0
    assert odo.push_frame(good, float(src.times[0])) is None
    with pytest.raises(ulvio.InputError):  # not after the previous frame
        odo.push_frame(good, float(src.times[0]))
    with pytest.raises(ulvio.InputError):
        odo.push_frame(good, float("nan"))
    with pytest.raises(ulvio.ImuCoverageError):  # IMU only up to frame 2
        odo.push_frame(src.frame(3), float(src.times[3]))
    assert odo.frames == 1
    assert odo.push_frame(src.frame(1), float(src.times[1])) is not None


def test_bad_imu_raises() -> None:
    odo = odometry()
    with pytest.raises(ulvio.InputError):
        odo.push_imu(0.0, [0.0, 9.8], [0, 0, 0])
    with pytest.raises(ulvio.InputError):
        odo.push_imu(0.0, [0.0, 0.0, float("nan")], [0, 0, 0])
    with pytest.raises(ulvio.InputError):
        odo.push_imu(0.0, "abc", [0, 0, 0])  # type: ignore[arg-type]
    with pytest.raises(ulvio.InputError):
        odo.push_imu_many(np.zeros((5, 6)))
    with pytest.raises(ulvio.InputError):
        odo.push_imu_many(np.zeros(7))
    odo.push_imu(1.0, np.array([0.0, 0.0, 9.8]), (0.0, 0.0, 0.0))
    with pytest.raises(ulvio.InputError):  # not after the previous sample
        odo.push_imu(0.5, [0.0, 0.0, 9.8], [0, 0, 0])
    rows = np.zeros((3, 7))
    rows[:, 0] = [2.0, 3.0, 2.5]
    with pytest.raises(ulvio.InputError):
        odo.push_imu_many(rows)


def test_a_frame_before_calibration_raises() -> None:
    odo = odometry()
    odo.push_imu(0.0, [0, 0, 9.8], [0, 0, 0])
    with pytest.raises(ulvio.NotCalibratedError) as e:
        odo.push_frame(np.zeros((64, 128, 3), np.uint8), 0.0)
    assert isinstance(e.value, RuntimeError) and isinstance(e.value, ulvio.Error)


def test_bad_construction_raises(tmp_path: Path) -> None:
    with pytest.raises(ulvio.InputError):
        ulvio.Odometry(threads=0)
    with pytest.raises(ulvio.InputError):
        ulvio.Odometry(height=0, width=16)
    with pytest.raises(ulvio.InputError):
        ulvio.Odometry(height=H, width=W, lr=-1.0)
    with pytest.raises(ulvio.FileError) as e:
        ulvio.Model.load(tmp_path / "absent.safetensors")
    assert e.value.errno == errno.ENOENT and e.value.filename is not None
    junk = tmp_path / "junk.pth"
    junk.write_bytes(b"\x00" * 64)
    with pytest.raises(ulvio.FileError):
        ulvio.Model.load(junk)
    with pytest.raises(ulvio.InputError):
        odometry().calibrate_source([])
    with pytest.raises(ulvio.InputError):
        odometry().calibrate_source(5)  # type: ignore[arg-type]


def test_models() -> None:
    m = ulvio.Model.embedded()
    assert m.has_inertial_decoder and m.parameters == 944_286 and m.name == "embedded"
    odo = ulvio.Odometry(m, height=H, width=W, threads=1)
    assert (odo.height, odo.width, odo.threads) == (H, W, 1)
    assert "Odometry(" in repr(odo)


def test_released_weights_cannot_adapt() -> None:
    from conftest import SHARED

    pth = SHARED / "weights" / "model_ulvio_v1.pth"
    if not pth.exists():
        pytest.skip(f"{pth} is absent")
    m = ulvio.Model.load(pth)
    assert not m.has_inertial_decoder and m.parameters == 893_976
    with pytest.raises(ulvio.InputError):
        ulvio.Odometry(m, height=H, width=W)


def test_run_streams_through_an_odometry(drive: Path) -> None:
    src = ulvio.open(drive)
    a = calibrated(src)
    traj = ulvio.run(drive, odometry=a, frames=(2, 8))
    assert traj.shape == (6, 4, 4) and a.frames == 6
    b = calibrated(src)
    est = []
    for ev in src.events(2, 8):
        if isinstance(ev, ulvio.ImuEvent):
            b.push_imu(ev.t, ev.accel, ev.gyro)
        elif (e := b.push_frame(ev.image, ev.t)) is not None:
            est.append(e.pose)
    np.testing.assert_array_equal(traj[0], np.eye(4))
    np.testing.assert_array_equal(traj[1:], np.array(est))
    # Run again: the odometry is reset first, so the trajectory starts afresh.
    np.testing.assert_array_equal(ulvio.run(drive, odometry=a, frames=(2, 8)), traj)
