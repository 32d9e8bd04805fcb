"""Carrying a grasped cuboid: object reference to fingertip setpoints and contact forces.

:class:`HeldObjectCommand` is a :class:`~bt_manip.command.FingertipCommand`. At every control
step it maps the desired object state (a pose trajectory sampled on simulation time) through the
rigid pinch grasp to fingertip targets, velocities and accelerations, and asks the ProxSuite
allocator for contact forces that produce the object's required wrench inside the friction cones
(gravity plus the trajectory's feed-forward acceleration). The impedance springs then correct
small tracking errors, and :meth:`HeldObjectCommand.correct` closes a slow outer loop on the
(delayed) camera pose: an integral offset of the commanded object pose that removes steady-state
error without fighting the 90 ms camera latency.

Frames: world frame throughout, object centre as the torque reference point; quaternions xyzw.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np
from numpy.typing import NDArray
from scipy.spatial.transform import Rotation

from bt_manip import cuboid
from bt_manip.command import FingertipSetpoint
from bt_manip.forces import ContactForceAllocator, ForceAllocation
from bt_manip.grasp_geometry import PinchGrasp


class ObjectStateLike(Protocol):
    """Desired object state at one instant (``bt_manip.motion.ObjectState`` fits)."""

    position: NDArray[np.float64]
    orientation: NDArray[np.float64]
    linear_velocity: NDArray[np.float64]
    angular_velocity: NDArray[np.float64]
    linear_acceleration: NDArray[np.float64]
    angular_acceleration: NDArray[np.float64]


@dataclass(frozen=True)
class StaticObjectState:
    """An object state at rest: a pose with zero velocity and acceleration."""

    position: NDArray[np.float64]
    orientation: NDArray[np.float64]
    linear_velocity: NDArray[np.float64] = field(default_factory=lambda: np.zeros(3))
    angular_velocity: NDArray[np.float64] = field(default_factory=lambda: np.zeros(3))
    linear_acceleration: NDArray[np.float64] = field(default_factory=lambda: np.zeros(3))
    angular_acceleration: NDArray[np.float64] = field(default_factory=lambda: np.zeros(3))


@dataclass(frozen=True)
class FeedbackGains:
    """Gains and bounds of the outer loop on the camera pose.

    Attributes:
        position_rate: integral gain on the position error [1/s]; keep well below
            1 / camera delay (about 11 1/s for 90 ms).
        orientation_rate: integral gain on the long-axis direction error [1/s].
        max_position_offset_m: bound on the accumulated position offset [m].
        max_orientation_offset_rad: bound on the accumulated orientation offset [rad].
    """

    position_rate: float = 2.0
    orientation_rate: float = 1.0
    max_position_offset_m: float = 0.02
    max_orientation_offset_rad: float = 0.35


class HeldObjectCommand:
    """Fingertip command that carries a pinched cuboid along an object reference.

    Args:
        grasp: the pinch grasp, contacts in the object frame.
        reference: desired object state as a function of simulation time [s].
        allocator: contact-force QP.
        object_mass_kg: mass used for the gravity and acceleration feed-forward [kg].
        squeeze_depth_m: how far the tip targets sit inside the faces [m]; the QP's minimum
            normal force already provides the squeeze, so 0 is the usual choice.
        force_period_s: the QP is re-solved when the sample time moved by at least this much [s];
            in between the last forces are reused.
        feedback: outer-loop gains (:meth:`correct`).
    """

    def __init__(
        self,
        grasp: PinchGrasp,
        reference: Callable[[float], ObjectStateLike],
        allocator: ContactForceAllocator,
        *,
        object_mass_kg: float = cuboid.MASS_KG,
        squeeze_depth_m: float = 0.0,
        force_period_s: float = 0.004,
        feedback: FeedbackGains = FeedbackGains(),
    ) -> None:
        if object_mass_kg <= 0:
            raise ValueError(f"object_mass_kg must be positive, got {object_mass_kg}")
        self.grasp = grasp
        self.reference = reference
        self.allocator = allocator
        self.mass_kg = object_mass_kg
        self.inertia_object = cuboid.inertia_matrix(object_mass_kg)
        self.squeeze_depth_m = squeeze_depth_m
        self.force_period_s = force_period_s
        self.feedback = feedback
        self.position_offset = np.zeros(3)
        self.orientation_offset = np.zeros(3)  # rotation vector, world frame [rad]
        self.last_allocation: ForceAllocation | None = None
        self._last_force_time = -np.inf
        self._tip_centres_object = grasp.tip_centres_object(squeeze_depth_m)

    def commanded_pose(self, t: float) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Return the commanded object pose (reference plus outer-loop offset) at time ``t``."""
        state = self.reference(t)
        return self._offset_pose(state.position, state.orientation)

    def _offset_pose(
        self, position: NDArray[np.float64], orientation: NDArray[np.float64]
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        rotation = Rotation.from_rotvec(self.orientation_offset) * Rotation.from_quat(orientation)
        return position + self.position_offset, rotation.as_quat()

    def setpoint(self, t: float) -> FingertipSetpoint:
        """Fingertip targets, velocities, accelerations and contact forces at time ``t`` [s]."""
        state = self.reference(t)
        position, orientation = self._offset_pose(state.position, state.orientation)
        rotation = cuboid.rotation_matrix(orientation)
        lever = self._tip_centres_object @ rotation.T  # tip centre minus object centre, world
        omega = np.asarray(state.angular_velocity, dtype=float)
        alpha = np.asarray(state.angular_acceleration, dtype=float)
        tips = lever + position
        omega_cross = _skew(omega).T  # row-vector form: r @ omega_cross == omega x r
        omega_cross_lever = lever @ omega_cross
        velocity = state.linear_velocity + omega_cross_lever
        acceleration = (
            state.linear_acceleration + lever @ _skew(alpha).T + omega_cross_lever @ omega_cross
        )
        if t - self._last_force_time >= self.force_period_s or self.last_allocation is None:
            self.last_allocation = self._allocate(position, rotation, state, omega, alpha)
            self._last_force_time = t
        return FingertipSetpoint(
            position=tips,
            velocity=velocity,
            force=self.last_allocation.forces,
            acceleration=acceleration,
        )

    def _allocate(
        self,
        position: NDArray[np.float64],
        rotation: NDArray[np.float64],
        state: ObjectStateLike,
        omega: NDArray[np.float64],
        alpha: NDArray[np.float64],
    ) -> ForceAllocation:
        inertia_world = rotation @ self.inertia_object @ rotation.T
        force = self.mass_kg * (np.asarray(state.linear_acceleration) - cuboid.GRAVITY)
        torque = inertia_world @ alpha + np.cross(omega, inertia_world @ omega)
        points = self.grasp.points_object @ rotation.T + position
        normals = self.grasp.normals_object @ rotation.T
        return self.allocator.allocate(points, normals, np.concatenate([force, torque]), position)

    def correct(
        self,
        capture_time_s: float,
        observed_position: NDArray[np.float64],
        observed_orientation: NDArray[np.float64],
        dt_s: float,
    ) -> None:
        """Integrate the camera-pose error into the commanded-pose offset.

        The observation is compared with the reference *at the time the frame was captured*, so
        the camera delay does not show up as an error while the object moves.

        Args:
            capture_time_s: simulation time at which the camera frame was taken [s].
            observed_position: estimated object centre, world frame [m].
            observed_orientation: estimated orientation, xyzw.
            dt_s: time since the previous correction [s].
        """
        state = self.reference(capture_time_s)
        gains = self.feedback
        position_error = np.asarray(state.position) - np.asarray(observed_position)
        self.position_offset = _clip_norm(
            self.position_offset + gains.position_rate * dt_s * position_error,
            gains.max_position_offset_m,
        )
        desired_axis = cuboid.long_axis(state.orientation)
        observed_axis = cuboid.long_axis(observed_orientation)
        axis_error = cuboid.rotation_between(observed_axis, desired_axis).as_rotvec()
        self.orientation_offset = _clip_norm(
            self.orientation_offset + gains.orientation_rate * dt_s * axis_error,
            gains.max_orientation_offset_rad,
        )


def _skew(v: NDArray[np.float64]) -> NDArray[np.float64]:
    """Return the cross-product matrix of a (3,) vector: ``_skew(a) @ b == a x b``."""
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


def _clip_norm(vector: NDArray[np.float64], bound: float) -> NDArray[np.float64]:
    norm = float(np.linalg.norm(vector))
    return vector if norm <= bound else vector * (bound / norm)
