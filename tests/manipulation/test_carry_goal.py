"""``nearest_holdable_goal``: the goal where a pinch holds it, else the nearest pose inwards."""

from __future__ import annotations

import numpy as np
import pytest
from trifinger_simulation.tasks import move_cuboid

from bt_manip.control.kinematics import TriFingerKinematics
from bt_manip.manipulation import GraspConfig, GraspPlanner, nearest_holdable_goal
from bt_manip.manipulation.carry import carry_orientations
from bt_manip.manipulation.carry_goal import poses_before_the_tilt
from bt_manip.task import cuboid

# The goal of level-4 evaluation episode seed 1533321145 (`bt-manip eval --seed 20261221`):
# 15.2 cm out, 7.8 cm high, the long axis tilted 72 deg. No three-finger pinch, 2 or 3 cm pair,
# reaches the cuboid there (docs/results.md).
FAR_GOAL = move_cuboid.Pose(
    np.array([0.14211957, 0.05491550, 0.07780077]),
    np.array([-0.32639370, 0.53135758, 0.73805034, -0.25769744]),
)
NEAR_GOAL = move_cuboid.Pose(np.array([0.03, -0.02, 0.07]), np.array([0.0, 0.0, 0.0, 1.0]))


@pytest.fixture(scope="module")
def planner() -> GraspPlanner:
    return GraspPlanner(TriFingerKinematics())


@pytest.fixture(scope="module")
def q0() -> np.ndarray:
    return np.array(TriFingerKinematics.DEFAULT_Q, dtype=float)


def _holdable(planner: GraspPlanner, position: np.ndarray, orientation: np.ndarray, q0) -> bool:
    return any(
        each.holds(position, o, q0)
        for each in (planner, planner.with_config(GraspConfig(pair_offset_m=0.03)))
        for o in carry_orientations(orientation, orientation, 4)
    )


def test_a_holdable_goal_is_kept(planner: GraspPlanner, q0: np.ndarray) -> None:
    answer = nearest_holdable_goal(planner, NEAR_GOAL, q0, level=4, pair_offsets_m=(0.03,))
    assert answer.holdable and answer.shift_m == 0.0
    np.testing.assert_array_equal(answer.position, NEAR_GOAL.position)
    np.testing.assert_array_equal(answer.orientation, NEAR_GOAL.orientation)


def test_a_far_goal_moves_inwards_to_the_first_holdable_pose(
    planner: GraspPlanner, q0: np.ndarray
) -> None:
    step = 0.003
    answer = nearest_holdable_goal(
        planner, FAR_GOAL, q0, level=4, pair_offsets_m=(0.03,), max_shift_m=0.03, step_m=step
    )
    assert answer.holdable and 0.0 < answer.shift_m <= 0.03
    assert _holdable(planner, answer.position, answer.orientation, q0)
    # straight inwards: same height and orientation, the xy radius smaller by the shift
    assert answer.position[2] == FAR_GOAL.position[2]
    np.testing.assert_array_equal(answer.orientation, FAR_GOAL.orientation)
    radius = np.hypot(*FAR_GOAL.position[:2])
    assert np.hypot(*answer.position[:2]) == pytest.approx(radius - answer.shift_m, abs=1e-9)
    # ... and the pose one step further out is not holdable (the first shift that is, is taken)
    inward = -FAR_GOAL.position[:2] / radius
    one_out = FAR_GOAL.position + np.r_[(answer.shift_m - step) * inward, 0.0]
    assert not _holdable(planner, one_out, FAR_GOAL.orientation, q0)


def test_nothing_holdable_within_the_limit_keeps_the_goal(
    planner: GraspPlanner, q0: np.ndarray
) -> None:
    answer = nearest_holdable_goal(planner, FAR_GOAL, q0, level=4, max_shift_m=0.0)
    assert not answer.holdable
    np.testing.assert_array_equal(answer.position, FAR_GOAL.position)


def test_the_search_can_start_further_in(planner: GraspPlanner, q0: np.ndarray) -> None:
    first = nearest_holdable_goal(planner, FAR_GOAL, q0, level=4, pair_offsets_m=(0.03,))
    start = first.shift_m + 0.01  # as HoldableGoal's next cycle with shift_per_cycle_m 0.01
    later = nearest_holdable_goal(
        planner, FAR_GOAL, q0, level=4, pair_offsets_m=(0.03,), start_shift_m=start
    )
    assert later.holdable and start <= later.shift_m <= start + 0.03
    radius = np.hypot(*FAR_GOAL.position[:2])
    assert np.hypot(*later.position[:2]) == pytest.approx(radius - later.shift_m, abs=1e-9)
    assert _holdable(planner, later.position, later.orientation, q0)
    # only the start tried (max_shift_m 0), and nothing holds there: the goal moved by the start
    none = nearest_holdable_goal(
        planner, FAR_GOAL, q0, level=4, pair_offsets_m=(0.03,), max_shift_m=0.0, start_shift_m=0.006
    )
    assert not none.holdable and none.shift_m == 0.006
    assert np.hypot(*none.position[:2]) == pytest.approx(radius - 0.006, abs=1e-9)


@pytest.mark.parametrize(
    ("name", "value"),
    [("max_shift_m", -0.01), ("step_m", 0.0), ("min_orientations", 0), ("start_shift_m", 0.2)],
)
def test_bad_arguments_say_which(planner: GraspPlanner, q0, name: str, value: float) -> None:
    with pytest.raises(ValueError, match=name):
        nearest_holdable_goal(planner, NEAR_GOAL, q0, level=4, **{name: value})


def test_holds_refuses_auto(planner: GraspPlanner, q0: np.ndarray) -> None:
    with pytest.raises(ValueError, match="fingers"):
        planner.holds(NEAR_GOAL.position, NEAR_GOAL.orientation, q0, fingers="auto")


# The goal of level-4 evaluation episode seed 3154331922: 11.7 cm out, 5.4 cm high, tilted. A
# pinch holds it at 4 of the 8 rolls, but not the cuboid lying flat above it, where the carry
# tilts it; every carry to it failed for 100 s (docs/results.md).
PRE_TILT_GOAL = move_cuboid.Pose(
    np.array([0.10359084, 0.05519321, 0.05359927]),
    np.array([-0.12345098, 0.74356831, 0.14328047, 0.64135539]),
)


def test_the_pose_before_the_tilt_must_hold_too(planner: GraspPlanner, q0: np.ndarray) -> None:
    (before,) = poses_before_the_tilt(PRE_TILT_GOAL.position, PRE_TILT_GOAL.orientation)
    position, orientation = before
    np.testing.assert_allclose(position[:2], PRE_TILT_GOAL.position[:2])
    assert position[2] >= PRE_TILT_GOAL.position[2]
    # flat: the long axis horizontal, along the goal's table projection
    axis, goal_axis = cuboid.long_axis(orientation), cuboid.long_axis(PRE_TILT_GOAL.orientation)
    assert abs(axis[2]) < 1e-9
    np.testing.assert_allclose(axis[:2], goal_axis[:2] / np.linalg.norm(goal_axis[:2]), atol=1e-9)

    wide = planner.with_config(GraspConfig(pair_offset_m=0.03))
    assert not any(each.holds(position, orientation, q0) for each in (planner, wide))
    assert _holdable(planner, PRE_TILT_GOAL.position, PRE_TILT_GOAL.orientation, q0)
    answer = nearest_holdable_goal(
        planner, PRE_TILT_GOAL, q0, level=4, pair_offsets_m=(0.03,), min_orientations=3
    )
    assert answer.holdable and answer.shift_m > 0.0


def test_a_flat_goal_has_no_pose_before_a_tilt() -> None:
    assert poses_before_the_tilt(NEAR_GOAL.position, NEAR_GOAL.orientation) == []
