"""Real-time mode: the tree ticks beside a control loop that nothing blocks.

:class:`RealTimeRunner` runs the same built tree as :class:`~bt_manip.framework.runner.Runner`,
against a platform whose time runs on its own (``platform.is_realtime``: the simulator's
:class:`~bt_manip.sim.realtime_process.ProcessRealTimePlatform` or
:class:`~bt_manip.sim.realtime.RealTimePlatform`, or the robot_fingers frontend)::

    control thread   ControlLoop.run: obs(t) -> setpoint((t+L) dt) -> torque -> append, 1 kHz
                     publishes LoopState(t, obs); takes the mailbox's newest command each step
    tree thread      every >= 1 / tick_rate_hz of platform time: clock <- t, robot_observation
                     <- obs(t), object_pose <- the loop's estimate at t, tree.tick() (may plan
                     for 0.1-2 s: the fingers keep tracking the last command meanwhile)

The tree's clock is the platform's time index of the newest published step, so timeouts and
trajectories still read platform time. A tick that overruns is not caught up: the next tick
comes at the newest step. Both threads share the GIL, so the runner favours the loop for the
episode (``docs/realtime.md``, measured there): the tree's thread runs at a lower priority
(``tree_nice``), ``sys.setswitchinterval`` is lowered so that a planning tick hands the GIL
over within ``switch_interval_s``, and the objects that exist at the start are frozen
(``gc.freeze``) so that a full garbage collection, which holds the GIL, only walks what the
episode allocated. The calling thread waits for the tree's thread.

``inline=True`` is the baseline the benchmark compares against: the stepped runner's
interleaving (tick, then control step, in one thread) driven against the real-time platform, so
every long tick shows up as repeated actions.

Scoring: the per-step cost is evaluated after the episode on the true poses the backend
recorded (simulation only; the robot has no true pose, so no score).
"""

from __future__ import annotations

import gc
import os
import sys
import threading
import time
from types import SimpleNamespace
from typing import Any

import numpy as np

from bt_manip.control.loop import checked_action_lead, repetition_runs
from bt_manip.framework.clock import SimulationClock
from bt_manip.framework.errors import NodeExecutionError
from bt_manip.framework.runner import (
    EpisodeError,
    EpisodeResult,
    Runner,
    _node_error,
    _observation_error,
    _TreeState,
)


def _percentiles_ms(values: Any) -> dict[str, float]:
    """p50, p99 and max of ``values`` [s] in ms (zeros when there are none)."""
    array = np.asarray(values, dtype=float).reshape(-1) * 1e3
    if array.size == 0:
        array = np.zeros(1)
    return {
        "p50_ms": float(np.percentile(array, 50)),
        "p99_ms": float(np.percentile(array, 99)),
        "max_ms": float(array.max()),
    }


TREE_NICE = 10
"""Default niceness added to the tree's thread in threaded real-time mode (``RealTimeRunner``)."""

SWITCH_INTERVAL_S = 5e-5
"""Default ``sys.setswitchinterval`` during a real-time episode [s]: how long the control loop
waits, at most, before a thread running Python must hand it the GIL (``docs/realtime.md``)."""


def _lower_thread_priority(nice: int | None) -> None:
    """Add ``nice`` to the calling thread's niceness (Linux: a thread is a task of its own);
    nothing where that is not possible."""
    if not nice:
        return
    try:
        tid = threading.get_native_id()
        current = os.getpriority(os.PRIO_PROCESS, tid)
        os.setpriority(os.PRIO_PROCESS, tid, min(current + nice, 19))
    except (AttributeError, OSError):
        pass


def _realtime_factor(start_wall_s: Any, time_step_s: float) -> float:
    """Simulated time over wall time between the first and the last step (1.0: real time;
    below 1 the simulated world ran slower than the wall clock)."""
    starts = np.asarray(start_wall_s, dtype=float)
    if starts.size < 2 or not starts[-1] > starts[0]:
        return 1.0
    return float((starts.size - 1) * time_step_s / (starts[-1] - starts[0]))


def _longest_runs(repeated: Any, count: int = 5) -> list[list[int]]:
    """The ``count`` longest runs of repeated actions as ``[first step, length]``."""
    flags = np.concatenate([[False], np.asarray(repeated, dtype=bool), [False]])
    edges = np.flatnonzero(np.diff(flags.astype(np.int8)))
    starts, ends = edges[0::2], edges[1::2]
    order = np.argsort(starts - ends, kind="stable")[:count]
    return [[int(starts[i]), int(ends[i] - starts[i])] for i in order]


class RealTimeRunner(Runner):
    """Runs one episode in real-time mode (same arguments as :class:`Runner`, plus):

    Args:
        inline: the baseline: tick and control step interleaved in one thread.
        switch_interval_s: ``sys.setswitchinterval`` during the episode [s] (``None``: leave
            it); restored afterwards.
        freeze_gc: ``gc.freeze()`` the objects that exist when the episode starts (unfrozen
            afterwards): the oldest generation's collections then skip the libraries' and the
            tree's long-lived objects.
        tree_nice: threaded mode ticks the tree on a thread of its own whose niceness is raised
            by this much (Linux; any user may lower a thread's priority), so that the operating
            system runs the control loop and the backend first when the cores are busy;
            ``None``: leave it.
        action_lead_steps: threaded mode: the control loop applies the action computed from
            observation t at step t + this (``ControlLoop.action_lead_steps``, 1 to
            ``MAX_ACTION_LEAD_STEPS``); ``None``: the loop's default (``ACTION_LEAD_STEPS``).
            The inline baseline always computes one step ahead.
    """

    def __init__(
        self,
        *args: Any,
        inline: bool = False,
        switch_interval_s: float | None = SWITCH_INTERVAL_S,
        freeze_gc: bool = True,
        tree_nice: int | None = TREE_NICE,
        action_lead_steps: int | None = None,
        **kwargs: Any,
    ) -> None:
        super().__init__(*args, **kwargs)
        if not getattr(self.context.platform, "is_realtime", False):
            raise ValueError("RealTimeRunner needs a platform that runs on its own clock")
        if switch_interval_s is not None and not switch_interval_s > 0:
            raise ValueError(f"switch_interval_s must be > 0, got {switch_interval_s!r}")
        self.inline = bool(inline)
        self.switch_interval_s = switch_interval_s
        self.freeze_gc = bool(freeze_gc)
        if tree_nice is not None and (
            isinstance(tree_nice, bool) or not isinstance(tree_nice, int)
        ):
            raise ValueError(f"tree_nice must be an int or None, got {tree_nice!r}")
        self.tree_nice = tree_nice
        if action_lead_steps is not None:
            self.loop.action_lead_steps = checked_action_lead(action_lead_steps)
        # Threaded: the control loop owns the estimator (it fuses each new camera frame at its
        # step) and a tick sees the snapshot published with the step it runs at.
        self.estimator = self.context.estimator
        self._estimate = None
        if not self.inline and self.estimator is not None and hasattr(self.estimator, "snapshot"):
            self.loop.estimator = self.estimator
            self.loop.estimate = self.estimator.snapshot()

    def run(self) -> EpisodeResult:
        """Run the episode on the platform's clock; see the module docstring."""
        wall_start = time.perf_counter()
        previous_interval = sys.getswitchinterval()
        if self.switch_interval_s is not None:
            sys.setswitchinterval(self.switch_interval_s)
        if self.freeze_gc:
            gc.collect()
            gc.freeze()
        self._start()
        state = _TreeState()
        try:
            if self.inline:
                self._run_inline(state)
            else:
                self._run_threaded(state)
        finally:
            self.context.estimator = self.estimator  # the live estimator again, after the run
            sys.setswitchinterval(previous_interval)
            if self.freeze_gc:
                gc.unfreeze()
            stop = getattr(self.context.platform, "stop", None)
            if stop is not None:
                stop()  # the backend stops stepping: the episode's record is final
        return self._result(state, wall_start)

    # ------------------------------------------------------------------ the two drivers
    def _run_threaded(self, state: _TreeState) -> None:
        loop = self.loop
        stop = threading.Event()
        thread = threading.Thread(
            target=loop.run, args=(self.n_steps, stop), name="control-loop", daemon=True
        )
        thread.start()
        failure: list[BaseException] = []

        def tick_until_done() -> None:
            _lower_thread_priority(self.tree_nice)
            try:
                self._tick_until_done(state)
            except BaseException as exc:  # noqa: BLE001 - re-raised on the calling thread
                failure.append(exc)

        ticks = threading.Thread(target=tick_until_done, name="tree-ticks", daemon=True)
        try:
            ticks.start()
            ticks.join()
        finally:
            stop.set()
            thread.join()
        if failure:
            raise failure[0]
        self._handle_faults(state)

    def _tick_until_done(self, state: _TreeState) -> None:
        """The tree side: tick at the newest published step until the loop or the tree ends."""
        loop, context = self.loop, self.context
        clock: SimulationClock = context.clock  # type: ignore[assignment]
        next_tick, first = 0, True
        while True:
            published = loop.wait_for(next_tick)
            if self._handle_faults(state):
                break
            if loop.finished:
                break
            if published is None or published.index < next_tick:
                continue
            step = published.index
            self._estimate = published.estimate
            clock.set_step(step)
            t = clock.now()
            context.robot_observation = published.observation
            if first:  # hold where the fingers are until a primitive commands
                context.hold_current_tips(owner=None)
                first = False
            if not state.tree_done:
                self._tick_tree(step, t, state)
                if state.error is not None and self.config.stop_on_error:
                    break
            next_tick = step + self.steps_per_tick if not state.tree_done else self.n_steps

    def _run_inline(self, state: _TreeState) -> None:
        loop, context, platform = self.loop, self.context, self.context.platform
        clock: SimulationClock = context.clock  # type: ignore[assignment]
        dt = context.time_step_s
        index = platform.append_desired_action(platform.Action(torque=np.zeros(9)))
        observation = platform.get_robot_observation(index)
        context.robot_observation = observation
        context.hold_current_tips(owner=None)
        next_tick = 0
        while index + 1 < self.n_steps:
            bad = _observation_error(observation, index, index * dt)
            if bad is not None:
                state.error = state.error or bad
                self._stop_tree(index * dt, bad)
                return
            clock.set_step(index)
            context.robot_observation = observation
            if not state.tree_done and index >= next_tick:
                self._tick_tree(index, index * dt, state)
                next_tick = index + self.steps_per_tick
                if state.error is not None and self.config.stop_on_error:
                    return
            target = index + 1
            started = time.perf_counter()
            tau, fault = loop.compute(target, target * dt, observation)
            if fault is not None:
                loop.faults.append(fault)
                if self._handle_faults(state):
                    return
                tau, fault = loop.compute(target, target * dt, observation)  # the halt's hold
                if tau is None:
                    return
            index = platform.append_desired_action(platform.Action(torque=tau))
            loop.stats.compute_s.append(time.perf_counter() - started)
            loop.stats.steps += 1
            if index > target:
                loop.stats.late_steps += index - target
            observation = platform.get_robot_observation(index)

    # ------------------------------------------------------------------ faults and result
    def _handle_faults(self, state: _TreeState) -> bool:
        """Turn the loop's faults into episode errors (tree halted); True when it must end."""
        must_end = False
        while self.loop.faults:
            fault = self.loop.faults.pop(0)
            t = fault.index * self.context.time_step_s
            if fault.stage == "setpoint":
                path = getattr(fault.owner, "node_path", "<runner>")
                error = _node_error(path, "setpoint", t, fault.error)
                self._halt(t, [error])
                state.error = state.error or EpisodeError.from_exception(error)
                state.tree_done = True
                must_end = must_end or self.config.stop_on_error
            elif fault.stage == "controller":
                path = getattr(fault.owner, "node_path", None) or "<runner hold>"
                error = NodeExecutionError(path, "controller", t, fault.error)
                self._halt(t, [error])
                state.error = state.error or EpisodeError.from_exception(error)
                must_end = True
            else:  # observation or platform: nothing sensible can be sent any more
                message = f"[<platform>] {fault.stage} at step {fault.index}: {fault.error}"
                error_ = EpisodeError("<platform>", fault.stage, t, message)
                state.error = state.error or error_
                self._stop_tree(t, error_)
                must_end = True
        return must_end

    def _result(self, state: _TreeState, wall_start: float) -> EpisodeResult:
        platform = self.context.platform
        record = platform.record() if hasattr(platform, "record") else None
        steps = self.loop.stats.steps
        total_cost, pose, cost = 0.0, None, None
        positions = orientations = torques = np.zeros((0, 3))
        if record is not None:
            n = min(len(record.torque), self.n_steps)
            positions, orientations = record.object_position[:n], record.object_orientation[:n]
            torques = record.torque[:n]
            steps = n
            costs = []
            if self.cost_fn is not None:
                for position, orientation in zip(positions, orientations, strict=True):
                    pose_i = SimpleNamespace(position=position, orientation=orientation)
                    costs.append(float(self.cost_fn(pose_i)))
            total_cost = sum(costs, 0.0)
            if n:
                pose = SimpleNamespace(position=positions[-1], orientation=orientations[-1])
                cost = costs[-1] if costs else 0.0  # the last pose's, already evaluated
        end_t = steps * self.context.time_step_s
        status = self._end(end_t, state.error)
        return self._episode_result(
            state,
            wall_start,
            score=-total_cost,
            steps=steps,
            pose=pose,
            cost=cost,
            status=status,
            object_position=positions,
            object_orientation=orientations if record is not None else np.zeros((0, 4)),
            torque=torques if record is not None else np.zeros((0, 9)),
            realtime=self._report(record, steps),
        )

    def _report(self, record: Any, steps: int) -> dict[str, Any]:
        """Repetitions, the longest run, loop compute time and tick wall times."""
        status = getattr(self.context.platform, "status", lambda: None)()
        report: dict[str, Any] = {
            "mode": "inline" if self.inline else "threaded",
            "action_lead_steps": 1 if self.inline else self.loop.action_lead_steps,
        }
        if record is not None:
            repeated = record.repeated[:steps]
            runs = repetition_runs(repeated)
            report.update(
                {
                    "steps": int(steps),
                    "action_repetitions": int(repeated.sum()),
                    "repetitions_per_1000_steps": 1000.0 * float(repeated.sum()) / max(steps, 1),
                    "longest_repetition_run": max(runs, default=0),
                    "longest_runs_at_step": _longest_runs(repeated),
                    "backend_start_lateness_max_ms": float(
                        record.start_lateness_s[:steps].max(initial=0.0) * 1e3
                    ),
                    "backend_realtime_factor": _realtime_factor(
                        record.start_wall_s[:steps], self.context.time_step_s
                    ),
                    **{
                        f"backend_step_{k}": v
                        for k, v in _percentiles_ms(record.step_duration_s[:steps]).items()
                    },
                }
            )
        if status is not None:
            report["termination_reason"] = status.termination_reason.value
            report["backend_error"] = status.error
        report["bad_camera_frames"] = self.loop.bad_camera_frames
        loop = self.loop.stats.summary()
        report.update({f"loop_{k}": v for k, v in loop.items()})
        report.update({f"tick_wall_{k}": v for k, v in _percentiles_ms(self.tick_walls_s).items()})
        return report

    def _object_pose(self, step: int, t: float) -> Any:
        """The tick's object pose. When the control loop owns the estimator, the tick's
        ``context.estimator`` is the snapshot published with step ``step`` (seen at ``t``), so
        the tree never reads an estimator that the loop is updating."""
        if self.loop.estimator is None or self._estimate is None:
            return super()._object_pose(step, t)
        if self.loop.bad_camera_frames:
            self._warn_bad_camera_frame(t, self.loop.bad_camera_stamp)
        snapshot = self._estimate.at(t)
        self.context.estimator = snapshot
        return snapshot.pose if snapshot.has_estimate else None
