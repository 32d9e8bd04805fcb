"""``HoldableGoal``: choose where to carry, the goal itself or the nearest pose inwards of it that
a pinch can hold.

Some level-4 goals lie where no three-finger pinch reaches the cuboid at the goal pose (13-15 cm
out and high). Every carry to them fails, however the cuboid is staged or turned first. This
node writes ``carry_goal``: the goal when a pinch can hold the cuboid there, else the goal moved
straight inwards (height and orientation kept) by the least multiple of ``step_m`` at which a
pinch holds the cuboid at ``min_orientations`` of the carry's end orientations (and flat above
it, where the carry tilts it), at most ``max_shift_m``. The nodes of the carry then take
``goal: "{carry_goal}"`` (``Grasp``, ``GraspReachable``) and ``target: "{carry_goal}"``
(``Reposition``).

Moved in by more than about 1 cm, the carry ends off the goal by the success criterion. With
``near_shift_m``, ``near_height_m`` and ``near_tilt_rad`` the search first tries the poses in
that box about the goal (``NearGoal``: a few mm in, a few mm lower or higher, the long axis
tilted a few degrees), the ``near_poses`` cheapest by the official cost first, and moves
straight inwards beyond the box only when none of them holds. The defaults leave the box out
(the search as before); the level-4 tree sets it.

It succeeds in either case; when nothing within ``max_shift_m`` is holdable it writes the goal
itself and says so in its feedback.

Holdable is necessary for a carry, not sufficient: from where the cuboid can be staged, a carry
to the edge of the pinches' reach may still find no grasp, or the wider pinch it needs may drop
the cuboid in the tilt, cycle after cycle. So where the goal itself is not holdable (the first
answer moved it), each later run of the node, a fresh cycle of a tree that keeps trying (the
last one did not end holding the cuboid), starts the search ``shift_per_cycle_m`` further
inwards than the first answer, up to ``max_cycle_shift_m`` beyond it: a hold a few cm off the
goal costs far less than a cuboid that is never carried (docs/results.md). A goal that a pinch
holds is never moved, and neither is a carry goal a carry has reached (``Reposition`` lists it
in ``reached_targets``): a cycle that ends after a knock at the carry goal runs again with it.

The search is a planning job: at once in stepped mode, in the planning process in real time
(RUNNING until answered).
"""

from __future__ import annotations

import math

import numpy as np
from py_trees.common import Status
from trifinger_simulation.tasks import move_cuboid

from bt_manip import Manifest, Param, Primitive
from bt_manip.manipulation import (
    MAX_GOAL_SHIFT_M,
    CarryGoal,
    NearGoal,
    cancel_plan,
    nearest_holdable_goal,
    submit_plan,
)


class HoldableGoal(Primitive):
    """Write ``carry_goal``: the goal, or the nearest pose inwards of it that a pinch can hold."""

    manifest = Manifest(
        name="HoldableGoal",
        summary="Choose the carry's end: the goal, or the nearest pose inwards a pinch can hold.",
        params=(
            Param(
                "fingers",
                str,
                "which pinches count: 'three' or 'two'",
                default="three",
                choices=("three", "two"),
            ),
            Param(
                "pair_offsets_m",
                float,
                "paired-tip offsets of the pinches to try (GraspConfig.pair_offset_m; the tree's "
                "Grasp nodes' geometries)",
                default=(0.02, 0.03),
                units="m",
                bounds=(0.0, 0.035),
                length=2,
            ),
            Param(
                "max_shift_m",
                float,
                "farthest the carry's end may lie inwards of the search's start (the goal, or "
                "further in after cycles: shift_per_cycle_m)",
                default=0.03,
                units="m",
                bounds=(0.0, 0.1),
            ),
            Param(
                "min_orientations",
                int,
                "how many of the carry's end orientations (8 rolls about the goal's long axis at "
                "level 4) a pinch must hold for a pose to count",
                default=3,
                bounds=(1, 8),
            ),
            Param(
                "step_m",
                float,
                "the shifts tried are the start's plus multiples of this",
                default=0.003,
                units="m",
                bounds=(0.001, 0.05),
            ),
            Param(
                "shift_per_cycle_m",
                float,
                "where the goal itself is not holdable: each later run of this node in the "
                "episode (a fresh cycle) starts the search this much further inwards than the "
                "first answer (0: never)",
                default=0.0,
                units="m",
                bounds=(0.0, 0.05),
            ),
            Param(
                "max_cycle_shift_m",
                float,
                "the most the cycles move the search's start inwards beyond the first answer",
                default=0.05,
                units="m",
                bounds=(0.0, 0.1),
            ),
            Param(
                "near_shift_m",
                float,
                "the box about the goal tried first (NearGoal; none while the three near_ sizes "
                "are 0): shifts inwards up to this",
                default=0.0,
                units="m",
                bounds=(0.0, 0.02),
            ),
            Param(
                "near_height_m",
                float,
                "the box about the goal: height offsets up and down up to this, in "
                f"{NearGoal.height_step_m * 1000:g} mm steps",
                default=0.0,
                units="m",
                bounds=(0.0, 0.02),
            ),
            Param(
                "near_tilt_rad",
                float,
                "the box about the goal: long-axis tilts up to this, in "
                f"{math.degrees(NearGoal.tilt_step_rad):g} deg steps (level 4)",
                default=0.0,
                units="rad",
                bounds=(0.0, 0.5),
            ),
            Param(
                "near_poses",
                int,
                "how many of the box's poses, the cheapest by the official cost, are tried",
                default=NearGoal.max_poses,
                bounds=(1, 500),
            ),
        ),
        reads=("goal_pose", "level"),
        reads_optional=("reached_targets",),
        writes=("carry_goal",),
        resources=(),
    )

    # The last answer and what it answered (goal position, orientation, parameters, start
    # shift): the goal does not move within an episode, so a new cycle that starts at the same
    # shift does not search again.
    _answered: tuple[tuple, CarryGoal] | None = None
    # Runs of this node before the current one (cycles of the tree) whose carry goal no carry
    # reached, and the first run's question (without the start shift) and answer: a new goal
    # starts the count again.
    _earlier_runs: int = -1
    _first: tuple[tuple, CarryGoal] | None = None

    def on_start(self) -> None:
        self.on_halted()  # a search of an earlier run is forgotten
        if not self._last_answer_reached():
            self._earlier_runs += 1

    def _last_answer_reached(self) -> bool:
        """Whether a carry reached the pose the last run wrote (in ``reached_targets``)."""
        if self._answered is None:
            return False
        position = self._answered[1].position
        return any(
            np.allclose(np.asarray(reached, dtype=float), position, rtol=0.0, atol=1e-9)
            for reached in self.read("reached_targets", ())
        )

    def on_halted(self) -> None:
        self._ticket = cancel_plan(getattr(self, "_ticket", None))

    def _start_shift_m(self) -> float:
        """Where this run's search starts [m]: at the goal, or, for a goal no pinch holds, after
        cycles that did not hold it, ``shift_per_cycle_m`` per cycle beyond the first answer
        (beyond ``max_shift_m`` when the first search found nothing: it looked up to there)."""
        if self._first is None:
            return 0.0
        first = self._first[1]
        later = min(
            self._earlier_runs * self.params.shift_per_cycle_m, self.params.max_cycle_shift_m
        )
        if (first.holdable and first.is_goal) or later <= 0.0:
            return 0.0
        searched = first.shift_m if first.holdable else self.params.max_shift_m
        return float(min(searched + later, MAX_GOAL_SHIFT_M))

    def on_running(self) -> Status:
        goal = self.read("goal_pose")
        goal_question = (
            tuple(np.asarray(goal.position, dtype=float)),
            tuple(np.asarray(goal.orientation, dtype=float)),
            self.read("level"),
            tuple(self.params.values()),
        )
        if self._first is not None and self._first[0] != goal_question:
            self._first, self._earlier_runs = None, 0  # another goal: its first run
        start_shift = self._start_shift_m()
        question = (*goal_question, start_shift)
        if self._answered is not None and self._answered[0] == question:
            return self._finish(self._answered[1])
        if self._ticket is None:
            context = self._require_context()
            self._ticket = submit_plan(
                context,
                nearest_holdable_goal,
                goal,
                np.asarray(context.robot_observation.position, dtype=float),
                self.read("level"),
                self.params.fingers,
                tuple(self.params.pair_offsets_m),
                self.params.max_shift_m,
                self.params.step_m,
                self.params.min_orientations,
                start_shift,
                self._near(),
            )
        if not self._ticket.done():
            self.feedback_message = "planning"
            return Status.RUNNING
        answer: CarryGoal = self._ticket.result()
        self._ticket = None
        self._answered = (question, answer)
        if self._first is None:
            self._first = (goal_question, answer)
        return self._finish(answer)

    def _near(self) -> NearGoal | None:
        """The box about the goal the search tries first (``None`` when the parameters leave
        it out)."""
        p = self.params
        if p.near_shift_m == 0.0 and p.near_height_m == 0.0 and p.near_tilt_rad == 0.0:
            return None
        return NearGoal(
            shift_m=p.near_shift_m,
            height_m=p.near_height_m,
            tilt_rad=p.near_tilt_rad,
            max_poses=p.near_poses,
        )

    def _finish(self, answer: CarryGoal) -> Status:
        self.write("carry_goal", move_cuboid.Pose(answer.position, answer.orientation))
        if not answer.holdable:
            where = (
                "the goal" if answer.shift_m == 0.0 else f"{answer.shift_m * 1000:.0f} mm inwards"
            )
            self.feedback_message = (
                f"no pinch holds within {self.params.max_shift_m * 1000:.0f} mm of the search's "
                f"start: aiming at {where}"
            )
        elif answer.is_goal:
            self.feedback_message = "the goal itself"
        else:
            self.feedback_message = _describe_move(answer)
        return Status.SUCCESS


def _describe_move(answer: CarryGoal) -> str:
    """How ``answer`` differs from the goal, e.g. "the goal moved 9 mm inwards, 4 mm lower, its
    long axis tilted 2.4 deg"."""
    moves = [f"{answer.shift_m * 1000:.0f} mm inwards"] if answer.shift_m > 0.0 else []
    if answer.height_offset_m != 0.0:
        way = "higher" if answer.height_offset_m > 0.0 else "lower"
        moves.append(f"{abs(answer.height_offset_m) * 1000:.0f} mm {way}")
    tilt = f"long axis tilted {math.degrees(answer.tilt_rad):.1f} deg"
    if not moves:
        return f"the goal's {tilt}"
    if answer.tilt_rad != 0.0:
        moves.append(f"its {tilt}")
    return "the goal moved " + ", ".join(moves)
