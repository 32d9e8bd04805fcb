"""``Grasp``: approach the cuboid through stand-off points and close a three-fingertip pinch.

Lifecycle:

1. **plan** (first tick with a pose estimate): snap the estimated pose to lying flat on the table,
   enumerate the pinch grasps (one tip on the centre of one long side face, two on the opposite
   face at +-``pair_offset_m``) and pick the finger assignment that is reachable by IK within the
   joint limits, keeps every finger link clear of the cuboid and also reaches the poses the next
   primitive will take the object to (``purpose``: the carry to the goal, or the next turn),
   plus any a plugin asks for (``reach_offset_m``: a move the next primitive makes before the
   carry, e.g. a lift; ``reach``: a blackboard key with more poses);
2. **approach**: one synchronised Ruckig trajectory of the three tips: up to the approach height,
   over the stand-off points, down beside the faces, and in to 2 mm from the faces;
3. **close**: a :class:`~bt_manip.manipulation.HeldObjectCommand` at the estimated pose; the
   ProxSuite QP squeezes with at least ``normal_force_n`` inside the friction cones;
4. **verify**: after ``settle_s`` every tip must sit on its face (within ``contact_tolerance_m``
   of touching, measured against the estimated pose); a tip that went through the face plane
   found nothing to push on.

On success the blackboard key ``grasp`` holds a :class:`~bt_manip.manipulation.GraspState` whose
command keeps squeezing until the next primitive takes it over.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np
from py_trees.common import Status
from trifinger_simulation.tasks import move_cuboid

from bt_manip import FingertipTrajectory, Manifest, MotionLimits, ObjectState, Param, Primitive
from bt_manip.control.forces import ContactForceAllocator
from bt_manip.manipulation import (
    CarryCheck,
    GraspCandidate,
    GraspConfig,
    GraspPlanner,
    GraspSearchReport,
    GraspState,
    HeldObjectCommand,
    PlanTicket,
    Pose,
    cancel_plan,
    carry_orientations,
    carry_waypoints,
    force_allocator,
    parked_tip_position,
    plan_carry,
    resting_pose,
    staging_candidates,
    submit_plan,
    turned_pose,
    yaw_error,
)
from bt_manip.primitives.params import APPROACH_HEIGHT_PARAM, PAIR_OFFSET_PARAM

PRE_CONTACT_GAP_M = 0.002
"""The approach ends this far out of the faces; closing covers the rest [m]."""


class Grasp(Primitive):
    """Approach the cuboid from stand-off points and close a three-finger pinch."""

    manifest = Manifest(
        name="Grasp",
        summary="Approach the cuboid and close a three-fingertip pinch on its long side faces.",
        params=(
            Param(
                "purpose",
                str,
                "what follows (its poses are checked for reach): 'carry' to the goal, 'rotate' "
                "on the table, or 'stage': a carry to a spot near the centre (written to "
                "staging_pose) from where the goal is reachable",
                default="carry",
                choices=("carry", "rotate", "stage"),
            ),
            Param(
                "fingers",
                str,
                "'three' (pinch), 'two' (antipodal, cannot tilt) or 'auto' (three if possible)",
                default="auto",
                choices=("three", "two", "auto"),
            ),
            Param(
                "normal_force_n",
                float,
                "minimum squeeze per contact",
                default=0.5,
                units="N",
                bounds=(0.05, 1.5),
            ),
            Param(
                "approach_offset_m",
                float,
                "stand-off distance out from each face",
                default=0.035,
                units="m",
                bounds=(0.01, 0.1),
            ),
            APPROACH_HEIGHT_PARAM,
            PAIR_OFFSET_PARAM,
            Param(
                "approach_speed_mps",
                float,
                "largest tip speed per axis during the approach",
                default=0.8,
                units="m/s",
                bounds=(0.02, 1.0),
            ),
            Param(
                "max_turn_rad",
                float,
                "with purpose 'rotate': the largest turn to plan for (smaller ones are tried "
                "when it is out of reach)",
                default=0.785398,
                units="rad",
                bounds=(0.0, 0.785398),
            ),
            Param(
                "settle_s",
                float,
                "squeeze this long before checking the contacts",
                default=0.15,
                units="s",
                bounds=(0.0, 2.0),
            ),
            Param(
                "contact_tolerance_m",
                float,
                "largest accepted tip-to-face gap or penetration",
                default=0.003,
                units="m",
                bounds=(0.0005, 0.02),
            ),
            Param(
                "timeout_s",
                float,
                "give up after this much simulation time",
                default=8.0,
                units="s",
                bounds=(0.1, 60.0),
            ),
            Param(
                "reach_offset_m",
                float,
                "with purpose 'carry': the next primitive first moves the object by this "
                "offset (e.g. a lift), world frame; the grasp must reach it and the carry is "
                "planned from there",
                default=(0.0, 0.0, 0.0),
                units="m",
                bounds=(-0.2, 0.2),
                length=3,
                bindable=False,
            ),
            Param(
                "reach",
                str,
                "a '{key}' blackboard reference to more object poses the grasp must reach: a "
                "list of (position, orientation xyzw) world poses, or a callable "
                "reach(position, orientation) -> such a list given the grasp pose; '' for none",
                default="",
            ),
            Param(
                "goal",
                str,
                "the pose a carry ends at (purposes 'carry' and 'stage'; 'rotate' turns towards "
                "its yaw), a blackboard reference",
                default="{goal_pose}",
            ),
            Param(
                "onward_pair_offset_m",
                float,
                "with purpose 'stage': a second pinch geometry (pair_offset_m) the carry after "
                "the staging may grasp with, as a Selector's wider Grasp does; a spot counts "
                "when this node's or this geometry carries the cuboid from there to the goal "
                "(0: this node's only)",
                default=0.0,
                units="m",
                bounds=(0.0, 0.035),
            ),
        ),
        reads=("object_pose", "level"),
        reads_optional=("reachable_carry",),
        writes=(
            "grasp",
            "staging_pose",
            "carry_orientation",
            "planned_turn_rad",
            "reachable_carry",
        ),
        failure_reasons=("no_feasible_grasp", "contact_not_made", "timeout"),
        resources=("fingers",),
    )

    def on_start(self) -> None:
        self._phase = "wait_pose"
        self._start_time = self.now()
        self._trajectory: FingertipTrajectory | None = None
        self._rise: FingertipTrajectory | None = None
        self._held: HeldObjectCommand | None = None
        self._pose = None
        self._note = ""  # what the search chose, appended to the success message
        # A search still running from a run that timed out is forgotten.
        self._ticket: PlanTicket[GraspAnswer] | None = cancel_plan(getattr(self, "_ticket", None))
        self.write("grasp", None)

    def on_halted(self) -> None:
        self._ticket = cancel_plan(self._ticket)

    def on_running(self) -> Status:
        now = self.now()
        if now - self._start_time > self.params.timeout_s:
            return self.fail("timeout", f"{self._phase} not done after {self.params.timeout_s} s")
        if self._phase == "wait_pose":
            return self._plan(now)
        if self._phase == "approach":
            assert self._trajectory is not None
            if self._trajectory.finished(now):
                self._close(now)
            return Status.RUNNING
        if now - self._close_time < self.params.settle_s:
            return Status.RUNNING
        return self._verify()

    # ------------------------------------------------------------------ phases
    def _plan(self, now: float) -> Status:
        """Find the grasp (first tick with an estimate), then wait for the search's result.

        A carry that ``GraspReachable`` has planned for the same question (``reachable_carry``:
        same geometry, fingers and goal, the cuboid not moved since) is taken as it is.
        Otherwise the search is a planning job; while it runs elsewhere (real time), the tips
        rise to the approach height, the approach's first move, so the cuboid does not wait
        for the search and then for the rise.
        """
        if self._ticket is None:
            estimate = self.read("object_pose")
            if estimate is None:
                return Status.RUNNING
            context = self._require_context()
            pose = resting_pose(np.asarray(estimate.position), np.asarray(estimate.orientation))
            offset = np.asarray(self.params.reach_offset_m, dtype=float)
            query = GraspQuery(
                purpose=self.params.purpose,
                # This node's geometry, without changing the shared planner other nodes use.
                config=GraspConfig(
                    pair_offset_m=self.params.pair_offset_m,
                    standoff_m=self.params.approach_offset_m,
                    approach_height_m=self.params.approach_height_m,
                ),
                pose=pose,
                joint_positions=np.asarray(context.robot_observation.position, dtype=float),
                goal=self.params.goal,
                level=self.read("level"),
                fingers=self.params.fingers,
                extra_poses=self._extra_poses(pose),
                via=(pose[0] + offset, pose[1]) if offset.any() else None,
                max_turn_rad=self.params.max_turn_rad,
                onward_pair_offset_m=self.params.onward_pair_offset_m,
            )
            self._pose = pose
            answer = _checked_answer(self.read("reachable_carry"), query)
            if answer is not None:
                # Taken once. One this Grasp cannot take (another geometry) stays for the next
                # Grasp, e.g. a Selector's wider pinch; it still answers only an unmoved cuboid.
                self.write("reachable_carry", None)
                return self._answered(answer, now)
            self._ticket = submit_plan(context, search_grasp, query)
            answered = self._ticket.done()
            if not answered:
                self._start_rise(now)
        else:
            answered = self._ticket.done()
        if not answered:
            self.feedback_message = "planning"
            return Status.RUNNING
        answer = self._ticket.result()
        self._ticket = None
        return self._answered(answer, now)

    def _answered(self, answer: GraspAnswer, now: float) -> Status:
        for key, value in answer.writes.items():
            self.write(key, value)
        self._note = f"; {answer.note}" if answer.note else ""
        if answer.candidate is None:
            return self.fail("no_feasible_grasp", answer.report.summary())
        self._approach(answer.candidate, self._pose, now)
        return Status.RUNNING

    def _travel_height(self, tips: np.ndarray) -> np.ndarray:
        """``tips`` (3, 3) raised to the approach height where they are lower [m]."""
        travel = np.array(tips)
        travel[:, 2] = np.maximum(travel[:, 2], self.params.approach_height_m)
        return travel

    def _limits(self) -> MotionLimits:
        speed = self.params.approach_speed_mps
        return MotionLimits(speed, 8.0 * speed, 120.0 * speed)

    def _start_rise(self, now: float) -> None:
        """Lift the tips straight up to the approach height while the search runs."""
        tips = self._require_context().tip_positions()
        travel = self._travel_height(tips)
        if np.allclose(travel, tips):
            return
        self._rise = FingertipTrajectory(tips, [travel], now, limits=self._limits())
        self.command(self._rise)

    def _approach(self, candidate: GraspCandidate, pose: Pose, now: float) -> None:
        """Command the approach from where the tips are now to 2 mm off the faces."""
        context = self._require_context()
        grasp = candidate.grasp
        tips = context.tip_positions()
        # From the rise's own state when the tips were rising (no jump in the setpoint).
        travel = self._travel_height(tips) if self._rise is None else self._rise.waypoints[-1]
        standoff = grasp.tip_centres_world(*pose, standoff_m=candidate.standoff_m)
        over = standoff.copy()
        over[:, 2] = self.params.approach_height_m
        pre_contact = grasp.tip_centres_world(*pose, standoff_m=PRE_CONTACT_GAP_M)
        self._parked = None
        if grasp.idle_finger is not None:  # the idle finger goes to its parked position
            self._parked = parked_tip_position(context.kinematics, grasp.idle_finger)
            for waypoint in (over, standoff, pre_contact):
                waypoint[grasp.idle_finger] = self._parked
        waypoints = [travel, over, standoff, pre_contact]
        if self._rise is None:
            self._trajectory = FingertipTrajectory(tips, waypoints, now, limits=self._limits())
        else:
            self._trajectory = self._rise.replan(now, waypoints)
        self.command(self._trajectory)
        self._grasp = grasp
        self._phase = "approach"
        self.feedback_message = f"approach, single finger {grasp.single_finger}"

    def _extra_poses(self, pose: Pose) -> tuple[Pose, ...]:
        """The poses of the ``reach`` parameter (resolved from the blackboard), as arrays."""
        extra = self.params.reach
        if isinstance(extra, str):  # '' (none) or an unresolved literal
            return ()
        if callable(extra):
            extra = extra(pose[0].copy(), pose[1].copy())
        poses = []
        try:
            for item in extra:
                position, orientation = (
                    (item.position, item.orientation) if hasattr(item, "position") else item
                )
                position = np.asarray(position, dtype=float).reshape(3)
                orientation = np.asarray(orientation, dtype=float).reshape(4)
                if not (np.isfinite(position).all() and np.isfinite(orientation).all()):
                    raise ValueError("not finite")
                poses.append((position, orientation / np.linalg.norm(orientation)))
        except (TypeError, ValueError) as exc:
            raise ValueError(
                f"parameter 'reach' must give (position (3,), orientation xyzw (4,)) poses: {exc}"
            ) from exc
        return tuple(poses)

    def _close(self, now: float) -> None:
        context = self._require_context()
        allocator = force_allocator(context, len(self._grasp.active_fingers))
        if allocator.config.min_normal_force != self.params.normal_force_n:
            allocator = ContactForceAllocator(
                replace(
                    allocator.config,
                    min_normal_force=self.params.normal_force_n,
                    target_normal_force=max(
                        allocator.config.target_normal_force, self.params.normal_force_n
                    ),
                ),
                n_contacts=allocator.n_contacts,
            )
        rest = ObjectState.at_rest(*self._pose)
        self._held = HeldObjectCommand(
            self._grasp,
            lambda _t: rest,
            allocator,
            parked_tip=self._parked,
        )
        self.command(self._held)
        self._close_time = now
        self._phase = "close"
        self.feedback_message = "closing"

    def _verify(self) -> Status:
        context = self._require_context()
        position, orientation = self._pose
        points, normals = self._grasp.contacts_world(position, orientation)
        tips = context.tip_positions()
        # Depth of each tip sphere past its face: 0 when touching, > 0 when it went through.
        active = list(self._grasp.active_fingers)
        depth = np.einsum("ij,ij->i", (tips - points)[active], normals[active])
        depth += self._grasp.tip_radius_m
        worst = float(np.abs(depth).max())
        if worst > self.params.contact_tolerance_m:
            return self.fail(
                "contact_not_made",
                f"tip depth past the faces {np.round(depth * 1000, 1).tolist()} mm "
                f"(tolerance {self.params.contact_tolerance_m * 1000:.1f} mm)",
            )
        assert self._held is not None
        self.write("grasp", GraspState(self._grasp, self._held))
        self.feedback_message = f"grasped, worst contact {worst * 1000:.1f} mm{self._note}"
        return Status.SUCCESS


# ---------------------------------------------------------------------- the search (a job)
@dataclass(frozen=True)
class GraspQuery:
    """What one Grasp node asks the planner: world frame, metres, radians, quaternions xyzw."""

    purpose: str
    """'carry', 'rotate' or 'stage' (the node's parameter)."""
    config: GraspConfig
    pose: Pose
    """The cuboid's pose snapped to lying on the table."""
    joint_positions: np.ndarray
    """The fingers' joint positions when the search was asked for [rad] (IK starts there)."""
    goal: move_cuboid.Pose
    level: int
    fingers: str
    extra_poses: tuple[Pose, ...] = ()
    """Purpose 'carry': more poses the grasp must reach (the ``reach`` parameter)."""
    via: Pose | None = None
    """Purpose 'carry': the pose after the next primitive's first move (``reach_offset_m``)."""
    max_turn_rad: float = math.pi / 4
    """Purpose 'rotate': the largest turn to plan for."""
    onward_pair_offset_m: float = 0.0
    """Purpose 'stage': a second pair offset [m] the carry after the staging may grasp with,
    besides ``config``'s own (0: none)."""


@dataclass(frozen=True)
class GraspAnswer:
    """The search's result: the grasp (``None``: none reachable), its report, and the
    blackboard keys to write (``staging_pose``, ``carry_orientation``, ``planned_turn_rad``)."""

    candidate: GraspCandidate | None
    report: GraspSearchReport | None
    writes: dict[str, object] = field(default_factory=dict)
    note: str = ""
    """What the search chose, for the node's success message (e.g. a staging relay)."""


def _checked_answer(check: CarryCheck | None, query: GraspQuery) -> GraspAnswer | None:
    """The answer ``check`` (``GraspReachable``'s plan) gives to ``query``, or ``None`` when it
    was asked something else: another purpose, fingers, geometry or goal, a moved cuboid, or
    poses beyond the carry's (``reach``, ``reach_offset_m``)."""
    if (
        check is None
        or query.purpose != "carry"
        or query.extra_poses
        or query.via is not None
        or not check.plan.found
        or not check.answers(query.pose, query.goal, query.level, query.fingers, query.config)
    ):
        return None
    plan = check.plan
    return GraspAnswer(plan.candidate, plan.report, {"carry_orientation": plan.target_orientation})


def search_grasp(planner: GraspPlanner, query: GraspQuery) -> GraspAnswer:
    """The Grasp node's planning job (:func:`bt_manip.manipulation.submit_plan`)."""
    planner = planner.with_config(query.config)
    q = query.joint_positions
    if query.purpose == "stage":
        return _search_staging(planner, query)
    if query.purpose == "rotate":
        return _search_turn(planner, query)
    plan = plan_carry(
        planner,
        query.pose,
        q,
        query.goal,
        query.level,
        query.fingers,
        extra_poses=query.extra_poses,
        via=query.via,
    )
    return GraspAnswer(plan.candidate, plan.report, {"carry_orientation": plan.target_orientation})


def _search_staging(planner: GraspPlanner, query: GraspQuery) -> GraspAnswer:
    """Grasp for a carry to a staging spot from where the goal can be reached.

    The spots of :func:`staging_candidates` are tried with the cuboid turned about the vertical
    as :func:`carry_orientations` proposes (the orientation it is put down in decides which
    grasps reach it next). A spot counts when a carry from it to the goal is found with this
    node's geometry or ``onward_pair_offset_m`` (a wider Grasp the tree falls back on).

    When no reachable spot has an onward grasp to the goal, the reachable spot nearest the goal
    is used (and only if it is nearer than the cuboid is now): the next attempt stages again
    from there, so the cuboid is relayed towards the goal and never back and forth.
    """
    pose, q, goal, level = query.pose, query.joint_positions, query.goal, query.level
    goal_position = np.asarray(goal.position, dtype=float)
    final_fingers = "three" if level == 4 else "auto"
    fallback = None
    fallback_distance = float(np.linalg.norm(pose[0][:2] - goal_position[:2]))
    report = None
    onward = query.onward_pair_offset_m
    onward_planners = planner.with_pair_offsets((onward,) if onward > 0.0 else ())
    for spot in staging_candidates(pose[0], goal_position):
        for staged_orientation in carry_orientations(pose[1], pose[1], level=None):
            staged = (spot, staged_orientation)
            candidate, report = planner.plan(
                *pose,
                q,
                carry_poses=tuple(carry_waypoints(pose, *staged)),
                fingers=query.fingers,
            )
            if candidate is None:
                continue
            if any(
                plan_carry(
                    onward_planner, staged, candidate.joint_positions, goal, level, final_fingers
                ).found
                for onward_planner in onward_planners
            ):
                note = f"staging at {_mm(spot)}, a carry on to the goal from there"
                writes = {"staging_pose": move_cuboid.Pose(*staged)}
                return GraspAnswer(candidate, report, writes, note)
            distance = float(np.linalg.norm(spot[:2] - goal_position[:2]))
            if distance < fallback_distance:
                fallback, fallback_distance = (candidate, staged), distance
    if fallback is not None:
        note = f"staging at {_mm(fallback[1][0])}, a relay: no spot has a carry on to the goal"
        writes = {"staging_pose": move_cuboid.Pose(*fallback[1])}
        return GraspAnswer(fallback[0], report, writes, note)
    return GraspAnswer(None, report)


def _mm(position: np.ndarray) -> str:
    """A table spot's xy in mm, world frame, e.g. ``(52, -13) mm``."""
    return f"({position[0] * 1000:.0f}, {position[1] * 1000:.0f}) mm"


def _search_turn(planner: GraspPlanner, query: GraspQuery) -> GraspAnswer:
    """Grasp for the largest turn towards the goal yaw that one grasp allows.

    Tries turns of ``max_turn_rad``, then 2/3 and 4/9 of it (clipped to the yaw error); the turn
    found is written to ``planned_turn_rad`` for Rotate45.
    """
    pose = query.pose
    error = yaw_error(pose[1], np.asarray(query.goal.orientation, dtype=float))
    first_report = None
    for fraction in (1.0, 2.0 / 3.0, 4.0 / 9.0):
        turn = math.copysign(min(abs(error), fraction * query.max_turn_rad), error)
        candidate, report = planner.plan(
            *pose,
            query.joint_positions,
            carry_poses=(turned_pose(pose, turn),),
            fingers=query.fingers,
        )
        first_report = first_report or report
        if candidate is not None:
            return GraspAnswer(candidate, report, {"planned_turn_rad": abs(turn)})
    return GraspAnswer(None, first_report)
