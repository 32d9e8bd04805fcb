"""Tests of goal / initial-pose sampling, scoring and the task files."""

from __future__ import annotations

import json

import numpy as np
import pybullet
import pytest
from scipy.spatial.transform import Rotation
from trifinger_simulation import collision_objects
from trifinger_simulation.tasks import move_cuboid

from bt_manip.task import cuboid
from bt_manip.task import goals as task
from bt_manip.task.goals import Goal, Pose, TaskFileError


def test_cuboid_constants_match_move_cuboid():
    np.testing.assert_array_equal(cuboid.SIZE_M, move_cuboid._CUBOID_SIZE)
    assert cuboid.RESTING_HEIGHT_M == move_cuboid._min_height == task.MIN_GOAL_HEIGHT_M
    assert task.EPISODE_STEPS == 120_000 and task.ARENA_RADIUS_M == 0.195


def test_cuboid_contact_constants_match_collision_objects_cuboid():
    client = pybullet.connect(pybullet.DIRECT)
    try:
        body = collision_objects.Cuboid(
            position=[0.0, 0.0, 0.01],
            orientation=[0.0, 0.0, 0.0, 1.0],
            half_extents=cuboid.HALF_SIZE_M,
            mass=cuboid.MASS_KG,
            pybullet_client_id=client,
        )
        info = pybullet.getDynamicsInfo(body._object_id, -1, physicsClientId=client)
        pybullet.removeBody(body._object_id, physicsClientId=client)
        body._pybullet_client_id = -1  # its __del__ must not touch a reused client id
    finally:
        pybullet.disconnect(physicsClientId=client)
    mass, lateral, restitution, spinning = info[0], info[1], info[5], info[7]
    assert mass == cuboid.MASS_KG
    assert lateral == cuboid.LATERAL_FRICTION
    assert restitution == cuboid.RESTITUTION
    assert spinning == cuboid.SPINNING_FRICTION


def test_goal_sampling_is_reproducible_and_leaves_move_cuboid_untouched():
    official_random = move_cuboid.random
    for level in task.LEVELS:
        first = task.sample_goal(level, np.random.default_rng(11))
        again = task.sample_goal(level, np.random.default_rng(11))
        np.testing.assert_array_equal(first.pose.position, again.pose.position)
        np.testing.assert_array_equal(first.pose.orientation, again.pose.orientation)
        assert first.level == level
    assert move_cuboid.random is official_random
    rng = np.random.default_rng(5)
    consecutive = [task.sample_goal(1, rng).pose.position for _ in range(3)]
    assert len({tuple(p) for p in consecutive}) == 3
    with pytest.raises(ValueError, match="level"):
        task.sample_goal(5, rng)
    with pytest.raises(TypeError, match="rng"):
        task.sample_goal(1, 42)


def test_sampled_goals_follow_the_level_definitions():
    rng = np.random.default_rng(0)
    for _ in range(200):
        goals = {level: task.sample_goal(level, rng) for level in task.LEVELS}
        for goal in goals.values():
            move_cuboid.validate_goal(goal.pose)
        assert goals[1].pose.position[2] == pytest.approx(0.01)
        np.testing.assert_allclose(goals[2].pose.position, [0.0, 0.0, 0.06])
        assert 0.01 <= goals[3].pose.position[2] <= 0.1
        assert 0.0424 <= goals[4].pose.position[2] <= 0.1


def test_initial_poses_lie_flat_on_a_long_face_inside_the_arena():
    rng = np.random.default_rng(2)
    poses = [task.sample_initial_pose(rng) for _ in range(500)]
    down_faces = set()
    yaws = []
    for pose in poses:
        assert pose.position[2] == 0.01
        assert np.linalg.norm(pose.position[:2]) <= task.MAX_CENTRE_DISTANCE_M
        corners = move_cuboid.get_cube_corner_positions(pose)
        np.testing.assert_allclose(corners[:, 2].min(), 0.0, atol=1e-12)  # on the table
        axis = task.long_axis(pose.orientation)
        assert abs(axis[2]) < 1e-9  # long axis horizontal: lying on a long face
        rotation = Rotation.from_quat(pose.orientation)
        down_faces.add(tuple(np.round(rotation.inv().apply([0, 0, -1])).astype(int)))
        yaws.append(np.arctan2(axis[1], axis[0]))
        task.initial_pose_from_dict(task.pose_to_dict(pose))  # passes the file validation
    assert down_faces == {(1, 0, 0), (-1, 0, 0), (0, 0, 1), (0, 0, -1)}
    assert np.histogram(yaws, bins=8, range=(-np.pi, np.pi))[0].min() > 35
    radii = np.linalg.norm([p.position[:2] for p in poses], axis=1)
    # uniform in the disc: half of the samples inside radius R / sqrt(2)
    assert np.mean(radii < task.MAX_CENTRE_DISTANCE_M / np.sqrt(2)) == pytest.approx(0.5, abs=0.06)
    again = task.sample_initial_pose(np.random.default_rng(2))
    np.testing.assert_array_equal(again.orientation, poses[0].orientation)


def test_evaluate_matches_the_documented_cost():
    goal = Goal(level=3, pose=Pose(np.array([0.0, 0.0, 0.05]), np.array([0, 0, 0, 1.0])))
    pose = Pose(np.array([0.039, 0.0, 0.04]), np.array([0, 0, 0, 1.0]))
    assert task.evaluate(goal, pose) == pytest.approx((0.039 / 0.39 + 0.01 / 0.1) / 2)
    assert task.evaluate(goal.pose, pose, level=3) == task.evaluate(goal, pose)
    with pytest.raises(ValueError, match="level"):
        task.evaluate(goal.pose, pose)
    with pytest.raises(ValueError, match="contradicts"):
        task.evaluate(goal, pose, level=4)
    # level 4: rotation about the long axis is free, an end-to-end flip costs pi
    level4 = Goal(level=4, pose=Pose(np.array([0.0, 0.0, 0.05]), np.array([0, 0, 0, 1.0])))
    about_long_axis = Rotation.from_euler("y", 1.0).as_quat()
    flipped = Rotation.from_euler("x", np.pi).as_quat()
    tilted = Rotation.from_euler("z", 0.3).as_quat()
    at_goal = np.array([0.0, 0.0, 0.05])
    assert task.evaluate(level4, Pose(at_goal, about_long_axis)) == pytest.approx(0.0, abs=1e-9)
    assert task.evaluate(level4, Pose(at_goal, flipped)) == pytest.approx(0.5)
    assert task.long_axis_angle_error([0, 0, 0, 1], tilted) == pytest.approx(0.3)
    assert task.evaluate(level4, Pose(at_goal, tilted)) == pytest.approx(0.3 / np.pi / 2)
    np.testing.assert_allclose(task.long_axis(tilted), [-np.sin(0.3), np.cos(0.3), 0.0])


def test_goal_and_pose_files_round_trip(tmp_path):
    rng = np.random.default_rng(9)
    goal = task.sample_goal(4, rng)
    goal_file = tmp_path / "goal.json"
    task.write_goal_file(goal_file, goal)
    data = json.loads(goal_file.read_text())
    assert set(data) == {"difficulty", "goal"} and data["difficulty"] == 4
    assert set(data["goal"]) == {"position", "orientation"}
    loaded = task.read_goal_file(goal_file)
    assert loaded.level == 4
    np.testing.assert_array_equal(loaded.pose.position, goal.pose.position)
    np.testing.assert_allclose(loaded.pose.orientation, goal.pose.orientation, atol=1e-15)
    pose = task.sample_initial_pose(rng)
    pose_file = tmp_path / "initial_pose.json"
    task.write_pose_file(pose_file, pose)
    loaded_pose = task.read_pose_file(pose_file)
    np.testing.assert_array_equal(loaded_pose.position, pose.position)
    np.testing.assert_allclose(loaded_pose.orientation, pose.orientation, atol=1e-15)


GOOD_GOAL = {"difficulty": 3, "goal": {"position": [0.0, 0.05, 0.05], "orientation": [0, 0, 0, 1]}}


def _with(goal_fields=None, **top):
    data = json.loads(json.dumps(GOOD_GOAL))
    data.update(top)
    data["goal"].update(goal_fields or {})
    return json.dumps(data)


BAD_GOAL_FILES = {
    "truncated": (json.dumps(GOOD_GOAL)[:-7], "invalid JSON at line 1"),
    "not an object": ("[1, 2]", "expected a JSON object"),
    "no difficulty": (json.dumps({"goal": GOOD_GOAL["goal"]}), "missing field 'difficulty'"),
    "unknown difficulty": (_with(difficulty=7), "'difficulty' must be one of"),
    "difficulty as text": (_with(difficulty="3"), "'difficulty' must be one of"),
    "no goal": (json.dumps({"difficulty": 2}), "missing field 'goal'"),
    "short position": (_with({"position": [0.0, 0.1]}), "'goal.position' must be a list of 3"),
    "NaN position": (
        _with({"position": [0.0, float("nan"), 0.05]}),
        "'goal.position' contains NaN",
    ),
    "text in position": (_with({"position": [0.0, "a", 0.05]}), "'goal.position' must contain"),
    "no orientation": (
        json.dumps({"difficulty": 3, "goal": {"position": [0, 0, 0.05]}}),
        "missing field 'goal.orientation'",
    ),
    "long quaternion": (_with({"orientation": [0, 0, 0, 1, 0]}), "'goal.orientation' must be"),
    "zero quaternion": (_with({"orientation": [0, 0, 0, 0]}), "'goal.orientation' is a zero"),
    "outside arena": (_with({"position": [0.16, 0.0, 0.05]}), "'goal.position' is not a valid"),
    "below table": (_with({"position": [0.0, 0.0, 0.005]}), "'goal.position' is not a valid"),
    "above range": (_with({"position": [0.0, 0.0, 0.2]}), "'goal.position' is not a valid"),
    "corner in table": (
        _with({"position": [0.0, 0.0, 0.02], "orientation": [0.7071068, 0, 0, 0.7071068]}),
        "'goal' is not a valid goal: Position of a corner is too low",
    ),
}


@pytest.mark.parametrize("case", sorted(BAD_GOAL_FILES))
def test_bad_goal_files_raise_task_file_error_naming_file_and_field(tmp_path, case):
    text, expected = BAD_GOAL_FILES[case]
    path = tmp_path / "goal.json"
    path.write_text(text)
    with pytest.raises(TaskFileError, match="goal.json") as error:
        task.read_goal_file(path)
    message = str(error.value)
    assert expected in message and "\n" not in message and str(path) in message
    assert isinstance(error.value, ValueError)


BAD_POSE_FILES = {
    "outside arena": ({"position": [0.0, 0.18, 0.01], "orientation": [0, 0, 0, 1]}, "outside"),
    "below table": ({"position": [0.0, 0.0, 0.005], "orientation": [0, 0, 0, 1]}, "5.0 mm below"),
    "standing upright in the floor": (
        {"position": [0.0, 0.0, 0.01], "orientation": [0.7071068, 0, 0, 0.7071068]},
        "30.0 mm below",
    ),
    "zero quaternion": ({"position": [0, 0, 0.01], "orientation": [0, 0, 0, 0]}, "zero quat"),
    "three-element quaternion": (
        {"position": [0, 0, 0.01], "orientation": [0, 0, 1]},
        "'orientation' must be a list of 4",
    ),
    "infinite position": (
        {"position": [0, float("inf"), 0.01], "orientation": [0, 0, 0, 1]},
        "'position' contains NaN or infinity",
    ),
}


@pytest.mark.parametrize("case", sorted(BAD_POSE_FILES))
def test_bad_pose_files_raise_task_file_error(tmp_path, case):
    data, expected = BAD_POSE_FILES[case]
    path = tmp_path / "initial_pose.json"
    path.write_text(json.dumps(data))
    with pytest.raises(TaskFileError, match=expected) as error:
        task.read_pose_file(path)
    assert str(path) in str(error.value)


def test_missing_file_is_reported(tmp_path):
    with pytest.raises(TaskFileError, match="cannot read file"):
        task.read_goal_file(tmp_path / "nope.json")


def test_rotation_matrix_is_scipys():
    """cuboid.rotation_matrix, written out for speed, gives scipy's matrix (unit and non-unit
    quaternions) and refuses the zero quaternion as scipy does."""
    rng = np.random.default_rng(4)
    quaternions = rng.normal(size=(2000, 4))
    quaternions[:1000] /= np.linalg.norm(quaternions[:1000], axis=1, keepdims=True)
    for q in quaternions:
        expected = Rotation.from_quat(q).as_matrix()
        assert np.abs(cuboid.rotation_matrix(q) - expected).max() < 1e-15
    with pytest.raises(ValueError, match="zero quaternion"):
        cuboid.rotation_matrix([0.0, 0.0, 0.0, 0.0])
