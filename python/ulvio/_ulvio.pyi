"""Types of the extension module ``ulvio._ulvio`` (everything is re-exported by ``ulvio``)."""

import os
import pathlib
from collections.abc import Iterator, Sequence
from typing import Literal, Optional, Union

import numpy as np
import numpy.typing as npt

_Path = Union[str, "os.PathLike[str]"]
_Image = npt.NDArray[np.uint8]
_Frames = Union[Sequence[npt.NDArray[np.uint8]], npt.NDArray[np.uint8]]
_Floats = npt.ArrayLike
_Poses = Union[_Path, npt.ArrayLike]

__version__: str

CORRUPTIONS: tuple[str, ...]
"""The corruption kinds :func:`corrupt` and the schedules take."""

class Error(Exception):
    """The base of every error the ulvio package raises."""

class InputError(Error, ValueError):
    """A bad input: an array of the wrong shape or dtype, a non-finite value, a time out of
    order, an argument out of range."""

class ImuCoverageError(InputError):
    """The IMU samples pushed so far do not reach the frame's time: push the samples up to
    it, then the frame again (the odometry is left as it was)."""

class NotCalibratedError(Error, RuntimeError):
    """The odometry has no source-domain proxy yet: call ``calibrate_source`` (or
    ``load_dictionary``) before pushing frames."""

class FileError(Error, OSError):
    """A file could not be read or written, or is not what it should be. ``errno`` and
    ``filename`` are set when the operating system gave them."""

class Model:
    """UL-VIO weights: the embedded default ones or a file. Immutable and shareable: every
    :class:`Odometry` and :func:`run` given it builds its own network from it."""

    @staticmethod
    def embedded() -> Model:
        """The default weights compiled into the package (inertial decoder included)."""
    @staticmethod
    def load(path: _Path) -> Model:
        """The weights in ``path`` (``.safetensors`` or PyTorch ``.pth``); :class:`FileError`
        when it cannot be read or is not a UL-VIO checkpoint."""
    @property
    def name(self) -> str:
        """``"embedded"`` or the file's path."""
    @property
    def parameters(self) -> int:
        """Learnt parameters (944,286 with the inertial decoder, 893,976 without)."""
    @property
    def has_inertial_decoder(self) -> bool:
        """Whether the weights hold the inertial decoder the adaptation learns from."""

class Estimate:
    """What one frame pair gave (returned by :meth:`Odometry.push_frame`)."""

    @property
    def time(self) -> float:
        """This frame's time (s)."""
    @property
    def relative(self) -> npt.NDArray[np.float64]:
        """The fused motion from the previous frame, ``(6,)`` ``[rx, ry, rz, tx, ty, tz]``
        (radians, ``R = Rz Ry Rx``; metres; camera frame)."""
    @property
    def inertial(self) -> npt.NDArray[np.float64]:
        """The inertial-only motion, ``(6,)``, same layout."""
    @property
    def label(self) -> npt.NDArray[np.float64]:
        """The pseudo-label of this pair's step, ``(6,)``."""
    @property
    def pose(self) -> npt.NDArray[np.float64]:
        """This frame's pose relative to the first frame's, ``(4, 4)``."""
    @property
    def domain(self) -> int:
        """The matched dictionary row: 0 the source, ``k`` the k-th domain."""
    @property
    def domain_distance(self) -> float:
        """The distance of the pair's domain feature to the matched proxy."""
    @property
    def new_domain(self) -> bool:
        """Whether the matched row was created for this pair (open-set)."""
    @property
    def update(self) -> Literal["frozen", "applied", "skipped"]:
        """What the adaptation did on this pair."""
    @property
    def loss(self) -> float:
        """The adaptation loss of the pair, before the update."""
    @property
    def elapsed_ms(self) -> float:
        """Wall time of the native call, milliseconds."""
    @property
    def ddf(self) -> npt.NDArray[np.float32]:
        """The pair's 32-value domain feature."""

class Odometry:
    """Visual-inertial odometry that adapts online, frame by frame; see the module docs.

    ``model`` defaults to the embedded weights; frames of any size are resized to
    ``height x width``; ``threads`` worker threads (default one per core) of its own; ``lr``
    the adaptation's learning rate (default 1e-3). One odometry serves one thread at a time
    (a call while another thread's runs raises RuntimeError); use one per thread.
    """

    def __init__(
        self,
        model: Optional[Model] = None,
        height: int = 256,
        width: int = 512,
        threads: Optional[int] = None,
        *,
        lr: Optional[float] = None,
    ) -> None: ...
    def calibrate_source(self, frames: _Frames) -> None:
        """Records the clean domain from consecutive clean frames (a list of uint8 images or
        one ``(N, H, W[, 3])`` array; 17 frames are the usual)."""
    def add_domain(self, frames: _Frames) -> int:
        """Adds a known degraded domain from consecutive frames of it; returns its row ``k``."""
    def push_imu(self, t: float, accel: _Floats, gyro: _Floats) -> None:
        """Buffers one IMU sample (m/s^2 with gravity, rad/s; body frame x forward, z up)."""
    def push_imu_many(self, samples: _Floats) -> None:
        """Buffers an ``(N, 7)`` array of ``t, ax, ay, az, wx, wy, wz`` rows."""
    def push_frame(self, image: _Image, t: float) -> Optional[Estimate]:
        """Feeds one uint8 ``(H, W, 3)`` or ``(H, W)`` frame taken at ``t`` (s): read in
        place when C-contiguous, else copied once. ``None`` for the first frame."""
    def reset(self) -> None:
        """Forgets the stream, keeping the dictionary: the next frame starts at the identity."""
    def save_dictionary(self, path: _Path) -> None:
        """Saves the dictionary rows, proxies and distance maps (safetensors, atomically)."""
    def load_dictionary(self, path: _Path) -> None:
        """Replaces the dictionary by a saved one (:class:`FileError` if it is not one)."""
    @property
    def pose(self) -> npt.NDArray[np.float64]:
        """The latest frame's pose relative to the first, ``(4, 4)``."""
    @property
    def frames(self) -> int:
        """Frames accepted since the start or the last reset."""
    @property
    def domains(self) -> int:
        """Dictionary rows (1 + known or created domains)."""
    @property
    def threads(self) -> int:
        """Worker threads of this odometry's pool."""
    @property
    def height(self) -> int:
        """The network's input height."""
    @property
    def width(self) -> int:
        """The network's input width."""

class ImuEvent:
    """One IMU sample of a :class:`Source`."""

    @property
    def t(self) -> float:
        """The sample's time (s)."""
    @property
    def kind(self) -> Literal["imu"]:
        """``"imu"``."""
    @property
    def accel(self) -> npt.NDArray[np.float64]:
        """Specific force with gravity, ``(3,)``, m/s^2."""
    @property
    def gyro(self) -> npt.NDArray[np.float64]:
        """Angular rate, ``(3,)``, rad/s."""

class FrameEvent:
    """One camera frame of a :class:`Source`."""

    @property
    def t(self) -> float:
        """The frame's time (s)."""
    @property
    def index(self) -> int:
        """The frame's index in the sequence."""
    @property
    def kind(self) -> Literal["frame"]:
        """``"frame"``."""
    @property
    def image(self) -> _Image:
        """The pixels, uint8 ``(H, W, 3)`` or ``(H, W)``."""

class EventIter(Iterator[Union[ImuEvent, FrameEvent]]):
    """The iterator of a :class:`Source`'s events."""

    def __iter__(self) -> EventIter: ...
    def __next__(self) -> Union[ImuEvent, FrameEvent]: ...

class Source:
    """A sequence of camera frames and IMU samples (:func:`open`). Iterating yields
    :class:`ImuEvent` and :class:`FrameEvent` in time order; ``len()`` is the frame count."""

    def __len__(self) -> int: ...
    def __iter__(self) -> EventIter: ...
    def events(self, start: int = 0, end: Optional[int] = None) -> EventIter:
        """The events of frames ``start`` to ``end`` (not included)."""
    def frame(self, i: int) -> _Image:
        """Frame ``i`` as read or rendered."""
    @property
    def name(self) -> str:
        """The sequence's name."""
    @property
    def kind(self) -> Literal["kitti", "folder", "euroc", "rendered"]:
        """The layout it was read as."""
    @property
    def path(self) -> pathlib.Path:
        """The path it was opened from."""
    @property
    def times(self) -> npt.NDArray[np.float64]:
        """Frame times (s), ``(N,)``."""
    @property
    def poses(self) -> npt.NDArray[np.float64]:
        """Ground-truth camera poses, ``(N, 4, 4)``."""
    @property
    def imu(self) -> Optional[npt.NDArray[np.float64]]:
        """IMU samples ``(M, 7)``: ``t, ax, ay, az, wx, wy, wz``; ``None`` without an IMU."""
    @property
    def calib(self) -> Optional[dict[str, npt.NDArray[np.float64]]]:
        """KITTI-style calibration (``P0``..``P3`` as (3, 4), ``Tr`` as (4, 4)), if any."""

def open(
    path: _Path,
    calib: Optional[_Path] = None,
    *,
    seq: Optional[str] = None,
    world: Optional[Literal["street", "drone"]] = None,
) -> Source:
    """Opens a KITTI root or sequence, a folder-format sequence or an EuRoC sequence (with
    the data set's loader; :func:`run` replays EuRoC folders and ROS bags as recordings, as
    ``ulvio run`` does; ``open`` does not read bags yet); ``world="street"`` renders a street
    along a KITTI sequence's real poses instead."""

def run(
    path: _Path,
    *,
    seq: Optional[str] = None,
    calib: Optional[_Path] = None,
    world: Optional[Literal["street", "drone"]] = None,
    model: Optional[Model] = None,
    height: int = 256,
    width: int = 512,
    frames: Union[tuple[int, Optional[int]], slice, None] = None,
    schedule: str = "clean",
    seed: int = 0,
    threads: Optional[int] = None,
    odometry: Optional[Odometry] = None,
    image_topic: Optional[str] = None,
    imu_topic: Optional[str] = None,
) -> npt.NDArray[np.float64]:
    """Runs a sequence or a recording (a ROS bag, an EuRoC folder; ``calib`` Kalibr's
    camchain) through the network and returns the trajectory ``(N, 4, 4)``: what ``ulvio run``
    computes, or, with ``odometry``, the stream of a sequence through it (adapting). A
    recording's replay warnings (``ulvio run``'s) are issued as ``UserWarning``."""

def eval(
    gt: _Poses,
    est: _Poses,
    align: Literal["none", "se3", "sim3"] = "se3",
    format: Optional[Literal["kitti", "tum"]] = None,
) -> dict[str, Optional[float]]:
    """``ulvio eval --json``'s errors: ``t_rel``, ``r_rel``, ``t_rmse``, ``r_rmse``, ``ate``."""

def corrupt(
    image: _Image,
    kind: str,
    severity: int,
    seed: int = 0,
    *,
    frame: int = 0,
    fixed: bool = False,
) -> _Image:
    """The image corrupted (one of :data:`CORRUPTIONS`, severity 1 to 5), a new array."""

def synth(
    out: _Path,
    *,
    drive: str = "procedural:0",
    world: Literal["street", "drone"] = "street",
    frames: Optional[int] = None,
    height: Optional[int] = None,
    width: Optional[int] = None,
    seed: int = 0,
    kitti_root: Optional[_Path] = None,
    seq: Optional[str] = None,
) -> pathlib.Path:
    """Renders a synthetic drive into a KITTI-layout folder under ``out``; returns ``out``."""
