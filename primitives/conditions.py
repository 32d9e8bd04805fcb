"""Stock conditions: ``ObjectGrasped``, ``YawAligned``, ``GraspReachable`` and ``ObjectAtGoal``.

Conditions read the blackboard (and the context's fingertip positions); they never command the
fingers, so a guard that re-checks them every tick is cheap and safe.
"""

from __future__ import annotations

import math

import numpy as np
from py_trees.common import Status

from bt_manip import Condition, Manifest, Param
from bt_manip.primitives.params import PAIR_OFFSET_PARAM


def _wrap_angle(angle: float) -> float:
    """Angle wrapped to [-pi, pi) [rad]."""
    return (angle + math.pi) % (2.0 * math.pi) - math.pi


class ObjectGrasped(Condition):
    """True while a grasp is held and the object estimate stays with the commanded pose.

    The estimate (camera, delayed) is compared with the pose the fingers were commanded to hold
    *when that camera frame was captured*, so a carry in progress is not mistaken for a drop.
    While the estimate is stale (no frame fused for ``STALE_ESTIMATE_S``, 0.25 s) the grasp is
    not judged: the condition stays True until a fresh frame decides.
    """

    manifest = Manifest(
        name="ObjectGrasped",
        summary="A grasp is held and the estimated object is where the fingers hold it.",
        params=(
            Param(
                "max_distance_m",
                float,
                "largest estimate-to-commanded-pose distance",
                default=0.02,
                units="m",
                bounds=(0.005, 0.2),
            ),
        ),
        reads=("grasp", "object_pose"),
        failure_reasons=("no_grasp", "object_dropped", "object_not_seen"),
    )

    def check(self) -> bool:
        state = self.read("grasp")
        if state is None:
            self.fail("no_grasp", "no grasp on the blackboard")
            return False
        from bt_manip.manipulation import estimate_is_stale, grasp_miss

        estimator = self._require_context().estimator
        if estimate_is_stale(estimator):
            return True  # frames are being gated out: not judged on an old estimate
        distance = grasp_miss(estimator, state)
        if distance is None:
            self.fail("object_not_seen", "no object pose estimate yet")
            return False
        if distance > self.params.max_distance_m:
            self.fail(
                "object_dropped",
                f"estimate {distance * 1000:.0f} mm from the commanded pose "
                f"(limit {self.params.max_distance_m * 1000:.0f} mm)",
            )
            return False
        return True


class YawAligned(Condition):
    """True when the object's long-axis yaw (table plane) is within tolerance of the goal's."""

    manifest = Manifest(
        name="YawAligned",
        summary="The object's long-axis yaw is within tolerance of the goal's (table plane).",
        params=(
            Param(
                "tolerance_rad",
                float,
                "largest accepted yaw error",
                default=math.pi / 4,
                units="rad",
                bounds=(0.0, math.pi),
            ),
            Param(
                "min_horizontal",
                float,
                "goal long axes steeper than this horizontal "
                "component count as aligned (turning on the table cannot help)",
                default=0.3,
                bounds=(0.0, 1.0),
            ),
        ),
        reads=("object_pose", "goal_pose"),
        failure_reasons=("yaw_not_aligned", "object_not_seen"),
    )

    def check(self) -> bool:
        from bt_manip.task.cuboid import long_axis

        pose = self.read("object_pose")
        if pose is None:
            self.fail("object_not_seen", "no object pose estimate yet")
            return False
        goal = self.read("goal_pose")
        goal_axis = long_axis(np.asarray(goal.orientation, dtype=float))
        if float(np.hypot(goal_axis[0], goal_axis[1])) < self.params.min_horizontal:
            return True
        axis = long_axis(np.asarray(pose.orientation, dtype=float))
        error = _wrap_angle(math.atan2(goal_axis[1], goal_axis[0]) - math.atan2(axis[1], axis[0]))
        if abs(error) > self.params.tolerance_rad:
            self.fail("yaw_not_aligned", f"yaw error {math.degrees(error):.1f} deg")
            return False
        return True


class GraspReachable(Condition):
    """True when one grasp can take the cuboid from where it lies to the goal.

    Plans as Grasp(purpose="carry") with the same ``pair_offset_m`` does, without moving
    anything: reach by IK within the joint limits and link clearance at the start, along the
    carry and at the goal. The search is a planning job
    (:func:`bt_manip.manipulation.submit_plan`): at once in stepped mode; in real time the node
    is RUNNING until the planning process answers.

    When it holds, the plan is written to ``reachable_carry`` (a
    :class:`~bt_manip.manipulation.CarryCheck`; ``None`` otherwise): a ``Grasp(purpose=carry)``
    with the same fingers and geometry that follows takes that grasp instead of searching again,
    as long as the cuboid has not moved. A ``GraspReachable`` that asks exactly the question of
    the ``reachable_carry`` there (the same tick: the same estimate and joint positions; the
    level-4 tree asks it up to three times) takes its answer without searching.
    """

    manifest = Manifest(
        name="GraspReachable",
        summary="One grasp reaches the cuboid where it lies and carries it to the goal.",
        params=(
            Param(
                "fingers",
                str,
                "which grasps count: 'three', 'two' or 'auto'",
                default="auto",
                choices=("three", "two", "auto"),
            ),
            Param(
                "goal",
                str,
                "the pose the carry ends at, a blackboard reference",
                default="{goal_pose}",
            ),
            PAIR_OFFSET_PARAM,
        ),
        reads=("object_pose", "level"),
        writes=("reachable_carry",),
        failure_reasons=("unreachable", "object_not_seen"),
    )

    def on_start(self) -> None:
        self.on_halted()  # a search of an earlier run is forgotten

    def on_halted(self) -> None:
        from bt_manip.manipulation import cancel_plan

        self._ticket = cancel_plan(getattr(self, "_ticket", None))

    def check(self) -> bool | Status:
        from bt_manip.manipulation import GraspConfig, check_carry, resting_pose, submit_plan

        if self._ticket is None:
            estimate = self.read("object_pose")
            if estimate is None:
                self.fail("object_not_seen", "no object pose estimate yet")
                return False
            context = self._require_context()
            pose = resting_pose(np.asarray(estimate.position), np.asarray(estimate.orientation))
            q = np.asarray(context.robot_observation.position, dtype=float)
            question = (
                pose,
                q,
                self.params.goal,
                self.read("level"),
                self.params.fingers,
                GraspConfig(pair_offset_m=self.params.pair_offset_m),
            )
            asked = self.read("reachable_carry")
            if asked is not None and asked.asks(*question):
                return True  # this tick's earlier check: its reachable_carry stands
            self._ticket = submit_plan(context, check_carry, *question)
        if not self._ticket.done():
            self.feedback_message = "planning"
            return Status.RUNNING
        check = self._ticket.result()
        self._ticket = None
        self.write("reachable_carry", check if check.plan.found else None)
        if not check.plan.found:
            self.fail("unreachable", check.plan.summary())
            return False
        return True


class ObjectAtGoal(Condition):
    """True when the estimated cuboid centre is within tolerance of the goal position.

    Judged on the estimate (camera, delayed by 90 ms): what a watching tree sees. Distances are
    world frame: horizontal (xy) and vertical (z) separately, since the score weighs them
    differently.

    With ``confirm_s`` > 0 the verdict has hysteresis: once the node has found the cuboid at the
    goal, it reports a departure only when every check over ``confirm_s`` of simulation time
    has found it out of tolerance. A noisy camera then does not make a watching tree re-place a
    cuboid that has not moved; a real knock is answered ``confirm_s`` later. Before the first
    "at the goal", and after a reported departure, each check decides alone.
    """

    # Hysteresis state, kept across the node's runs (a watching tree ticks it once a cycle).
    _seen_at_goal: bool = False
    _out_since: float | None = None

    manifest = Manifest(
        name="ObjectAtGoal",
        summary="The estimated cuboid centre is within tolerance of the goal position.",
        params=(
            Param(
                "xy_tolerance_m",
                float,
                "largest accepted horizontal distance",
                default=0.006,
                units="m",
                bounds=(0.0005, 0.1),
            ),
            Param(
                "z_tolerance_m",
                float,
                "largest accepted height difference",
                default=0.006,
                units="m",
                bounds=(0.0005, 0.1),
            ),
            Param(
                "confirm_s",
                float,
                "once at the goal, a departure counts only when every check over this long "
                "finds the cuboid out of tolerance (0: each check decides alone)",
                default=0.0,
                units="s",
                bounds=(0.0, 10.0),
            ),
        ),
        reads=("object_pose", "goal_pose"),
        failure_reasons=("not_at_goal", "object_not_seen"),
    )

    def check(self) -> bool:
        pose = self.read("object_pose")
        if pose is None:
            self.fail("object_not_seen", "no object pose estimate yet")
            return False
        error = np.asarray(pose.position, dtype=float) - np.asarray(
            self.read("goal_pose").position, dtype=float
        )
        xy, z = float(np.hypot(error[0], error[1])), float(abs(error[2]))
        distance = f"xy {xy * 1000:.1f} mm, z {z * 1000:.1f} mm from the goal"
        if xy <= self.params.xy_tolerance_m and z <= self.params.z_tolerance_m:
            self._seen_at_goal, self._out_since = True, None
            return True
        if self._seen_at_goal and self.params.confirm_s > 0.0:
            now = self.now()
            if self._out_since is None:
                self._out_since = now
            if now - self._out_since < self.params.confirm_s:
                return True
        self._seen_at_goal, self._out_since = False, None
        self.fail("not_at_goal", distance)
        return False
