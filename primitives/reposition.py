"""``Reposition``: carry the grasped cuboid to the goal and hold it there, closing the loop.

On start it takes over the :class:`~bt_manip.manipulation.HeldObjectCommand` of the grasp and
makes it follow a new path: a chain of Ruckig object trajectories (lift off the table unless the
cuboid is already lifted, travel, tilt at a safe height, lower; see
:func:`bt_manip.manipulation.carry_waypoints`). At level 4 the
target orientation is the smallest rotation that points the long axis along the goal's (rotation
about the long axis is not scored). Contact forces come from the QP at every control step.

Every tick it feeds the estimated (camera) pose back: the integral outer loop of
:meth:`HeldObjectCommand.correct` compares the estimate with the reference *at the frame's
capture time*, so the 90 ms camera delay is not mistaken for an error while moving, and it
removes the steady-state error of the hold. It also watches for a drop: an estimate more than
``drop_distance_m`` from the commanded pose fails with ``object_dropped``, so the tree can
re-grasp. With ``slip_angle_rad`` set (the level-4 tree sets it) it also watches the long axis:
an estimate whose long axis stays more than that angle off the commanded one for
``slip_confirm_s`` means the cuboid has turned in the grasp (a steep tilt can swing it round
the pinch); held like that it would be held wrong for the rest of the episode, so Reposition
lets go (the tips back off and rise, as ``Release``; the cuboid falls) and fails with
``object_slipped``, and the tree recovers as from a drop.

With ``hold`` it stays RUNNING at the goal (the episode's score keeps counting); otherwise it
succeeds once the estimate is within ``position_tolerance_m`` of the target. Either way, the
first time in a run that the path has finished with the estimate that close, it adds the
target's position to ``reached_targets`` (a tuple of world-frame positions [m], one per run that
got there): what a carry has reached once, a carry can reach (``HoldableGoal`` keeps such a
carry goal when a later cycle starts after a drop).
"""

from __future__ import annotations

import math

import numpy as np
from py_trees.common import Status

from bt_manip import Manifest, MotionLimits, ObjectPath, Param, Primitive
from bt_manip.manipulation import GraspState, aligned_orientation, carry_waypoints, grasp_miss
from bt_manip.primitives.params import DROP_DISTANCE_PARAM, RELEASE_PARAMS
from bt_manip.task.goals import long_axis_angle_error


class Reposition(Primitive):
    """Move the grasped cuboid to the goal and, with ``hold``, keep it there."""

    manifest = Manifest(
        name="Reposition",
        summary="Carry the grasped cuboid to the goal pose with pose feedback; with hold, stay.",
        params=(
            Param(
                "target",
                str,
                "target pose, a blackboard reference",
                default="{goal_pose}",
            ),
            Param(
                "hold",
                bool,
                "stay RUNNING, holding at the target, instead of succeeding",
                default=True,
            ),
            Param(
                "orient",
                str,
                "orientation at the target: 'auto' (the one Grasp planned the carry for, else "
                "the aligned long axis at level 4 and unchanged below), 'align' (long axis "
                "onto the target's), 'target' (the target's orientation) or 'keep'",
                default="auto",
                choices=("auto", "align", "target", "keep"),
            ),
            Param(
                "speed_mps",
                float,
                "largest object speed per axis",
                default=0.3,
                units="m/s",
                bounds=(0.005, 0.5),
            ),
            Param(
                "angular_speed_rad_s",
                float,
                "largest object angular speed",
                default=1.5,
                units="rad/s",
                bounds=(0.05, 4.0),
            ),
            Param(
                "position_tolerance_m",
                float,
                "the estimate this close after the path counts as reached (reached_targets); "
                "without hold: success",
                default=0.002,
                units="m",
                bounds=(0.0001, 0.05),
            ),
            DROP_DISTANCE_PARAM,
            Param(
                "slip_angle_rad",
                float,
                "long axis of the estimate this far off the commanded one (for slip_confirm_s) "
                "counts as turned in the grasp: let go and fail (0: not watched)",
                default=0.0,
                units="rad",
                bounds=(0.0, math.pi / 2),
            ),
            Param(
                "slip_confirm_s",
                float,
                "how long the long axis must stay off before it counts as a slip",
                default=0.5,
                units="s",
                bounds=(0.0, 10.0),
            ),
            *RELEASE_PARAMS,
            Param(
                "timeout_s",
                float,
                "without hold: give up after the trajectory plus this much time",
                default=5.0,
                units="s",
                bounds=(0.1, 120.0),
            ),
        ),
        reads=("object_pose", "grasp", "level"),
        reads_optional=("carry_orientation",),
        writes=("grasp", "reached_targets"),
        failure_reasons=("no_grasp", "object_dropped", "object_slipped", "timeout"),
        resources=("fingers",),
    )

    def on_start(self) -> None:
        self._state: GraspState | None = self.read("grasp")
        self._path: ObjectPath | None = None
        self._last_tick = self.now()
        self._slip_since: float | None = None
        self._reached = False

    def on_running(self) -> Status:
        now = self.now()
        if self._state is None:
            return self.fail("no_grasp", "no grasp on the blackboard: run Grasp first")
        if self._path is None:
            self._start_path(now)
        assert self._path is not None
        held = self._state.command
        context = self._require_context()
        estimator = context.estimator
        dt, self._last_tick = now - self._last_tick, now
        miss = grasp_miss(estimator, self._state)
        if miss is not None:
            if miss > self.params.drop_distance_m:
                self.write("grasp", None)
                return self.fail(
                    "object_dropped",
                    f"estimate {miss * 1000:.0f} mm from the commanded pose",
                )
            slip = self._slip(now, estimator)
            if slip:
                self._let_go(now)
                return self.fail("object_slipped", slip)
            held.correct(
                estimator.timestamp,
                np.asarray(estimator.position),
                np.asarray(estimator.orientation),
                dt,
            )
        if not self._path.finished(now) or (self.params.hold and (miss is None or self._reached)):
            return Status.RUNNING  # holding: judged on fresh estimates, until reached
        target_position = np.asarray(self.params.target.position, dtype=float)
        error = float(np.linalg.norm(np.asarray(estimator.position) - target_position))
        if error <= self.params.position_tolerance_m:
            if miss is not None:
                self._note_reached(target_position)
            return Status.RUNNING if self.params.hold else Status.SUCCESS
        if not self.params.hold and now > self._path.end_time + self.params.timeout_s:
            return self.fail("timeout", f"still {error * 1000:.1f} mm from the target")
        return Status.RUNNING

    def _note_reached(self, target_position: np.ndarray) -> None:
        """Add the target to ``reached_targets``, once per run."""
        if self._reached:
            return
        self._reached = True
        reached = tuple(self.read("reached_targets", ()))
        self.write("reached_targets", (*reached, target_position.copy()))
        if self.params.hold:
            self.feedback_message = f"holding at the target, reached at {self.now():.2f} s"

    def _slip(self, now: float, estimator) -> str:  # noqa: ANN001 - the context's estimator
        """Why the cuboid counts as turned in the grasp (``slip_angle_rad``), or ``""``."""
        limit = self.params.slip_angle_rad
        if limit <= 0.0:
            return ""
        assert self._state is not None
        _, commanded = self._state.commanded_pose(estimator.timestamp)
        signed = long_axis_angle_error(commanded, estimator.orientation)
        angle = min(signed, math.pi - signed)  # unsigned: a tracker's end-for-end flip is no slip
        if angle <= limit:
            self._slip_since = None
            return ""
        if self._slip_since is None:
            self._slip_since = now
        if now - self._slip_since < self.params.slip_confirm_s:
            return ""
        return (
            f"long axis {math.degrees(angle):.0f} deg off the commanded one for "
            f"{now - self._slip_since:.1f} s: turned in the grasp, let go"
        )

    def _let_go(self, now: float) -> None:
        """Open the grasp as ``Release`` does (the cuboid falls; the tree grasps it again)."""
        assert self._state is not None
        self.command(
            self._state.release_trajectory(
                self._require_context().tip_positions(),
                now,
                self.params.release_distance_m,
                self.params.retreat_height_m,
            )
        )
        self.write("grasp", None)

    def _start_path(self, now: float) -> None:
        assert self._state is not None
        held = self._state.command
        target = self.params.target
        start = held.reference(now)
        start_pose = (np.asarray(start.position), np.asarray(start.orientation))
        orient = self.params.orient
        planned = self.read("carry_orientation")
        goal_orientation = np.asarray(target.orientation, dtype=float)
        if orient == "auto" and planned is not None:
            orientation = np.asarray(planned, dtype=float)  # what Grasp found reachable
        elif orient == "target":
            orientation = goal_orientation
        elif orient == "align" or (orient == "auto" and self.read("level") == 4):
            orientation = aligned_orientation(start_pose[1], goal_orientation)
        else:
            orientation = start_pose[1]
        waypoints = carry_waypoints(start_pose, np.asarray(target.position), orientation)
        speed = self.params.speed_mps
        angular = self.params.angular_speed_rad_s
        self._path = held.follow_waypoints(
            now,
            waypoints,
            MotionLimits(speed, 8.0 * speed, 100.0 * speed),
            MotionLimits(angular, 6.0 * angular, 60.0 * angular),
        )
        self.command(held)
        self.feedback_message = f"carry, {self._path.end_time - now:.2f} s planned"
