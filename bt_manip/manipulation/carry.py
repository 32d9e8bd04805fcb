"""Carry planning: the object poses of a carry, and a grasp that reaches all of them.

A grasp is only as good as the motion it must survive: fingertips that reach the cuboid on the
table may not reach it 12 cm away or tilted. :func:`plan_carry` therefore plans the grasp
*together with* the carry's waypoints (:func:`carry_waypoints`), trying the target orientations
of :func:`carry_orientations` in order, and returns a typed :class:`CarryPlan`. When no grasp
reaches the goal from where the cuboid lies, :func:`staging_candidates` proposes spots nearer the
arena centre to relay it through.

Frames: world frame, metres, radians; quaternions xyzw.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.spatial.transform import Rotation

from bt_manip.manipulation.grasp_geometry import (
    GraspCandidate,
    GraspConfig,
    GraspPlanner,
    GraspSearchReport,
)
from bt_manip.manipulation.poses import Pose, aligned_orientation
from bt_manip.task import cuboid

TABLE_CLEARANCE_M = 0.008
"""How far above its resting height a cuboid on the table is lifted before it travels sideways
[m]: its lowest edge clears the table even when the grasp tilts it by a few degrees. A cuboid
already that high travels at its own height (no second lift). A higher lift costs time, and at
level 1, where the goal lies on the table, height error too (docs/results.md)."""
TILT_HEIGHT_M = 0.055
"""Lowest centre height at which the long axis may be tilted out of the table plane [m]:
half the length (0.04 m) plus margin."""

STAGING_RADII_M = (0.05, 0.08, 0.11)
"""Distances from the arena centre of the staging spots towards the goal [m]."""
MIN_STAGING_MOVE_M = 0.02
"""Staging spots closer than this to the cuboid are skipped (no progress) [m]."""

CARRY_ROLLS_RAD = (0.0, 0.5, -0.5, 1.0, -1.0, math.pi / 2, -math.pi / 2, math.pi)
"""Turns about the goal long axis tried for a level-4 carry target, in order [rad]."""
CARRY_YAWS_RAD = (0.0, math.pi / 4, -math.pi / 4, math.pi / 2, -math.pi / 2)
"""Turns about the vertical tried for a level 1-3 carry target (orientation is free), in order
[rad]."""

REUSE_POSITION_TOLERANCE_M = 0.001
"""A :class:`CarryCheck` answers a later question about a pose at most this far away [m]."""
REUSE_ANGLE_TOLERANCE_RAD = math.radians(1.0)
"""... and turned at most this much from its own [rad]."""

_TILT_THRESHOLD_RAD = math.radians(3.0)
"""A turn larger than this that is not about the vertical counts as a tilt."""


def carry_waypoints(
    start: Pose, goal_position: ArrayLike, goal_orientation: ArrayLike
) -> list[Pose]:
    """Object poses of a carry from ``start`` to the goal, avoiding the table.

    A cuboid on the table is first lifted to :data:`TABLE_CLEARANCE_M` above its resting
    height; it travels at least that high (or at its own height, when it is already higher) and
    is lowered onto a goal below the travel height at the end. A turn about the vertical happens
    during the travel; any other orientation change (a tilt) happens above the goal at
    :data:`TILT_HEIGHT_M` or higher, so a tilted cuboid's ends clear the table.

    Args:
        start: the object pose the carry starts from.
        goal_position: (3,) world [m].
        goal_orientation: (4,) xyzw, the orientation to arrive in.

    Returns:
        The poses to pass through after ``start``, the last one the goal.
    """
    start_position, start_orientation = (np.asarray(v, dtype=float) for v in start)
    goal_position = np.asarray(goal_position, dtype=float)
    goal_orientation = np.asarray(goal_orientation, dtype=float)
    clear_height = cuboid.RESTING_HEIGHT_M + TABLE_CLEARANCE_M
    travel_height = max(goal_position[2], start_position[2], clear_height)
    turn = (
        Rotation.from_quat(goal_orientation) * Rotation.from_quat(start_orientation).inv()
    ).as_rotvec()
    angle = float(np.linalg.norm(turn))
    tilts = angle > _TILT_THRESHOLD_RAD and abs(turn[2]) < math.cos(_TILT_THRESHOLD_RAD) * angle
    if tilts:
        travel_height = max(travel_height, TILT_HEIGHT_M)
    points: list[Pose] = []
    lifted = start_position.copy()
    lifted[2] = max(start_position[2], min(travel_height, clear_height))
    if lifted[2] > start_position[2] + 1e-4:
        points.append((lifted, start_orientation))
    above_goal = np.array([goal_position[0], goal_position[1], travel_height])
    points.append((above_goal, start_orientation if tilts else goal_orientation))
    if tilts:
        points.append((above_goal, goal_orientation))
    if travel_height > goal_position[2] + 1e-4:
        points.append((goal_position, goal_orientation))
    return points


def world_axis_yaw(orientation: ArrayLike) -> float:
    """Turn about the vertical [rad] that brings the long axis onto the nearest world axis
    (x or y, either sign), in ``[-pi/4, pi/4]``; 0 when the long axis is (nearly) vertical."""
    axis = cuboid.long_axis(np.asarray(orientation, dtype=float))
    if math.hypot(axis[0], axis[1]) < 1e-6:
        return 0.0
    yaw = math.atan2(axis[1], axis[0])
    quarter = math.pi / 2
    return round(yaw / quarter) * quarter - yaw


def carry_orientations(
    orientation: ArrayLike, goal_orientation: ArrayLike, level: int | None
) -> list[NDArray[np.float64]]:
    """Target orientations (xyzw) a carry may end in, best first.

    Levels 1-3 do not score the orientation: the current one first, then turned about the
    vertical by :data:`CARRY_YAWS_RAD` (a turn can bring the far side of the goal within reach).
    Level 1 leaves the cuboid on the table, where the simulator lets a resting cuboid creep at
    a speed that depends on its yaw (docs/results.md, ``bench/resting_creep.py``), so there the
    first candidate is the long axis turned onto the nearest world axis (:func:`world_axis_yaw`).
    At level 4 only the long axis is scored, so every orientation whose long axis is the goal's
    will do: the smallest rotation that aligns it, then that one turned about the goal long axis
    by :data:`CARRY_ROLLS_RAD`.
    """
    if level != 4:
        start = Rotation.from_quat(orientation)
        yaws = list(CARRY_YAWS_RAD)
        turn = world_axis_yaw(orientation) if level == 1 else 0.0
        if turn != 0.0:  # 0: the current orientation, already the next candidate
            yaws.insert(0, turn)
        return [(Rotation.from_euler("z", yaw) * start).as_quat() for yaw in yaws]
    aligned = Rotation.from_quat(aligned_orientation(orientation, goal_orientation))
    axis = cuboid.long_axis(np.asarray(goal_orientation, dtype=float))
    return [(Rotation.from_rotvec(roll * axis) * aligned).as_quat() for roll in CARRY_ROLLS_RAD]


@dataclass(frozen=True)
class CarryPlan:
    """The result of :func:`plan_carry`.

    Attributes:
        candidate: the grasp (with its joint positions) that reaches the start and every
            waypoint, or ``None`` when none does.
        report: the grasp search's report (why candidates were refused); for a failed plan the
            first orientation's.
        target_orientation: (4,) xyzw the carry ends in, or ``None`` for a failed plan.
        waypoints: the carry's object poses after the start (empty for a failed plan).
    """

    candidate: GraspCandidate | None
    report: GraspSearchReport | None
    target_orientation: NDArray[np.float64] | None = None
    waypoints: tuple[Pose, ...] = field(default=())

    @property
    def found(self) -> bool:
        """True when a grasp reaches the whole carry."""
        return self.candidate is not None

    def summary(self) -> str:
        """One line: the chosen grasp, or why none was found."""
        if self.report is None:
            return "no grasp searched"
        return self.report.summary()


def plan_carry(
    planner: GraspPlanner,
    pose: Pose,
    q: ArrayLike,
    goal: Any,
    level: int | None,
    fingers: str,
    extra_poses: Sequence[Pose] = (),
    via: Pose | None = None,
) -> CarryPlan:
    """Plan a grasp at ``pose`` that also reaches every waypoint of the carry to the goal.

    Args:
        planner: the grasp planner (:func:`bt_manip.manipulation.shared.grasp_planner`).
        pose: the object pose to grasp at (usually
            :func:`~bt_manip.manipulation.poses.resting_pose`).
        q: (9,) current joint positions [rad] (the IK seed).
        goal: the goal pose (``.position`` (3,) [m], ``.orientation`` (4,) xyzw).
        level: the task level (level 4 scores the long axis; others ignore orientation).
        fingers: ``"three"``, ``"two"`` or ``"auto"``.
        extra_poses: further object poses the grasp must reach (checked before the carry's),
            e.g. what a later plugin primitive will do with the object.
        via: where the object will be when the carry starts, if something moves it there first
            (e.g. a plugin primitive that lifts it): the carry's waypoints are then planned
            from ``via`` (which must be reachable too) instead of from ``pose``.
    """
    first_report = None
    goal_position = np.asarray(goal.position, dtype=float)
    carry_start = pose if via is None else via
    before = tuple(extra_poses) + (() if via is None else (via,))
    for target in carry_orientations(carry_start[1], np.asarray(goal.orientation), level):
        waypoints = tuple(carry_waypoints(carry_start, goal_position, target))
        candidate, report = planner.plan(*pose, q, carry_poses=before + waypoints, fingers=fingers)
        if candidate is not None:
            return CarryPlan(candidate, report, target, waypoints)
        first_report = first_report or report
    return CarryPlan(None, first_report)


@dataclass(frozen=True)
class CarryCheck:
    """A :class:`CarryPlan` kept with the question it answers (the job :func:`check_carry`).

    A condition that plans a carry to decide (``GraspReachable``) writes one to the blackboard,
    so the ``Grasp`` that follows it can take the grasp instead of searching again: on the
    robot's clock the search runs in the planning process and a second one costs the time the
    cuboid waits on the table (docs/realtime.md).

    Attributes:
        plan: the plan found (or not).
        pose: the resting pose planned at, world frame (position [m], orientation xyzw).
        goal_position: (3,) the goal position planned to [m].
        goal_orientation: (4,) the goal orientation planned to, xyzw.
        level: the task level planned for.
        fingers: ``"three"``, ``"two"`` or ``"auto"``.
        config: the grasp geometry of the planner that searched.
        q: (9,) the joint positions the IK started from [rad] (``None``: not kept).
    """

    plan: CarryPlan
    pose: Pose
    goal_position: NDArray[np.float64]
    goal_orientation: NDArray[np.float64]
    level: int | None
    fingers: str
    config: GraspConfig
    q: NDArray[np.float64] | None = None

    def asks(
        self,
        pose: Pose,
        q: ArrayLike,
        goal: Any,
        level: int | None,
        fingers: str,
        config: GraspConfig,
    ) -> bool:
        """Whether a search with these inputs is the one this check answers, exactly: the same
        pose, joint positions, goal, level, fingers and geometry. The search is deterministic,
        so its answer would be this one (several nodes of one tick asking the same question
        search once)."""
        return (
            self.q is not None
            and np.array_equal(np.asarray(q, dtype=float), self.q)
            and np.array_equal(np.asarray(pose[0], dtype=float), self.pose[0])
            and np.array_equal(np.asarray(pose[1], dtype=float), self.pose[1])
            and self.answers(pose, goal, level, fingers, config)
        )

    def answers(
        self, pose: Pose, goal: Any, level: int | None, fingers: str, config: GraspConfig
    ) -> bool:
        """Whether this check's plan holds for a search with these inputs.

        The same goal, level, fingers and grasp geometry, and a pose within
        :data:`REUSE_POSITION_TOLERANCE_M` and :data:`REUSE_ANGLE_TOLERANCE_RAD` of the one
        planned at (the cuboid has not moved since). The joint positions are not compared: they
        only seed the IK.
        """
        if (level, fingers, config) != (self.level, self.fingers, self.config):
            return False
        if not (
            np.array_equal(np.asarray(goal.position, dtype=float), self.goal_position)
            and np.array_equal(np.asarray(goal.orientation, dtype=float), self.goal_orientation)
        ):
            return False
        shift = float(np.linalg.norm(np.asarray(pose[0]) - self.pose[0]))
        dot = min(1.0, abs(float(np.dot(np.asarray(pose[1]), self.pose[1]))))
        return shift <= REUSE_POSITION_TOLERANCE_M and 2.0 * math.acos(dot) <= (
            REUSE_ANGLE_TOLERANCE_RAD
        )


def check_carry(
    planner: GraspPlanner,
    pose: Pose,
    q: ArrayLike,
    goal: Any,
    level: int | None,
    fingers: str,
    config: GraspConfig | None = None,
) -> CarryCheck:
    """:func:`plan_carry` as a planning job whose answer says what it was asked (a
    :class:`CarryCheck`); the arguments are :func:`plan_carry`'s, and ``config`` a grasp
    geometry to plan with instead of the planner's own."""
    if config is not None:
        planner = planner.with_config(config)
    plan = plan_carry(planner, pose, q, goal, level, fingers)
    return CarryCheck(
        plan,
        (np.array(pose[0], dtype=float), np.array(pose[1], dtype=float)),
        np.array(goal.position, dtype=float),
        np.array(goal.orientation, dtype=float),
        level,
        fingers,
        planner.config,
        np.array(q, dtype=float),
    )


def staging_candidates(position: ArrayLike, goal_position: ArrayLike) -> list[NDArray[np.float64]]:
    """Spots (3,) on the table to put the cuboid down at when no grasp reaches the goal from here.

    Most fingertip workspace at table height lies near the arena centre, so the candidates are
    near it: towards the goal at :data:`STAGING_RADII_M`, the centre, and 5 cm towards the
    current position, in that order; spots the cuboid is already at are left out, so repeated
    staging always moves on (a relay towards a far goal).
    """
    position = np.asarray(position, dtype=float)
    goal_position = np.asarray(goal_position, dtype=float)
    directions = [(goal_position[:2], radius) for radius in STAGING_RADII_M]
    directions += [(np.zeros(2), 0.0), (position[:2], STAGING_RADII_M[0])]
    spots = []
    for direction, radius in directions:
        norm = float(np.linalg.norm(direction))
        xy = direction / norm * min(radius, norm) if norm > 1e-9 else np.zeros(2)
        if np.linalg.norm(xy - position[:2]) >= MIN_STAGING_MOVE_M:
            spots.append(np.array([xy[0], xy[1], cuboid.RESTING_HEIGHT_M]))
    return spots
