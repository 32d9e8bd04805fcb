"""Shared machinery of the stock primitives (private: third-party primitives use ``bt_manip``).

It holds what Grasp, Rotate45 and Reposition must agree on: the :class:`GraspState` they pass on
the blackboard, where a carry or a turn will take the object (so Grasp can pick fingers that
reach it), the chained object path, and lazily created collaborators in the run context.

Frames: world frame, metres, radians; quaternions xyzw.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.spatial.transform import Rotation

from bt_manip.control.forces import ContactForceAllocator
from bt_manip.control.motion import FingertipTrajectory, MotionLimits, ObjectState, ObjectTrajectory
from bt_manip.framework.context import Context
from bt_manip.framework.manifest import Param
from bt_manip.manipulation.grasp_geometry import GraspPlanner, PinchGrasp
from bt_manip.manipulation.held_object import HeldObjectCommand
from bt_manip.task import cuboid

Pose = tuple[NDArray[np.float64], NDArray[np.float64]]
"""(position (3,) [m], orientation (4,) xyzw), world frame."""

TABLE_CLEARANCE_M = 0.02
"""How far a cuboid on the table is lifted before it travels sideways [m]."""
TILT_HEIGHT_M = 0.055
"""Lowest centre height at which the long axis may be tilted out of the table plane [m]:
half the length (0.04 m) plus margin."""


@dataclass
class GraspState:
    """A held grasp, as Grasp writes it to the blackboard key ``grasp``.

    Attributes:
        grasp: the contacts, object frame.
        command: the live fingertip command that holds (and later carries) the object.
    """

    grasp: PinchGrasp
    command: HeldObjectCommand

    def commanded_pose(self, t: float) -> Pose:
        """Object pose the fingers are commanded to hold at time ``t`` [s]."""
        return self.command.commanded_pose(t)


STAGING_RADII_M = (0.05, 0.08, 0.11)
"""Distances from the arena centre of the staging spots towards the goal [m]."""
MIN_STAGING_MOVE_M = 0.02
"""Staging spots closer than this to the cuboid are skipped (no progress) [m]."""


def staging_candidates(
    position: NDArray[np.float64], goal_position: NDArray[np.float64]
) -> list[NDArray[np.float64]]:
    """Spots on the table to put the cuboid down at when no grasp reaches the goal from here.

    Most fingertip workspace at table height lies near the arena centre, so the candidates are
    near it: towards the goal at :data:`STAGING_RADII_M`, the centre, and 5 cm towards the
    current position, in that order; spots the cuboid is already at are left out, so repeated
    staging always moves on (a relay towards a far goal).
    """
    directions = [(goal_position[:2], radius) for radius in STAGING_RADII_M]
    directions += [(np.zeros(2), 0.0), (position[:2], STAGING_RADII_M[0])]
    spots = []
    for direction, radius in directions:
        norm = float(np.linalg.norm(direction))
        xy = direction / norm * min(radius, norm) if norm > 1e-9 else np.zeros(2)
        if np.linalg.norm(xy - position[:2]) >= MIN_STAGING_MOVE_M:
            spots.append(np.array([xy[0], xy[1], cuboid.RESTING_HEIGHT_M]))
    return spots


def release_trajectory(
    context: Context, state: GraspState, now: float, distance_m: float, height_m: float
) -> FingertipTrajectory:
    """Fingertip trajectory that lets go: back away from the faces, then rise.

    Args:
        context: run context (for the current tip positions).
        state: the grasp being released.
        now: start time [s].
        distance_m: how far each touching tip backs away along its face's outward normal [m].
        height_m: the height all tips rise to afterwards [m] (world z).
    """
    tips = context.tip_positions()
    position, orientation = state.commanded_pose(now)
    _, normals = state.grasp.contacts_world(position, orientation)
    backed = np.array(tips)
    for finger in state.grasp.active_fingers:
        backed[finger] -= distance_m * normals[finger]
    raised = backed.copy()
    raised[:, 2] = np.maximum(raised[:, 2], height_m)
    return FingertipTrajectory(tips, [backed, raised], now, limits=MotionLimits(0.4, 4.0, 60.0))


RELEASE_PARAMS = (
    Param(
        "release_distance_m",
        float,
        "tips back away from the faces this far",
        default=0.025,
        units="m",
        bounds=(0.005, 0.08),
    ),
    Param(
        "retreat_height_m",
        float,
        "tip height after the release",
        default=0.06,
        units="m",
        bounds=(0.02, 0.2),
    ),
)
"""Parameters of a release (:func:`release_trajectory`), shared by Release and Rotate45."""

APPROACH_HEIGHT_PARAM = Param(
    "approach_height_m",
    float,
    "tip height while travelling over the cuboid",
    default=0.06,
    units="m",
    bounds=(0.03, 0.2),
)
"""Parameter of the primitives that bring a fingertip to the cuboid from above."""

DROP_DISTANCE_PARAM = Param(
    "drop_distance_m",
    float,
    "estimate this far from the commanded pose counts as a drop",
    default=0.02,
    units="m",
    bounds=(0.005, 0.1),
)
"""Parameter of :func:`grasp_miss` checks, shared by the primitives that hold the cuboid."""


STALE_ESTIMATE_S = 0.25
"""An estimate older than this [s] (camera delay 0.09 s + one frame period 0.1 s + margin: frames
are being gated out) is not used to judge or correct a grasp (:func:`estimate_is_stale`)."""


def estimate_is_stale(context: Context) -> bool:
    """True when the object estimate's newest fused frame is older than STALE_ESTIMATE_S.

    Frames are gated out while the filter disagrees with them (a real drop, until the filter
    re-acquires; or a prediction gone wrong). Judging the grasp on the last fused frame would then
    compare an old estimate with the commanded pose, and the camera outer loop would integrate
    the same old error again at every tick. The verdict of the last fresh frame stands instead.
    """
    estimator = context.estimator
    if estimator is None or not estimator.has_estimate:
        return False
    return float(getattr(estimator, "age_s", 0.0)) > STALE_ESTIMATE_S


def grasp_miss(context: Context, state: GraspState) -> float | None:
    """Distance [m] between the object estimate and the pose the fingers were commanded to hold.

    The commanded pose is taken *at the capture time of the camera frame* behind the estimate,
    so a carry in progress does not read as a miss. ``None`` before the first estimate and
    while the estimate is stale (:func:`estimate_is_stale`): then there is nothing to judge.
    """
    estimator = context.estimator
    if estimator is None or not estimator.has_estimate or estimate_is_stale(context):
        return None
    commanded, _ = state.commanded_pose(estimator.timestamp)
    return float(np.linalg.norm(np.asarray(estimator.position) - commanded))


def grasp_planner(context: Context) -> GraspPlanner:
    """The context's grasp planner (``extras["grasp_planner"]``), created on first use."""
    planner = context.extras.get("grasp_planner")
    if planner is None:
        planner = GraspPlanner(context.kinematics)
        context.extras["grasp_planner"] = planner
    return planner


def force_allocator(context: Context, n_contacts: int = 3) -> ContactForceAllocator:
    """The context's contact-force QP for ``n_contacts`` contacts, created on first use.

    The three-contact one is ``context.force_allocator``; others live in ``context.extras``.
    Their configuration follows ``context.force_allocator``'s (the default when none is set).
    """
    if context.force_allocator is None:
        context.force_allocator = ContactForceAllocator()
    if n_contacts == context.force_allocator.n_contacts:
        return context.force_allocator
    key = f"force_allocator_{n_contacts}"
    allocator = context.extras.get(key)
    if allocator is None:
        allocator = ContactForceAllocator(context.force_allocator.config, n_contacts=n_contacts)
        context.extras[key] = allocator
    return allocator


def resting_pose(position: NDArray[np.float64], orientation: NDArray[np.float64]) -> Pose:
    """Snap an estimated pose of a cuboid on the table to lying flat at the resting height."""
    flat = cuboid.lying_flat_orientation(np.asarray(orientation, dtype=float))
    snapped = np.array(position, dtype=float)
    snapped[2] = cuboid.RESTING_HEIGHT_M
    return snapped, flat


def wrap_angle(angle: float) -> float:
    """Angle wrapped to [-pi, pi) [rad]."""
    return (angle + math.pi) % (2.0 * math.pi) - math.pi


def yaw_error(orientation: NDArray[np.float64], goal_orientation: NDArray[np.float64]) -> float:
    """Signed yaw [rad] that turns the long axis onto the goal long axis' table projection."""
    goal_axis = cuboid.long_axis(goal_orientation)
    return wrap_angle(math.atan2(goal_axis[1], goal_axis[0]) - cuboid.yaw_of_long_axis(orientation))


def turned_pose(pose: Pose, yaw: float) -> Pose:
    """The pose turned about the world vertical through its centre by ``yaw`` [rad]."""
    position, orientation = pose
    turned = Rotation.from_euler("z", yaw) * Rotation.from_quat(orientation)
    return np.array(position, dtype=float), turned.as_quat()


def aligned_orientation(
    orientation: NDArray[np.float64], goal_orientation: NDArray[np.float64]
) -> NDArray[np.float64]:
    """Smallest rotation of ``orientation`` that points its long axis along the goal's.

    Rotation about the long axis is not scored at level 4, so the smallest rotation is the
    cheapest way to a zero orientation cost.
    """
    turn = cuboid.rotation_between(
        cuboid.long_axis(orientation), cuboid.long_axis(goal_orientation)
    )
    return (turn * Rotation.from_quat(orientation)).as_quat()


def carry_waypoints(
    start: Pose, goal_position: NDArray[np.float64], goal_orientation: NDArray[np.float64]
) -> list[Pose]:
    """Object poses of a carry from ``start`` to the goal, avoiding the table.

    A cuboid on the table is first lifted by :data:`TABLE_CLEARANCE_M`; it travels at least that
    high and is lowered onto a goal on the table at the end. A turn about the vertical happens
    during the travel; any other orientation change (a tilt) happens above the goal at
    :data:`TILT_HEIGHT_M` or higher, so a tilted cuboid's ends clear the table.
    """
    start_position, start_orientation = (np.asarray(v, dtype=float) for v in start)
    goal_position = np.asarray(goal_position, dtype=float)
    goal_orientation = np.asarray(goal_orientation, dtype=float)
    travel_height = max(goal_position[2], start_position[2] + TABLE_CLEARANCE_M)
    turn = (
        Rotation.from_quat(goal_orientation) * Rotation.from_quat(start_orientation).inv()
    ).as_rotvec()
    angle = float(np.linalg.norm(turn))
    tilts = angle > math.radians(3.0) and abs(turn[2]) < math.cos(math.radians(3.0)) * angle
    if tilts:
        travel_height = max(travel_height, TILT_HEIGHT_M)
    points: list[Pose] = []
    lifted = start_position.copy()
    lifted[2] = max(start_position[2], min(travel_height, start_position[2] + TABLE_CLEARANCE_M))
    if lifted[2] > start_position[2] + 1e-4:
        points.append((lifted, start_orientation))
    above_goal = np.array([goal_position[0], goal_position[1], travel_height])
    points.append((above_goal, start_orientation if tilts else goal_orientation))
    if tilts:
        points.append((above_goal, goal_orientation))
    if travel_height > goal_position[2] + 1e-4:
        points.append((goal_position, goal_orientation))
    return points


CARRY_ROLLS_RAD = (0.0, 0.5, -0.5, 1.0, -1.0, math.pi / 2, -math.pi / 2, math.pi)
"""Turns about the goal long axis tried for a level-4 carry target, in order [rad]."""
CARRY_YAWS_RAD = (0.0, math.pi / 4, -math.pi / 4, math.pi / 2, -math.pi / 2)
"""Turns about the vertical tried for a level 1-3 carry target (orientation is free), in order
[rad]."""


def carry_orientations(
    orientation: NDArray[np.float64], goal_orientation: NDArray[np.float64], level: int | None
) -> list[NDArray[np.float64]]:
    """Target orientations a carry may end in, best first.

    Levels 1-3 do not score the orientation: the current one first, then turned about the
    vertical by :data:`CARRY_YAWS_RAD` (a turn can bring the far side of the goal within reach).
    At level 4 only the long axis is scored, so every orientation whose long axis is the goal's
    will do: the smallest rotation that aligns it, then that one turned about the goal long axis
    by :data:`CARRY_ROLLS_RAD`. The first that a grasp can reach is used.
    """
    if level != 4:
        start = Rotation.from_quat(orientation)
        return [(Rotation.from_euler("z", yaw) * start).as_quat() for yaw in CARRY_YAWS_RAD]
    aligned = Rotation.from_quat(aligned_orientation(orientation, goal_orientation))
    axis = cuboid.long_axis(np.asarray(goal_orientation, dtype=float))
    return [(Rotation.from_rotvec(roll * axis) * aligned).as_quat() for roll in CARRY_ROLLS_RAD]


def plan_carry(
    planner: GraspPlanner,
    pose: Pose,
    q: NDArray[np.float64],
    goal,  # noqa: ANN001 - a goal pose (.position, .orientation)
    level: int | None,
    fingers: str,
):  # noqa: ANN201 - (GraspCandidate | None, GraspSearchReport, target orientation | None)
    """Plan a grasp at ``pose`` that also reaches every waypoint of the carry to the goal.

    Tries the target orientations of :func:`carry_orientations` in order.

    Returns:
        ``(candidate, report, target_orientation)``; candidate and orientation are ``None`` when
        no grasp works (the report is then the first orientation's).
    """
    first_report = None
    goal_position = np.asarray(goal.position, dtype=float)
    for target in carry_orientations(pose[1], np.asarray(goal.orientation), level):
        waypoints = carry_waypoints(pose, goal_position, target)
        candidate, report = planner.plan(*pose, q, carry_poses=tuple(waypoints), fingers=fingers)
        if candidate is not None:
            return candidate, report, target
        first_report = first_report or report
    return None, first_report, None


class ObjectPath:
    """Object trajectory through a list of poses: Ruckig segments chained at rest.

    Callable as ``path(t) -> ObjectState``, the reference of a :class:`HeldObjectCommand`.

    Args:
        t0: start time [s].
        start: start pose.
        waypoints: poses to pass through, in order.
        linear_limits, angular_limits: Ruckig limits of the object motion.
    """

    def __init__(
        self,
        t0: float,
        start: Pose,
        waypoints: Sequence[Pose],
        linear_limits: MotionLimits,
        angular_limits: MotionLimits,
    ) -> None:
        self.segments: list[ObjectTrajectory] = []
        t = t0
        position, orientation = start
        for goal_position, goal_orientation in waypoints:
            segment = ObjectTrajectory(
                position,
                orientation,
                goal_position,
                goal_orientation,
                t,
                linear_limits=linear_limits,
                angular_limits=angular_limits,
            )
            self.segments.append(segment)
            t = segment.end_time
            position, orientation = goal_position, segment.sample(t).orientation
        self.t0 = t0
        self.end_time = t
        self._start_state = ObjectState.at_rest(*start)

    def finished(self, t: float) -> bool:
        """True from the end of the last segment on."""
        return t >= self.end_time

    def __call__(self, t: float) -> ObjectState:
        if not self.segments:
            return self._start_state
        for segment in self.segments:
            if t < segment.end_time:
                return segment.sample(t)
        return self.segments[-1].sample(t)
