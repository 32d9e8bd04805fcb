"""Two fingers must not plan through each other.

Where the cuboid's long axis stands steeply, the paired fingertips are stacked one above the
other and the upper finger's lower link can come down onto the other's tip. The planner used to
check each finger against the cuboid only; such a carry was tracked with one finger pressed into
the other at the torque limit until the cuboid slipped (docs/results.md, "Where the points go").
"""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np
import pybullet
import pytest
from trifinger_simulation.tasks import move_cuboid

from bt_manip.control.kinematics import TriFingerKinematics
from bt_manip.manipulation import GraspPlanner
from bt_manip.manipulation.carry import plan_carry
from bt_manip.manipulation.collision import FINGER_PAIRS, FingerCollisionChecker

# Level-4 episode seed 54874886 (`bt-manip eval --levels 4 --episodes 13 --seed 0`), the
# cuboid put down at a staging spot 2.75 s in: its resting pose, the joints then, and the goal.
STAGED_POSE = (
    np.array([-0.03344295, 0.03665445, 0.01]),
    np.array([-0.32120216, -0.62994378, -0.32120216, 0.62994378]),
)
STAGED_Q = np.array([0.67038216, 0.84890768, -1.57535016, 0.38209149, 0.55942625, -1.62307433,
                     0.0, 1.20000269, -2.00000125])  # fmt: skip
GOAL = move_cuboid.Pose(
    np.array([-0.06525144, 0.06202078, 0.05364972]),
    np.array([-0.84827229, 0.42327982, -0.11733100, 0.29580695]),
)
# The joints 5.8 s into that episode run with the direct carry the check now refuses: finger 0's
# lower link pressed onto finger 2's tip.
FINGERS_MEET_Q = np.array([0.61627233, 0.74690758, -1.275575, 0.42993467, 0.1847344,
                           -1.35433297, -0.09643035, 0.63313039, -1.53594469])  # fmt: skip


@pytest.fixture(scope="module")
def checker() -> Iterator[FingerCollisionChecker]:
    with FingerCollisionChecker() as each:
        yield each


def test_fingers_apart_at_the_default_position(checker: FingerCollisionChecker) -> None:
    gaps = checker.finger_clearance(TriFingerKinematics.DEFAULT_Q, max_distance_m=0.02)
    assert gaps.shape == (len(FINGER_PAIRS),)
    np.testing.assert_array_equal(gaps, 0.02)  # every pair farther apart than 2 cm


def test_fingers_that_meet_overlap(checker: FingerCollisionChecker) -> None:
    gaps = dict(zip(FINGER_PAIRS, checker.finger_clearance(FINGERS_MEET_Q), strict=True))
    assert gaps[(0, 2)] < 0.0, gaps
    assert gaps[(0, 1)] > 0.004 and gaps[(1, 2)] > 0.004, gaps


def test_a_carry_with_fingers_through_each_other_is_refused() -> None:
    """Without the check the planner finds a carry whose waypoints put two fingers inside each
    other; with it, it finds none for the 2 cm pinch and says why."""
    planner = GraspPlanner(TriFingerKinematics())
    unchecked = GraspPlanner(
        planner.kinematics, collision_checker=planner.collision_checker, finger_clearance_m=-1.0
    )
    plan = plan_carry(unchecked, STAGED_POSE, STAGED_Q, GOAL, 4, "three")
    assert plan.found
    grasp, q_seed = plan.candidate.grasp, plan.candidate.joint_positions
    overlaps = []
    for position, orientation in plan.waypoints:
        targets = grasp.tip_centres_world(position, orientation, standoff_m=planner.CHECK_GAP_M)
        ik = unchecked._ik(grasp, targets, q_seed)
        q_seed = ik.q
        overlaps.append(planner.collision_checker.finger_clearance(ik.q).min())
    assert min(overlaps) < 0.0, overlaps

    refused = plan_carry(planner, STAGED_POSE, STAGED_Q, GOAL, 4, "three")
    assert not refused.found
    assert refused.report.rejected.get("fingers hit each other", 0) > 0, refused.report.rejected


def test_clearance_equals_one_query_per_link(checker: FingerCollisionChecker) -> None:
    """``clearance`` asks pybullet once for all links: the same distances as asking per link,
    near the fingertips at random joints and cuboid orientations."""
    kinematics = TriFingerKinematics()
    client, robot, box = checker._client, checker._robot, checker._box
    rng = np.random.default_rng(2)
    close = 0
    for _ in range(200):
        q = rng.uniform(kinematics.JOINT_LOWER, kinematics.JOINT_UPPER)
        position = kinematics.tip_positions(q)[rng.integers(3)] + rng.normal(0.0, 0.02, 3)
        orientation = rng.normal(size=4)
        orientation /= np.linalg.norm(orientation)
        result = checker.clearance(q, position, orientation)
        expected = np.full((3, 2), 0.05)
        for finger, links in enumerate(checker._finger_links):
            for index, link in enumerate(links):
                column = 1 if index == len(links) - 1 else 0
                for point in pybullet.getClosestPoints(
                    robot, box, 0.05, link, -1, physicsClientId=client
                ):
                    expected[finger, column] = min(expected[finger, column], point[8])
        assert np.array_equal(result, expected)
        close += (expected < 0.05).any()
    assert close > 150  # the cuboid was near some link in most of them
