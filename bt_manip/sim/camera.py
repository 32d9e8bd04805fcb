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
from bt_manip.validators import non_negative_number, positive_number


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
    """

    rate_hz: float = 10.0
    delay_s: float = 0.09
    position_noise_m: float = 0.0
    orientation_noise_rad: float = 0.0
    quaternion_sign_flips: bool = False

    def __post_init__(self) -> None:
        positive_number(self.rate_hz, "CameraModel.rate_hz")
        non_negative_number(self.delay_s, "CameraModel.delay_s")
        non_negative_number(self.position_noise_m, "CameraModel.position_noise_m")
        non_negative_number(self.orientation_noise_rad, "CameraModel.orientation_noise_rad")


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
        frame = self._make_frame(t, position, orientation)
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

    def _make_frame(self, t: int, position: ArrayLike, orientation: ArrayLike) -> CameraObservation:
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
