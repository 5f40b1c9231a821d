"""The package computes what the command line computes: `ulvio.run` against `ulvio run`,
`ulvio.eval` against `ulvio eval --json`, on the same synthetic drive."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest

import ulvio
from conftest import FRAMES, SHARED, read_kitti, run_cli


def test_run_equals_the_command_line(drive: Path, cli_trajectory: Path) -> None:
    traj = ulvio.run(drive)
    assert traj.shape == (FRAMES, 4, 4) and traj.dtype == np.float64
    cli = read_kitti(cli_trajectory)
    assert cli.shape == traj.shape
    # The pose file holds the numbers as text; everything before it is the same computation.
    np.testing.assert_allclose(traj, cli, rtol=0, atol=1e-6)
    np.testing.assert_array_equal(traj[0], np.eye(4))


def test_run_thread_count_does_not_change_the_poses(drive: Path) -> None:
    a = ulvio.run(drive, threads=1, frames=(0, 8))
    b = ulvio.run(drive, threads=2, frames=(0, 8))
    np.testing.assert_allclose(a, b, rtol=0, atol=1e-6)


def test_frame_range_equals_the_command_line(cli: Path, drive: Path, tmp_path: Path) -> None:
    out = tmp_path / "est.txt"
    run_cli(cli, "run", "--data", drive, "--seq", "00", "--frames", "5..17", "--out", out)
    traj = ulvio.run(drive, seq="00", frames=(5, 17))
    assert traj.shape == (12, 4, 4)
    np.testing.assert_allclose(traj, read_kitti(out), rtol=0, atol=1e-6)
    np.testing.assert_allclose(ulvio.run(drive, frames=slice(5, 17)), traj, rtol=0, atol=0)


def test_schedule_equals_the_command_line(cli: Path, drive: Path, tmp_path: Path) -> None:
    out = tmp_path / "est.txt"
    args = ["--frames", "0..10", "--schedule", "stationary:rain:3", "--seed", "4"]
    run_cli(cli, "run", "--data", drive, "--seq", "00", *args, "--out", out)
    traj = ulvio.run(drive, frames=(0, 10), schedule="stationary:rain:3", seed=4)
    np.testing.assert_allclose(traj, read_kitti(out), rtol=0, atol=1e-6)
    clean = ulvio.run(drive, frames=(0, 10))
    assert np.abs(traj - clean).max() > 1e-6


def test_eval_equals_the_command_line_json(
    cli: Path, drive: Path, cli_trajectory: Path
) -> None:
    gt = drive / "poses" / "00.txt"
    for align in ("none", "se3", "sim3"):
        out = run_cli(
            cli, "eval", "--gt", gt, "--est", cli_trajectory, "--align", align, "--json"
        )
        want = json.loads(out)
        got = ulvio.eval(gt, cli_trajectory, align=align)
        assert list(got) == list(want) == ["t_rel", "r_rel", "t_rmse", "r_rmse", "ate"]
        assert got == want, align
    # Arrays give the same numbers (to the text's precision).
    got = ulvio.eval(ulvio.open(drive).poses, ulvio.run(drive))
    want = ulvio.eval(gt, cli_trajectory)
    for k, v in want.items():
        if v is None:
            assert got[k] is None
        else:
            assert got[k] == pytest.approx(v, rel=1e-5, abs=1e-9), k


def test_eval_rejects_mismatched_inputs(drive: Path, tmp_path: Path) -> None:
    gt = ulvio.open(drive).poses
    with pytest.raises(ulvio.InputError):
        ulvio.eval(gt, gt[:5])
    with pytest.raises(ValueError):
        ulvio.eval(gt, gt, align="sideways")
    with pytest.raises(ulvio.InputError):
        ulvio.eval(gt, np.zeros((30, 5)))
    with pytest.raises(ulvio.FileError) as e:
        ulvio.eval(tmp_path / "absent.txt", gt)
    assert isinstance(e.value, OSError) and e.value.errno == 2
    bad = tmp_path / "bad.txt"
    bad.write_text("1 2 3\n")
    with pytest.raises(ulvio.FileError):
        ulvio.eval(bad, gt)


def test_folder_format_runs_like_kitti(drive: Path, tmp_path: Path) -> None:
    src = ulvio.open(drive)
    folder = tmp_path / "seq"
    (folder / "frames").mkdir(parents=True)
    for p in sorted((drive / "sequences" / "00" / "image_2").glob("*.png")):
        shutil.copy(p, folder / "frames" / p.name)
    shutil.copy(drive / "poses" / "00.txt", folder / "poses.txt")
    shutil.copy(drive / "sequences" / "00" / "times.txt", folder / "times.txt")
    imu = src.imu
    assert imu is not None
    np.savetxt(
        folder / "imu.csv", imu[:, 1:], delimiter=",", header="ax,ay,az,wx,wy,wz", comments=""
    )
    f = ulvio.open(folder)
    assert f.kind == "folder" and len(f) == FRAMES
    np.testing.assert_array_equal(f.times, src.times)
    a = ulvio.run(folder, frames=(0, 6))
    b = ulvio.run(drive, frames=(0, 6))
    np.testing.assert_allclose(a, b, rtol=0, atol=1e-9)


def test_run_rejects_bad_arguments(drive: Path, tmp_path: Path) -> None:
    with pytest.raises(ulvio.InputError):
        ulvio.run(drive, frames=(3, 4))
    with pytest.raises(ulvio.InputError):
        ulvio.run(drive, frames=(0, 1000))
    with pytest.raises(ulvio.InputError):
        ulvio.run(drive, frames=slice(0, 10, 2))
    with pytest.raises(ulvio.InputError):
        ulvio.run(drive, schedule="sometimes:blur")
    with pytest.raises(ulvio.InputError):
        ulvio.run(drive, threads=0)
    with pytest.raises(ulvio.InputError):
        ulvio.run(drive, height=0, width=8)
    with pytest.raises(ulvio.FileError):
        ulvio.run(tmp_path / "nowhere")


def test_ctrl_c_interrupts_a_run(drive: Path) -> None:
    import _thread
    import threading
    import time

    # A big network input makes the run long enough to interrupt in its middle.
    size = {"height": 512, "width": 1024}
    t0 = time.perf_counter()
    ulvio.run(drive, **size)  # type: ignore[arg-type]
    whole = time.perf_counter() - t0
    delay = whole / 4
    timer = threading.Timer(delay, _thread.interrupt_main)
    stopped = None
    try:
        t0 = time.perf_counter()
        timer.start()
        try:
            ulvio.run(drive, **size)  # type: ignore[arg-type]
        except KeyboardInterrupt:
            stopped = time.perf_counter() - t0
        else:
            time.sleep(1.0)  # where a late interrupt lands, not in the tests after this one
    except KeyboardInterrupt:
        pass
    finally:
        timer.cancel()
    # Stopped between frames, well before the run's end.
    assert stopped is not None, f"the run ({whole:.2f} s) ended before the interrupt"
    assert stopped < delay + whole / 2, (stopped, whole)


REC = SHARED / "data" / "recordings" / "street07-40"


@pytest.mark.parametrize("name", ["ros1.bag", "ros2", "ros2/ros2.mcap"])
@pytest.mark.parametrize("calibrated", [False, True])
def test_recording_equals_the_command_line(
    cli: Path, tmp_path: Path, name: str, calibrated: bool
) -> None:
    bag = REC / name
    if not bag.exists():
        pytest.skip(f"{bag} is absent")
    calib = REC / "camchain-imucam.yaml" if calibrated else None
    out = tmp_path / "est.txt"
    args = ["--calib", str(calib)] if calib else []
    run_cli(cli, "run", "--data", bag, *args, "--format", "kitti", "--out", out)
    traj = ulvio.run(bag, calib=calib)
    want = read_kitti(out)
    assert traj.shape == want.shape and len(traj) >= 2
    np.testing.assert_allclose(traj, want, rtol=0, atol=1e-6)


def test_recording_arguments(tmp_path: Path) -> None:
    bag = REC / "ros1.bag"
    if not bag.exists():
        pytest.skip(f"{bag} is absent")
    with pytest.raises(ulvio.InputError):
        ulvio.run(bag, frames=(0, 10))
    with pytest.raises(ulvio.InputError):
        ulvio.run(bag, schedule="stationary:blur:3")
    with pytest.raises(ulvio.Error):
        ulvio.run(bag, image_topic="/no/such/topic")
    with pytest.raises(ulvio.FileError):
        ulvio.run(tmp_path / "absent.bag")


def test_recording_warnings_reach_python(tmp_path: Path) -> None:
    bag = REC / "ros1.bag"
    if not bag.exists():
        pytest.skip(f"{bag} is absent")
    # Kalibr's file without its T_cam_imu (and the timeshift that goes with it): the replay
    # warns and takes the IMU as mounted like the training camera's.
    lines = (REC / "camchain-imucam.yaml").read_text().splitlines()
    start = lines.index("  T_cam_imu:")
    kept = [ln for ln in lines[:start] + lines[start + 5 :] if "timeshift_cam_imu" not in ln]
    calib = tmp_path / "no-extrinsics.yaml"
    calib.write_text("\n".join(kept) + "\n")
    with pytest.warns(UserWarning, match="no T_cam_imu"):
        traj = ulvio.run(bag, calib=calib)
    assert len(traj) >= 2
