"""The stock Grasp's staging search (``purpose: stage``) on the real kinematics: a spot with a
carry on to the goal when there is one, else a relay towards the goal, and the node's message
says which."""

from __future__ import annotations

import numpy as np
import pytest
from trifinger_simulation.tasks import move_cuboid

from bt_manip.control.kinematics import TriFingerKinematics
from bt_manip.control.robot import DEFAULT_JOINT_POSITION
from bt_manip.manipulation import GraspConfig, GraspPlanner
from bt_manip.manipulation.poses import resting_pose
from bt_manip.primitives.grasp import GraspQuery, search_grasp

# Level-4 hard start 1403 (`bench/hard_starts.py --seed 1000`): the cuboid lies 13.8 cm out, the
# goal is 14.3 cm out on the other side, 4.8 cm high and tilted. HoldableGoal moves it 6 mm in;
# from there no staging spot has a carry on to it, 26 mm in one has (docs/results.md).
START = (
    np.array([0.08615865, 0.10754917, 0.01]),
    np.array([0.0, 0.0, 0.97878335, 0.20489791]),
)
GOAL_POSITION = np.array([-0.06956482, -0.12523475, 0.04801125])
GOAL_ORIENTATION = np.array([0.67458284, 0.39979661, 0.04516126, 0.61891931])


def _moved_in(shift_m: float) -> move_cuboid.Pose:
    inward = -np.r_[GOAL_POSITION[:2], 0.0] / np.hypot(*GOAL_POSITION[:2])
    return move_cuboid.Pose(GOAL_POSITION + shift_m * inward, GOAL_ORIENTATION)


@pytest.mark.parametrize(
    ("shift_m", "kind"),
    [(0.006, "a relay: no spot has a carry on to the goal"), (0.026, "a carry on to the goal")],
)
def test_the_staging_answer_says_whether_the_spot_carries_on(shift_m: float, kind: str) -> None:
    goal = _moved_in(shift_m)
    answer = search_grasp(
        GraspPlanner(TriFingerKinematics()),
        GraspQuery(
            purpose="stage",
            config=GraspConfig(),
            pose=resting_pose(*START),
            joint_positions=np.array(DEFAULT_JOINT_POSITION, dtype=float),
            goal=goal,
            level=4,
            fingers="auto",
            onward_pair_offset_m=0.03,
        ),
    )
    assert answer.candidate is not None
    assert kind in answer.note
    spot = answer.writes["staging_pose"].position
    # towards the goal from where the cuboid lies, never further from it
    assert np.hypot(*(spot[:2] - goal.position[:2])) < np.hypot(*(START[0][:2] - goal.position[:2]))
