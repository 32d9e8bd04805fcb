"""Where to carry: the goal itself, or the nearest pose inwards of it that a pinch can hold.

Near the arena wall and high up, the fingers run out of reach: at some level-4 goals 13-15 cm
out no three-finger pinch holds the cuboid at the goal pose at any roll about its long axis,
and every carry to them fails however the cuboid is staged (docs/results.md). A pose 1-2 cm
further in often is holdable. Holding there costs the xy error for as long as it is held (by
the official cost, 1 cm of xy error costs 0.013 per step at levels 1-3 and half that at level
4, where the orientation shares the cost: 770 points over 120 s), where a carry that never
happens costs the whole distance and height. :func:`nearest_holdable_goal` finds that pose.
Moving straight inwards keeps the goal's height and orientation: height error costs four times
as much per metre, and the long axis' direction is what level 4 scores.

Beyond about 1 cm in, though, the episode ends off the goal by the success criterion
(docs/results.md: xy and height within 1 cm, the long axis within 15 deg). A :class:`NearGoal`
makes the search try the poses within such a box first, cheapest by the official cost first:
a few mm in, a few mm lower or higher, the long axis tilted a few degrees. A high goal out at
the wall is often holdable 4-8 mm lower, where no shift of up to 1 cm holds it.

Frames: world frame, metres, radians; quaternions xyzw.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.spatial.transform import Rotation
from trifinger_simulation.tasks import move_cuboid

from bt_manip.manipulation.carry import carry_orientations, carry_waypoints
from bt_manip.manipulation.grasp_geometry import GraspPlanner
from bt_manip.manipulation.poses import Pose
from bt_manip.task import cuboid
from bt_manip.task.goals import evaluate
from bt_manip.validators import (
    finite_number,
    non_negative_number,
    positive_int,
    positive_number,
)

#: The farthest a search of :func:`nearest_holdable_goal` may start or look inwards [m].
MAX_GOAL_SHIFT_M = 0.1


@dataclass(frozen=True)
class CarryGoal:
    """The answer of :func:`nearest_holdable_goal`.

    Attributes:
        position: (3,) the pose to carry to, world frame [m]: the goal's position moved
            ``shift_m`` towards the arena's vertical axis and ``height_offset_m`` up.
        orientation: (4,) xyzw, the goal's orientation, or that tilted by ``tilt_rad``.
        shift_m: how far the position was moved in [m] (0: the goal itself).
        holdable: whether a pinch holds the cuboid there; ``False`` when none does within the
            largest shift tried (the position is then the goal's moved by the search's least
            shift, usually 0: unchanged).
        height_offset_m: how far the position was moved up (negative: down) [m]; only a
            :class:`NearGoal` pose moves it.
        tilt_rad: the angle between this orientation's long axis and the goal's [rad]; only a
            :class:`NearGoal` pose tilts it.
    """

    position: np.ndarray
    orientation: np.ndarray
    shift_m: float
    holdable: bool
    height_offset_m: float = 0.0
    tilt_rad: float = 0.0

    @property
    def is_goal(self) -> bool:
        """Whether this is the goal pose itself (nothing moved or tilted)."""
        return self.shift_m == 0.0 and self.height_offset_m == 0.0 and self.tilt_rad == 0.0


@dataclass(frozen=True)
class NearGoal:
    """The poses about the goal that :func:`nearest_holdable_goal` tries before it moves further in.

    Every combination of a shift straight inwards (the search's ``start_shift_m`` plus multiples
    of its ``step_m``, up to ``shift_m``), a height offset (multiples of ``height_step_m``, up
    and down, up to ``height_m``) and, at level 4, a tilt of the goal orientation (multiples of
    ``tilt_step_rad`` up to ``tilt_rad``, either way about the vertical and about the horizontal
    axes along and across the goal's direction from the arena centre), tried in the order of
    the official cost of holding the cuboid there (``move_cuboid.evaluate_state``), cheapest
    first, the ``max_poses`` cheapest of them. Poses whose lowest corner would lie below the
    table are left out.

    Keep the box inside the success criterion's (docs/results.md: 1 cm, 15 deg) with a margin
    for the hold's own error. Each pose tried costs one holdability check, a few hundred IK
    solves where nothing holds it (docs/results.md gives the time), so ``max_poses`` bounds
    the search's time where nothing near the goal holds.

    Attributes:
        shift_m: the largest shift inwards [m].
        height_m: the largest height offset, up or down [m].
        height_step_m: the height offsets' step [m].
        tilt_rad: the largest tilt of the long axis [rad] (level 4).
        tilt_step_rad: the tilts' step [rad].
        max_poses: how many of the poses, the cheapest, are tried.
    """

    shift_m: float = 0.0
    height_m: float = 0.0
    height_step_m: float = 0.004
    tilt_rad: float = 0.0
    tilt_step_rad: float = math.radians(6.0)
    max_poses: int = 24

    def __post_init__(self) -> None:
        finite_number(self.shift_m, "NearGoal.shift_m", low=0.0, high=MAX_GOAL_SHIFT_M)
        non_negative_number(self.height_m, "NearGoal.height_m")
        non_negative_number(self.tilt_rad, "NearGoal.tilt_rad")
        positive_number(self.height_step_m, "NearGoal.height_step_m")
        positive_number(self.tilt_step_rad, "NearGoal.tilt_step_rad")
        positive_int(self.max_poses, "NearGoal.max_poses")


def nearest_holdable_goal(
    planner: GraspPlanner,
    goal: Any,
    q: ArrayLike,
    level: int | None,
    fingers: str = "three",
    pair_offsets_m: Sequence[float] = (),
    max_shift_m: float = 0.03,
    step_m: float = 0.003,
    min_orientations: int = 1,
    start_shift_m: float = 0.0,
    near: NearGoal | None = None,
) -> CarryGoal:
    """The goal, or the pose nearest it at which a pinch holds the cuboid: first those of a
    :class:`NearGoal` box, if given, then moved straight inwards.

    A pose counts as holdable when :meth:`GraspPlanner.holds` finds a pinch (of any of the
    geometries) at ``min_orientations`` or more of the orientations a carry to the goal may end
    in (:func:`carry_orientations`: at level 4 the goal's long axis at 8 rolls about it, at
    levels 1-3 turns about the vertical), and, where the carry tilts the cuboid, also before the
    tilt: lying flat above the pose, its long axis along the goal's table projection
    (:func:`carry_waypoints` tilts there). This is a necessary condition for a carry, not a
    sufficient one: the carry's path and where it starts are planned afterwards (``Grasp``,
    staging), and a pose that only one orientation holds leaves them little to find.

    Args:
        planner: the grasp planner (:func:`bt_manip.manipulation.shared.grasp_planner`).
        goal: the goal pose (``.position`` (3,) [m], ``.orientation`` (4,) xyzw).
        q: (9,) joint positions to seed the IK [rad].
        level: the task level (which orientations a carry may end in).
        fingers: ``"three"`` or ``"two"``.
        pair_offsets_m: further pinch geometries to try, as ``GraspConfig.pair_offset_m``
            values [m], besides the planner's own.
        max_shift_m: the farthest the position may move beyond ``start_shift_m`` in [m].
        step_m: the shifts tried are ``start_shift_m`` plus multiples of this [m].
        min_orientations: how many of the carry's orientations must be holdable (at least 1).
        start_shift_m: the least shift [m]: the search starts this far inwards of the goal
            (``HoldableGoal`` moves it in after cycles that did not hold the cuboid).
        near: poses about the goal to try first (:class:`NearGoal`; ``None``: none).

    Returns:
        The first holdable pose of ``near``'s, cheapest first; else of shifts ``start_shift_m``
        + 0, ``step_m``, 2 ``step_m``, ... up to ``start_shift_m`` + ``max_shift_m`` (never past
        the arena's vertical axis); when none is, the goal moved by ``start_shift_m``, not
        holdable.
    """
    for name, value in (("max_shift_m", max_shift_m), ("start_shift_m", start_shift_m)):
        if not 0.0 <= value <= MAX_GOAL_SHIFT_M:
            raise ValueError(f"{name} must be within [0, {MAX_GOAL_SHIFT_M}] m, got {value!r}")
    if not step_m > 0.0:
        raise ValueError(f"step_m must be > 0, got {step_m!r}")
    if min_orientations < 1:
        raise ValueError(f"min_orientations must be at least 1, got {min_orientations!r}")
    position = np.asarray(goal.position, dtype=float)
    orientation = np.asarray(goal.orientation, dtype=float)
    q_seed = np.asarray(q, dtype=float)
    planners = planner.with_pair_offsets(pair_offsets_m)
    radius = float(np.hypot(position[0], position[1]))
    inward = np.zeros(3) if radius < 1e-9 else -np.array([position[0], position[1], 0.0]) / radius
    start_shift_m = min(start_shift_m, radius)
    steps = int(np.floor(min(max_shift_m, radius - start_shift_m) / step_m + 1e-9))
    shifts = [start_shift_m + index * step_m for index in range(steps + 1)]

    def holdable(
        candidate: NDArray[np.float64], candidate_orientation: NDArray[np.float64]
    ) -> bool:
        held = 0
        for o in carry_orientations(candidate_orientation, candidate_orientation, level):
            held += any(each.holds(candidate, o, q_seed, fingers) for each in planners)
            if held >= min_orientations:
                break
        return held >= min_orientations and all(
            any(each.holds(*pose, q_seed, fingers) for each in planners)
            for pose in poses_before_the_tilt(candidate, candidate_orientation)
        )

    tried: set[float] = set()
    if near is not None:
        near_shifts = [shift for shift in shifts if shift <= near.shift_m + 1e-9]
        for candidate in _near_poses(goal, level, near, near_shifts, inward):
            if candidate.height_offset_m == 0.0 and candidate.tilt_rad == 0.0:
                tried.add(candidate.shift_m)
            if holdable(candidate.position, candidate.orientation):
                return candidate
    for shift in shifts:
        if shift not in tried and holdable(position + shift * inward, orientation):
            return CarryGoal(position + shift * inward, orientation, shift, True)
    return CarryGoal(position + start_shift_m * inward, orientation, start_shift_m, False)


_UP = np.array([0.0, 0.0, 1.0])
_MIN_TILT_RAD = math.radians(0.5)
"""A turn of the goal orientation that moves its long axis less than this is no tilt (it turns
about the long axis, which level 4 leaves free)."""


def _near_poses(
    goal: Any, level: int | None, near: NearGoal, shifts: Sequence[float], inward: NDArray
) -> list[CarryGoal]:
    """``near``'s poses at these shifts, as holdable answers: its ``max_poses`` cheapest to hold,
    the cheapest first (the goal itself, when among them, first of all)."""
    position = np.asarray(goal.position, dtype=float)
    orientation = np.asarray(goal.orientation, dtype=float)
    heights = near.height_step_m * np.arange(
        1, int(np.floor(near.height_m / near.height_step_m + 1e-9)) + 1
    )
    offsets = [0.0, *(sign * h for h in heights for sign in (-1.0, 1.0))]
    turns: list[tuple[NDArray[np.float64], float]] = [(orientation, 0.0)]
    if level == 4 and near.tilt_rad > 0.0:
        across = np.cross(_UP, inward) if np.any(inward) else np.array([1.0, 0.0, 0.0])
        along = np.cross(across, _UP)
        axis = cuboid.long_axis(orientation)
        count = int(np.floor(near.tilt_rad / near.tilt_step_rad + 1e-9))
        for about in (across, along, _UP):
            for angle in near.tilt_step_rad * np.arange(1, count + 1):
                for sign in (-1.0, 1.0):
                    rotation = Rotation.from_rotvec(sign * angle * about)
                    tilted = (rotation * Rotation.from_quat(orientation)).as_quat()
                    tilt = math.acos(np.clip(axis @ cuboid.long_axis(tilted), -1.0, 1.0))
                    if tilt >= _MIN_TILT_RAD:  # else a turn about the long axis, no tilt
                        turns.append((tilted, tilt))
    ranked = []
    for shift in shifts:
        for offset in offsets:
            candidate = position + shift * inward + offset * _UP
            for tilted, tilt in turns:
                pose = move_cuboid.Pose(candidate, tilted)
                if move_cuboid.get_cube_corner_positions(pose)[:, 2].min() < -1e-9:
                    continue  # a corner in the table
                # no level: scored as levels 1-3 are, on the position alone
                cost = evaluate(move_cuboid.Pose(position, orientation), pose, level or 3)
                answer = CarryGoal(candidate, tilted, shift, True, offset, tilt)
                ranked.append(((cost, shift, abs(offset), tilt), answer))
    ranked.sort(key=lambda row: row[0])
    return [answer for _, answer in ranked[: near.max_poses]]


def poses_before_the_tilt(position: ArrayLike, orientation: ArrayLike) -> list[Pose]:
    """The poses a carry to this end holds the cuboid in above it before it tilts it.

    Those of :func:`carry_waypoints` for a cuboid that lay on the table with its long axis
    along the end orientation's table projection (as the level-4 tree turns it before the
    carry): at the end's xy, still flat. Empty when the carry does not tilt (a flat end).

    Args:
        position: (3,) the carry's end, world frame [m].
        orientation: (4,) xyzw, its orientation.
    """
    position = np.asarray(position, dtype=float)
    orientation = np.asarray(orientation, dtype=float)
    axis = cuboid.long_axis(orientation)
    yaw = math.atan2(axis[1], axis[0])
    # the long axis (object y) along the end's table projection
    flat: NDArray[np.float64] = Rotation.from_euler("z", yaw - math.pi / 2).as_quat()
    lying = (np.array([0.0, 0.0, cuboid.RESTING_HEIGHT_M]), flat)
    return [
        (p, o)
        for p, o in carry_waypoints(lying, position, orientation)
        if np.allclose(p[:2], position[:2])
        and np.allclose(o, flat)
        and not np.allclose(o, orientation)  # a flat end: no tilt
    ]
