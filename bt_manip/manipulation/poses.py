"""Poses of the cuboid on the table and towards a goal: snapping, yaw errors, turns, alignment.

Frames: world frame, metres, radians; quaternions xyzw; the cuboid's long axis is its object y.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.spatial.transform import Rotation

from bt_manip.task import cuboid

Pose = tuple[NDArray[np.float64], NDArray[np.float64]]
"""(position (3,) [m], orientation (4,) xyzw), world frame."""


def resting_pose(position: ArrayLike, orientation: ArrayLike) -> Pose:
    """Snap an estimated pose of a cuboid on the table to lying flat at the resting height."""
    flat = cuboid.lying_flat_orientation(np.asarray(orientation, dtype=float))
    snapped = np.array(position, dtype=float)
    snapped[2] = cuboid.RESTING_HEIGHT_M
    return snapped, flat


def wrap_angle(angle: float) -> float:
    """Angle wrapped to [-pi, pi) [rad]."""
    return (angle + math.pi) % (2.0 * math.pi) - math.pi


def yaw_error(orientation: ArrayLike, goal_orientation: ArrayLike) -> float:
    """Signed yaw [rad] that turns the long axis onto the goal long axis' table projection."""
    goal_axis = cuboid.long_axis(np.asarray(goal_orientation, dtype=float))
    yaw = cuboid.yaw_of_long_axis(np.asarray(orientation, dtype=float))
    return wrap_angle(math.atan2(goal_axis[1], goal_axis[0]) - yaw)


def turned_pose(pose: Pose, yaw: float) -> Pose:
    """The pose turned about the world vertical through its centre by ``yaw`` [rad]."""
    position, orientation = pose
    turned = Rotation.from_euler("z", yaw) * Rotation.from_quat(orientation)
    return np.array(position, dtype=float), turned.as_quat()


def aligned_orientation(orientation: ArrayLike, goal_orientation: ArrayLike) -> NDArray[np.float64]:
    """Smallest rotation of ``orientation`` that points its long axis along the goal's (xyzw).

    Rotation about the long axis is not scored at level 4, so the smallest rotation is the
    cheapest way to a zero orientation cost.
    """
    orientation = np.asarray(orientation, dtype=float)
    turn = cuboid.rotation_between(
        cuboid.long_axis(orientation), cuboid.long_axis(np.asarray(goal_orientation, dtype=float))
    )
    return (turn * Rotation.from_quat(orientation)).as_quat()
