"""Object-pose estimation from the delayed, 10 Hz, noisy camera pose.

Primitives must never read the true pose; they read an :class:`ObjectPoseEstimator`. It fuses only
new camera frames (by their capture timestamp) with two alpha-beta filters:

* **Position** (world frame, metres): predict ``x + v dt``, innovation ``r = z - x_pred``, then
  ``x = x_pred + alpha r`` and ``v += beta r / dt``, where ``dt`` is the time between the frames'
  capture timestamps (0.1 s at 10 Hz, longer if frames are missed).
* **Orientation** on SO(3): predict ``R_pred = exp(w dt) R``; the innovation is the world-frame
  rotation vector ``r = log(Z R_pred^-1)`` (so quaternion signs never matter); then
  ``R = exp(alpha r) R_pred`` and ``w += beta r / dt``.

Motion prior: while a grasp carries the object, ``update(..., motion=...)`` takes the commanded
object pose as a function of time. The prediction then adds the commanded motion between the
two frames' capture times (translation, and the rotation applied in the world frame), and the
velocity terms estimate only what the command does not explain. Without it a carry at 0.3 m/s
moves the cuboid 30 mm between 10 Hz frames: more than the gate, so frames were gated out and
the estimate froze behind the cuboid, long enough for a false drop detection (measured in
docs/platform.md, "Object-pose estimation").

Outliers: a frame whose innovation exceeds the gate (``position_gate_m`` or
``orientation_gate_rad``) is not fused. If ``reacquire_frames`` consecutive gated frames agree
with each other (within the gate), the object really moved (pushed, dropped) and the filter
re-initialises on the newest one. A gap longer than ``reset_after_gap_s`` also re-initialises.

Optional cuboid symmetry: the cuboid looks the same after a half turn about any object axis. With
``use_cuboid_symmetry`` each measurement is replaced by the symmetric variant closest to the
prediction, removing 180-degree tracker flips; note that two of the three half turns reverse the
long axis, whose sign level 4 scores, so the sign is then taken from continuity. Off by default.

Latency: the estimate describes the object at the newest frame's *capture* time, which is already
``delay_s`` (0.09 s) old when it arrives; ``age_s`` reports that age. The filter itself adds lag
on top (the step response with the default constants is measured in
``tests/control/test_estimation.py`` and listed in ``docs/platform.md``), and a constant velocity
is tracked without steady-state lag thanks to the ``beta`` terms.
:meth:`ObjectPoseEstimator.predict` extrapolates to a later time with the velocity estimates.

Quaternions are xyzw, object to world.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.spatial.transform import Rotation
from trifinger_simulation.tasks import move_cuboid

from bt_manip.validators import finite_number, finite_vector, positive_int, positive_number


@dataclass(frozen=True, eq=False)
class ObjectPose:
    """One object-pose measurement of the tracker (cf. ``trifinger_object_tracking.ObjectPose``):
    what a platform's camera observation carries and what the estimator takes and gives.

    Attributes:
        position: (3,) cuboid centre, world frame [m].
        orientation: (4,) unit quaternion xyzw, object-to-world.
        confidence: Tracker confidence in [0, 1]; always 1.0 in simulation.
        timestamp: Capture time of the underlying images [s] (simulation time).
    """

    position: NDArray[np.float64]
    orientation: NDArray[np.float64]
    confidence: float = 1.0
    timestamp: float = 0.0


@dataclass(frozen=True, eq=False)
class EstimateSnapshot:
    """The estimator's outputs at one moment, as one whole value.

    In real-time mode the control loop owns the estimator and publishes one of these per fused
    frame; a tree tick reads a snapshot (never the live estimator), so it always sees position,
    orientation and timestamp of the same frame. It answers what the primitives ask of an
    estimator: ``has_estimate``, ``position``, ``orientation``, ``pose``, ``timestamp`` and
    ``age_s``.

    Attributes:
        has_estimate: whether a frame has been fused; the other fields are only meaningful then.
        position: (3,) filtered cuboid centre at ``timestamp``, world frame [m].
        orientation: (4,) filtered orientation, xyzw.
        timestamp: capture time of the newest fused frame [s].
        t_now: the time the snapshot stands for [s] (``age_s = t_now - timestamp``).
    """

    has_estimate: bool
    position: NDArray[np.float64]
    orientation: NDArray[np.float64]
    timestamp: float
    t_now: float

    @property
    def pose(self) -> move_cuboid.Pose:
        """The filtered pose (position, orientation) at ``timestamp``."""
        return move_cuboid.Pose(position=self.position.copy(), orientation=self.orientation.copy())

    @property
    def age_s(self) -> float:
        """How old the estimate's information is at ``t_now`` [s]."""
        return self.t_now - self.timestamp

    def at(self, t_now: float) -> EstimateSnapshot:
        """The same estimate seen at time ``t_now`` [s] (a later tick: only the age grows)."""
        return EstimateSnapshot(
            self.has_estimate, self.position, self.orientation, self.timestamp, float(t_now)
        )


NO_ESTIMATE = EstimateSnapshot(False, np.full(3, np.nan), np.full(4, np.nan), -math.inf, 0.0)
"""The snapshot before the first fused frame."""


#: ``t [s] -> (position (3,) [m], orientation xyzw)``: a pose something moves the object along.
MotionPrior = Callable[[float], tuple[ArrayLike, ArrayLike]]

_HALF_TURNS = Rotation.from_quat(
    [[0.0, 0.0, 0.0, 1.0], [1.0, 0.0, 0.0, 0.0], [0.0, 1.0, 0.0, 0.0], [0.0, 0.0, 1.0, 0.0]]
)
"""Identity and the half turns about object x, y, z: the cuboid's symmetry group."""


@dataclass(frozen=True)
class EstimatorConfig:
    """Constants of :class:`ObjectPoseEstimator` (per camera frame, not per control step).

    Attributes:
        position_alpha: Position gain in (0, 1]; 1 passes measurements through.
        position_beta: Linear-velocity gain, >= 0 (0 disables velocity estimation).
        orientation_alpha: Orientation gain in (0, 1].
        orientation_beta: Angular-velocity gain, >= 0.
        position_gate_m: Largest position innovation fused [m].
        orientation_gate_rad: Largest orientation innovation fused [rad].
        reacquire_frames: Consecutive, mutually consistent gated frames after which the filter
            re-initialises on the measurement.
        reset_after_gap_s: A gap between frames longer than this re-initialises the filter [s].
        use_cuboid_symmetry: Resolve 180-degree flips by continuity (see the module docstring).
        max_extrapolation_s: :meth:`ObjectPoseEstimator.predict` extrapolates at most this far
            beyond the newest frame [s].
    """

    position_alpha: float = 0.4
    position_beta: float = 0.05
    orientation_alpha: float = 0.3
    orientation_beta: float = 0.03
    position_gate_m: float = 0.02
    orientation_gate_rad: float = math.radians(35.0)
    reacquire_frames: int = 3
    reset_after_gap_s: float = 1.0
    use_cuboid_symmetry: bool = False
    max_extrapolation_s: float = 0.3

    def __post_init__(self) -> None:
        for name in ("position", "orientation"):
            alpha = getattr(self, f"{name}_alpha")
            beta = getattr(self, f"{name}_beta")
            alpha = finite_number(
                alpha, f"EstimatorConfig.{name}_alpha", low=0.0, high=1.0, low_open=True
            )
            # alpha-beta stability region: 0 <= beta < 4 - 2 alpha
            beta = finite_number(beta, f"EstimatorConfig.{name}_beta", low=0.0)
            if beta >= 4.0 - 2.0 * alpha:
                raise ValueError(
                    f"EstimatorConfig.{name}_beta must be in [0, 4 - 2 alpha) = "
                    f"[0, {4.0 - 2.0 * alpha:g}), got {beta!r}"
                )
        for name in (
            "position_gate_m",
            "orientation_gate_rad",
            "reset_after_gap_s",
            "max_extrapolation_s",
        ):
            positive_number(getattr(self, name), f"EstimatorConfig.{name}")
        positive_int(self.reacquire_frames, "EstimatorConfig.reacquire_frames")


def _timestamp_of(measurement: object) -> float:
    """Capture timestamp [s] of a camera observation or an object pose."""
    timestamp = getattr(measurement, "timestamp", None)
    if timestamp is None:
        timestamp = getattr(getattr(measurement, "object_pose", None), "timestamp", None)
    if timestamp is None:
        raise TypeError(
            "camera_observation must have a timestamp [s] (a CameraObservation or an ObjectPose)"
        )
    return float(timestamp)


def _pose_of(measurement: object) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Validated position (3,) and orientation (4,) of a camera observation or object pose."""
    pose = getattr(measurement, "object_pose", measurement)
    position = finite_vector(pose.position, 3, "camera_observation pose position")
    orientation = finite_vector(pose.orientation, 4, "camera_observation pose orientation")
    if np.linalg.norm(orientation) < 1e-6:
        raise ValueError("camera_observation orientation must be a non-zero quaternion xyzw")
    return position, orientation


class ObjectPoseEstimator:
    """Filtered cuboid pose from camera frames; see the module docstring for the filter.

    Call :meth:`update` as often as you like (e.g. every control step); it fuses a frame only
    when its timestamp is newer than the last one seen.
    """

    def __init__(self, config: EstimatorConfig | None = None) -> None:
        if config is None:
            config = EstimatorConfig()
        if not isinstance(config, EstimatorConfig):
            raise TypeError(f"config must be an EstimatorConfig, got {type(config).__name__}")
        self.config = config
        self.reset()

    def reset(self) -> None:
        """Forget everything; the next frame initialises the estimate."""
        self._position: NDArray[np.float64] | None = None
        self._rotation: Rotation | None = None
        self._orientation = np.array([0.0, 0.0, 0.0, 1.0])
        self._velocity = np.zeros(3)
        self._angular_velocity = np.zeros(3)
        self._timestamp = -math.inf  # newest fused frame
        self._seen_timestamp = -math.inf  # newest frame looked at, fused or gated out
        self._t_now = -math.inf
        self._rejected_position: NDArray[np.float64] | None = None
        self._rejected_rotation: Rotation | None = None
        self._rejected_streak = 0
        #: Frames fused / gated out / re-initialisations since the last reset.
        self.fused_frames = 0
        self.rejected_frames = 0
        self.reinitialisations = 0

    # ------------------------------------------------------------------ inputs

    def update(
        self,
        camera_observation: object,
        t_now_s: float,
        motion: MotionPrior | None = None,
    ) -> bool:
        """Fuse ``camera_observation`` if it is a new frame.

        Args:
            camera_observation: A :class:`bt_manip.sim.camera.CameraObservation` (its
                ``object_pose`` is used; ``filtered_object_pose`` is ignored) or anything with
                ``position``, ``orientation`` and ``timestamp`` [s].
            t_now_s: Current simulation time [s], for :attr:`age_s`.
            motion: the pose the object is being moved along, if something moves it (a grasp:
                :meth:`bt_manip.manipulation.held_object.HeldObjectCommand.commanded_pose`), as a
                function
                of simulation time returning ``(position (3,) [m], orientation xyzw)``, world
                frame. The prediction from the last fused frame then adds the change of this
                pose between the two frames' capture times (see the module docstring).

        Returns:
            True if the frame was new and fused (or re-initialised the filter), False if it was
            old or gated out as an outlier.
        """
        timestamp = _timestamp_of(camera_observation)
        if timestamp > t_now_s + 1e-9:
            raise ValueError(
                f"camera_observation timestamp {timestamp} s lies after t_now_s {t_now_s} s"
            )
        self._t_now = max(self._t_now, float(t_now_s))
        if timestamp <= self._seen_timestamp:
            return False  # the cheap path taken at every control step between frames
        position, orientation = _pose_of(camera_observation)
        self._seen_timestamp = timestamp
        measured = Rotation.from_quat(orientation)
        if self._position is None or timestamp - self._timestamp > self.config.reset_after_gap_s:
            self._initialise(position, measured, timestamp)
            return True
        return self._fuse(position, measured, timestamp, motion)

    # ------------------------------------------------------------------ outputs

    @property
    def has_estimate(self) -> bool:
        """Whether at least one frame has been fused."""
        return self._position is not None

    @property
    def position(self) -> NDArray[np.float64]:
        """(3,) filtered cuboid position at the newest frame's capture time, world frame [m]."""
        self._require_estimate()
        return self._position.copy()

    @property
    def orientation(self) -> NDArray[np.float64]:
        """(4,) filtered orientation, xyzw, sign kept continuous between updates."""
        self._require_estimate()
        return self._orientation.copy()

    @property
    def pose(self) -> move_cuboid.Pose:
        """Filtered pose (position, orientation) at the newest frame's capture time."""
        return move_cuboid.Pose(position=self.position, orientation=self.orientation)

    @property
    def velocity(self) -> NDArray[np.float64]:
        """(3,) linear velocity estimate, world frame [m/s]."""
        self._require_estimate()
        return self._velocity.copy()

    @property
    def angular_velocity(self) -> NDArray[np.float64]:
        """(3,) angular velocity estimate, world frame [rad/s]."""
        self._require_estimate()
        return self._angular_velocity.copy()

    @property
    def timestamp(self) -> float:
        """Capture time of the newest fused frame [s]."""
        self._require_estimate()
        return self._timestamp

    @property
    def age_s(self) -> float:
        """How old the estimate's information is at the last ``t_now_s`` [s] (>= camera delay)."""
        self._require_estimate()
        return self._t_now - self._timestamp

    def snapshot(self) -> EstimateSnapshot:
        """The outputs now, as one whole value (:class:`EstimateSnapshot`, copies)."""
        if self._position is None:
            return NO_ESTIMATE.at(self._t_now)
        return EstimateSnapshot(
            True, self._position.copy(), self._orientation.copy(), self._timestamp, self._t_now
        )

    def predict(self, t_s: float) -> move_cuboid.Pose:
        """Pose extrapolated to time ``t_s`` with the velocity estimates.

        The horizon ``t_s - timestamp`` is clipped to ``[0, max_extrapolation_s]``.
        """
        self._require_estimate()
        horizon = min(max(float(t_s) - self._timestamp, 0.0), self.config.max_extrapolation_s)
        position = self._position + self._velocity * horizon
        rotation = Rotation.from_rotvec(self._angular_velocity * horizon) * self._rotation
        return move_cuboid.Pose(position=position, orientation=self._continuous_quat(rotation))

    # ------------------------------------------------------------------ internals

    def _require_estimate(self) -> None:
        if self._position is None:
            raise RuntimeError("ObjectPoseEstimator has no estimate yet: call update() first")

    def _continuous_quat(self, rotation: Rotation) -> NDArray[np.float64]:
        quaternion = rotation.as_quat()
        if float(np.dot(quaternion, self._orientation)) < 0.0:
            quaternion = -quaternion
        return quaternion

    def _initialise(self, position: NDArray[np.float64], rotation: Rotation, stamp: float) -> None:
        if self._position is not None:
            self.reinitialisations += 1
        if self._rotation is not None and self.config.use_cuboid_symmetry:
            rotation = self._closest_symmetric(rotation, self._rotation)
        self._position = position.copy()
        self._rotation = rotation
        self._orientation = self._continuous_quat(rotation)
        self._velocity = np.zeros(3)
        self._angular_velocity = np.zeros(3)
        self._timestamp = stamp
        self._rejected_streak = 0
        self.fused_frames += 1

    @staticmethod
    def _closest_symmetric(measured: Rotation, reference: Rotation) -> Rotation:
        candidates = measured * _HALF_TURNS
        angles = (candidates * reference.inv()).magnitude()
        return candidates[int(np.argmin(angles))]

    def _fuse(
        self,
        position: NDArray[np.float64],
        measured: Rotation,
        stamp: float,
        motion: MotionPrior | None = None,
    ) -> bool:
        config = self.config
        dt = stamp - self._timestamp
        predicted_position = self._position + self._velocity * dt
        predicted_rotation = Rotation.from_rotvec(self._angular_velocity * dt) * self._rotation
        if motion is not None:
            # Commanded motion between the two capture times: its translation, and its rotation
            # applied in the world frame (a rigidly held object turns with the grasp).
            before_position, before_orientation = motion(self._timestamp)
            after_position, after_orientation = motion(stamp)
            predicted_position = predicted_position + (
                np.asarray(after_position, dtype=float) - np.asarray(before_position, dtype=float)
            )
            turn = (
                Rotation.from_quat(after_orientation) * Rotation.from_quat(before_orientation).inv()
            )
            predicted_rotation = turn * predicted_rotation
        if config.use_cuboid_symmetry:
            measured = self._closest_symmetric(measured, predicted_rotation)
        position_innovation = position - predicted_position
        rotation_innovation = (measured * predicted_rotation.inv()).as_rotvec()
        if (
            np.linalg.norm(position_innovation) > config.position_gate_m
            or np.linalg.norm(rotation_innovation) > config.orientation_gate_rad
        ):
            return self._reject(position, measured, stamp)
        self._rejected_streak = 0
        self._position = predicted_position + config.position_alpha * position_innovation
        self._velocity = self._velocity + config.position_beta * position_innovation / dt
        self._rotation = (
            Rotation.from_rotvec(config.orientation_alpha * rotation_innovation)
            * predicted_rotation
        )
        self._angular_velocity = (
            self._angular_velocity + config.orientation_beta * rotation_innovation / dt
        )
        self._orientation = self._continuous_quat(self._rotation)
        self._timestamp = stamp
        self.fused_frames += 1
        return True

    def _reject(self, position: NDArray[np.float64], measured: Rotation, stamp: float) -> bool:
        config = self.config
        consistent = (
            self._rejected_streak > 0
            and np.linalg.norm(position - self._rejected_position) <= config.position_gate_m
            and (measured * self._rejected_rotation.inv()).magnitude()
            <= config.orientation_gate_rad
        )
        self._rejected_streak = self._rejected_streak + 1 if consistent else 1
        self._rejected_position = position
        self._rejected_rotation = measured
        self.rejected_frames += 1
        if self._rejected_streak >= config.reacquire_frames:
            self._initialise(position, measured, stamp)
            return True
        return False


def as_pose(position: ArrayLike, orientation: ArrayLike, timestamp: float) -> ObjectPose:
    """A minimal measurement for :meth:`ObjectPoseEstimator.update` (tests, replayed logs)."""
    return ObjectPose(
        position=np.asarray(position, dtype=float),
        orientation=np.asarray(orientation, dtype=float),
        timestamp=float(timestamp),
    )
