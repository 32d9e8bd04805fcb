"""The object-pose camera as a controller sees it: 10 Hz, delayed, noisy.

On the real TriFingerPro the cuboid pose comes from three cameras and an object tracker. A
controller receives it as ``TriCameraObjectObservation.object_pose`` (and a
``filtered_object_pose``), about 10 times a second and roughly 90 ms after the images were taken.
:class:`DelayedPoseCamera` reproduces that on simulation time, with no pybullet dependency:

* A frame is *captured* at every time index ``t`` that is a multiple of ``period_steps``
  (``round(1 / (rate_hz * time_step_s))``; 100 steps at 10 Hz and 1 kHz). It holds the true pose
  at that instant plus optional Gaussian noise.
* The frame becomes *visible* at ``t + delay_steps`` (``round(delay_s / time_step_s)``, 90 by
  default). Until then the previous visible frame is returned. Several frames may be in flight
  when ``delay_s`` exceeds the frame period.
* The frame captured at ``t = 0`` is visible at once: the object was at rest before the episode
  began, so a frame taken ``delay_s`` earlier would show the same pose.
* ``timestamp`` is the capture time [s] (``t * time_step_s``), as on the real robot, so
  ``t_now - timestamp`` is the age of the information.

Noise: position noise is drawn per axis from N(0, position_noise_m^2); orientation noise is a
rotation about a uniformly random axis by an angle drawn from N(0, orientation_noise_rad^2),
applied in the world frame (``q_seen = q_noise * q_true``). Draws come from a seeded
:class:`numpy.random.Generator`, so runs are reproducible.

Tracker faults beyond Gaussian noise (all off by default; ``bt-manip run --camera-faults``):

* **Outliers** (``outlier_rate``): that fraction of frames is off by a translation of uniformly
  random direction and a length uniform in ``[0, outlier_max_position_m]``, and by a rotation
  about a uniformly random axis with an angle uniform in ``[0, outlier_max_orientation_rad]``
  (world frame, on top of the Gaussian noise).
* **Symmetry flips** (``flip_rate``): that fraction of frames comes turned by 180 degrees about
  one of the cuboid's short axes (object x or z, chosen at random): the tracker cannot tell the
  cuboid's two ends apart. Flips are intermittent, frame by frame; a persistent flip could not
  be seen from the camera at all.
* **Dropouts** (``dropout_max_gap_s``): gaps in which no new frame arrives; the controller keeps
  seeing the last frame (its old timestamp), as with a tracker that stalls. The gaps' lengths
  are uniform in ``(0, dropout_max_gap_s]``, the time from the end of one gap to the start of
  the next exponential with mean ``dropout_period_s``. Frames captured inside a gap are lost.

The frame of time index 0 (:meth:`DelayedPoseCamera.reset`) gets the Gaussian noise but none of
these faults: the tracker has seen the resting cuboid before the episode starts.

The fault draws come from a generator of their own (``default_rng([seed, FAULT_STREAM])``), the
same number per frame whether or not a fault is on, and the gap schedule from a third
(``default_rng([seed, DROPOUT_STREAM])``): turning a fault on changes neither the Gaussian
noise nor another fault.

``filtered_object_pose`` is the same frame as ``object_pose`` (as in trifinger_simulation's own
platform); bt_manip's filtering lives in :mod:`bt_manip.control.estimation`.

Quaternions are xyzw, world frame; positions in metres, world frame.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.spatial.transform import Rotation

from bt_manip.control.estimation import ObjectPose
from bt_manip.validators import finite_number, non_negative_number, positive_number

FAULT_STREAM = 1
"""Second seed word of the per-frame fault generator (outliers, flips)."""
DROPOUT_STREAM = 2
"""Second seed word of the dropout-gap generator."""

_SHORT_AXIS_HALF_TURNS = (
    Rotation.from_quat([1.0, 0.0, 0.0, 0.0]),
    Rotation.from_quat([0.0, 0.0, 1.0, 0.0]),
)
"""Half turns about the cuboid's short axes (object x and z; the long axis is object y)."""


@dataclass(frozen=True)
class CameraModel:
    """Timing and noise of the object-pose camera.

    Attributes:
        rate_hz: Frame rate [Hz]; frames are captured every ``1 / rate_hz`` of simulation time.
        delay_s: Latency between capture and visibility to the controller [s].
        position_noise_m: Standard deviation of the Gaussian position noise, per world axis [m].
        orientation_noise_rad: Standard deviation of the angle of a random-axis rotation noise
            [rad].
        quaternion_sign_flips: If true, each frame's quaternion is negated with probability 1/2
            (same rotation, other sign), as a tracker may report it; for testing estimators.
        outlier_rate: Fraction of frames that are outliers, in [0, 1].
        outlier_max_position_m: Largest position error of an outlier [m].
        outlier_max_orientation_rad: Largest orientation error of an outlier [rad].
        flip_rate: Fraction of frames turned 180 degrees about a short axis, in [0, 1].
        dropout_max_gap_s: Longest gap without frames [s]; 0 disables dropouts.
        dropout_period_s: Mean time between the end of a gap and the start of the next [s].
    """

    rate_hz: float = 10.0
    delay_s: float = 0.09
    position_noise_m: float = 0.0
    orientation_noise_rad: float = 0.0
    quaternion_sign_flips: bool = False
    outlier_rate: float = 0.0
    outlier_max_position_m: float = 0.03
    outlier_max_orientation_rad: float = float(np.radians(30.0))
    flip_rate: float = 0.0
    dropout_max_gap_s: float = 0.0
    dropout_period_s: float = 10.0

    def __post_init__(self) -> None:
        positive_number(self.rate_hz, "CameraModel.rate_hz")
        for name in (
            "delay_s",
            "position_noise_m",
            "orientation_noise_rad",
            "outlier_max_position_m",
            "outlier_max_orientation_rad",
            "dropout_max_gap_s",
        ):
            non_negative_number(getattr(self, name), f"CameraModel.{name}")
        for name in ("outlier_rate", "flip_rate"):
            finite_number(getattr(self, name), f"CameraModel.{name}", low=0.0, high=1.0)
        positive_number(self.dropout_period_s, "CameraModel.dropout_period_s")


def _read_only(values: ArrayLike) -> NDArray[np.float64]:
    array = np.array(values, dtype=float)
    array.setflags(write=False)
    return array


@dataclass(frozen=True, eq=False)
class CameraImage:
    """Stand-in for ``trifinger_cameras.CameraObservation``: no image is rendered."""

    image: None
    timestamp: float


@dataclass(frozen=True, eq=False)
class CameraObservation:
    """What ``get_camera_observation(t)`` returns (cf. ``TriCameraObjectObservation``).

    Attributes:
        object_pose: The (noisy, delayed) tracked pose.
        filtered_object_pose: Identical to ``object_pose`` in this simulation.
        timestamp: Capture time [s]; equal to ``object_pose.timestamp``.
        cameras: Three :class:`CameraImage` entries (camera60, camera180, camera300) with
            ``image = None`` and the capture timestamp, so code reading
            ``observation.cameras[i].timestamp`` as on the real robot works.
    """

    object_pose: ObjectPose
    filtered_object_pose: ObjectPose
    timestamp: float
    cameras: tuple[CameraImage, CameraImage, CameraImage]


def _steps(duration_s: float, time_step_s: float, name: str) -> int:
    steps = round(duration_s / time_step_s)
    if abs(steps * time_step_s - duration_s) > 1e-9 + 1e-6 * duration_s:
        raise ValueError(
            f"{name} = {duration_s} s is not a whole number of {time_step_s} s time steps"
        )
    return steps


class DelayedPoseCamera:
    """Schedules, perturbs and delays object-pose frames on a discrete time index.

    Usage per control step ``t`` (non-decreasing): if :meth:`is_capture_step` ``(t)``, call
    :meth:`capture` with the true pose at ``t``; read the controller's view with
    :meth:`observation_at` ``(t)``.
    """

    def __init__(self, model: CameraModel, time_step_s: float, seed: int = 0) -> None:
        """
        Args:
            model: Timing and noise parameters.
            time_step_s: Duration of one time index [s].
            seed: Seed of the noise generator.
        """
        if not isinstance(model, CameraModel):
            raise TypeError(f"model must be a CameraModel, got {type(model).__name__}")
        positive_number(time_step_s, "time_step_s")
        self.model = model
        self.time_step_s = float(time_step_s)
        self.period_steps = _steps(1.0 / model.rate_hz, time_step_s, "1 / CameraModel.rate_hz")
        if self.period_steps < 1:
            raise ValueError(
                f"CameraModel.rate_hz = {model.rate_hz} exceeds the simulation rate "
                f"{1.0 / time_step_s} Hz"
            )
        self.delay_steps = _steps(model.delay_s, time_step_s, "CameraModel.delay_s")
        self._rng = np.random.default_rng(seed)
        self._fault_rng = np.random.default_rng([int(seed), FAULT_STREAM])
        self._gap_rng = np.random.default_rng([int(seed), DROPOUT_STREAM])
        self._gap: tuple[float, float] = self._next_gap(0.0)
        #: Frames captured so far (after reset) and how many of them were outliers, flipped or
        #: lost in a dropout gap; ``gaps`` lists the (start, end) [s] of the gaps begun so far.
        self.captured_frames = 0
        self.outlier_frames = 0
        self.flipped_frames = 0
        self.dropped_frames = 0
        self.gaps: list[tuple[float, float]] = []
        self._pending: deque[tuple[int, CameraObservation]] = deque()
        self._visible: CameraObservation | None = None

    def reset(self, position: ArrayLike, orientation: ArrayLike) -> None:
        """Drop all frames and make the frame of time index 0 (this pose) visible at once."""
        self._pending.clear()
        self._visible = self._make_frame(0, position, orientation)

    def is_capture_step(self, t: int) -> bool:
        """Whether a frame is captured at time index ``t`` (``t = 0`` is taken by reset)."""
        return t > 0 and t % self.period_steps == 0

    def capture(self, t: int, position: ArrayLike, orientation: ArrayLike) -> None:
        """Capture the true pose at time index ``t``; it becomes visible at ``t + delay_steps``.

        Args:
            t: Time index of the capture.
            position: (3,) true cuboid position, world frame [m].
            orientation: (4,) true orientation, xyzw.
        """
        frame = self._make_frame(t, position, orientation, faults=True)
        if self._in_gap(t * self.time_step_s):
            self.dropped_frames += 1
            return
        ready_t = t + self.delay_steps
        if self.delay_steps == 0:
            self._visible = frame
        else:
            self._pending.append((ready_t, frame))

    def observation_at(self, t: int) -> CameraObservation:
        """Return the newest frame visible at time index ``t`` (``t`` must not decrease)."""
        if self._visible is None:
            raise RuntimeError("DelayedPoseCamera.reset() must be called before observation_at()")
        while self._pending and self._pending[0][0] <= t:
            self._visible = self._pending.popleft()[1]
        return self._visible

    def peek_observation_at(self, t: int) -> CameraObservation:
        """Like :meth:`observation_at` but without consuming pending frames."""
        if self._visible is None:
            raise RuntimeError("DelayedPoseCamera.reset() must be called before observation_at()")
        visible = self._visible
        for ready_t, frame in self._pending:
            if ready_t > t:
                break
            visible = frame
        return visible

    def _next_gap(self, after_s: float) -> tuple[float, float]:
        """The next dropout gap (start, end) [s] after ``after_s`` (drawn even when disabled)."""
        wait_s, length = self._gap_rng.random(2)
        start = after_s - self.model.dropout_period_s * float(np.log1p(-wait_s))
        return start, start + self.model.dropout_max_gap_s * float(1.0 - length)

    def _in_gap(self, time_s: float) -> bool:
        """Whether a frame captured at ``time_s`` [s] falls in a dropout gap (times increase)."""
        if self.model.dropout_max_gap_s <= 0.0:
            return False
        while time_s >= self._gap[1]:
            self._gap = self._next_gap(self._gap[1])
        if time_s < self._gap[0]:
            return False
        if not self.gaps or self.gaps[-1] != self._gap:
            self.gaps.append(self._gap)
        return True

    def _make_frame(
        self, t: int, position: ArrayLike, orientation: ArrayLike, faults: bool = False
    ) -> CameraObservation:
        model = self.model
        seen_position = np.array(position, dtype=float)
        seen_orientation = np.array(orientation, dtype=float)
        if model.position_noise_m > 0.0:
            seen_position = seen_position + self._rng.normal(0.0, model.position_noise_m, 3)
        if model.orientation_noise_rad > 0.0:
            axis = self._rng.normal(size=3)
            axis /= np.linalg.norm(axis)
            angle = self._rng.normal(0.0, model.orientation_noise_rad)
            noise = Rotation.from_rotvec(axis * angle)
            seen_orientation = (noise * Rotation.from_quat(seen_orientation)).as_quat()
        if faults:
            seen_position, seen_orientation = self._apply_faults(seen_position, seen_orientation)
        seen_orientation = seen_orientation / np.linalg.norm(seen_orientation)
        if model.quaternion_sign_flips and self._rng.random() < 0.5:
            seen_orientation = -seen_orientation
        timestamp = t * self.time_step_s
        pose = ObjectPose(
            position=_read_only(seen_position),
            orientation=_read_only(seen_orientation),
            confidence=1.0,
            timestamp=timestamp,
        )
        image = CameraImage(image=None, timestamp=timestamp)
        return CameraObservation(
            object_pose=pose,
            filtered_object_pose=pose,
            timestamp=timestamp,
            cameras=(image, image, image),
        )

    def _apply_faults(
        self, position: NDArray[np.float64], orientation: NDArray[np.float64]
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Outlier and flip of one captured frame (same draws whether or not they are on)."""
        model = self.model
        rng = self._fault_rng
        u_outlier, u_length, u_angle, u_flip, u_axis = rng.random(5)
        direction, axis = rng.normal(size=(2, 3))
        self.captured_frames += 1
        if u_outlier < model.outlier_rate:
            self.outlier_frames += 1
            position = position + direction / np.linalg.norm(direction) * (
                u_length * model.outlier_max_position_m
            )
            turn = Rotation.from_rotvec(
                axis / np.linalg.norm(axis) * (u_angle * model.outlier_max_orientation_rad)
            )
            orientation = (turn * Rotation.from_quat(orientation)).as_quat()
        if u_flip < model.flip_rate:
            self.flipped_frames += 1
            half_turn = _SHORT_AXIS_HALF_TURNS[int(u_axis < 0.5)]
            orientation = (Rotation.from_quat(orientation) * half_turn).as_quat()
        return position, orientation
