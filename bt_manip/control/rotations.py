"""Small quaternion helpers. Quaternions are ``(x, y, z, w)``, as pybullet and trifinger_simulation
use (and scipy's ``Rotation.from_quat`` by default). Rotations act on world-frame vectors.

These run on Python floats: they are called at 1 kHz on single quaternions, where numpy and scipy
call overhead would dominate.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

from bt_manip.validators import unit_quaternion


def quaternion_multiply(a: ArrayLike, b: ArrayLike) -> NDArray[np.float64]:
    """Hamilton product ``a * b`` of (x, y, z, w) quaternions: rotate by ``b`` first, then ``a``."""
    ax, ay, az, aw = a
    bx, by, bz, bw = b
    return np.array(
        [
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
            aw * bw - ax * bx - ay * by - az * bz,
        ]
    )


def quaternion_conjugate(quaternion: ArrayLike) -> NDArray[np.float64]:
    """Conjugate (the inverse, for a unit quaternion) of an ``(x, y, z, w)`` quaternion."""
    x, y, z, w = quaternion
    return np.array([-x, -y, -z, w])


def axis_angle_quaternion(axis: ArrayLike, angle: float) -> NDArray[np.float64]:
    """Unit quaternion ``(x, y, z, w)`` of a rotation by ``angle`` [rad] about unit ``axis``."""
    half = 0.5 * float(angle)
    s = math.sin(half)
    ux, uy, uz = axis
    return np.array([ux * s, uy * s, uz * s, math.cos(half)])


def geodesic(start: ArrayLike, goal: ArrayLike) -> tuple[NDArray[np.float64], float]:
    """Shortest rotation taking orientation ``start`` to ``goal``, both ``(x, y, z, w)``.

    Returns:
        ``(axis, angle)``: unit axis (3,) in the world frame and angle [rad] in ``[0, pi]`` with
        ``goal = axis_angle_quaternion(axis, angle) * start``. For ``angle`` below 1e-12 the axis
        is arbitrary and returned as world +z.
    """
    start_q = unit_quaternion(start, "start")
    goal_q = unit_quaternion(goal, "goal")
    x, y, z, w = quaternion_multiply(goal_q, quaternion_conjugate(start_q))
    if w < 0.0:  # q and -q are the same rotation: take the short way round
        x, y, z, w = -x, -y, -z, -w
    sine = math.sqrt(x * x + y * y + z * z)
    angle = 2.0 * math.atan2(sine, w)
    if sine < 1e-12:
        return np.array([0.0, 0.0, 1.0]), 0.0
    return np.array([x, y, z]) / sine, angle
