"""TriFingerPro constants shared by the simulator wrapper and the controllers.

Plain numbers, so that the control modules need not import the simulator to know them.
``bt_manip.sim.platform`` checks them against ``trifinger_simulation`` (``SimFinger`` and
``trifingerpro_limits``) when it builds a platform, and ``tests/sim/test_platform.py`` does at test
time.
"""

from __future__ import annotations

import numpy as np

N_FINGERS = 3
N_JOINTS = 9

SAFETY_KD = np.array([0.08, 0.08, 0.04] * N_FINGERS)
"""SimFinger's hidden joint damping [N·m·s/rad]: it subtracts ``SAFETY_KD * qdot`` from every
torque command (the real robot does the same). Feed it forward to cancel it."""
SAFETY_KD.setflags(write=False)

MAX_MOTOR_TORQUE_NM = 0.396
"""SimFinger clips each joint torque to +-this value before and after the damping [N·m]."""

TORQUE_LIMIT_NM = 0.397
"""The published torque limit [N·m] (``trifingerpro_limits.max_torque_Nm``:
``MAX_MOTOR_TORQUE_NM`` plus a rounding margin)."""
