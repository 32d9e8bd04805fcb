"""CarryCheck.answers: when a carry plan found earlier holds for a new search (the Grasp after
GraspReachable takes it instead of searching again)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from bt_manip.manipulation import CarryCheck, CarryPlan, GraspConfig
from bt_manip.manipulation.carry import REUSE_ANGLE_TOLERANCE_RAD, REUSE_POSITION_TOLERANCE_M
from bt_manip.task import goals as task

GOAL = task.Pose(np.array([0.05, 0.02, 0.06]), np.array([0.0, 0.0, 0.0, 1.0]))
POSE = (np.array([0.0, 0.0, 0.01]), Rotation.from_euler("z", 20, degrees=True).as_quat())


def _check() -> CarryCheck:
    return CarryCheck(
        CarryPlan(None, None),
        POSE,
        GOAL.position.copy(),
        GOAL.orientation.copy(),
        level=2,
        fingers="auto",
        config=GraspConfig(),
    )


def _turned(angle_rad: float) -> np.ndarray:
    return (Rotation.from_rotvec([0.0, 0.0, angle_rad]) * Rotation.from_quat(POSE[1])).as_quat()


def test_the_same_question_about_a_pose_that_has_not_moved_is_answered() -> None:
    check = _check()
    assert check.answers(POSE, GOAL, 2, "auto", GraspConfig())
    # The other quaternion sign of the same orientation, and moves within the tolerances.
    assert check.answers((POSE[0], -POSE[1]), GOAL, 2, "auto", GraspConfig())
    nudged = POSE[0] + [0.9 * REUSE_POSITION_TOLERANCE_M, 0.0, 0.0]
    assert check.answers(
        (nudged, _turned(0.9 * REUSE_ANGLE_TOLERANCE_RAD)), GOAL, 2, "auto", GraspConfig()
    )


@pytest.mark.parametrize(
    "change",
    ["moved", "turned", "goal", "level", "fingers", "geometry"],
)
def test_any_other_question_is_not(change: str) -> None:
    pose, goal, level, fingers, config = POSE, GOAL, 2, "auto", GraspConfig()
    if change == "moved":
        pose = (POSE[0] + [0.0, 1.5 * REUSE_POSITION_TOLERANCE_M, 0.0], POSE[1])
    elif change == "turned":
        pose = (POSE[0], _turned(1.5 * REUSE_ANGLE_TOLERANCE_RAD))
    elif change == "goal":
        goal = task.Pose(GOAL.position + [0.0, 0.0, 0.01], GOAL.orientation)
    elif change == "level":
        level = 3
    elif change == "fingers":
        fingers = "two"
    else:
        config = GraspConfig(pair_offset_m=0.015)
    assert not _check().answers(pose, goal, level, fingers, config)


Q = np.array([0.0, 0.9, -1.7] * 3)


@pytest.mark.parametrize(
    "change",
    [None, "joints", "moved", "turned", "goal", "level", "fingers", "geometry", "joints unknown"],
)
def test_asks_is_the_exact_question(change: str | None) -> None:
    """``asks``: the very search (a node of the same tick), every input exactly equal."""
    check = dataclasses.replace(_check(), q=Q.copy())
    pose, q, goal, level, fingers, config = POSE, Q, GOAL, 2, "auto", GraspConfig()
    if change == "joints":
        q = Q + 1e-9
    elif change == "moved":
        pose = (POSE[0] + [1e-9, 0.0, 0.0], POSE[1])
    elif change == "turned":
        pose = (POSE[0], -POSE[1])  # the same orientation, but not the same question
    elif change == "goal":
        goal = task.Pose(GOAL.position + [0.0, 0.0, 1e-9], GOAL.orientation)
    elif change == "level":
        level = 3
    elif change == "fingers":
        fingers = "three"
    elif change == "geometry":
        config = GraspConfig(pair_offset_m=0.03)
    elif change == "joints unknown":
        check = _check()  # made without the joint positions
    assert check.asks(pose, q, goal, level, fingers, config) is (change is None)
