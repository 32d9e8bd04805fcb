"""Pinch, lift and hold the cuboid with the product's own tree, measured from the outside.

:func:`pinch_lift_hold` runs what an episode runs, only with a short tree: the stock primitives

    Sequence(memory)
      Grasp(purpose: carry, fingers: three)       plan at the camera estimate, approach, close
      Reposition(target: {goal_pose}, hold: true)  carry to ``lift_m`` straight above, then hold

built with the framework's builder (:mod:`bt_manip.framework.spec`, :func:`~bt_manip.framework.
build.build`, the installed registry) on a :class:`~bt_manip.sim.platform.CuboidPlatform` with the
real collaborators (:func:`bt_manip.episodes.episode.make_context`: kinematics, impedance
controller, contact-force QP, camera-pose estimator) and run by the
:class:`~bt_manip.framework.runner.Runner`'s 1 kHz loop. So the approach is Grasp's, the lift is
Reposition's carry (lift off the table, then up to the goal) and the hold is Reposition's, with
its camera outer loop.

Nothing inside is changed. The measurements come from outside:

* **a runner step hook** (:class:`_HoldMonitor`, called before each physics step, i.e. it sees the
  state after the previous one): the *true* object pose against the commanded one (drop), its
  drift over the hold, pybullet's contact forces per finger, fingertip-to-surface gaps;
* **wrappers** on the collaborators' instances (as ``bench/episode.py`` does):
  ``Context.set_command`` (which command runs when: the phases), ``ImpedanceController.torques``,
  the held command's ``setpoint``, ``follow`` and ``correct``, and its force allocator's
  ``allocate`` (wall times, torque peaks, QP feasibility per phase);
* **the tree's timeline**: whether Grasp succeeded and what it reported.

Phases (simulation time): *approach* (Grasp's fingertip trajectory), *squeeze* (from Grasp's
:class:`~bt_manip.manipulation.held_object.HeldObjectCommand` on: closing and Grasp's contact
check), *lift* (Reposition's :class:`~bt_manip.control.motion.ObjectPath`), *settle* (``settle_s``
after the path's end), *hold* (the next ``hold_s``). The episode lasts ``before_hold_s + settle_s +
hold_s``; steps after the hold window are simulated but not measured.

Units: metres, seconds, newtons, N·m in the code; the report's ``*_mm`` / ``*_us`` fields are
millimetres / microseconds (wall time). World frame; quaternions xyzw.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pybullet
from numpy.typing import NDArray
from trifinger_simulation.tasks import move_cuboid

from bt_manip.control.forces import ForceAllocation
from bt_manip.control.motion import FingertipTrajectory, ObjectPath
from bt_manip.episodes.episode import make_context
from bt_manip.framework.blackboard import clear_namespace
from bt_manip.framework.build import build
from bt_manip.framework.context import Context
from bt_manip.framework.registry import Registry, default_registry
from bt_manip.framework.runner import Runner, RunnerConfig
from bt_manip.framework.spec import P, TreeSpec, sequence, tree
from bt_manip.manipulation.grasp_geometry import GraspPlanner
from bt_manip.manipulation.held_object import HeldObjectCommand
from bt_manip.manipulation.shared import GRASP_PLANNER_KEY
from bt_manip.sim.platform import CuboidPlatform, PlatformConfig
from bt_manip.task import cuboid
from bt_manip.validators import finite_number, finite_vector

DROP_HEIGHT_MARGIN_M = 0.005
"""The object counts as dropped when its centre is less than this above its resting height on
the table [m] during the hold."""

DROP_DISTANCE_M = 0.02
"""The object counts as dropped when its true centre is farther than this from the commanded
object position [m], from the start of the lift on."""

PHASES = ("approach", "squeeze", "lift", "settle", "hold")
"""The measured phases, in order (see the module docstring)."""

TREE_NAME = "pinch_lift_hold"
"""Main tree name of the harness's tree (its blackboard namespace)."""


def pinch_lift_hold_tree(fingers: str = "three") -> TreeSpec:
    """The harness's tree: stock ``Grasp`` for a carry, then stock ``Reposition`` holding.

    ``Reposition`` carries to the blackboard's ``goal_pose`` (the runner's goal) and stays there.
    """
    return tree(
        TREE_NAME,
        sequence(
            P.Grasp(purpose="carry", fingers=fingers),
            P.Reposition(target="{goal_pose}", hold=True),
            memory=True,
            name="pinch lift hold",
        ),
    )


@dataclass(frozen=True)
class PinchHoldReport:
    """Measured outcome of one :func:`pinch_lift_hold` run.

    Poses are world frame (position [m], orientation xyzw). Distances in ``*_mm`` fields are
    millimetres, times in ``*_s`` seconds of simulation time unless they say ``wall``, and
    ``*_us`` microseconds of wall time. Fields that a run did not reach (Grasp failed, dropped
    before the hold) are NaN.

    Attributes:
        grasped: whether Grasp succeeded (its timeline entry).
        grasp_message: Grasp's final status, failure reason and message from the timeline (on a
            failed plan the planner's summary of the assignments tried).
        single_finger: index of the finger alone on its face (-1 without a grasp).
        initial_position, initial_orientation: true pose before the run.
        grasped_position, grasped_orientation: the pose Grasp closed on (its camera estimate
            snapped to lying flat); NaN without a grasp.
        goal_position: Reposition's target, ``lift_m`` above the initial pose at resting height
            [m].
        drift_mm: largest distance of the true object centre from where it was when the hold
            began, over the hold.
        final_position: true object centre at the end of the measured window (end of the hold,
            or the drop) [m].
        final_height_m: its z [m].
        height_error_mm: final true z minus the goal z.
        final_position_error_mm: distance of the final true centre from ``goal_position``.
        tip_gap_min_mm, tip_gap_max_mm: smallest / largest distance between a fingertip's sphere
            (the grasp's ``tip_radius_m`` about the pybullet tip frame) and the cuboid's surface
            (true pose, :func:`bt_manip.task.cuboid.surface_distance`) over the hold, any finger;
            negative = overlap. The tip mesh is only roughly that sphere (tessellation, the
            narrowing above the equator, rolling), so touching tips show up to about 1 mm here;
            ``hold_min_contact_force_n`` is the exact contact test.
        hold_min_contact_force_n: (3,) per finger, the smallest summed normal force between that
            finger and the cuboid over the hold steps, from pybullet's contact points [N]
            (0 = it lost contact at some step).
        hold_contact_lost_ticks: hold steps in which some finger had no contact with the cuboid.
        hold_other_link_contact_ticks: hold steps in which a link other than a fingertip link
            (e.g. a lower-link shaft) touched the cuboid.
        dropped: whether the object fell (see ``DROP_HEIGHT_MARGIN_M`` / ``DROP_DISTANCE_M``, or
            Reposition failed with ``object_dropped``); measuring stops at the first such step.
        drop_reason: why (empty when not dropped).
        drop_time_s: simulation time of the drop (NaN when not dropped).
        allocations: number of QP allocations per phase (keys of ``PHASES`` after approach).
        infeasible_allocations: of those, how many were infeasible (wrench fallback used).
        hold_allocations_feasible: every allocation during the hold met the wrench.
        max_abs_torque_nm: largest joint torque magnitude the controller returned [N·m].
        hold_saturated_ticks: hold steps in which some joint torque reached the controller's clip.
        phase_start_s: simulation start time of each phase reached [s].
        hold_measured_s: length of the hold actually measured [s] (``hold_s`` for a full hold).
        end_s: end of the run [s].
        tree_status: the root's status at the end (``RUNNING`` while Reposition holds).
        error: the episode error's message (a node or hook raised), empty without one.
        qp_period_ms: how often the command re-solves the QP [ms of simulation time].
        camera_corrections: how many camera estimates Reposition fed to the outer loop.
        position_offset_mm: the outer loop's final commanded-position offset (3,) [mm].
        approach_plan_us: Ruckig planning wall time of Grasp's approach.
        setpoint_us, impedance_us: mean wall time per step of the held command's ``setpoint``
            (QP included) and of ``ImpedanceController.torques``, from the squeeze to the end of
            the hold.
        qp_amortised_us: QP wall time (whole ``allocate`` calls) per step over the same steps.
        qp_solve_us, qp_allocate_us: median ProxSuite solve / whole-allocate wall time.
        wall_s: wall time of the run, platform construction included [s].
    """

    grasped: bool
    grasp_message: str
    single_finger: int
    initial_position: NDArray[np.float64]
    initial_orientation: NDArray[np.float64]
    grasped_position: NDArray[np.float64]
    grasped_orientation: NDArray[np.float64]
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
    hold_measured_s: float
    end_s: float
    tree_status: str
    error: str
    qp_period_ms: float
    camera_corrections: int
    position_offset_mm: NDArray[np.float64]
    approach_plan_us: float
    setpoint_us: float
    impedance_us: float
    qp_amortised_us: float
    qp_solve_us: float
    qp_allocate_us: float
    wall_s: float

    @property
    def held(self) -> bool:
        """Grasp succeeded, the object was not dropped and the hold ran to its end."""
        return self.grasped and not self.dropped and math.isfinite(self.drift_mm)

    def summary(self) -> str:
        """One line for logs and assertion messages."""
        if not self.grasped:
            return f"no grasp: {self.grasp_message}; tree {self.tree_status} {self.error}".strip()
        infeasible = sum(self.infeasible_allocations.values())
        phases = {name: round(start, 3) for name, start in self.phase_start_s.items()}
        return (
            f"drift {self.drift_mm:.2f} mm, height error {self.height_error_mm:.2f} mm, "
            f"hold {self.hold_measured_s:.3f} s, "
            f"tip gaps [{self.tip_gap_min_mm:.2f}, {self.tip_gap_max_mm:.2f}] mm, "
            f"min contact forces {np.round(self.hold_min_contact_force_n, 2).tolist()} N, "
            f"shaft contacts {self.hold_other_link_contact_ticks} ticks, "
            f"dropped {self.dropped}{' (' + self.drop_reason + ')' if self.dropped else ''}, "
            f"infeasible QPs {infeasible}/{sum(self.allocations.values())}, "
            f"max |tau| {self.max_abs_torque_nm:.3f} N m, single finger {self.single_finger}, "
            f"phases {phases}, "
            f"tree {self.tree_status}{' ' + self.error if self.error else ''}, "
            f"wall {self.wall_s:.1f} s"
        )


def pinch_lift_hold(
    initial_pose: object,
    *,
    lift_m: float = 0.05,
    hold_s: float = 10.0,
    settle_s: float = 0.5,
    before_hold_s: float = 3.0,
    fingers: str = "three",
    platform_config: PlatformConfig | None = None,
    seed: int = 0,
    registry: Registry | None = None,
) -> PinchHoldReport:
    """Grasp the cuboid, lift it by ``lift_m`` and hold it for ``hold_s``, all by the stock tree.

    See the module docstring for the tree, the phases and how they are measured. The run builds
    and closes its own platform and context.

    Args:
        initial_pose: anything with ``position`` (3,) [m] and ``orientation`` (4,) xyzw, e.g. a
            ``move_cuboid.Pose``; the cuboid should lie on a long face on the table.
        lift_m: height of the lift [m], in (0, 0.15]: the goal is this far above the resting
            centre, straight above the initial pose, in the initial orientation.
        hold_s: duration of the measured hold after the lift and ``settle_s`` [s].
        settle_s: time between the end of the lift and the start of the hold [s].
        before_hold_s: simulation time allowed for Grasp and the lift [s]; the episode lasts
            ``before_hold_s + settle_s + hold_s``, and a slower grasp or lift shortens the
            measured hold (``hold_measured_s``).
        fingers: Grasp's ``fingers`` parameter (``"three"``: the three-fingertip pinch).
        platform_config: physics and camera model (noise, delay); default
            :class:`~bt_manip.sim.platform.PlatformConfig`.
        seed: platform (camera noise) and context seed.
        registry: where the primitives come from; default the installed plugins.

    Returns:
        The measured :class:`PinchHoldReport`.
    """
    wall_begin = time.perf_counter()
    true_position, true_orientation = _validated_pose(initial_pose)
    finite_number(lift_m, "lift_m", low=0.0, high=0.15, low_open=True)
    finite_number(hold_s, "hold_s", low=0.0, high=600.0)
    finite_number(settle_s, "settle_s", low=0.0, high=10.0)
    finite_number(before_hold_s, "before_hold_s", low=0.0, high=60.0, low_open=True)
    goal_position = np.array(
        [true_position[0], true_position[1], cuboid.RESTING_HEIGHT_M + lift_m], dtype=float
    )
    goal = move_cuboid.Pose(position=goal_position, orientation=true_orientation)
    spec = pinch_lift_hold_tree(fingers)
    registry = registry or default_registry()

    built = None
    with CuboidPlatform(initial_pose, config=platform_config, seed=seed) as platform:
        context = make_context(platform, seed)
        try:
            built = build(spec, registry, context)
            monitor = _HoldMonitor(platform, context, settle_s, hold_s)
            runner = Runner(
                built,
                goal_pose=goal,
                level=1,
                config=RunnerConfig(
                    duration_s=before_hold_s + settle_s + hold_s, record_trajectory=False
                ),
                step_hooks=(monitor,),
            )
            result = runner.run()
        finally:
            planner = context.extras.get(GRASP_PLANNER_KEY)
            if isinstance(planner, GraspPlanner):
                planner.collision_checker.close()
            if built is not None:
                clear_namespace(built.namespace)

    grasp_entries = [e for e in result.timeline if e.path.endswith("/Grasp")]
    grasp_entry = grasp_entries[-1] if grasp_entries else None
    grasped = grasp_entry is not None and grasp_entry.status == "SUCCESS"
    grasp_message = "Grasp never ran"
    if grasp_entry is not None:
        grasp_message = " ".join(
            part for part in (grasp_entry.status, grasp_entry.reason, grasp_entry.message) if part
        )
    for entry in result.timeline:  # Reposition saw the drop first (camera estimate)
        if entry.reason == "object_dropped":
            monitor.drop(entry.end_s or result.steps * platform.time_step_s, entry.message)
    held = monitor.held
    times = monitor.instruments
    allocations = times.allocations
    ticks = max(times.held_ticks, 1)
    nan3 = np.full(3, math.nan)
    final = monitor.last_position if monitor.last_position is not None else nan3
    measured = monitor.hold_ticks > 0
    return PinchHoldReport(
        grasped=grasped,
        grasp_message=grasp_message,
        single_finger=-1 if held is None else int(held.grasp.single_finger),
        initial_position=true_position,
        initial_orientation=true_orientation,
        grasped_position=nan3 if monitor.grasped_pose is None else monitor.grasped_pose[0],
        grasped_orientation=np.full(4, math.nan)
        if monitor.grasped_pose is None
        else monitor.grasped_pose[1],
        goal_position=goal_position,
        drift_mm=monitor.drift_mm(),
        final_position=final,
        final_height_m=float(final[2]),
        height_error_mm=float((final[2] - goal_position[2]) * 1e3),
        final_position_error_mm=float(np.linalg.norm(final - goal_position) * 1e3),
        tip_gap_min_mm=monitor.gap_min * 1e3 if measured else math.nan,
        tip_gap_max_mm=monitor.gap_max * 1e3 if measured else math.nan,
        hold_min_contact_force_n=monitor.min_contact_force.copy() if measured else nan3,
        hold_contact_lost_ticks=monitor.contact_lost_ticks,
        hold_other_link_contact_ticks=monitor.other_link_contact_ticks,
        dropped=monitor.dropped,
        drop_reason=monitor.drop_reason,
        drop_time_s=monitor.drop_time_s,
        allocations=dict(times.allocation_counts),
        infeasible_allocations=dict(times.infeasible_counts),
        hold_allocations_feasible=times.infeasible_counts["hold"] == 0
        and times.allocation_counts["hold"] > 0,
        max_abs_torque_nm=times.max_abs_torque,
        hold_saturated_ticks=times.hold_saturated_ticks,
        phase_start_s=dict(monitor.phase_start),
        hold_measured_s=monitor.hold_ticks * platform.time_step_s,
        end_s=result.steps * platform.time_step_s,
        tree_status=result.tree_status,
        error="" if result.error is None else result.error.message,
        qp_period_ms=math.nan if held is None else held.force_period_s * 1e3,
        camera_corrections=times.corrections,
        position_offset_mm=np.zeros(3) if held is None else held.position_offset * 1e3,
        approach_plan_us=times.approach_plan_us,
        setpoint_us=times.setpoint_s * 1e6 / ticks if times.held_ticks else math.nan,
        impedance_us=times.impedance_s * 1e6 / ticks if times.held_ticks else math.nan,
        qp_amortised_us=sum(a.total_time_us for a in allocations) / ticks,
        qp_solve_us=_median([a.solve_time_us for a in allocations]),
        qp_allocate_us=_median([a.total_time_us for a in allocations]),
        wall_s=time.perf_counter() - wall_begin,
    )


@dataclass
class _Instruments:
    """Wrappers on the context's collaborators: what runs when, and how long it takes.

    Installed once on the context; the held command and its allocator are wrapped when Grasp
    first commands the held command. Wall times count only from the squeeze to the end of the
    hold (``measuring``).
    """

    context: Context
    phase: Callable[[float], str]
    held: HeldObjectCommand | None = None
    approach_plan_us: float = math.nan
    lift_path: ObjectPath | None = None
    squeeze_start_s: float = math.nan
    setpoint_s: float = 0.0
    impedance_s: float = 0.0
    held_ticks: int = 0
    corrections: int = 0
    max_abs_torque: float = 0.0
    hold_saturated_ticks: int = 0
    allocations: list[ForceAllocation] = field(default_factory=list)
    allocation_counts: dict[str, int] = field(default_factory=lambda: dict.fromkeys(PHASES[1:], 0))
    infeasible_counts: dict[str, int] = field(default_factory=lambda: dict.fromkeys(PHASES[1:], 0))

    def install(self) -> None:
        context = self.context
        real_set_command = context.set_command
        controller = context.controller
        real_torques = controller.torques
        limit = float(controller.torque_limit) - 1e-9

        def set_command(command: Any, owner: object | None = None) -> None:
            if isinstance(command, FingertipTrajectory) and self.held is None:
                self.approach_plan_us = float(command.plan_time_us)  # Grasp's approach
            if isinstance(command, HeldObjectCommand) and self.held is None:
                self.squeeze_start_s = context.now()
                self._wrap_held(command)
            real_set_command(command, owner)

        def torques(q: Any, dq: Any, setpoint: Any) -> Any:
            begin = time.perf_counter()
            tau = real_torques(q, dq, setpoint)
            elapsed = time.perf_counter() - begin
            phase = self.phase(context.now())
            if phase in PHASES[1:]:
                self.impedance_s += elapsed
                self.held_ticks += 1
            peak = float(np.abs(tau).max())
            self.max_abs_torque = max(self.max_abs_torque, peak)
            self.hold_saturated_ticks += int(phase == "hold" and peak >= limit)
            return tau

        context.set_command = set_command  # type: ignore[method-assign]
        controller.torques = torques  # type: ignore[method-assign]

    def _wrap_held(self, held: HeldObjectCommand) -> None:
        self.held = held
        context = self.context
        real_setpoint, real_follow, real_correct = held.setpoint, held.follow, held.correct
        allocator = held.allocator
        real_allocate = allocator.allocate

        def setpoint(t: float) -> Any:
            begin = time.perf_counter()
            try:
                return real_setpoint(t)
            finally:
                if self.phase(t) in PHASES[1:]:
                    self.setpoint_s += time.perf_counter() - begin

        def follow(reference: Any) -> None:
            if isinstance(reference, ObjectPath) and self.lift_path is None:
                self.lift_path = reference  # Reposition's carry: the lift
            real_follow(reference)

        def correct(*args: Any, **kwargs: Any) -> Any:
            self.corrections += 1
            return real_correct(*args, **kwargs)

        def allocate(*args: Any, **kwargs: Any) -> ForceAllocation:
            allocation = real_allocate(*args, **kwargs)
            phase = self.phase(context.now())
            if phase in PHASES[1:]:
                self.allocations.append(allocation)
                self.allocation_counts[phase] += 1
                self.infeasible_counts[phase] += int(not allocation.feasible)
            return allocation

        held.setpoint = setpoint  # type: ignore[method-assign]
        held.follow = follow  # type: ignore[method-assign]
        held.correct = correct  # type: ignore[method-assign]
        allocator.allocate = allocate  # type: ignore[method-assign]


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
    """The runner step hook ``hook(step, t)``: scores the run with the true pose.

    Called before the step at ``t``, it sees the state after the previous step, i.e. the result
    of the command at ``t - dt``: drops from the lift on, and over the hold window drift, gaps,
    contact forces.
    """

    __name__ = "pinch_hold_monitor"

    def __init__(
        self, platform: CuboidPlatform, context: Context, settle_s: float, hold_s: float
    ) -> None:
        self.platform = platform
        self.dt = platform.time_step_s
        self.settle_s = settle_s
        self.hold_s = hold_s
        self.probe = _ContactProbe(platform)
        self.instruments = _Instruments(context, self.phase)
        self.instruments.install()
        self.min_contact_force = np.full(3, math.inf)
        self.contact_lost_ticks = 0
        self.other_link_contact_ticks = 0
        self.hold_start_position: NDArray[np.float64] | None = None
        self.last_position: NDArray[np.float64] | None = None
        self.grasped_pose: tuple[NDArray[np.float64], NDArray[np.float64]] | None = None
        self.max_drift_m = 0.0
        self.gap_min = math.inf
        self.gap_max = -math.inf
        self.hold_ticks = 0
        self.dropped = False
        self.drop_reason = ""
        self.drop_time_s = math.nan

    @property
    def held(self) -> HeldObjectCommand | None:
        """Grasp's held command, once it closed."""
        return self.instruments.held

    @property
    def phase_start(self) -> dict[str, float]:
        """Simulation start time [s] of each phase reached so far."""
        starts = {"approach": 0.0}
        instruments = self.instruments
        if math.isfinite(instruments.squeeze_start_s):
            starts["squeeze"] = instruments.squeeze_start_s
        path = instruments.lift_path
        if path is not None:
            starts["lift"] = path.t0
            starts["settle"] = path.end_time
            starts["hold"] = path.end_time + self.settle_s
        return starts

    def phase(self, t: float) -> str:
        """Name of the phase at simulation time ``t`` [s]; ``"after"`` past the hold window."""
        instruments = self.instruments
        path = instruments.lift_path
        if path is not None and t >= path.t0 - 1e-9:
            hold_start = path.end_time + self.settle_s
            if t >= hold_start + self.hold_s - 1e-9:
                return "after"
            if t >= hold_start - 1e-9:
                return "hold"
            return "settle" if t >= path.end_time - 1e-9 else "lift"
        if math.isfinite(instruments.squeeze_start_s) and t >= instruments.squeeze_start_s - 1e-9:
            return "squeeze"
        return "approach"

    def __call__(self, step: int, t: float) -> None:
        held = self.held
        if self.dropped or held is None or step == 0:
            return
        t_state = t - self.dt  # the state seen now results from the command at t - dt
        phase = self.phase(t_state)
        if phase in ("approach", "after"):
            return
        pose = self.platform.get_true_object_pose()
        position = np.asarray(pose.position, dtype=float)
        if self.grasped_pose is None:
            commanded = held.commanded_pose(t_state)
            self.grasped_pose = (np.array(commanded[0]), np.array(commanded[1]))
        if phase == "squeeze":
            return
        self.last_position = position
        distance = float(np.linalg.norm(position - np.asarray(held.commanded_pose(t_state)[0])))
        if distance > DROP_DISTANCE_M:
            self.drop(t_state, f"{distance * 1e3:.1f} mm from the commanded pose in the {phase}")
            return
        if phase != "hold":
            return
        if position[2] < cuboid.RESTING_HEIGHT_M + DROP_HEIGHT_MARGIN_M:
            self.drop(t_state, f"centre at z = {position[2] * 1e3:.1f} mm in the hold")
            return
        if self.hold_start_position is None:
            self.hold_start_position = position.copy()
        self.max_drift_m = max(
            self.max_drift_m, float(np.linalg.norm(position - self.hold_start_position))
        )
        tips = self.platform.get_tip_positions()
        gaps = cuboid.surface_distance(tips, position, pose.orientation) - held.grasp.tip_radius_m
        self.gap_min = min(self.gap_min, float(gaps.min()))
        self.gap_max = max(self.gap_max, float(gaps.max()))
        forces, other_links = self.probe.normal_forces()
        np.minimum(self.min_contact_force, forces, out=self.min_contact_force)
        self.contact_lost_ticks += int(forces.min() <= 0.0)
        self.other_link_contact_ticks += int(other_links > 0)
        self.hold_ticks += 1

    def drop(self, t: float, reason: str) -> None:
        """Record the first drop (at simulation time ``t`` [s]); measuring stops."""
        if not self.dropped:
            self.dropped, self.drop_reason, self.drop_time_s = True, reason, t

    def drift_mm(self) -> float:
        """Largest drift over the hold [mm]; NaN if the hold never began or was cut short."""
        if self.hold_start_position is None or self.dropped:
            return math.nan
        return self.max_drift_m * 1e3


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


def _median(values: list[float]) -> float:
    return float(np.median(values)) if values else math.nan
