"""The RRC 2020 Phase 3 cuboid: dimensions, faces and pose helpers.

Object frame: origin at the cuboid's centre, axes along its edges; the long axis is object y
(0.08 m), the two short axes are object x and z (0.02 m each). Faces are named by their outward
normal in the object frame: ``+x``, ``-x``, ``+y``, ``-y`` (the 2 x 2 cm end faces), ``+z``, ``-z``.
Quaternions are xyzw, as pybullet and trifinger_simulation use.

This module is the one home of the cuboid's constants; ``tests/task/test_task.py`` checks them
against ``trifinger_simulation`` (``tasks.move_cuboid``, ``collision_objects.Cuboid``).
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.spatial.transform import Rotation

SIZE_M = np.array([0.02, 0.08, 0.02])
"""Edge lengths along object x, y, z [m]."""
HALF_SIZE_M = SIZE_M / 2.0
"""Half edge lengths along object x, y, z [m]."""
LONG_AXIS_OBJECT = np.array([0.0, 1.0, 0.0])
"""The cuboid's long axis in the object frame."""
MASS_KG = 0.016
"""Cuboid mass [kg]."""
RESTING_HEIGHT_M = 0.01
"""Height of the centre above the table when lying on a long face [m]."""
LATERAL_FRICTION = 1.0
"""The cuboid's lateral friction coefficient (``collision_objects.Cuboid``'s)."""
SPINNING_FRICTION = 0.001
"""The cuboid's spinning (torsional) friction, Bullet units (``collision_objects.Cuboid``'s)."""
RESTITUTION = 0.0
"""The cuboid's restitution (``collision_objects.Cuboid``'s)."""
GRAVITY = np.array([0.0, 0.0, -9.81])
"""Gravitational acceleration, world frame [m/s^2]."""


def inertia_matrix(mass_kg: float = MASS_KG) -> NDArray[np.float64]:
    """Return the solid-box inertia tensor about the centre, object frame [kg m^2]."""
    sx, sy, sz = SIZE_M
    return np.diag(
        [
            mass_kg * (sy**2 + sz**2) / 12.0,
            mass_kg * (sx**2 + sz**2) / 12.0,
            mass_kg * (sx**2 + sy**2) / 12.0,
        ]
    )


def rotation_matrix(orientation_xyzw: ArrayLike) -> NDArray[np.float64]:
    """Return the (3, 3) object-to-world rotation of an xyzw quaternion (normalised first).

    ``Rotation.from_quat(q).as_matrix()`` written out on Python floats: the grasp searches call
    it thousands of times per search, where scipy's per-object overhead dominates
    (docs/control.md, *Compiled IK*). ``tests/task/test_task.py`` checks it against scipy.

    Raises:
        ValueError: a zero quaternion (as scipy does).
    """
    x, y, z, w = np.asarray(orientation_xyzw, dtype=float).reshape(4).tolist()
    norm = math.sqrt(x * x + y * y + z * z + w * w)
    if norm == 0.0:
        raise ValueError("orientation_xyzw must not be the zero quaternion")
    x, y, z, w = x / norm, y / norm, z / norm, w / norm
    x2, y2, z2, w2 = x * x, y * y, z * z, w * w
    xy, zw, xz, yw, yz, xw = x * y, z * w, x * z, y * w, y * z, x * w
    return np.array(
        [
            [x2 - y2 - z2 + w2, 2 * (xy - zw), 2 * (xz + yw)],
            [2 * (xy + zw), -x2 + y2 - z2 + w2, 2 * (yz - xw)],
            [2 * (xz - yw), 2 * (yz + xw), -x2 - y2 + z2 + w2],
        ]
    )


def long_axis(orientation_xyzw: NDArray[np.float64]) -> NDArray[np.float64]:
    """Return the cuboid's long axis (object y) in the world frame, a unit (3,) vector."""
    return rotation_matrix(orientation_xyzw)[:, 1]


def vertical_short_axis(orientation_xyzw: NDArray[np.float64]) -> tuple[int, float]:
    """Return which short axis (0 = object x, 2 = object z) is closest to world vertical.

    Returns:
        ``(axis_index, sign)`` where ``sign`` is +1 if that object axis points up, -1 if down.
    """
    rot = rotation_matrix(orientation_xyzw)
    up_components = rot[2, [0, 2]]
    pick = int(np.argmax(np.abs(up_components)))
    axis = (0, 2)[pick]
    return axis, float(np.sign(up_components[pick]) or 1.0)


def lying_flat_orientation(orientation_xyzw: NDArray[np.float64]) -> NDArray[np.float64]:
    """Return the nearest orientation with a long face flat on the table (xyzw).

    The short axis closest to vertical is snapped to exactly vertical by the smallest rotation, so
    small tilts from pose noise or rolling fingertips are removed while the yaw is kept.
    """
    rot = rotation_matrix(orientation_xyzw)
    axis, sign = vertical_short_axis(orientation_xyzw)
    current_up = sign * rot[:, axis]
    correction = rotation_between(current_up, np.array([0.0, 0.0, 1.0]))
    return (correction * Rotation.from_matrix(rot)).as_quat()


def yaw_of_long_axis(orientation_xyzw: NDArray[np.float64]) -> float:
    """Return the world yaw [rad] of the long axis projected onto the table plane."""
    y_axis = long_axis(orientation_xyzw)
    return float(np.arctan2(y_axis[1], y_axis[0]))


def rotation_between(a: NDArray[np.float64], b: NDArray[np.float64]) -> Rotation:
    """Return the smallest rotation (scipy ``Rotation``) taking direction ``a`` onto ``b``."""
    a = np.asarray(a, dtype=float) / np.linalg.norm(a)
    b = np.asarray(b, dtype=float) / np.linalg.norm(b)
    axis = np.cross(a, b)
    sin_angle = np.linalg.norm(axis)
    cos_angle = float(np.dot(a, b))
    if sin_angle < 1e-12:
        if cos_angle > 0:
            return Rotation.identity()
        # Opposite vectors: turn by pi about any axis orthogonal to a.
        helper = np.array([1.0, 0.0, 0.0]) if abs(a[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
        orthogonal = np.cross(a, helper)
        return Rotation.from_rotvec(np.pi * orthogonal / np.linalg.norm(orthogonal))
    return Rotation.from_rotvec(axis / sin_angle * np.arctan2(sin_angle, cos_angle))


def surface_distance(
    points_world: ArrayLike, position: ArrayLike, orientation_xyzw: ArrayLike
) -> NDArray[np.float64]:
    """Signed distance of world points to the surface of the cuboid at a pose [m].

    Positive outside, 0 on the surface, negative inside (minus the depth to the nearest face).
    A fingertip sphere of radius ``r`` centred at a point touches the cuboid when this distance
    is ``r``; ``surface_distance(tips, ...) - r`` is its gap (negative: overlap).

    Args:
        points_world: (..., 3) points, world frame [m] (e.g. the three fingertip centres).
        position: (3,) cuboid centre, world frame [m].
        orientation_xyzw: (4,) cuboid orientation (object to world), xyzw.

    Returns:
        (...,) distances [m], one per point.
    """
    x, y, z, w = (float(v) for v in np.asarray(orientation_xyzw, dtype=float).reshape(4))
    norm = x * x + y * y + z * z + w * w
    s = 2.0 / norm
    # object-to-world rotation by formula: far cheaper than a scipy Rotation per call
    # (it runs at every hold step of bt_manip.testing.pinch_hold)
    rotation = np.array(
        [
            [1.0 - s * (y * y + z * z), s * (x * y - z * w), s * (x * z + y * w)],
            [s * (x * y + z * w), 1.0 - s * (x * x + z * z), s * (y * z - x * w)],
            [s * (x * z - y * w), s * (y * z + x * w), 1.0 - s * (x * x + y * y)],
        ]
    )
    local = (np.asarray(points_world, dtype=float) - np.asarray(position, dtype=float)) @ rotation
    excess = np.abs(local) - HALF_SIZE_M
    outside = np.linalg.norm(np.maximum(excess, 0.0), axis=-1)
    inside = np.minimum(excess.max(axis=-1), 0.0)
    return outside + inside
