"""TriFingerPro constants: the one home of every robot number bt_manip uses.

Plain numbers (numpy only), so that the control modules need not import the simulator to know
them. Where ``trifinger_simulation`` has the same value (``trifingerpro_limits``, ``SimFinger``),
``tests/control/test_robot.py`` checks that they agree, and :mod:`bt_manip.sim.platform` checks
the ``SimFinger`` ones again whenever it builds a platform.

Joint order: finger 0, 120, 240; per finger upper, middle, lower joint. Units SI.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

N_FINGERS = 3
"""Number of fingers."""
N_JOINTS = 9
"""Number of joints (3 per finger)."""


def _per_finger(values: ArrayLike) -> NDArray[np.float64]:
    """A read-only (9,) float array: the (3,) per-finger ``values`` for each finger."""
    array = np.tile(np.asarray(values, dtype=float), N_FINGERS)
    array.setflags(write=False)
    return array


TIP_LINK_NAMES = ("finger_tip_link_0", "finger_tip_link_120", "finger_tip_link_240")
"""URDF links (and pinocchio frames) of the fingertips, one per finger: the centre of the tip
sphere (``SimFinger.tip_link_names``)."""

TIME_STEP_S = 0.001
"""Control and physics period [s]: 1 kHz, like the real robot (``SimFinger``'s default)."""

JOINT_LOWER_LIMITS = _per_finger([-0.33, 0.0, -2.7])
"""(9,) lower joint limits [rad]: the URDF's values (IK clamps to them).
``trifingerpro_limits.robot_position.low`` holds the same numbers rounded to float32."""
JOINT_UPPER_LIMITS = _per_finger([1.0, 1.57, 0.0])
"""(9,) upper joint limits [rad]: the URDF's values (``trifingerpro_limits.robot_position.high``
in float32)."""
JOINT_LIMIT_GUARD_RAD = 0.01
"""Default width of the impedance controller's joint-limit guard band inside each joint limit
[rad]: in it the torque never pushes a joint towards its limit (``ImpedanceController``'s
``joint_limit_margin``). A grasp that needs a joint in the band cannot squeeze with it."""
MAX_JOINT_VELOCITY_RADPS = 10.0
"""Joint velocity limit [rad/s] (``trifingerpro_limits.max_velocity_radps``)."""
DEFAULT_JOINT_POSITION = _per_finger([0.0, 0.9, -1.7])
"""(9,) default joint position [rad], tips above the arena
(``trifingerpro_limits.robot_position.default``)."""

SAFETY_KD = _per_finger([0.08, 0.08, 0.04])
"""SimFinger's hidden joint damping [N·m·s/rad]: it subtracts ``SAFETY_KD * qdot`` from every
torque command (the real robot does the same). Feed it forward to cancel it."""

MAX_MOTOR_TORQUE_NM = 0.396
"""SimFinger clips each joint torque to +-this value before and after the damping [N·m]."""

TORQUE_LIMIT_NM = 0.397
"""The published torque limit [N·m] (``trifingerpro_limits.max_torque_Nm``:
``MAX_MOTOR_TORQUE_NM`` plus a rounding margin)."""

EFFECTIVE_TIP_RADIUS_M = 0.01098
"""Distance from a tip link's origin to a surface it touches [m]: the 10 mm tip sphere plus
Bullet's collision margin, as measured in contact (``docs/platform.md``). Above the sphere's
equator the tip narrows into the shaft."""

FINGER_LATERAL_FRICTION = 0.5
"""Lateral friction of the finger links in the stock simulator (pybullet's default; SimFinger's
own setting is ignored, see ``docs/platform.md``). Bullet multiplies it with the cuboid's."""
