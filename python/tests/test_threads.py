"""The GIL is released while the network runs: other Python threads go on meanwhile, and two
odometries with a worker each on two Python threads run side by side."""

from __future__ import annotations

import os
import threading
import time
from pathlib import Path

import numpy as np
import pytest

import ulvio


def frames_and_imu(drive: Path, n: int) -> tuple[list[np.ndarray], np.ndarray, np.ndarray]:
    src = ulvio.open(drive)
    imu = src.imu
    assert imu is not None
    return [src.frame(i) for i in range(n)], src.times[:n], imu[imu[:, 0] <= src.times[n - 1]]


def test_python_threads_run_while_the_network_does(drive: Path) -> None:
    frames, times, imu = frames_and_imu(drive, 8)
    ticks = 0
    done = threading.Event()

    def count() -> None:
        nonlocal ticks
        while not done.is_set():
            ticks += 1

    odo = ulvio.Odometry(height=128, width=256, threads=1)
    odo.calibrate_source(frames[:5])
    odo.push_imu_many(imu)
    t = threading.Thread(target=count)
    t.start()
    # The counter's pace while this thread sleeps (the GIL free)...
    before = ticks
    t0 = time.perf_counter()
    time.sleep(0.1)
    idle_rate = (ticks - before) / (time.perf_counter() - t0)
    # ... and inside the native calls.
    native_ticks, native_s = 0, 0.0
    for f, tt in zip(frames, times):
        before = ticks
        t0 = time.perf_counter()
        odo.push_frame(f, float(tt))
        native_s += time.perf_counter() - t0
        native_ticks += ticks - before
    done.set()
    t.join()
    # A call holding the GIL would stall the counter for its whole length.
    assert native_ticks / native_s > 0.05 * idle_rate, (native_ticks, native_s, idle_rate)


def timed_drive(
    frames: list[np.ndarray], times: np.ndarray, imu: np.ndarray, spans: list[tuple[float, float]]
) -> ulvio.Odometry:
    odo = ulvio.Odometry(height=128, width=256, threads=1)
    odo.calibrate_source(frames[:5])
    odo.push_imu_many(imu)
    for f, t in zip(frames, times):
        t0 = time.perf_counter()
        odo.push_frame(f, float(t))
        spans.append((t0, time.perf_counter()))
    return odo


def overlap(a: list[tuple[float, float]], b: list[tuple[float, float]]) -> float:
    """The time the calls of `a` and those of `b` were in progress together."""
    return sum(max(0.0, min(x1, y1) - max(x0, y0)) for x0, x1 in a for y0, y1 in b)


@pytest.mark.skipif((os.cpu_count() or 1) < 2, reason="needs two cores")
def test_two_odometries_on_two_threads_run_in_parallel(drive: Path) -> None:
    frames, times, imu = frames_and_imu(drive, 12)
    timed_drive(frames[:3], times[:3], imu[imu[:, 0] <= times[2]], [])  # warm up
    t0 = time.perf_counter()
    timed_drive(frames, times, imu, [])
    one = time.perf_counter() - t0
    spans: list[list[tuple[float, float]]] = [[], []]
    results: list[ulvio.Odometry] = []

    def work(k: int) -> None:
        results.append(timed_drive(frames, times, imu, spans[k]))

    threads = [threading.Thread(target=work, args=(k,)) for k in range(2)]
    t0 = time.perf_counter()
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    two = time.perf_counter() - t0
    assert len(results) == 2
    np.testing.assert_array_equal(results[0].pose, results[1].pose)
    # The native calls of the two threads were in progress at the same time for much of
    # their length (a lock held across them would make this zero) ...
    busy = min(sum(e - s for s, e in sp) for sp in spans)
    assert overlap(*spans) > 0.25 * busy, (overlap(*spans), busy)
    # ... and, on a machine with two cores to spare, two drives take well under twice the
    # time of one (2x when idle).
    if os.getloadavg()[0] < (os.cpu_count() or 1) - 1.0:
        speedup = 2 * one / two
        assert speedup > 1.3, f"one odometry {one:.2f} s, two in parallel {two:.2f} s"


def test_one_odometry_on_two_threads_raises_not_crashes(drive: Path) -> None:
    frames, times, imu = frames_and_imu(drive, 12)
    odo = ulvio.Odometry(height=256, width=512, threads=1)
    odo.calibrate_source(frames[:5])
    odo.push_imu_many(imu)
    errors: list[BaseException] = []

    def work(k: int) -> None:
        for i in range(k, 12, 2):
            try:
                odo.push_frame(frames[i], float(times[i]))
            except (RuntimeError, ValueError) as e:  # busy, or a frame out of order
                errors.append(e)

    threads = [threading.Thread(target=work, args=(k,)) for k in range(2)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert 1 <= odo.frames <= 12
    assert all(isinstance(e, (RuntimeError, ulvio.InputError)) for e in errors)
