"""Where to carry: the goal itself, or the nearest pose inwards of it that a pinch can hold.

Near the arena wall and high up, the fingers run out of reach: at some level-4 goals 13-15 cm
out no three-finger pinch holds the cuboid at the goal pose at any roll about its long axis,
and every carry to them fails however the cuboid is staged (docs/results.md). A pose 1-2 cm
further in often is holdable. Holding there costs the xy error for as long as it is held (by
the official cost, 1 cm of xy error costs 0.013 per step at levels 1-3 and half that at level
4, where the orientation shares the cost: 770 points over 120 s), where a carry that never
happens costs the whole distance and height. :func:`nearest_holdable_goal` finds that pose.
It keeps the goal's height and orientation: height error costs four times as much per metre,
and the long axis' direction is what level 4 scores.

Frames: world frame, metres; quaternions xyzw.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.spatial.transform import Rotation

from bt_manip.manipulation.carry import carry_orientations, carry_waypoints
from bt_manip.manipulation.grasp_geometry import GraspPlanner
from bt_manip.manipulation.poses import Pose
from bt_manip.task import cuboid

#: The farthest a search of :func:`nearest_holdable_goal` may start or look inwards [m].
MAX_GOAL_SHIFT_M = 0.1


@dataclass(frozen=True)
class CarryGoal:
    """The answer of :func:`nearest_holdable_goal`.

    Attributes:
        position: (3,) the pose to carry to, world frame [m]: the goal's position moved
            ``shift_m`` towards the arena's vertical axis.
        orientation: (4,) xyzw, the goal's orientation.
        shift_m: how far the position was moved in [m] (0: the goal itself).
        holdable: whether a pinch holds the cuboid there; ``False`` when none does within the
            largest shift tried (the position is then the goal's moved by the search's least
            shift, usually 0: unchanged).
    """

    position: np.ndarray
    orientation: np.ndarray
    shift_m: float
    holdable: bool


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
) -> CarryGoal:
    """The goal, or the pose nearest it, moved straight inwards, at which a pinch holds the cuboid.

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

    Returns:
        The first holdable pose of shifts ``start_shift_m`` + 0, ``step_m``, 2 ``step_m``, ...
        up to ``start_shift_m`` + ``max_shift_m`` (never past the arena's vertical axis); when
        none is, the goal moved by ``start_shift_m``, not holdable.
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
    orientations = carry_orientations(orientation, orientation, level)
    radius = float(np.hypot(position[0], position[1]))
    inward = np.zeros(3) if radius < 1e-9 else -np.array([position[0], position[1], 0.0]) / radius
    start_shift_m = min(start_shift_m, radius)
    steps = int(np.floor(min(max_shift_m, radius - start_shift_m) / step_m + 1e-9))
    for index in range(steps + 1):
        shift = start_shift_m + index * step_m
        candidate = position + shift * inward
        held = 0
        for o in orientations:
            held += any(each.holds(candidate, o, q_seed, fingers) for each in planners)
            if held >= min_orientations:
                break
        if held >= min_orientations and all(
            any(each.holds(*pose, q_seed, fingers) for each in planners)
            for pose in poses_before_the_tilt(candidate, orientation)
        ):
            return CarryGoal(candidate, orientation, shift, True)
    return CarryGoal(position + start_shift_m * inward, orientation, start_shift_m, False)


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
