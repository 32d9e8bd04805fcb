"""Reusable closed-loop scenarios on the simulated platform, with measured reports.

:func:`pinch_lift_hold` is the control stack end to end, the way a primitive would use it:

1. **Sense.** The object pose comes from the platform's camera (10 Hz, delayed, optionally
   noisy) through :class:`~bt_manip.control.estimation.ObjectPoseEstimator`; the true pose is read
   only
   to *score* the run, never to plan or control.
2. **Plan.** :class:`~bt_manip.manipulation.grasp_geometry.GraspPlanner` picks a collision-free
pinch grasp
   at the estimated pose.
3. **Approach.** A :class:`~bt_manip.control.motion.FingertipTrajectory` (Ruckig) takes the tips
through
   *lift* (straight up to the approach height), *over* (above the stand-off points),
   *stand-off* (``standoff_m`` out of the faces) and *contact* (tip surfaces on the faces).
4. **Squeeze.** A :class:`~bt_manip.manipulation.held_object.HeldObjectCommand` holds the object at
the
   estimated pose with QP contact forces (the allocator's minimum normal force is the squeeze)
   while it still rests on the table.
5. **Lift.** The same command follows an :class:`~bt_manip.control.motion.ObjectTrajectory` up by
   ``lift_m`` (before its start time that trajectory is the static estimated pose, so squeeze and
   lift are one continuous reference).
6. **Settle, then hold** for ``hold_s``. With ``use_camera_feedback`` each newly fused camera
   frame feeds :meth:`~bt_manip.manipulation.held_object.HeldObjectCommand.correct` (the slow
   integral loop
   on the estimated pose) from the squeeze on.

Every step runs the same 1 kHz loop (:class:`_ControlLoop`): read the robot and the camera,
sample the command at simulation time,
:meth:`~bt_manip.control.impedance.ImpedanceController.torques`,
``platform.append_desired_action``.

The :class:`PinchHoldReport` holds measured numbers only: drift of the *true* object centre over
the hold, final height and its error, fingertip-to-surface gaps, a drop flag, QP feasibility per
phase, torques, and wall-clock timings (diagnostics; control uses simulation time only).

Units: metres, seconds, newtons, N·m in the code; the report's ``*_mm`` / ``*_us`` fields are
millimetres / microseconds. World frame; quaternions xyzw.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np
import pybullet
from numpy.typing import ArrayLike, NDArray

from bt_manip.control.command import FingertipCommand, FingertipSetpoint
from bt_manip.control.estimation import EstimatorConfig, MotionPrior, ObjectPoseEstimator
from bt_manip.control.forces import ContactForceAllocator, ForceAllocation, ForceAllocatorConfig
from bt_manip.control.impedance import ImpedanceController, ImpedanceGains
from bt_manip.control.kinematics import TriFingerKinematics
from bt_manip.control.motion import (
    DEFAULT_OBJECT_LINEAR_LIMITS,
    FingertipTrajectory,
    MotionLimits,
    ObjectTrajectory,
)
from bt_manip.manipulation.grasp_geometry import GraspConfig, GraspPlanner, PinchGrasp
from bt_manip.manipulation.held_object import FeedbackGains, HeldObjectCommand
from bt_manip.sim.platform import CuboidPlatform, PlatformConfig
from bt_manip.task import cuboid
from bt_manip.validators import finite_number, finite_vector

APPROACH_LIMITS = MotionLimits(max_velocity=0.2, max_acceleration=2.0, max_jerk=20.0)
"""Per-axis fingertip limits of the approach [m/s, m/s^2, m/s^3]: slow enough to arrive on the
faces gently (the last segment ends at rest on the contact points)."""

DROP_HEIGHT_MARGIN_M = 0.005
"""The object counts as dropped when its centre is less than this above its resting height on
the table [m] during the hold."""

DROP_DISTANCE_M = 0.02
"""The object counts as dropped when its true centre is farther than this from the commanded
object position [m], from the start of the lift on."""

_PHASES = ("approach", "squeeze", "lift", "settle", "hold")


@dataclass(frozen=True)
class PinchHoldReport:
    """Measured outcome of one :func:`pinch_lift_hold` run.

    Poses are world frame (position [m], orientation xyzw). Distances in ``*_mm`` fields are
    millimetres, times in ``*_s`` seconds of simulation time unless they say ``wall``, and
    ``*_us`` microseconds of wall time. Fields that a run did not reach (no grasp found, dropped
    before the hold) are NaN.

    Attributes:
        grasp_found: whether the planner found a grasp at the estimated pose.
        grasp_search: the planner's one-line summary of the assignments tried and rejected.
        single_finger: index of the finger alone on its face (-1 without a grasp).
        initial_position, initial_orientation: true pose before the run.
        estimated_position, estimated_orientation: the estimator's pose the grasp was planned at.
        goal_position: commanded object centre at the end of the lift (estimate + lift) [m].
        drift_mm: largest distance of the true object centre from where it was when the hold
            began, over the hold.
        final_position: true object centre at the end of the run [m].
        final_height_m: its z [m].
        height_error_mm: final true z minus the goal z.
        final_position_error_mm: distance of the final true centre from ``goal_position``.
        tip_gap_min_mm, tip_gap_max_mm: smallest / largest distance between a fingertip's sphere
            (``tip_radius_m`` about the tip frame) and the cuboid's surface (true pose) over the
            hold, any finger; negative = overlap. The tip mesh is only roughly that sphere
            (tessellation, the narrowing above the equator, rolling), so touching tips show up
            as small positive gaps here (docs/platform.md); ``hold_min_contact_force_n`` is the
            exact contact test.
        hold_min_contact_force_n: (3,) per finger, the smallest summed normal force between that
            finger and the cuboid over the hold steps, from pybullet's contact points [N]
            (0 = it lost contact at some step).
        hold_contact_lost_ticks: hold steps in which some finger had no contact with the cuboid.
        hold_other_link_contact_ticks: hold steps in which a link other than a fingertip link
            (e.g. a lower-link shaft) touched the cuboid.
        dropped: whether the object fell (see ``DROP_HEIGHT_MARGIN_M`` / ``DROP_DISTANCE_M``);
            the run stops at the first such step.
        drop_reason: why (empty when not dropped).
        drop_time_s: simulation time of the drop (NaN when not dropped).
        allocations: number of QP allocations per phase (keys of ``_PHASES`` after approach).
        infeasible_allocations: of those, how many were infeasible (wrench fallback used).
        hold_allocations_feasible: every allocation during the hold met the wrench.
        max_abs_torque_nm: largest commanded joint torque magnitude over the run [N·m].
        hold_saturated_ticks: hold ticks in which some joint torque reached the controller's clip.
        phase_start_s: simulation start time of each phase [s]; ``end_s``: end of the run [s].
        qp_period_ms: how often the command re-solves the QP [ms of simulation time].
        camera_corrections: how many camera frames fed the outer loop.
        position_offset_mm: the outer loop's final commanded-position offset (3,) [mm].
        approach_plan_us, lift_plan_us: Ruckig planning wall time.
        setpoint_us, impedance_us: mean wall time per tick of ``command.setpoint`` and of
            ``ImpedanceController.torques`` while holding the object (squeeze to end).
        qp_amortised_us: QP wall time (whole ``allocate`` calls) per tick over the same ticks.
        qp_solve_us, qp_allocate_us: median ProxSuite solve / whole-allocate wall time.
        wall_s: wall time of the run, platform construction included [s].
    """

    grasp_found: bool
    grasp_search: str
    single_finger: int
    initial_position: NDArray[np.float64]
    initial_orientation: NDArray[np.float64]
    estimated_position: NDArray[np.float64]
    estimated_orientation: NDArray[np.float64]
    goal_position: NDArray[np.float64]
    drift_mm: float
    final_position: NDArray[np.float64]
    final_height_m: float
    height_error_mm: float
    final_position_error_mm: float
    tip_gap_min_mm: float
    tip_gap_max_mm: float
    hold_min_contact_force_n: NDArray[np.float64]
    hold_contact_lost_ticks: int
    hold_other_link_contact_ticks: int
    dropped: bool
    drop_reason: str
    drop_time_s: float
    allocations: dict[str, int]
    infeasible_allocations: dict[str, int]
    hold_allocations_feasible: bool
    max_abs_torque_nm: float
    hold_saturated_ticks: int
    phase_start_s: dict[str, float]
    end_s: float
    qp_period_ms: float
    camera_corrections: int
    position_offset_mm: NDArray[np.float64]
    approach_plan_us: float
    lift_plan_us: float
    setpoint_us: float
    impedance_us: float
    qp_amortised_us: float
    qp_solve_us: float
    qp_allocate_us: float
    wall_s: float

    @property
    def held(self) -> bool:
        """The grasp was found, the object was not dropped and the hold ran to its end."""
        return self.grasp_found and not self.dropped and math.isfinite(self.drift_mm)

    def summary(self) -> str:
        """One line for logs and assertion messages."""
        if not self.grasp_found:
            return f"no grasp: {self.grasp_search}"
        infeasible = sum(self.infeasible_allocations.values())
        return (
            f"drift {self.drift_mm:.2f} mm, height error {self.height_error_mm:.2f} mm, "
            f"tip gaps [{self.tip_gap_min_mm:.2f}, {self.tip_gap_max_mm:.2f}] mm, "
            f"min contact forces {np.round(self.hold_min_contact_force_n, 2).tolist()} N, "
            f"shaft contacts {self.hold_other_link_contact_ticks} ticks, "
            f"dropped {self.dropped}{' (' + self.drop_reason + ')' if self.dropped else ''}, "
            f"infeasible QPs {infeasible}/{sum(self.allocations.values())}, "
            f"max |tau| {self.max_abs_torque_nm:.3f} N m, single finger {self.single_finger}, "
            f"wall {self.wall_s:.1f} s"
        )


@dataclass
class _TickTimes:
    """Wall-time samples [us] of the loop's two computations, per tick."""

    setpoint_us: list[float] = field(default_factory=list)
    impedance_us: list[float] = field(default_factory=list)


class _ControlLoop:
    """The 1 kHz loop: ``sense()`` then ``act(command)`` once per simulation step.

    ``sense`` reads the robot state at the current time index and fuses a new camera frame into
    the estimator; ``act`` samples the command at the current simulation time, computes the
    impedance torques and appends them (which steps the physics by one ``time_step_s``).
    """

    def __init__(
        self,
        platform: CuboidPlatform,
        controller: ImpedanceController,
        estimator: ObjectPoseEstimator,
    ) -> None:
        self.platform = platform
        self.controller = controller
        self.estimator = estimator
        self.dt = platform.time_step_s
        self.index = 0  # time index of the next action; time_s = index * dt
        self.times = _TickTimes()
        self.max_abs_torque = 0.0
        self.saturated = False  # whether the last torque reached the clip on some joint
        self._observation = None

    @property
    def observation(self):  # noqa: ANN201 - trifinger_simulation Observation
        """The robot observation read by the last :meth:`sense` (state before the next action)."""
        return self._observation

    @property
    def time_s(self) -> float:
        """Simulation time of the next action [s]."""
        return self.index * self.dt

    def sense(self, motion: MotionPrior | None = None) -> bool:
        """Read robot and camera at the current index; return whether a new frame was fused.

        ``motion``: the estimator's motion prior (the held object's commanded pose), if any.
        """
        self._observation = self.platform.get_robot_observation(self.index)
        frame = self.platform.get_camera_observation(self.index)
        return self.estimator.update(frame, self.time_s, motion=motion)

    def act(self, command: FingertipCommand) -> FingertipSetpoint:
        """Sample ``command``, compute and apply the torques for one step; return the setpoint."""
        observation = self._observation
        begin = time.perf_counter()
        setpoint = command.setpoint(self.time_s)
        middle = time.perf_counter()
        torque = self.controller.torques(observation.position, observation.velocity, setpoint)
        finish = time.perf_counter()
        self.times.setpoint_us.append((middle - begin) * 1e6)
        self.times.impedance_us.append((finish - middle) * 1e6)
        peak = float(np.abs(torque).max())
        self.max_abs_torque = max(self.max_abs_torque, peak)
        self.saturated = peak >= self.controller.torque_limit - 1e-9
        self.platform.append_desired_action(self.platform.Action(torque=torque))
        self.index += 1
        return setpoint


def _validated_pose(pose: object) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    try:
        position = np.asarray(pose.position, dtype=float).reshape(-1)  # type: ignore[attr-defined]
        orientation = np.asarray(pose.orientation, dtype=float).reshape(-1)  # type: ignore[attr-defined]
    except AttributeError as error:
        raise TypeError("initial_pose must have position (3,) and orientation (4,)") from error
    return (
        finite_vector(position, 3, "initial_pose.position"),
        finite_vector(orientation, 4, "initial_pose.orientation"),
    )


def tip_surface_gaps(
    tip_positions: ArrayLike,
    object_position: ArrayLike,
    object_orientation: ArrayLike,
    tip_radius_m: float,
) -> NDArray[np.float64]:
    """Distance [m] between each fingertip sphere's surface and the cuboid surface, (3,).

    Args:
        tip_positions: (3, 3) fingertip centres, world frame [m].
        object_position: (3,) cuboid centre, world frame [m].
        object_orientation: (4,) cuboid orientation, xyzw.
        tip_radius_m: effective fingertip radius [m].

    Returns:
        Per finger, negative when the sphere overlaps the cuboid.
    """
    # pybullet's C conversion, far cheaper than scipy's Rotation at every hold step
    # (docs/performance.md)
    rotation = np.array(pybullet.getMatrixFromQuaternion(object_orientation)).reshape(3, 3)
    local = (np.asarray(tip_positions, dtype=float) - np.asarray(object_position)) @ rotation
    excess = np.abs(local) - cuboid.HALF_SIZE_M
    outside = np.linalg.norm(np.maximum(excess, 0.0), axis=-1)
    inside = np.minimum(excess.max(axis=-1), 0.0)  # signed distance to the box, < 0 inside
    return outside + inside - tip_radius_m


def approach_waypoints(
    start_tips: ArrayLike,
    grasp: PinchGrasp,
    position: ArrayLike,
    orientation_xyzw: ArrayLike,
    config: GraspConfig,
    standoff_m: float | None = None,
) -> list[NDArray[np.float64]]:
    """Fingertip waypoints (3, 3) each, world [m], from ``start_tips`` to the grasp's contacts.

    *lift*: straight up to ``config.approach_height_m`` (left out when the tips are already at
    or above it); *over*: above the stand-off points at that height; *stand-off*: ``standoff_m``
    (default ``config.standoff_m``; the planner may have found only a shorter one reachable) out
    of the faces along their normals; *contact*: tip spheres touching the faces. Computed for
    the object pose (``position`` [m], ``orientation_xyzw``).
    """
    standoff_m = config.standoff_m if standoff_m is None else standoff_m
    start = np.asarray(start_tips, dtype=float).reshape(3, 3)
    position = np.asarray(position, dtype=float)
    orientation = np.asarray(orientation_xyzw, dtype=float)
    contact = grasp.tip_centres_world(position, orientation)
    standoff = grasp.tip_centres_world(position, orientation, standoff_m=standoff_m)
    over = standoff.copy()
    over[:, 2] = config.approach_height_m
    lifted = start.copy()
    lifted[:, 2] = max(config.approach_height_m, float(start[:, 2].max()))
    waypoints = [lifted, over, standoff, contact]
    if np.abs(lifted - start).max() < 1e-6:
        waypoints = waypoints[1:]
    return waypoints


def pinch_lift_hold(
    initial_pose: object,
    *,
    lift_m: float = 0.05,
    hold_s: float = 10.0,
    platform_config: PlatformConfig | None = None,
    seed: int = 0,
    use_camera_feedback: bool = True,
    kinematics: TriFingerKinematics | None = None,
    planner: GraspPlanner | None = None,
    gains: ImpedanceGains | None = None,
    grasp_config: GraspConfig | None = None,
    allocator_config: ForceAllocatorConfig | None = None,
    estimator_config: EstimatorConfig | None = None,
    feedback_gains: FeedbackGains | None = None,
    approach_limits: MotionLimits = APPROACH_LIMITS,
    lift_limits: MotionLimits = DEFAULT_OBJECT_LINEAR_LIMITS,
    squeeze_s: float = 0.3,
    settle_s: float = 0.5,
) -> PinchHoldReport:
    """Pinch the cuboid with three fingertips, lift it by ``lift_m`` and hold it for ``hold_s``.

    See the module docstring for the phases. The run builds and closes its own
    :class:`~bt_manip.sim.platform.CuboidPlatform`.

    Args:
        initial_pose: anything with ``position`` (3,) [m] and ``orientation`` (4,) xyzw, e.g. a
            ``move_cuboid.Pose``; the cuboid should lie on a long face on the table.
        lift_m: height of the lift [m], in (0, 0.15].
        hold_s: duration of the hold after the lift and ``settle_s`` [s].
        platform_config: physics and camera model (noise, delay); default
            :class:`~bt_manip.sim.platform.PlatformConfig`.
        seed: camera-noise seed.
        use_camera_feedback: close the slow outer loop on the estimated pose while holding.
        kinematics: a shared :class:`TriFingerKinematics` (built when None).
        planner: a shared :class:`GraspPlanner` (it keeps a collision-checking pybullet client;
            built with ``grasp_config`` and closed after planning when None). When given, its
            own config is used and ``grasp_config`` must be None or the same.
        gains: impedance gains (the seed team's by default).
        grasp_config: pinch geometry and approach heights.
        allocator_config: contact-force QP parameters (mu 0.5, 0.5 N squeeze by default).
        estimator_config: camera-pose filter constants.
        feedback_gains: outer-loop gains of :class:`HeldObjectCommand`.
        approach_limits: per-axis fingertip limits of the approach.
        lift_limits: per-axis object limits of the lift.
        squeeze_s: time the grasp squeezes the object on the table before the lift [s].
        settle_s: time between the end of the lift and the start of the hold [s].

    Returns:
        The measured :class:`PinchHoldReport`.
    """
    wall_begin = time.perf_counter()
    true_position, true_orientation = _validated_pose(initial_pose)
    finite_number(lift_m, "lift_m", low=0.0, high=0.15, low_open=True)
    finite_number(hold_s, "hold_s", low=0.0, high=600.0)
    finite_number(squeeze_s, "squeeze_s", low=0.0, high=10.0)
    finite_number(settle_s, "settle_s", low=0.0, high=10.0)
    if kinematics is None:
        kinematics = TriFingerKinematics()
    if not isinstance(kinematics, TriFingerKinematics):
        raise TypeError(f"kinematics must be a TriFingerKinematics, got {type(kinematics)}")
    if planner is None:
        planner = GraspPlanner(kinematics, GraspConfig() if grasp_config is None else grasp_config)
        own_planner = True
    elif not isinstance(planner, GraspPlanner):
        raise TypeError(f"planner must be a GraspPlanner, got {type(planner).__name__}")
    elif grasp_config is not None and grasp_config != planner.config:
        raise ValueError("grasp_config differs from planner.config: pass one or the other")
    else:
        own_planner = False
    grasp_config = planner.config
    controller = ImpedanceController(kinematics, gains)
    estimator = ObjectPoseEstimator(estimator_config)
    allocator = ContactForceAllocator(allocator_config)

    with CuboidPlatform(initial_pose, config=platform_config, seed=seed) as platform:
        loop = _ControlLoop(platform, controller, estimator)
        loop.sense()  # the frame captured at t = 0 is visible at once
        position, orientation = estimator.position, estimator.orientation
        q_start = loop.observation.position
        try:
            candidate, search = planner.plan(position, orientation, q_start)
        finally:
            if own_planner:
                planner.collision_checker.close()
        result: dict[str, object] = {
            "grasp_found": candidate is not None,
            "grasp_search": search.summary(),
            "single_finger": -1 if candidate is None else candidate.grasp.single_finger,
            "initial_position": true_position,
            "initial_orientation": true_orientation,
            "estimated_position": position,
            "estimated_orientation": orientation,
        }
        if candidate is None:
            return _empty_report(result, time.perf_counter() - wall_begin)
        grasp = candidate.grasp

        start = kinematics.tip_positions(q_start).copy()
        waypoints = approach_waypoints(
            start, grasp, position, orientation, grasp_config, candidate.standoff_m
        )
        approach = FingertipTrajectory(start, waypoints, 0.0, limits=approach_limits)

        # Squeeze then lift: one reference, static at the estimated pose until the lift starts.
        lift_start = approach.end_time + squeeze_s
        goal_position = position + np.array([0.0, 0.0, lift_m])
        lift = ObjectTrajectory(
            position, orientation, goal_position, orientation, lift_start, linear_limits=lift_limits
        )
        held = HeldObjectCommand(
            grasp,
            lift.sample,
            allocator,
            feedback=FeedbackGains() if feedback_gains is None else feedback_gains,
        )
        phase_start = {
            "approach": 0.0,
            "squeeze": approach.end_time,
            "lift": lift_start,
            "settle": lift.end_time,
            "hold": lift.end_time + settle_s,
        }
        end_time = phase_start["hold"] + hold_s
        result.update(
            goal_position=goal_position,
            phase_start_s=phase_start,
            approach_plan_us=approach.plan_time_us,
            lift_plan_us=lift.plan_time_us,
        )

        while loop.time_s < approach.end_time:
            loop.sense()  # keeps the estimator current; the approach is open loop
            loop.act(approach)

        monitor = _HoldMonitor(phase_start, grasp.tip_radius_m, _ContactProbe(platform))
        held_from_tick = loop.index
        last_correction = loop.time_s
        corrections = 0
        last_allocation: ForceAllocation | None = None
        while loop.time_s < end_time - 1e-9:
            now = loop.time_s
            if loop.sense(held.commanded_pose) and use_camera_feedback:
                held.correct(
                    estimator.timestamp,
                    estimator.position,
                    estimator.orientation,
                    now - last_correction,
                )
                last_correction = now
                corrections += 1
            loop.act(held)
            if held.last_allocation is not last_allocation:
                last_allocation = held.last_allocation
                monitor.count_allocation(now, last_allocation)
            true_pose = platform.get_true_object_pose()
            commanded_position = np.asarray(held.commanded_pose(now)[0])
            monitor.observe(
                now,
                np.asarray(true_pose.position),
                np.asarray(true_pose.orientation),
                commanded_position,
                kinematics.state.tip_position,
                loop.saturated,
            )
            if monitor.dropped:
                break

        final = platform.get_true_object_pose()
        final_position = np.asarray(final.position, dtype=float)
        setpoint_us = loop.times.setpoint_us[held_from_tick:]
        impedance_us = loop.times.impedance_us[held_from_tick:]
        held_ticks = max(len(setpoint_us), 1)
        allocations = monitor.allocations_list
        result.update(
            drift_mm=monitor.drift_mm(),
            final_position=final_position,
            final_height_m=float(final_position[2]),
            height_error_mm=float((final_position[2] - goal_position[2]) * 1e3),
            final_position_error_mm=float(np.linalg.norm(final_position - goal_position) * 1e3),
            tip_gap_min_mm=monitor.gap_min * 1e3 if monitor.hold_ticks else math.nan,
            tip_gap_max_mm=monitor.gap_max * 1e3 if monitor.hold_ticks else math.nan,
            hold_min_contact_force_n=monitor.min_contact_force.copy()
            if monitor.hold_ticks
            else np.full(3, math.nan),
            hold_contact_lost_ticks=monitor.contact_lost_ticks,
            hold_other_link_contact_ticks=monitor.other_link_contact_ticks,
            dropped=monitor.dropped,
            drop_reason=monitor.drop_reason,
            drop_time_s=monitor.drop_time_s,
            allocations=monitor.allocations,
            infeasible_allocations=monitor.infeasible,
            hold_allocations_feasible=monitor.infeasible["hold"] == 0
            and monitor.allocations["hold"] > 0,
            max_abs_torque_nm=loop.max_abs_torque,
            hold_saturated_ticks=monitor.saturated_ticks,
            end_s=loop.time_s,
            qp_period_ms=held.force_period_s * 1e3,
            camera_corrections=corrections,
            position_offset_mm=held.position_offset * 1e3,
            setpoint_us=float(np.mean(setpoint_us)) if setpoint_us else math.nan,
            impedance_us=float(np.mean(impedance_us)) if impedance_us else math.nan,
            qp_amortised_us=sum(a.total_time_us for a in allocations) / held_ticks,
            qp_solve_us=_median([a.solve_time_us for a in allocations]),
            qp_allocate_us=_median([a.total_time_us for a in allocations]),
        )
    result["wall_s"] = time.perf_counter() - wall_begin
    return PinchHoldReport(**result)  # type: ignore[arg-type]


class _ContactProbe:
    """Simulation-only scoring: normal force between each finger and the cuboid (pybullet).

    Sums the normal forces of pybullet's contact points per finger (any link of it) and counts
    contacts on links other than the fingertip link (a shaft or middle link touching the cuboid).
    Points pybullet reports within its contact margin but not touching (distance >= 0 and no
    force) are ignored.
    """

    def __init__(self, platform: CuboidPlatform) -> None:
        self._client = platform.pybullet_client_id
        self._finger = platform.finger_id
        self._object = platform.object_id
        self._link_finger: dict[int, tuple[int, bool]] = {}
        for link in range(pybullet.getNumJoints(self._finger, physicsClientId=self._client)):
            name = pybullet.getJointInfo(self._finger, link, physicsClientId=self._client)[12]
            name = name.decode()
            for finger, suffix in enumerate(("_0", "_120", "_240")):
                if name.endswith(suffix):
                    self._link_finger[link] = (finger, name.startswith("finger_tip_link"))

    def normal_forces(self) -> tuple[NDArray[np.float64], int]:
        """(3,) summed normal force per finger [N], and the number of non-tip-link contacts."""
        forces = np.zeros(3)
        other_links = 0
        for point in pybullet.getContactPoints(
            self._finger, self._object, physicsClientId=self._client
        ):
            # pybullet also lists points within its contact margin; touching means a normal
            # force or a penetration (distance < 0)
            distance, normal_force = point[8], point[9]
            if normal_force <= 0.0 and distance >= 0.0:
                continue
            finger, is_tip = self._link_finger.get(point[3], (-1, False))
            if finger >= 0:
                forces[finger] += normal_force
            other_links += int(not is_tip)
        return forces, other_links


class _HoldMonitor:
    """Scores a run from the squeeze on with the true pose: drift, gaps, drops, QP counts."""

    def __init__(
        self, phase_start: dict[str, float], tip_radius_m: float, probe: _ContactProbe
    ) -> None:
        self.phase_start = phase_start
        self.probe = probe
        self.min_contact_force = np.full(3, math.inf)
        self.contact_lost_ticks = 0
        self.other_link_contact_ticks = 0
        self.tip_radius_m = tip_radius_m
        self.allocations = dict.fromkeys(_PHASES[1:], 0)
        self.infeasible = dict.fromkeys(_PHASES[1:], 0)
        self.allocations_list: list[ForceAllocation] = []
        self.hold_start_position: NDArray[np.float64] | None = None
        self.max_drift_m = 0.0
        self.gap_min = math.inf
        self.gap_max = -math.inf
        self.hold_ticks = 0
        self.saturated_ticks = 0
        self.dropped = False
        self.drop_reason = ""
        self.drop_time_s = math.nan

    def phase(self, t: float) -> str:
        """Name of the phase running at simulation time ``t`` [s]."""
        current = _PHASES[0]
        for name in _PHASES:
            if t >= self.phase_start[name] - 1e-9:
                current = name
        return current

    def count_allocation(self, t: float, allocation: ForceAllocation) -> None:
        phase = self.phase(t)
        self.allocations_list.append(allocation)
        self.allocations[phase] += 1
        self.infeasible[phase] += int(not allocation.feasible)

    def observe(
        self,
        t: float,
        position: NDArray[np.float64],
        orientation: NDArray[np.float64],
        commanded_position: NDArray[np.float64],
        tip_positions: NDArray[np.float64],
        saturated: bool,
    ) -> None:
        """Account one step: true pose after it, commanded pose and tip centres at ``t``."""
        phase = self.phase(t)
        if phase in ("lift", "settle", "hold"):
            distance = float(np.linalg.norm(position - commanded_position))
            if distance > DROP_DISTANCE_M:
                self._drop(t, f"{distance * 1e3:.1f} mm from the commanded pose in the {phase}")
        if phase != "hold":
            return
        if position[2] < cuboid.RESTING_HEIGHT_M + DROP_HEIGHT_MARGIN_M:
            self._drop(t, f"centre at z = {position[2] * 1e3:.1f} mm in the hold")
        if self.hold_start_position is None:
            self.hold_start_position = position.copy()
        drift = float(np.linalg.norm(position - self.hold_start_position))
        self.max_drift_m = max(self.max_drift_m, drift)
        gaps = tip_surface_gaps(tip_positions, position, orientation, self.tip_radius_m)
        self.gap_min = min(self.gap_min, float(gaps.min()))
        self.gap_max = max(self.gap_max, float(gaps.max()))
        forces, other_links = self.probe.normal_forces()
        np.minimum(self.min_contact_force, forces, out=self.min_contact_force)
        self.contact_lost_ticks += int(forces.min() <= 0.0)
        self.other_link_contact_ticks += int(other_links > 0)
        self.hold_ticks += 1
        self.saturated_ticks += int(saturated)

    def _drop(self, t: float, reason: str) -> None:
        if not self.dropped:
            self.dropped, self.drop_reason, self.drop_time_s = True, reason, t

    def drift_mm(self) -> float:
        """Largest drift over the hold [mm]; NaN if the hold never began or was cut short."""
        if self.hold_start_position is None or self.dropped:
            return math.nan
        return self.max_drift_m * 1e3


def _median(values: list[float]) -> float:
    return float(np.median(values)) if values else math.nan


def _empty_report(result: dict[str, object], wall_s: float) -> PinchHoldReport:
    """A report for a run that ended before the object was touched (no grasp)."""
    nan3 = np.full(3, math.nan)
    defaults: dict[str, object] = {
        "goal_position": nan3,
        "drift_mm": math.nan,
        "final_position": nan3,
        "final_height_m": math.nan,
        "height_error_mm": math.nan,
        "final_position_error_mm": math.nan,
        "tip_gap_min_mm": math.nan,
        "tip_gap_max_mm": math.nan,
        "hold_min_contact_force_n": np.full(3, math.nan),
        "hold_contact_lost_ticks": 0,
        "hold_other_link_contact_ticks": 0,
        "dropped": False,
        "drop_reason": "",
        "drop_time_s": math.nan,
        "allocations": dict.fromkeys(_PHASES[1:], 0),
        "infeasible_allocations": dict.fromkeys(_PHASES[1:], 0),
        "hold_allocations_feasible": False,
        "max_abs_torque_nm": 0.0,
        "hold_saturated_ticks": 0,
        "phase_start_s": {},
        "end_s": 0.0,
        "qp_period_ms": math.nan,
        "camera_corrections": 0,
        "position_offset_mm": np.zeros(3),
        "approach_plan_us": math.nan,
        "lift_plan_us": math.nan,
        "setpoint_us": math.nan,
        "impedance_us": math.nan,
        "qp_amortised_us": math.nan,
        "qp_solve_us": math.nan,
        "qp_allocate_us": math.nan,
        "wall_s": wall_s,
    }
    return PinchHoldReport(**{**defaults, **result})  # type: ignore[arg-type]
