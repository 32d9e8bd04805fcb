"""Recovery on the real simulator: pulling a cuboid off the arena wall, and the level-1 watch.

* WallDrag / WallRoll: the cuboid lies flat 17.5 cm from the centre with its long axis along the
  wall (outside the 15.26 cm that initial-pose files allow, so the test hands the pose to the
  platform directly). WallDrag at azimuth 30 deg (two fingers reach both end faces there) must
  move the true centre at least 25 mm inwards within 5 s; WallRoll at azimuth 90 deg (only
  finger 0 reaches there) at least 8 mm within 6 s (measured 12 mm: the roll does not complete
  the quarter turn, see docs/primitives.md).
* Push towards the goal: a cuboid 10 cm out, its long axis about along the wall, and a goal 15
  cm out on the table (where level 1 missed a goal: no pinch reaches round the cuboid there);
  pushes along the faces that point at the goal must bring the true centre within 3 mm (xy)
  within 8 pushes (what it takes: docs/primitives.md, "Push").
* Push towards the centre that cannot move the cuboid inwards: the start of a level-2 episode
  that missed (seed 1317565695 of the 50 new ones), the cuboid 15.2 cm out with an end against
  the wall, long axis 40 deg off the radius; the push slides it along the wall. Push must fail
  with ``object_not_moved`` (the tree then tries the wall primitives) instead of succeeding.
* A cuboid that turns in the grasp: level 4, seed 54874886 (of the project's 13), with the
  planner's finger clearance off: its direct carry is then planned with finger 0's lower link
  coming down onto finger 2's tip in the turn, and the cuboid turns in the grasp (what the
  clearance was made for, docs/results.md). Reposition, watching the long axis
  (``slip_angle_rad`` in the level-4 tree), must fail with ``object_slipped`` and let go, so the
  tree grasps again, within the first 10 s.
* A goal no 2 cm pinch can hold: level 4, seed 2734018059 of the new 50 (goal 7.3 cm out, 4.6
  cm high, long axis tilted 41 deg). With the pair 2 cm off the face centre a finger link is
  inside the cuboid at the goal at every roll, and the tree cycled for 120 s; the level-4 tree's
  fallback grasp with the pair 3 cm out ("Grasp wide") must take over and hold the cuboid at
  the goal (the results.md criterion) by 12 s.
* A goal no pinch can hold at all: level 4, seed 2328671920 of the new 50 (goal 14.4 cm out,
  5.8 cm high, long axis tilted 18 deg; in the evaluation the tree cycled for 120 s and ended
  84 mm off). ``HoldableGoal`` moves the carry's end inwards to the first pose that pinches
  hold at 3 of the carry's 8 end orientations (12 mm); from where the cuboid lay after the
  tree's pushes in a run of that episode (7.8 cm out), the tree must hold it there (within the
  3 cm the node may move it, at the goal's height and long axis) by 16 s (measured: 13 s).
* Level 1: after the tree has put the cuboid down at the goal and let go, a knock at 6 s
  (``FaultConfig(drop_at_s=6, knock_horizontal_mps=0.45)``, ~1 cm on the table) moves it; the
  tree, which keeps watching, must put it back: final true xy error < 3 mm, and the tree is
  still RUNNING at the end.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

import bt_manip.episodes.episode as episode_module
from bt_manip.control.rotations import axis_angle_quaternion
from bt_manip.episodes.episode import run_episode
from bt_manip.episodes.success import final_errors, is_success
from bt_manip.framework.runner import EpisodeResult
from bt_manip.manipulation.collision import FingerCollisionChecker
from bt_manip.sim.faults import FaultConfig
from bt_manip.task import cuboid
from bt_manip.task import goals as task

TREES = Path(__file__).parent / "trees"
WALL_RADIUS_M = 0.175
CENTRE_GOAL = task.Goal(1, task.Pose(np.array([0.0, 0.0, 0.01]), np.array([0.0, 0.0, 0.0, 1.0])))


def _against_the_wall(azimuth_deg: float) -> task.Pose:
    azimuth = math.radians(azimuth_deg)
    return task.Pose(
        np.array(
            [
                WALL_RADIUS_M * math.cos(azimuth),
                WALL_RADIUS_M * math.sin(azimuth),
                cuboid.RESTING_HEIGHT_M,
            ]
        ),
        axis_angle_quaternion([0.0, 0.0, 1.0], azimuth),  # long axis along the wall
    )


@pytest.mark.parametrize(
    ("tree", "azimuth_deg", "duration_s", "min_inwards_mm"),
    [
        pytest.param("wall_drag", 30.0, 5.0, 25.0, id="WallDrag_az30"),
        pytest.param("wall_roll", 90.0, 6.0, 8.0, id="WallRoll_az90"),
    ],
)
def test_wall_primitives_move_a_cuboid_off_the_wall(
    tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch,
    tree: str,
    azimuth_deg: float,
    duration_s: float,
    min_inwards_mm: float,
) -> None:
    pose = _against_the_wall(azimuth_deg)
    monkeypatch.setattr(episode_module, "read_initial_pose", lambda _path: pose)
    goal_file = tmp_path / "goal.json"
    task.write_goal_file(goal_file, CENTRE_GOAL)
    result = run_episode(
        goal_file=goal_file,
        init_file=tmp_path / "unused.json",
        seed=0,
        duration_s=duration_s,
        tree=TREES / f"{tree}.yaml",
    )
    assert result.ok, result.error
    start, end = result.object_position[0], result.object_position[-1]
    inwards_mm = (np.linalg.norm(start[:2]) - np.linalg.norm(end[:2])) * 1e3
    print(
        f"{tree}: centre {np.linalg.norm(start[:2]) * 1e3:.1f} -> "
        f"{np.linalg.norm(end[:2]) * 1e3:.1f} mm from the middle; {result.tree_status}"
    )
    assert result.tree_status == "SUCCESS", result.timeline
    assert inwards_mm >= min_inwards_mm
    assert abs(end[2] - cuboid.RESTING_HEIGHT_M) < 0.002  # lying flat on the table again


def _run_from(
    tmp_path: Path, start: task.Pose, goal: task.Goal, tree: str, duration_s: float
) -> EpisodeResult:
    """An episode of a test tree from a given start pose and goal (files in ``tmp_path``)."""
    task.write_goal_file(tmp_path / "goal.json", goal)
    task.write_pose_file(tmp_path / "init.json", start)
    result = run_episode(
        goal_file=tmp_path / "goal.json",
        init_file=tmp_path / "init.json",
        seed=0,
        duration_s=duration_s,
        tree=TREES / f"{tree}.yaml",
    )
    assert result.ok, result.error
    return result


def test_pushes_bring_the_cuboid_to_a_far_goal_on_the_table(tmp_path: Path) -> None:
    goal = task.Goal(1, task.Pose(np.array([-0.016, 0.150, 0.01]), np.array([0.0, 0.0, 0.0, 1.0])))
    start = task.Pose(
        np.array([-0.03, 0.10, cuboid.RESTING_HEIGHT_M]),
        axis_angle_quaternion([0.0, 0.0, 1.0], math.radians(-70.0)),
    )
    result = _run_from(tmp_path, start, goal, "push_to_goal", 25.0)
    error_mm = np.linalg.norm(result.object_position[-1][:2] - goal.pose.position[:2]) * 1e3
    print(f"push to goal: {error_mm:.1f} mm from the goal at the end; {result.tree_status}")
    assert result.tree_status == "SUCCESS"
    assert error_mm < 3.0


def test_a_push_that_slides_the_cuboid_along_the_wall_fails(tmp_path: Path) -> None:
    start = task.Pose(
        np.array([-0.13120880864790344, -0.07597985014665495, cuboid.RESTING_HEIGHT_M]),
        np.array([-0.6958303527788612, 0.1257780591027133, 0.6958303527788612, 0.1257780591027133]),
    )
    result = _run_from(tmp_path, start, CENTRE_GOAL, "push_centre", 5.0)
    (push,) = [e for e in result.timeline if e.path == "push_centre"]  # the root: Push
    begin, end = result.object_position[0], result.object_position[-1]
    inwards_mm = (np.linalg.norm(begin[:2]) - np.linalg.norm(end[:2])) * 1e3
    print(f"push: {push.status} {push.reason} {push.message}; {inwards_mm:.1f} mm inwards")
    assert inwards_mm < 15.0  # a quarter of the 6 cm asked: the case the check is for
    assert (push.status, push.reason) == ("FAILURE", "object_not_moved")


def test_level4_lets_go_of_a_cuboid_that_turned_in_the_grasp(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """A carry planned with one finger's links through another's turns the cuboid in the grasp
    (54874886, where that was found). The planner no longer plans such grasps
    (``GraspPlanner.finger_clearance_m``); with the finger clearance off again, this episode's
    direct carry turns the cuboid, and Reposition's slip check lets go."""
    monkeypatch.setattr(
        FingerCollisionChecker,
        "finger_clearance",
        lambda self, q, max_distance_m=0.02: np.full(3, max_distance_m),
    )
    result = run_episode(level=4, seed=54874886, duration_s=10.0)
    assert result.ok, result.error
    slips = [
        e
        for e in result.timeline
        if e.path.endswith("/Reposition") and e.reason == "object_slipped"
    ]
    print([(e.end_s, e.message) for e in slips])
    assert slips, "no slip detected"
    assert result.tree_status == "RUNNING"


def test_level4_holds_a_tilted_goal_with_the_wide_pair() -> None:
    result = run_episode(level=4, seed=2734018059, duration_s=12.0)
    assert result.ok, result.error
    wide = [e for e in result.timeline if e.path.endswith("/Grasp wide")]
    assert any(e.status == "SUCCESS" for e in wide), wide
    errors = final_errors(result.to_dict())
    print(errors)
    assert is_success(4, errors)


def test_level4_holds_a_far_goal_from_the_nearest_holdable_pose(tmp_path: Path) -> None:
    goal = task.Goal(
        4,
        task.Pose(
            np.array([-0.0363656408793752, -0.1396009499255516, 0.05838046761060545]),
            np.array(
                [0.2678414488761346, 0.18368413451148546, 0.943216783526893, -0.0697366206944514]
            ),
        ),
    )
    start = task.Pose(
        np.array([-0.05501837, -0.05488138, cuboid.RESTING_HEIGHT_M]),
        np.array([0.0, 0.0, 0.955813762, -0.293972877]),
    )
    task.write_goal_file(tmp_path / "goal.json", goal)
    task.write_pose_file(tmp_path / "init.json", start)
    result = run_episode(
        goal_file=tmp_path / "goal.json", init_file=tmp_path / "init.json", seed=0, duration_s=16.0
    )
    assert result.ok, result.error
    (chosen, *_) = [e for e in result.timeline if e.path.endswith("/HoldableGoal")]
    errors = final_errors(result.to_dict())
    print(chosen.message, errors)
    assert "inwards" in chosen.message
    # held at the carry's end: at most HoldableGoal's 3 cm inwards of the goal, at its height and
    # with its long axis (the evaluation's episode ended 84 mm / 48 mm / 20 deg off)
    assert errors["xy_error_m"] < 0.03 + 0.002
    assert errors["z_error_m"] < 0.002
    assert errors["axis_error_deg"] < 5.0


def test_level1_puts_a_knocked_cuboid_back(tmp_path: Path) -> None:
    goal = task.Goal(1, task.Pose(np.array([-0.03, 0.0, 0.01]), np.array([0.0, 0.0, 0.0, 1.0])))
    goal_file, init_file = tmp_path / "goal.json", tmp_path / "init.json"
    task.write_goal_file(goal_file, goal)
    task.write_pose_file(
        init_file,
        task.Pose(
            np.array([0.04, 0.03, cuboid.RESTING_HEIGHT_M]),
            axis_angle_quaternion([0.0, 0.0, 1.0], 0.5),
        ),
    )
    knock_s = 6.0
    result = run_episode(
        goal_file=goal_file,
        init_file=init_file,
        seed=0,
        duration_s=12.0,
        tree="level1",
        faults=FaultConfig(drop_at_s=knock_s, knock_horizontal_mps=0.45, knock_downward_mps=0.0),
    )
    assert result.ok, result.error
    positions = result.object_position
    k = round(knock_s * 1000)
    before_mm = np.linalg.norm(positions[k - 1, :2] - goal.pose.position[:2]) * 1e3
    moved_mm = np.linalg.norm(positions[k + 500, :2] - positions[k - 1, :2]) * 1e3
    final_mm = np.linalg.norm(positions[-1, :2] - goal.pose.position[:2]) * 1e3
    print(
        f"before the knock {before_mm:.2f} mm, knocked {moved_mm:.1f} mm, final {final_mm:.2f} mm"
    )
    assert before_mm < 6.0  # released at the goal before the knock
    assert moved_mm > 8.0  # the knock moved it about 1 cm
    regrasps = [e for e in result.timeline if e.path.endswith("/Grasp") and e.start_s > knock_s]
    assert regrasps, "no grasp after the knock"
    assert final_mm < 3.0
    assert result.tree_status == "RUNNING"  # still watching
