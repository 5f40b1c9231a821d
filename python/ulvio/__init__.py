"""UL-VIO: ultra-lightweight visual-inertial odometry that adapts online, in Rust.

numpy in, poses out. The network (under 1 M parameters) and its online adaptation run in
native code without the GIL; this package is a thin typed layer over it.

Quick start::

    import ulvio

    src = ulvio.open("data/kitti", seq="07")          # KITTI, folder format or EuRoC
    odo = ulvio.Odometry(threads=2)                     # embedded weights, 256 x 512 input
    odo.calibrate_source([src.frame(i) for i in range(17)])
    for ev in src:                                      # IMU samples and frames, in time order
        if isinstance(ev, ulvio.ImuEvent):
            odo.push_imu(ev.t, ev.accel, ev.gyro)
        else:
            est = odo.push_frame(ev.image, ev.t)        # None for the first frame
            if est is not None:
                print(est.time, est.pose[:3, 3], est.domain, est.update)

    traj = ulvio.run("data/kitti", seq="07")            # what `ulvio run` computes: (N, 4, 4)
    print(ulvio.eval(src.poses, traj))                  # the dict of `ulvio eval --json`

Errors are :class:`Error` subclasses: :class:`InputError` (a ValueError) for bad shapes,
dtypes and values, :class:`FileError` (an OSError) for files.
"""

from ulvio._ulvio import (
    CORRUPTIONS,
    Error,
    Estimate,
    EventIter,
    FileError,
    FrameEvent,
    ImuCoverageError,
    ImuEvent,
    InputError,
    Model,
    NotCalibratedError,
    Odometry,
    Source,
    __version__,
    corrupt,
    eval,
    open,
    run,
    synth,
)

__all__ = [
    "CORRUPTIONS",
    "Error",
    "Estimate",
    "EventIter",
    "FileError",
    "FrameEvent",
    "ImuCoverageError",
    "ImuEvent",
    "InputError",
    "Model",
    "NotCalibratedError",
    "Odometry",
    "Source",
    "__version__",
    "corrupt",
    "eval",
    "open",
    "run",
    "synth",
]
