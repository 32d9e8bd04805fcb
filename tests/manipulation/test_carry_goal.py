"""``nearest_holdable_goal``: the goal where a pinch holds it, else the nearest pose inwards."""

from __future__ import annotations

import numpy as np
import pytest
from trifinger_simulation.tasks import move_cuboid

from bt_manip.control.kinematics import TriFingerKinematics
from bt_manip.manipulation import GraspConfig, GraspPlanner, NearGoal, nearest_holdable_goal
from bt_manip.manipulation.carry import carry_orientations
from bt_manip.manipulation.carry_goal import _near_poses, poses_before_the_tilt
from bt_manip.task import cuboid
from bt_manip.task.goals import evaluate, long_axis_angle_error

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


# The goal of level-4 evaluation episode seed 3456339492 (`bt-manip eval --seed 20261221`):
# 14.5 cm out, 9.3 cm high. Straight inwards the first pose a pinch holds is 12 mm in, off the
# goal by the 1 cm criterion; 4 mm lower, it holds at the goal's xy (docs/results.md).
HIGH_WALL_GOAL = move_cuboid.Pose(
    np.array([0.11906624154948145, -0.08285994347689278, 0.09258469554939644]),
    np.array([0.5052168124899272, 0.2846155845993165, 0.8141234835972204, 0.03086899473960356]),
)


def _search(planner: GraspPlanner, goal, q0, near: NearGoal | None = None):
    return nearest_holdable_goal(
        planner, goal, q0, 4, "three", (0.02, 0.03), 0.03, 0.003, 3, 0.0, near
    )


def test_a_near_pose_is_taken_before_moving_further_in(planner: GraspPlanner, q0) -> None:
    straight = _search(planner, HIGH_WALL_GOAL, q0)
    assert straight.holdable and straight.shift_m > 0.01  # off the goal by the criterion
    near = _search(planner, HIGH_WALL_GOAL, q0, NearGoal(shift_m=0.009, height_m=0.008))
    assert near.holdable and not near.is_goal
    assert near.shift_m <= 0.009 and abs(near.height_offset_m) <= 0.008 and near.tilt_rad == 0.0
    radius = np.hypot(*HIGH_WALL_GOAL.position[:2])
    assert np.hypot(*near.position[:2]) == pytest.approx(radius - near.shift_m, abs=1e-9)
    assert near.position[2] == pytest.approx(HIGH_WALL_GOAL.position[2] + near.height_offset_m)
    np.testing.assert_array_equal(near.orientation, HIGH_WALL_GOAL.orientation)
    # it holds there (at 3 of the rolls, the search's own rule)
    wide = planner.with_config(GraspConfig(pair_offset_m=0.03))
    assert (
        sum(
            any(each.holds(near.position, o, q0) for each in (planner, wide))
            for o in carry_orientations(near.orientation, near.orientation, 4)
        )
        >= 3
    )


def test_near_poses_are_the_cheapest_in_the_box_first() -> None:
    goal = HIGH_WALL_GOAL
    radius = np.hypot(*goal.position[:2])
    inward = -np.r_[goal.position[:2], 0.0] / radius
    box = NearGoal(shift_m=0.006, height_m=0.008, tilt_rad=np.radians(12.0), max_poses=500)
    poses = _near_poses(goal, 4, box, [0.0, 0.003, 0.006], inward)
    costs = [evaluate(goal, move_cuboid.Pose(p.position, p.orientation), 4) for p in poses]
    assert poses[0].is_goal and costs == sorted(costs)
    for pose in poses:
        assert pose.shift_m <= 0.006 and abs(pose.height_offset_m) <= 0.008 + 1e-12
        tilt = long_axis_angle_error(goal.orientation, pose.orientation)
        assert tilt == pytest.approx(pose.tilt_rad, abs=1e-6) and tilt <= np.radians(12.0) + 1e-9
        offset = pose.position - goal.position - pose.shift_m * inward
        np.testing.assert_allclose(offset, [0.0, 0.0, pose.height_offset_m], atol=1e-12)
    # three shifts, five heights, the goal's orientation and tilts of 6 and 12 deg either way
    # about three axes (fewer where a turn is about the long axis)
    assert 3 * 5 < len(poses) <= 3 * 5 * 13
    capped = _near_poses(
        goal, 4, NearGoal(shift_m=0.006, height_m=0.008, max_poses=4), [0.0], inward
    )
    assert len(capped) == 4 and capped[0].is_goal


def test_near_poses_stay_out_of_the_table_and_untilted_below_level_4() -> None:
    on_table = move_cuboid.Pose(
        np.array([0.1, 0.0, cuboid.RESTING_HEIGHT_M]), np.array([0, 0, 0, 1.0])
    )
    box = NearGoal(height_m=0.008, tilt_rad=0.2, max_poses=500)
    poses = _near_poses(on_table, 1, box, [0.0], np.array([-1.0, 0.0, 0.0]))
    assert [p.height_offset_m for p in poses] == [0.0, 0.004, 0.008]  # none lower, none tilted


@pytest.mark.parametrize(
    ("name", "value"),
    [
        ("shift_m", -0.001),
        ("shift_m", 0.2),
        ("height_m", -1.0),
        ("tilt_rad", -0.1),
        ("height_step_m", 0.0),
        ("tilt_step_rad", 0.0),
        ("max_poses", 0),
    ],
)
def test_a_bad_near_box_says_which_field(name: str, value: float) -> None:
    with pytest.raises(ValueError, match=f"NearGoal.{name}"):
        NearGoal(**{name: value})


@pytest.mark.parametrize(("name", "value"), [("max_poses", True), ("height_m", "8 mm")])
def test_a_near_box_of_the_wrong_kind_says_which_field(name: str, value: object) -> None:
    with pytest.raises(TypeError, match=f"NearGoal.{name}"):
        NearGoal(**{name: value})
