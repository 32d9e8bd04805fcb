"""The runner: ticks a tree on simulation time while the 1 kHz impedance loop keeps running.

One physics step (``time_step_s``, 1 ms) of :meth:`Runner.run`::

    t = step * time_step_s                                  simulation time [s]
    every steps_per_tick steps:                             default 250 Hz, i.e. every 4 steps
        blackboard.object_pose <- estimator(camera obs)     (or the camera pose without estimator)
        tree.tick()                                         primitives may set context.command
        events / timeline <- status changes
        a node raised?  -> halt the tree in order, hold the tips, stop the episode
    control step (bt_manip.control.loop.ControlLoop.compute):
        command = the mailbox's newest (context.set_command posts there)
        setpoint = command.setpoint(t)                      a trajectory sampled on sim time
        tau = controller.torques(q, dq, setpoint)           clipped to +-0.397 N m, never NaN
    platform.append_desired_action(Action(torque=tau))
    q, dq <- robot observation after the step
    cost += cost_fn(true object pose)                       score = -sum(cost)

Before each step the runner calls its *step hooks* ``hook(step, t)`` (fault injection such as
:class:`bt_manip.sim.faults.DropInjector`, video capture); a hook that raises ends the episode like
a
node that raises.

Safety rules (tested in ``tests/framework/test_bad_inputs.py``):

* A torque that is not finite is never sent. If the controller returns one, the runner halts the
  tree, reports the owner of the command (``[node/path]``) and ends the episode.
* Finite torques are clipped to ``+- torque_limit_nm`` (0.397 N m).
* A robot observation with a non-finite joint position or velocity ends the episode at once: no
  further torque is sent (nothing sensible can be computed from it; on the real robot the
  frontend then stops the motors), the tree is halted and the error names ``<platform>``.
* A camera frame with a non-finite pose is not given to the estimator (the last estimate stays);
  a ``warning`` event records it.

Why 250 Hz: the tree's work (planning, QP set-up, condition checks) runs in Python between
physics steps; ticking every 4 ms keeps that cost at a quarter of the steps while any reaction
(drop detection, timeouts) still lands within 4 ms. The controller never waits for the tree: it
tracks the last command (a time-parameterised trajectory) at every step. Any rate that divides
1 / time_step_s is accepted.

Real-time mode (:class:`bt_manip.framework.realtime_runner.RealTimeRunner`) reuses the tick
(:meth:`Runner._tick_tree`) and the control step, but on two threads: the platform's time runs
on its own and the control loop never waits for a tick.

When the root finishes (SUCCESS or FAILURE) the tree is not ticked again; physics continues until
``duration_s`` with the last command (a successful primitive keeps its command; a failed one left
a hold), because the task's score sums the cost over the whole episode.
"""

from __future__ import annotations

import math
import time
import traceback
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import IO, Any

import numpy as np
import py_trees
from numpy.typing import NDArray
from py_trees.common import Access, Status

from bt_manip.control.command import ObjectCommand
from bt_manip.control.loop import ControlLoop, finite_observation, finite_pose
from bt_manip.control.robot import TORQUE_LIMIT_NM
from bt_manip.framework.build import BuiltTree
from bt_manip.framework.clock import SimulationClock
from bt_manip.framework.errors import NodeExecutionError
from bt_manip.framework.events import Event, EventLog, StatusTracker, TimelineEntry
from bt_manip.framework.primitive import LAST_FAILURE_KEY


def pose_dict(pose: Any) -> dict[str, list[float]] | None:
    """``{"position": [...], "orientation": [...] (xyzw)}`` of anything with those attributes."""
    if pose is None:
        return None
    return {
        "position": [float(v) for v in np.asarray(pose.position, dtype=float).reshape(-1)],
        "orientation": [float(v) for v in np.asarray(pose.orientation, dtype=float).reshape(-1)],
    }


@dataclass(frozen=True)
class RunnerConfig:
    """How the runner runs.

    Attributes:
        tick_rate_hz: tree tick rate on simulation time [Hz]; must divide 1 / time_step_s.
        duration_s: episode length [s] of simulation time (the task: 120 s).
        torque_limit_nm: every torque sent is clipped to +- this [N m].
        record_trajectory: keep the per-step true object pose and torques.
        stop_on_error: end the episode when a node raises (otherwise hold and keep stepping).
            Non-finite torques or observations always end it.
        live_period_s: with a live stream, print the tree with statuses at most this often
            [s of simulation time], whenever a status changed.
    """

    tick_rate_hz: float = 250.0
    duration_s: float = 120.0
    torque_limit_nm: float = TORQUE_LIMIT_NM
    record_trajectory: bool = True
    stop_on_error: bool = True
    live_period_s: float = 0.5

    def __post_init__(self) -> None:
        for name in ("tick_rate_hz", "duration_s", "torque_limit_nm", "live_period_s"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int | float):
                raise TypeError(f"RunnerConfig.{name} must be a number, got {value!r}")
            if not math.isfinite(value) or value < 0 or (value == 0 and name != "live_period_s"):
                raise ValueError(f"RunnerConfig.{name} must be finite and > 0, got {value!r}")
        if self.torque_limit_nm > TORQUE_LIMIT_NM:
            raise ValueError(
                f"RunnerConfig.torque_limit_nm must be <= {TORQUE_LIMIT_NM}, "
                f"got {self.torque_limit_nm}"
            )


@dataclass
class EpisodeError:
    """A node exception that ended (or interrupted) the episode."""

    node_path: str
    hook: str
    sim_time_s: float | None
    message: str
    traceback: str = ""

    @classmethod
    def from_exception(cls, error: NodeExecutionError) -> EpisodeError:
        return cls(error.node_path, error.hook, error.sim_time_s, str(error), error.traceback_text)

    def to_dict(self) -> dict[str, Any]:
        return {
            "node_path": self.node_path,
            "hook": self.hook,
            "sim_time_s": self.sim_time_s,
            "message": self.message,
            "traceback": self.traceback,
        }


@dataclass
class EpisodeResult:
    """What an episode produced.

    Attributes:
        score: minus the sum over steps of the per-step cost (higher is better).
        steps: physics steps simulated.
        final_pose / final_cost: true object pose after the last step and its cost.
        timeline: which node ran when (simulation time), with status and failure reason.
        tree_status: root status at the end (``RUNNING``, ``SUCCESS``, ``FAILURE``, ``HALTED``).
        error: the node exception that ended the episode, or ``None``.
        wall_time_s: wall-clock duration of the run [s] (reporting only).
        ticks: number of tree ticks; ``max_tick_wall_s``: slowest tick [s] (wall time);
            ``max_tick_node``: path of the node the slowest tick ended in (the tree's tip, the
            deepest node ticked last; ``None`` before a tick); ``max_tick_t_s``: its
            simulation time [s].
        object_position (N, 3) [m], object_orientation (N, 4) xyzw, torque (N, 9) [N m],
            joint_position (N, 9) [rad], joint_velocity (N, 9) [rad/s]: per step true object
            pose after the step, torque sent in the step, joint state after the step (empty
            when not recorded).
        metadata: level, seed, goal, initial pose, tree... filled by the caller.
    """

    score: float
    steps: int
    final_pose: dict[str, list[float]] | None
    final_cost: float | None
    timeline: list[TimelineEntry]
    tree_status: str
    error: EpisodeError | None
    wall_time_s: float
    ticks: int
    max_tick_wall_s: float
    tick_rate_hz: float
    object_position: NDArray[np.float64] = field(
        repr=False, default_factory=lambda: np.zeros((0, 3))
    )
    object_orientation: NDArray[np.float64] = field(
        repr=False, default_factory=lambda: np.zeros((0, 4))
    )
    torque: NDArray[np.float64] = field(repr=False, default_factory=lambda: np.zeros((0, 9)))
    joint_position: NDArray[np.float64] = field(
        repr=False, default_factory=lambda: np.zeros((0, 9))
    )
    joint_velocity: NDArray[np.float64] = field(
        repr=False, default_factory=lambda: np.zeros((0, 9))
    )
    metadata: dict[str, Any] = field(default_factory=dict)
    max_tick_node: str | None = None
    max_tick_t_s: float | None = None
    realtime: dict[str, Any] | None = None
    """Real-time mode only: action repetitions, loop compute time, tick wall times."""

    @property
    def ok(self) -> bool:
        """True when no node raised."""
        return self.error is None

    def to_dict(self) -> dict[str, Any]:
        """The result.json mapping (metadata keys first)."""
        data = dict(self.metadata)
        data.update(
            {
                "score": self.score,
                "steps": self.steps,
                "final_pose": self.final_pose,
                "final_cost": self.final_cost,
                "tree_status": self.tree_status,
                "error": None if self.error is None else self.error.to_dict(),
                "timeline": [entry.to_dict() for entry in self.timeline],
                "ticks": self.ticks,
                "tick_rate_hz": self.tick_rate_hz,
                "max_tick_wall_s": self.max_tick_wall_s,
                "max_tick_node": self.max_tick_node,
                "max_tick_t_s": self.max_tick_t_s,
                "wall_time_s": self.wall_time_s,
            }
        )
        if self.realtime is not None:
            data["realtime"] = self.realtime
        return data


class Runner:
    """Runs one episode of a built tree.

    Args:
        tree: the built tree; its ``context`` must hold ``platform`` and ``controller`` (and
            ``kinematics`` for the safe hold), and a :class:`SimulationClock`.
        goal_pose: goal, anything with ``.position`` (3,) and ``.orientation`` (4,) xyzw.
        level: task level, written to the blackboard.
        cost_fn: per-step cost of the true object pose (``task.evaluate`` bound to the goal);
            ``None`` scores 0.
        config: rates, duration, limits.
        events: event log (status changes); default an in-memory one.
        live: a text stream for a live tree view (``None``: off).
        step_hooks: callables ``hook(step, t)`` run before every physics step, in order
            (``t`` = simulation time of the step [s]); e.g. fault injection, video capture.
    """

    def __init__(
        self,
        tree: BuiltTree,
        *,
        goal_pose: Any,
        level: int,
        cost_fn: Callable[[Any], float] | None = None,
        config: RunnerConfig | None = None,
        events: EventLog | None = None,
        live: IO[str] | None = None,
        step_hooks: Sequence[Callable[[int, float], None]] = (),
    ) -> None:
        self.tree = tree
        self.step_hooks = tuple(step_hooks)
        for hook in self.step_hooks:
            if not callable(hook):
                raise TypeError(f"step_hooks must be callables hook(step, t), got {hook!r}")
        self._bad_camera_stamp: float | None = None
        self.context = tree.context
        self.config = config or RunnerConfig()
        self.events = events if events is not None else EventLog()
        self.live = live
        self.goal_pose = goal_pose
        self.level = level
        self.cost_fn = cost_fn
        context = self.context
        for name in ("platform", "controller"):
            if getattr(context, name) is None:
                raise ValueError(f"context.{name} is required to run a tree")
        if not isinstance(context.clock, SimulationClock):
            raise TypeError("context.clock must be a SimulationClock (the runner advances it)")
        dt = float(getattr(context.platform, "time_step_s", context.time_step_s))
        context.time_step_s = dt
        context.clock.time_step_s = dt
        steps_per_tick = 1.0 / (self.config.tick_rate_hz * dt)
        if steps_per_tick < 1 - 1e-9 or abs(steps_per_tick - round(steps_per_tick)) > 1e-6:
            raise ValueError(
                f"tick_rate_hz = {self.config.tick_rate_hz} must divide the control rate "
                f"{1 / dt:g} Hz"
            )
        self.steps_per_tick = round(steps_per_tick)
        self.n_steps = round(self.config.duration_s / dt)
        self.loop = ControlLoop(
            context.platform,
            context.controller,
            context.mailbox,
            kinematics=getattr(context.controller, "kinematics", None) or context.kinematics,
            torque_limit_nm=self.config.torque_limit_nm,
        )
        self.tick_walls_s: list[float] = []
        self.tracker = StatusTracker(tree.nodes, self.events)
        self.blackboard = py_trees.blackboard.Client(name="runner", namespace=tree.namespace)
        for key in ("level", "goal_pose", "object_pose", LAST_FAILURE_KEY):
            self.blackboard.register_key(key, access=Access.WRITE)

    # ------------------------------------------------------------------ helpers
    def _warn_bad_camera_frame(self, t: float, stamp: float) -> None:
        """Record a camera frame with a non-finite pose once, as a ``warning`` event."""
        if self._bad_camera_stamp == stamp:
            return
        self._bad_camera_stamp = stamp
        self.events.emit(
            Event(
                t,
                "warning",
                "<camera>",
                "WARNING",
                "non_finite_camera_pose",
                f"camera frame captured at t={stamp:.3f} s has a non-finite pose; not used",
            )
        )

    def _object_pose(self, step: int, t: float) -> Any:
        """The object pose for the blackboard: the estimate, or the camera pose without one.

        A frame whose pose is not finite is skipped (the previous estimate stays, or ``None``
        without estimator) and recorded once as a ``warning`` event.
        """
        platform, estimator = self.context.platform, self.context.estimator
        camera = platform.get_camera_observation(step)
        seen = getattr(camera, "filtered_object_pose", None) or camera.object_pose
        if not finite_pose(seen):
            self._warn_bad_camera_frame(t, float(getattr(camera, "timestamp", t)))
            if estimator is None or not getattr(estimator, "has_estimate", True):
                return None
            return estimator.pose
        if estimator is not None:
            # A command that carries the object tells the estimator how it is being moved.
            command = self.context.command
            motion = command.commanded_pose if isinstance(command, ObjectCommand) else None
            if motion is None:
                estimator.update(camera, t)
            else:
                estimator.update(camera, t, motion=motion)
            if not getattr(estimator, "has_estimate", True):
                return None  # no camera frame fused yet
            return estimator.pose
        return seen

    def _halt(self, t: float, errors: list[NodeExecutionError]) -> None:
        """Stop every running node (children before parents), then hold the tips."""
        try:
            self.tree.root.stop(Status.INVALID)
        except Exception as exc:  # noqa: BLE001 - a failing halt must still end in a hold
            errors.append(NodeExecutionError(self.tree.spec.main, "halt", t, exc))
        errors.extend(self.context.errors)  # on_halted hooks that raised while stopping
        self.context.errors.clear()
        for error in errors:
            self.events.emit(Event(t, "error", error.node_path, "ERROR", "exception", str(error)))
        self.context.hold_current_tips(owner=None)
        self.tracker.observe(t)

    def _tick_tree(self, step: int, t: float, state: _TreeState) -> None:
        """One tree tick at ``step`` (time ``t`` [s]): object pose, tick, events, errors.

        Updates ``state`` (ticks, slowest tick, ``tree_done``, ``error``); on a node error the
        tree is halted and the tips held.
        """
        bb = self.blackboard
        bb.set("object_pose", self._object_pose(step, t))
        node_errors: list[NodeExecutionError] = []
        tick_start = time.perf_counter()
        try:
            self.tree.root.tick_once()
        except Exception as exc:  # noqa: BLE001 - a composite bug is reported like a node's
            node_errors.append(NodeExecutionError(self.tree.spec.main, "tick", t, exc))
        tick_wall = time.perf_counter() - tick_start
        self.tick_walls_s.append(tick_wall)
        state.ticks += 1
        if tick_wall > state.max_tick:
            tip = self.tree.root.tip()
            state.max_tick, state.max_tick_t = tick_wall, t
            state.max_tick_node = None if tip is None else getattr(tip, "node_path", tip.name)
        changed = self.tracker.observe(t)
        node_errors = list(self.context.errors) + node_errors
        self.context.errors.clear()
        if node_errors:
            self._halt(t, node_errors)
            state.error = state.error or EpisodeError.from_exception(node_errors[0])
            state.tree_done = True
        elif self.tree.root.status in (Status.SUCCESS, Status.FAILURE):
            state.tree_done = True
            self.events.emit(
                Event(
                    t,
                    "episode",
                    self.tree.spec.main,
                    self.tree.root.status.name,
                    message="tree finished; holding the last command",
                )
            )
        if self.live is not None and changed and t - state.last_live >= self.config.live_period_s:
            state.last_live = t
            self._print_live()

    def _start(self) -> None:
        """Blackboard keys and the START event."""
        bb = self.blackboard
        bb.set("level", self.level)
        bb.set("goal_pose", self.goal_pose)
        bb.set(LAST_FAILURE_KEY, None)
        self.events.emit(Event(0.0, "episode", self.tree.spec.main, "START"))

    def _end(self, end_t: float, error: EpisodeError | None) -> str:
        """The END event; returns the final tree status name."""
        status = self.tree.root.status.name
        if error is not None:
            status = "HALTED"
        self.events.emit(
            Event(
                end_t, "episode", self.tree.spec.main, "END", "exception" if error else None, status
            )
        )
        if self.live is not None:
            self._print_live()
        return status

    def _stop_tree(self, t: float, error: EpisodeError) -> None:
        """Halt the tree without computing a new command (for non-finite observations)."""
        self.events.emit(Event(t, "error", error.node_path, "ERROR", "exception", error.message))
        try:
            self.tree.root.stop(Status.INVALID)
        except Exception as exc:  # noqa: BLE001 - logged; the episode ends with `error` anyway
            self.context.errors.append(NodeExecutionError(self.tree.spec.main, "halt", t, exc))
        for extra in self.context.errors:
            self.events.emit(Event(t, "error", extra.node_path, "ERROR", "exception", str(extra)))
        self.context.errors.clear()
        self.tracker.observe(t)

    def _print_live(self) -> None:
        assert self.live is not None
        self.live.write(
            f"--- t = {self.context.now():.3f} s\n"
            + py_trees.display.unicode_tree(self.tree.root, show_status=True)
            + "\n"
        )
        self.live.flush()

    # ------------------------------------------------------------------ the loop
    def run(self) -> EpisodeResult:
        """Run the episode in stepped mode; see the module docstring for one step."""
        if getattr(self.context.platform, "is_realtime", False):
            raise ValueError(
                "this platform runs on its own clock: use "
                "bt_manip.framework.realtime_runner.RealTimeRunner"
            )
        wall_start = time.perf_counter()
        context, platform = self.context, self.context.platform
        clock: SimulationClock = context.clock  # type: ignore[assignment]
        record = self.config.record_trajectory
        n = self.n_steps
        positions = np.zeros((n if record else 0, 3))
        orientations = np.zeros((n if record else 0, 4))
        torques = np.zeros((n if record else 0, 9))
        joint_positions = np.zeros((n if record else 0, 9))
        joint_velocities = np.zeros((n if record else 0, 9))
        clock.set_step(0)
        observation = platform.get_robot_observation(0)
        self._start()
        total_cost, steps = 0.0, 0
        state = _TreeState()
        state.error = _observation_error(observation, 0, 0.0)
        if state.error is None:
            context.robot_observation = observation
            context.errors.clear()
            context.hold_current_tips(owner=None)  # until a primitive commands something
        else:
            error = state.error
            self.events.emit(
                Event(0.0, "error", error.node_path, "ERROR", "exception", error.message)
            )
            n = 0
        pose = None
        cost = None
        for step in range(n):
            clock.set_step(step)
            t = clock.now()
            context.robot_observation = observation
            if self._run_step_hooks(step, t, state):
                break
            if not state.tree_done and step % self.steps_per_tick == 0:
                self._tick_tree(step, t, state)
                if state.error is not None and self.config.stop_on_error:
                    break
            tau, fault = self.loop.compute(step, t, observation)
            if fault is not None and fault.stage == "setpoint":
                path = getattr(fault.owner, "node_path", "<runner>")
                exc_error = _node_error(path, "setpoint", t, fault.error)
                self._halt(t, [exc_error])
                state.error = state.error or EpisodeError.from_exception(exc_error)
                state.tree_done = True
                if self.config.stop_on_error:
                    break
                tau, fault = self.loop.compute(step, t, observation)  # the hold set by _halt
            if tau is None:
                assert fault is not None
                path = getattr(fault.owner, "node_path", None) or "<runner hold>"
                exc_error = NodeExecutionError(path, fault.stage, t, fault.error)
                self._halt(t, [exc_error])
                state.error = state.error or EpisodeError.from_exception(exc_error)
                break
            index = platform.append_desired_action(platform.Action(torque=tau))
            observation = platform.get_robot_observation(index + 1)
            pose = platform.get_true_object_pose()
            cost = float(self.cost_fn(pose)) if self.cost_fn is not None else 0.0
            total_cost += cost
            if record:
                positions[step] = pose.position
                orientations[step] = pose.orientation
                torques[step] = tau
                joint_positions[step] = observation.position
                joint_velocities[step] = observation.velocity
            steps += 1
            bad_observation = _observation_error(observation, steps, steps * context.time_step_s)
            if bad_observation is not None:
                state.error = state.error or bad_observation
                self._stop_tree(bad_observation.sim_time_s or 0.0, bad_observation)
                break
        end_t = steps * context.time_step_s
        clock.set_step(steps)
        if _observation_error(observation, steps, end_t) is None:
            context.robot_observation = observation
        status = self._end(end_t, state.error)
        if pose is None:
            pose = platform.get_true_object_pose()
            cost = float(self.cost_fn(pose)) if self.cost_fn is not None else 0.0
        return self._episode_result(
            state,
            wall_start,
            score=-total_cost,
            steps=steps,
            pose=pose,
            cost=cost,
            status=status,
            object_position=positions[:steps],
            object_orientation=orientations[:steps],
            torque=torques[:steps],
            joint_position=joint_positions[:steps],
            joint_velocity=joint_velocities[:steps],
        )

    def _episode_result(
        self,
        state: _TreeState,
        wall_start: float,
        *,
        score: float,
        steps: int,
        pose: Any,
        cost: float | None,
        status: str,
        **arrays: Any,
    ) -> EpisodeResult:
        """The :class:`EpisodeResult` of a finished run: the tree's part from this runner,
        ``arrays`` (the recorded series, ``realtime``) from the caller."""
        return EpisodeResult(
            score=score,
            steps=steps,
            final_pose=pose_dict(pose),
            final_cost=cost,
            timeline=list(self.tracker.timeline),
            tree_status=status,
            error=state.error,
            wall_time_s=time.perf_counter() - wall_start,
            ticks=state.ticks,
            max_tick_wall_s=state.max_tick,
            max_tick_node=state.max_tick_node,
            max_tick_t_s=state.max_tick_t,
            tick_rate_hz=self.config.tick_rate_hz,
            **arrays,
        )

    def _run_step_hooks(self, step: int, t: float, state: _TreeState) -> bool:
        """Run the step hooks; True when one raised (the tree is halted, ``state.error`` set)."""
        for hook in self.step_hooks:
            try:
                hook(step, t)
            except Exception as exc:  # noqa: BLE001 - reported like a node's exception
                name = getattr(hook, "__name__", type(hook).__name__)
                error = NodeExecutionError(
                    f"<step hook {name}>", "step", t, exc, traceback.format_exc()
                )
                self._halt(t, [error])
                state.error = state.error or EpisodeError.from_exception(error)
                return True
        return False


@dataclass
class _TreeState:
    """The tree side's running totals of one episode."""

    ticks: int = 0
    max_tick: float = 0.0
    max_tick_t: float | None = None
    max_tick_node: str | None = None
    tree_done: bool = False
    error: EpisodeError | None = None
    last_live: float = -math.inf


def _node_error(path: str, hook: str, t: float, exc: BaseException) -> NodeExecutionError:
    """A :class:`NodeExecutionError` carrying ``exc``'s own traceback."""
    text = "".join(traceback.format_exception(type(exc), exc, exc.__traceback__))
    return NodeExecutionError(path, hook, t, exc, text)


def _observation_error(observation: Any, step: int, t: float) -> EpisodeError | None:
    """An :class:`EpisodeError` if the robot observation has a non-finite joint state."""
    if finite_observation(observation):
        return None
    q = np.asarray(observation.position, dtype=float).reshape(-1)
    dq = np.asarray(observation.velocity, dtype=float).reshape(-1)
    bad = [name for name, v in (("position", q), ("velocity", dq)) if not np.isfinite(v).all()]
    joints = sorted({int(i) for v in (q, dq) for i in np.flatnonzero(~np.isfinite(v))})
    message = (
        f"[<platform>] robot observation at step {step} (t={t:.3f} s) has non-finite joint "
        f"{' and '.join(bad)} (joints {joints}); stopped the episode without sending another "
        "torque"
    )
    return EpisodeError("<platform>", "observation", t, message)
