"""Jerk-limited motion with Ruckig: fingertip trajectories and grasped-object pose trajectories.

Both classes plan once, at construction, and are then sampled on simulation time ``t`` [s]:
sampling is a bisection over the segment start times plus one ``ruckig.Trajectory.at_time`` call,
a few microseconds, so a 1 kHz controller can sample every step.

* :class:`FingertipTrajectory`: the three fingertips as one 9-DoF Ruckig problem per segment, time
  synchronised so all fingers start and finish each segment together. The community Ruckig has
  no intermediate waypoints, so a path through waypoints is a chain of segments, each ending at
  rest on its waypoint (the fingers stop briefly at every waypoint). Implements the
  :class:`bt_manip.control.command.FingertipCommand` protocol.
* :class:`ObjectTrajectory`: a grasped object's position (3 DoF) and its rotation angle along the
  geodesic from the start to the goal orientation (1 DoF), one 4-DoF Ruckig problem with separate
  linear and angular limits.

Synchronisation: by default ``"phase"`` (Ruckig ``Synchronization.Phase``): every DoF follows the
same time-scaled profile, so a segment that starts at rest is an exact straight line in 9-D (each
fingertip moves straight to its waypoint; for the object, the rotation angle advances in
proportion to the distance travelled). It is the strictest form of time synchronisation; Ruckig
falls back to ``Synchronization.Time`` when phase synchronisation is impossible (e.g. replanning
from a velocity not parallel to the remaining displacement), which still finishes all DoFs
together but may bow the path. ``"time"`` selects plain time synchronisation.

Limits are Ruckig's: per DoF, i.e. per world Cartesian axis for positions (so the Euclidean tip
speed can reach ``sqrt(3) max_velocity`` on a diagonal) and on the angle for rotations.

Frames and units: world frame, metres, seconds, radians; quaternions ``(x, y, z, w)``.
"""

from __future__ import annotations

import bisect
import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray
from ruckig import InputParameter, Result, Ruckig, Synchronization, Trajectory

from bt_manip.control.command import FingertipSetpoint
from bt_manip.control.robot import N_FINGERS
from bt_manip.control.rotations import (
    axis_angle_quaternion,
    geodesic,
    quaternion_multiply,
)
from bt_manip.validators import finite_number, finite_vector, positive_number, unit_quaternion

ForceSource = Callable[[float], ArrayLike]

_SYNCHRONIZATION = {"phase": Synchronization.Phase, "time": Synchronization.Time}
_RUCKIG_OK = (Result.Working, Result.Finished)


@dataclass(frozen=True)
class MotionLimits:
    """Kinematic limits per degree of freedom (each Cartesian axis, or a rotation angle).

    Units are m/s, m/s^2, m/s^3 for positions and rad/s, rad/s^2, rad/s^3 for angles. The
    defaults suit free-space fingertip moves on the TriFingerPro: 0.3 m/s covers an 8 cm approach
    in about 0.4 s; 3 m/s^2 and 50 m/s^3 are gentle next to the 16 g cuboid and well within what
    the impedance-controlled fingers track (the torque limit allows more).
    """

    max_velocity: float = 0.3
    max_acceleration: float = 3.0
    max_jerk: float = 50.0

    def __post_init__(self) -> None:
        for name in ("max_velocity", "max_acceleration", "max_jerk"):
            value = getattr(self, name)
            positive_number(value, f"MotionLimits.{name}")


#: Defaults for carrying a grasped cuboid (held by impedance and friction: slower than free tips).
DEFAULT_OBJECT_LINEAR_LIMITS = MotionLimits(max_velocity=0.1, max_acceleration=0.5, max_jerk=5.0)
#: Angular defaults for a grasped cuboid [rad/s, rad/s^2, rad/s^3].
DEFAULT_OBJECT_ANGULAR_LIMITS = MotionLimits(max_velocity=0.6, max_acceleration=3.0, max_jerk=30.0)


def _vector(value: ArrayLike | None, size: int, name: str) -> list[float]:
    """Validate a flat finite vector of ``size`` numbers (zeros when ``None``)."""
    if value is None:
        return [0.0] * size
    return finite_vector(value, size, name).tolist()


def _synchronization(name: str) -> Synchronization:
    try:
        return _SYNCHRONIZATION[name]
    except KeyError:
        raise ValueError(
            f"synchronization must be one of {sorted(_SYNCHRONIZATION)}, got {name!r}"
        ) from None


def _plan_segment(
    start: tuple[list[float], list[float], list[float]],
    target: list[float],
    max_velocity: list[float],
    max_acceleration: list[float],
    max_jerk: list[float],
    synchronization: Synchronization,
) -> Trajectory:
    """One Ruckig rest-at-target trajectory from ``start = (position, velocity, acceleration)``."""
    dofs = len(target)
    parameters = InputParameter(dofs)
    parameters.current_position, parameters.current_velocity = start[0], start[1]
    parameters.current_acceleration = start[2]
    parameters.target_position = target
    parameters.target_velocity = [0.0] * dofs
    parameters.target_acceleration = [0.0] * dofs
    parameters.max_velocity = max_velocity
    parameters.max_acceleration = max_acceleration
    parameters.max_jerk = max_jerk
    parameters.synchronization = synchronization
    trajectory = Trajectory(dofs)
    result = Ruckig(dofs).calculate(parameters, trajectory)
    if result not in _RUCKIG_OK:
        raise ValueError(f"Ruckig could not plan the segment to {target}: {result}")
    return trajectory


class _SegmentChain:
    """Ruckig segments back to back from ``t0``; sampling clamps to the start and the end."""

    def __init__(self, t0: float, segments: list[Trajectory], final: list[float]) -> None:
        self.t0 = t0
        self.segments = segments
        self.final = final
        starts = [t0]
        for segment in segments:
            starts.append(starts[-1] + segment.duration)
        self.starts = starts[:-1]
        self.end_time = starts[-1]

    def at(self, t: float) -> tuple[list[float], list[float], list[float]]:
        """(position, velocity, acceleration) lists at simulation time ``t`` [s].

        Raises:
            ValueError: ``t`` is NaN (ruckig 0.19.4's ``Trajectory.at_time(nan)`` segfaults).
        """
        if t != t:  # NaN
            raise ValueError(f"t must be a simulation time [s], got {t}")
        if t >= self.end_time:
            zeros = [0.0] * len(self.final)
            return list(self.final), zeros, zeros
        t = max(t, self.t0)
        index = bisect.bisect_right(self.starts, t) - 1
        return self.segments[index].at_time(t - self.starts[index])


class _ChainTiming:
    """Start, end and duration of a trajectory held in ``self._chain`` (a ``_SegmentChain``)."""

    _chain: _SegmentChain

    @property
    def t0(self) -> float:
        """Simulation time at which the motion starts [s]."""
        return self._chain.t0

    @property
    def duration(self) -> float:
        """Total duration of the motion [s]."""
        return self._chain.end_time - self._chain.t0

    @property
    def end_time(self) -> float:
        """Simulation time at which the motion ends (last waypoint or goal reached) [s]."""
        return self._chain.end_time

    def finished(self, t: float) -> bool:
        """Whether the motion is over at simulation time ``t`` [s]."""
        return t >= self._chain.end_time


class FingertipTrajectory(_ChainTiming):
    """Time-synchronised jerk-limited motion of the three fingertips through waypoints.

    Args:
        start_position: (3, 3) fingertip positions at ``t0``, one row per finger, world [m].
        waypoints: sequence of (3, 3) tip positions to pass through in order (e.g. lift, over,
            stand-off, contact); the motion stops (v = a = 0) at each one.
        t0: simulation time at which the motion starts [s].
        limits: per-axis velocity / acceleration / jerk limits.
        start_velocity: (3, 3) tip velocities at ``t0`` [m/s] (zeros when None).
        start_acceleration: (3, 3) tip accelerations at ``t0`` [m/s^2] (zeros when None).
        force: contact force of the setpoints: None (zero), a constant (3, 3) array [N], or a
            callable ``force(t) -> (3, 3)`` evaluated at each sample.
        synchronization: ``"phase"`` (default: straight segments when starting at rest) or
            ``"time"``; see the module docstring.

    Attributes:
        plan_time_us: wall time Ruckig took to plan all segments [us] (diagnostic only).
    """

    def __init__(
        self,
        start_position: ArrayLike,
        waypoints: Sequence[ArrayLike],
        t0: float = 0.0,
        *,
        limits: MotionLimits | None = None,
        start_velocity: ArrayLike | None = None,
        start_acceleration: ArrayLike | None = None,
        force: ArrayLike | ForceSource | None = None,
        synchronization: str = "phase",
    ) -> None:
        self.limits = MotionLimits() if limits is None else limits
        if not isinstance(self.limits, MotionLimits):
            raise TypeError(f"limits must be MotionLimits, got {type(self.limits).__name__}")
        finite_number(t0, "t0")
        if isinstance(waypoints, np.ndarray) and waypoints.ndim == 2:
            raise ValueError("waypoints must be a sequence of (3, 3) arrays, got a single (3, 3)")
        if len(waypoints) == 0:
            raise ValueError("waypoints must contain at least one (3, 3) array")
        self._synchronization_name = synchronization
        sync = _synchronization(synchronization)
        dofs = 3 * N_FINGERS
        state = (
            _vector(start_position, dofs, "start_position"),
            _vector(start_velocity, dofs, "start_velocity"),
            _vector(start_acceleration, dofs, "start_acceleration"),
        )
        targets = [_vector(w, dofs, f"waypoints[{i}]") for i, w in enumerate(waypoints)]
        self.waypoints = tuple(np.array(target).reshape(N_FINGERS, 3) for target in targets)
        self._force, self._force_source = self._force_from(force)
        limits = self.limits
        begin = time.perf_counter()
        segments = []
        for target in targets:
            segments.append(
                _plan_segment(
                    state,
                    target,
                    [limits.max_velocity] * dofs,
                    [limits.max_acceleration] * dofs,
                    [limits.max_jerk] * dofs,
                    sync,
                )
            )
            state = (target, [0.0] * dofs, [0.0] * dofs)
        self.plan_time_us = (time.perf_counter() - begin) * 1e6
        self._chain = _SegmentChain(float(t0), segments, targets[-1])

    @staticmethod
    def _force_from(
        force: ArrayLike | ForceSource | None,
    ) -> tuple[NDArray[np.float64], ForceSource | None]:
        """(constant force (3, 3) read-only [N], callback or None); zeros when ``force`` is None."""
        if callable(force):
            return np.zeros((N_FINGERS, 3)), force
        constant = np.array(_vector(force, 3 * N_FINGERS, "force")).reshape(N_FINGERS, 3)
        constant.setflags(write=False)  # shared by every setpoint
        return constant, None

    @property
    def segment_end_times(self) -> tuple[float, ...]:
        """Simulation time at which each waypoint is reached [s]."""
        return tuple(self._chain.starts[1:]) + (self._chain.end_time,)

    def state(self, t: float) -> tuple[NDArray, NDArray, NDArray]:
        """(position, velocity, acceleration), each (3, 3) world, at simulation time ``t`` [s].

        Times before ``t0`` give the start state; times after the end the last waypoint at rest.
        """
        position, velocity, acceleration = self._chain.at(t)
        return (
            np.array(position).reshape(N_FINGERS, 3),
            np.array(velocity).reshape(N_FINGERS, 3),
            np.array(acceleration).reshape(N_FINGERS, 3),
        )

    def setpoint(self, t: float) -> FingertipSetpoint:
        """The :class:`~bt_manip.control.command.FingertipSetpoint` at simulation time ``t`` [s]."""
        position, velocity, acceleration = self._chain.at(t)
        if self._force_source is not None or not math.isfinite(
            sum(position) + sum(velocity) + sum(acceleration)
        ):
            # A force callback (user code), or defensively non-finite samples: validate.
            force = self._force if self._force_source is None else self._force_source(t)
            return FingertipSetpoint(
                position=position, velocity=velocity, force=force, acceleration=acceleration
            )
        # Finite samples of a validated plan: skip the checks (1 kHz path). One array, 3 views.
        rows = np.array(position + velocity + acceleration).reshape(3, N_FINGERS, 3)
        return FingertipSetpoint.trusted(rows[0], rows[1], self._force, rows[2])

    def replan(
        self,
        t: float,
        waypoints: Sequence[ArrayLike],
        *,
        limits: MotionLimits | None = None,
        force: ArrayLike | ForceSource | None = None,
    ) -> FingertipTrajectory:
        """A new trajectory through ``waypoints``, from this one's state at time ``t`` [s].

        Position, velocity and acceleration are continuous at ``t``. ``limits`` default to this
        trajectory's, and the synchronisation mode is kept; ``force`` is the new one (None: zero).
        """
        position, velocity, acceleration = self._chain.at(t)
        return FingertipTrajectory(
            position,
            waypoints,
            t0=t,
            limits=self.limits if limits is None else limits,
            start_velocity=velocity,
            start_acceleration=acceleration,
            force=force,
            synchronization=self._synchronization_name,
        )


@dataclass(frozen=True)
class ObjectState:
    """Desired state of a grasped object at one instant, world frame.

    Attributes:
        position: (3,) object centre [m].
        orientation: (4,) unit quaternion (x, y, z, w).
        linear_velocity: (3,) [m/s].
        angular_velocity: (3,) [rad/s].
        linear_acceleration: (3,) [m/s^2].
        angular_acceleration: (3,) [rad/s^2].
    """

    position: NDArray[np.float64]
    orientation: NDArray[np.float64]
    linear_velocity: NDArray[np.float64]
    angular_velocity: NDArray[np.float64]
    linear_acceleration: NDArray[np.float64]
    angular_acceleration: NDArray[np.float64]

    @classmethod
    def at_rest(cls, position: ArrayLike, orientation: ArrayLike) -> ObjectState:
        """The object held still at a pose: zero velocities and accelerations."""
        zeros = np.zeros(3)
        zeros.setflags(write=False)
        return cls(
            np.asarray(position, dtype=float),
            np.asarray(orientation, dtype=float),
            zeros,
            zeros,
            zeros,
            zeros,
        )


class ObjectTrajectory(_ChainTiming):
    """Jerk-limited pose trajectory of a grasped object from a start pose to a goal pose.

    The orientation follows the geodesic (the shortest rotation, about a fixed world axis ``u``)
    from ``start_orientation`` to ``goal_orientation``; its angle ``theta(t)`` in ``[0, angle]`` is
    a fourth Ruckig DoF synchronised with the position. Hence ``q(t) = exp(theta(t) u) * q_start``,
    the angular velocity is ``theta_dot u`` and the angular acceleration ``theta_ddot u`` (world).

    Args:
        start_position: (3,) object centre at ``t0``, world [m].
        start_orientation: (4,) xyzw at ``t0``.
        goal_position: (3,) world [m].
        goal_orientation: (4,) xyzw.
        t0: simulation time at which the motion starts [s].
        linear_limits: limits per Cartesian axis [m/s, m/s^2, m/s^3].
        angular_limits: limits on the rotation angle [rad/s, rad/s^2, rad/s^3].
        start_linear_velocity: (3,) at ``t0`` [m/s] (zeros when None). The rotation starts at
            rest.
        start_linear_acceleration: (3,) at ``t0`` [m/s^2] (zeros when None).
        synchronization: ``"phase"`` (default) or ``"time"``, see the module docstring.

    Attributes:
        axis: (3,) unit rotation axis, world frame; angle: total rotation [rad] in [0, pi].
        plan_time_us: wall time Ruckig took to plan [us] (diagnostic only).
    """

    def __init__(
        self,
        start_position: ArrayLike,
        start_orientation: ArrayLike,
        goal_position: ArrayLike,
        goal_orientation: ArrayLike,
        t0: float = 0.0,
        *,
        linear_limits: MotionLimits = DEFAULT_OBJECT_LINEAR_LIMITS,
        angular_limits: MotionLimits = DEFAULT_OBJECT_ANGULAR_LIMITS,
        start_linear_velocity: ArrayLike | None = None,
        start_linear_acceleration: ArrayLike | None = None,
        synchronization: str = "phase",
    ) -> None:
        for name, value in (("linear_limits", linear_limits), ("angular_limits", angular_limits)):
            if not isinstance(value, MotionLimits):
                raise TypeError(f"{name} must be MotionLimits, got {type(value).__name__}")
        finite_number(t0, "t0")
        self.start_orientation = unit_quaternion(start_orientation, "start_orientation")
        self.goal_orientation = unit_quaternion(goal_orientation, "goal_orientation")
        self.goal_position = np.array(_vector(goal_position, 3, "goal_position"))
        axis, angle = geodesic(self.start_orientation, self.goal_orientation)
        self.axis, self.angle = axis, angle
        # q and -q are the same rotation. Sample exp(theta u) * q_path with q_path = +-q_start
        # chosen so that the path ends on the goal quaternion itself (no sign jump at the end).
        end = quaternion_multiply(axis_angle_quaternion(axis, angle), self.start_orientation)
        sign = 1.0 if float(end @ self.goal_orientation) >= 0.0 else -1.0
        self._path_start_list = (sign * self.start_orientation).tolist()
        self._axis_list = axis.tolist()
        start = (
            _vector(start_position, 3, "start_position") + [0.0],
            _vector(start_linear_velocity, 3, "start_linear_velocity") + [0.0],
            _vector(start_linear_acceleration, 3, "start_linear_acceleration") + [0.0],
        )
        target = self.goal_position.tolist() + [angle]
        begin = time.perf_counter()
        segment = _plan_segment(
            start,
            target,
            [linear_limits.max_velocity] * 3 + [angular_limits.max_velocity],
            [linear_limits.max_acceleration] * 3 + [angular_limits.max_acceleration],
            [linear_limits.max_jerk] * 3 + [angular_limits.max_jerk],
            _synchronization(synchronization),
        )
        self.plan_time_us = (time.perf_counter() - begin) * 1e6
        self._chain = _SegmentChain(float(t0), [segment], target)

    def sample(self, t: float) -> ObjectState:
        """Desired object state at simulation time ``t`` [s] (clamped to the start and the goal).

        At and after the end the pose is exactly the goal (the given goal quaternion, normalised);
        the quaternion is continuous in time and may start as ``-start_orientation`` (the same
        rotation).
        """
        position, velocity, acceleration = self._chain.at(t)
        if t >= self._chain.end_time:
            orientation = self.goal_orientation.copy()
        else:
            # exp(theta u) * q_path on Python floats (as rotations.axis_angle_quaternion and
            # quaternion_multiply, inlined: this runs at 1 kHz).
            half = 0.5 * position[3]
            sine = math.sin(half)
            ux, uy, uz = self._axis_list
            ax, ay, az, aw = ux * sine, uy * sine, uz * sine, math.cos(half)
            bx, by, bz, bw = self._path_start_list
            orientation = np.array(
                [
                    aw * bx + ax * bw + ay * bz - az * by,
                    aw * by - ax * bz + ay * bw + az * bx,
                    aw * bz + ax * by - ay * bx + az * bw,
                    aw * bw - ax * bx - ay * by - az * bz,
                ]
            )
        ux, uy, uz = self._axis_list
        rate, angular_acceleration = velocity[3], acceleration[3]
        return ObjectState(
            position=np.array(position[:3]),
            orientation=orientation,
            linear_velocity=np.array(velocity[:3]),
            angular_velocity=np.array([rate * ux, rate * uy, rate * uz]),
            linear_acceleration=np.array(acceleration[:3]),
            angular_acceleration=np.array(
                [angular_acceleration * ux, angular_acceleration * uy, angular_acceleration * uz]
            ),
        )

    __call__ = sample


class ObjectPath:
    """Object trajectory through a list of poses: Ruckig segments chained at rest.

    Callable as ``path(t) -> ObjectState`` on simulation time, the reference a
    :class:`~bt_manip.manipulation.held_object.HeldObjectCommand` follows. Before ``t0`` it
    gives the start (at rest), after ``end_time`` the last pose (at rest).

    Args:
        t0: start time [s].
        start: start pose (position (3,) [m], orientation (4,) xyzw), world frame.
        waypoints: poses to pass through, in order (the object stops at each).
        linear_limits: Ruckig limits of the object centre's motion, per axis.
        angular_limits: Ruckig limits of the rotation angle.
    """

    def __init__(
        self,
        t0: float,
        start: tuple[ArrayLike, ArrayLike],
        waypoints: Sequence[tuple[ArrayLike, ArrayLike]],
        linear_limits: MotionLimits = DEFAULT_OBJECT_LINEAR_LIMITS,
        angular_limits: MotionLimits = DEFAULT_OBJECT_ANGULAR_LIMITS,
    ) -> None:
        self.segments: list[ObjectTrajectory] = []
        t = t0
        position, orientation = start
        for goal_position, goal_orientation in waypoints:
            segment = ObjectTrajectory(
                position,
                orientation,
                goal_position,
                goal_orientation,
                t,
                linear_limits=linear_limits,
                angular_limits=angular_limits,
            )
            self.segments.append(segment)
            t = segment.end_time
            position, orientation = goal_position, segment.sample(t).orientation
        self.t0 = t0
        self.end_time = t
        self._start_state = ObjectState.at_rest(*start)

    def finished(self, t: float) -> bool:
        """True from the end of the last segment on."""
        return t >= self.end_time

    def __call__(self, t: float) -> ObjectState:
        if not self.segments:
            return self._start_state
        for segment in self.segments:
            if t < segment.end_time:
                return segment.sample(t)
        return self.segments[-1].sample(t)
