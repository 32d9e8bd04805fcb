"""Which fingertip reaches: a single-finger choice by inverse kinematics.

Primitives that touch the cuboid with one fingertip (Push, WallRoll) pick the finger that
reaches every point of their motion with the least joint travel.

Frames: world frame, metres; joint positions in radians.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import ArrayLike


def pick_finger(
    kinematics: Any, q: ArrayLike, tips: ArrayLike, points: Sequence[ArrayLike]
) -> int | None:
    """The finger (0, 1, 2) with the least joint travel that reaches every point by IK.

    Args:
        kinematics: ``TriFingerKinematics``-like (``inverse_kinematics(targets, q_seed,
            fingers=(finger,))`` returning ``.q`` (9,) and ``.success`` (3,)).
        q: (9,) current joint positions [rad], the first IK seed.
        tips: (3, 3) current tip positions, world frame [m]; the other fingers stay there.
        points: the tip positions (3,) [m] the finger must reach, in order (each IK is seeded
            with the previous answer).

    Returns:
        The finger, or ``None`` when no finger reaches every point.
    """
    best, best_travel = None, np.inf
    for finger in range(3):
        q_seed, travel = np.asarray(q, dtype=float), 0.0
        for point in points:
            targets = np.array(tips, dtype=float)
            targets[finger] = point
            ik = kinematics.inverse_kinematics(targets, q_seed, fingers=(finger,))
            if not ik.success[finger]:
                break
            travel += float(np.abs(ik.q - q_seed).sum())
            q_seed = ik.q
        else:
            if travel < best_travel:
                best, best_travel = finger, travel
    return best


def inward_progress(start_xy: ArrayLike, position: ArrayLike) -> float:
    """How far [m] the cuboid moved from ``start_xy`` towards the arena centre (world xy).

    Args:
        start_xy: (2,) where it started, world frame [m].
        position: (3,) or (2,) where it is now, world frame [m].
    """
    start_xy = np.asarray(start_xy, dtype=float)[:2]
    inward = -start_xy / max(float(np.linalg.norm(start_xy)), 1e-9)
    return float(np.dot(np.asarray(position, dtype=float)[:2] - start_xy, inward))
