"""A wall-clock TriFingerPro: the simulator advances at 1 kHz on a backend of its own.

:class:`RealTimePlatform` is the simulated counterpart of robot_interfaces' real-time mode
(``RobotBackend`` with ``real_time_mode = true``, see ``docs/realtime.md``): a backend thread owns
the simulator (a :class:`~bt_manip.sim.platform.CuboidPlatform`, or any object with its stepping
interface) and steps it once per period of a :class:`Pacer` (by default the wall clock, 1 ms).
Nothing the caller does stops time.

One backend step ``t`` (as ``RobotBackend::loop``)::

    wait for the pacer (step t starts at start + t * time_step_s, wall clock)
    publish the robot observation t and the camera observation t (state before action t)
    no desired action for t yet?  repeat action t - 1 (appended as action t), count it;
        more than max_action_repetitions in a row: stop with NEXT_ACTION_TIMEOUT
    step the simulator with action t (1 ms of physics); record applied torque and true pose

Frontend (what the control loop calls), with the real frontend's semantics:

* :meth:`RealTimePlatform.append_desired_action` returns at once with the index ``t`` at which
  the action will be applied (the newest desired index + 1: a late action lands after the
  repetitions that replaced it). It raises :class:`RealTimeError` once the backend has stopped.
* :meth:`get_robot_observation` / :meth:`get_camera_observation` block until step ``t`` has been
  published and raise ``ValueError`` for an index older than the buffer.

The backend waits for the first action before step 0 (``first_action_timeout_s``, as the real
one), so a caller sends one action (e.g. zero torque) before it reads observation 0.

Units: SI; indices count ``time_step_s`` periods (1 ms).
"""

from __future__ import annotations

import enum
import math
import threading
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np
from numpy.typing import NDArray


class TerminationReason(enum.Enum):
    """Why the backend stopped (robot_interfaces' ``RobotBackendTerminationReason``)."""

    NOT_TERMINATED = "not_terminated"
    SHUTDOWN_REQUESTED = "shutdown_requested"
    MAXIMUM_NUMBER_OF_ACTIONS_REACHED = "maximum_number_of_actions_reached"
    DRIVER_ERROR = "driver_error"
    FIRST_ACTION_TIMEOUT = "first_action_timeout"
    NEXT_ACTION_TIMEOUT = "next_action_timeout"


class RealTimeError(RuntimeError):
    """The real-time backend stopped with an error; no further action is applied."""

    def __init__(self, reason: TerminationReason, message: str) -> None:
        super().__init__(message)
        self.reason = reason


@dataclass(frozen=True)
class RealTimeConfig:
    """Backend settings (robot_interfaces' ``RobotBackend`` options).

    Attributes:
        max_action_repetitions: how many consecutive steps may repeat the previous action
            before the backend stops with ``NEXT_ACTION_TIMEOUT`` (0: none allowed). 100 (0.1 s)
            by default, where the robot's ``MonitoredRobotDriver`` watchdog would end a run.
        first_action_timeout_s: the backend stops with ``FIRST_ACTION_TIMEOUT`` if no action
            came within this long of its start [s, wall clock]; ``inf`` waits forever.
        max_number_of_actions: stop with ``MAXIMUM_NUMBER_OF_ACTIONS_REACHED`` after this many
            steps (0: unlimited).
        buffer_steps: how many past observations / actions stay readable (robot_interfaces
            keeps a bounded time series too).
        catch_up: what a step that starts late does to the schedule. ``True``: the schedule
            stays, the missed steps follow back to back (time runs on, as on the robot) and
            the control loop gets less than a period for each of them. ``False``: the schedule
            restarts at the late step, so every observation is followed by a full period before
            the next action is read (a simulator slower than real time then slows the world
            down instead of shortening the controller's budget; on the robot the world never
            waits, but the backend is never slow either). ``None`` (default): the backend's
            choice: the thread backend catches up (there the caller's own GIL holds make it
            late, and those must show as repetitions); the process backend does not (only the
            simulator's own step time and the OS can make it late, never the caller's GIL).
    """

    max_action_repetitions: int = 100
    first_action_timeout_s: float = math.inf
    max_number_of_actions: int = 0
    buffer_steps: int = 2000
    catch_up: bool | None = None

    def __post_init__(self) -> None:
        for name in ("max_action_repetitions", "max_number_of_actions", "buffer_steps"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 0:
                raise ValueError(f"RealTimeConfig.{name} must be an int >= 0, got {value!r}")
        if self.catch_up is not None and not isinstance(self.catch_up, bool):
            raise ValueError(
                f"RealTimeConfig.catch_up must be a bool or None, got {self.catch_up!r}"
            )
        if self.buffer_steps < 2:
            raise ValueError(f"RealTimeConfig.buffer_steps must be >= 2, got {self.buffer_steps}")
        timeout = self.first_action_timeout_s
        if isinstance(timeout, bool) or not isinstance(timeout, int | float) or not timeout > 0:
            raise ValueError(
                f"RealTimeConfig.first_action_timeout_s must be > 0 (inf: wait), got {timeout!r}"
            )


@dataclass(frozen=True)
class RealTimeStatus:
    """The backend's status after its newest step.

    Attributes:
        steps: steps applied so far.
        action_repetitions: repetitions in the current run (0 when the last action was fresh).
        total_repetitions: repeated actions since the start.
        longest_repetition_run: the longest run of consecutive repetitions.
        termination_reason: why the backend stopped (``NOT_TERMINATED`` while it runs).
        error: the error message, or ``None``.
    """

    steps: int
    action_repetitions: int
    total_repetitions: int
    longest_repetition_run: int
    termination_reason: TerminationReason
    error: str | None


@dataclass
class RealTimeRecord:
    """What the backend recorded per applied step (for scoring and reports; not for control).

    Attributes:
        object_position (N, 3) [m], object_orientation (N, 4) xyzw: true pose after each step.
        torque (N, 9) [N m]: the desired torque applied at each step (repeated ones included).
        repeated (N,): whether step i repeated the previous action.
        start_lateness_s (N,): how late each step started against its wall-clock deadline [s].
        step_duration_s (N,): the backend's own work per step, publication to applied action
            (the simulator's physics step included) [s, wall clock].
        start_wall_s (N,): when each step started, from the start of step 0 [s, wall clock]
            (simulated time over wall time is the backend's real-time factor).
    """

    object_position: NDArray[np.float64]
    object_orientation: NDArray[np.float64]
    torque: NDArray[np.float64]
    repeated: NDArray[np.bool_]
    start_lateness_s: NDArray[np.float64]
    step_duration_s: NDArray[np.float64]
    start_wall_s: NDArray[np.float64]


class StepRecorder:
    """A backend's per-step record as it grows; :meth:`record` gives the
    :class:`RealTimeRecord` so far. Both backends fill one, so the record has one layout."""

    def __init__(self) -> None:
        self._positions: list[NDArray[np.float64]] = []
        self._orientations: list[NDArray[np.float64]] = []
        self._torques: list[NDArray[np.float64]] = []
        self._repeated: list[bool] = []
        self._lateness: list[float] = []
        self._durations: list[float] = []
        self._starts: list[float] = []

    def __len__(self) -> int:
        return len(self._torques)

    def append(
        self,
        *,
        position: Any,
        orientation: Any,
        torque: Any,
        repeated: bool,
        lateness_s: float,
        duration_s: float,
        start_s: float,
    ) -> None:
        """One applied step: the true pose after it (world [m], xyzw), the torque applied
        [N m], whether it was repeated, how late it started, how long the backend's work took,
        and when it started from the start of step 0 [s, wall clock]."""
        self._positions.append(np.array(position, dtype=float))
        self._orientations.append(np.array(orientation, dtype=float))
        self._torques.append(np.array(torque, dtype=float))
        self._repeated.append(bool(repeated))
        self._lateness.append(lateness_s)
        self._durations.append(duration_s)
        self._starts.append(start_s)

    def record(self) -> RealTimeRecord:
        """The record of every step appended so far."""
        n = len(self)
        return RealTimeRecord(
            object_position=np.array(self._positions, dtype=float).reshape(n, 3),
            object_orientation=np.array(self._orientations, dtype=float).reshape(n, 4),
            torque=np.array(self._torques, dtype=float).reshape(n, 9),
            repeated=np.array(self._repeated, dtype=bool),
            start_lateness_s=np.array(self._lateness, dtype=float),
            step_duration_s=np.array(self._durations, dtype=float),
            start_wall_s=np.array(self._starts, dtype=float),
        )


class RepetitionCounter:
    """Repeated actions of a backend: the current run, the total and the longest run, with
    robot_interfaces' limit on consecutive repetitions.

    Args:
        limit: consecutive repetitions allowed (``RealTimeConfig.max_action_repetitions``).
    """

    def __init__(self, limit: int) -> None:
        self.limit = limit
        self.current = 0
        self.total = 0
        self.longest = 0

    def fresh(self) -> None:
        """Step with a fresh action: the current run ends."""
        self.current = 0

    def repeat(self, t: int) -> str | None:
        """Count a repetition at step ``t``; past the limit count nothing and return the
        ``NEXT_ACTION_TIMEOUT`` message (the backend stops)."""
        if self.current >= self.limit:
            return (
                f"next action was not provided in time at step {t}: more than {self.limit} "
                "consecutive repetitions; robot shut down"
            )
        self.current += 1
        self.total += 1
        self.longest = max(self.longest, self.current)
        return None


class Pacer(Protocol):
    """When backend steps may start."""

    def wait_for_step(self, t: int, stop: threading.Event) -> float:
        """Block until step ``t`` may start (or ``stop`` is set); return its lateness [s]."""
        ...

    def step_done(self, t: int) -> None:
        """Step ``t`` has been applied."""
        ...

    def now(self) -> float:
        """The pacer's time [s] (first-action timeout)."""
        ...


REBASE_AFTER_PERIODS = 0.25
"""Without catch-up, a step later than this many periods restarts the schedule (smaller
lateness, e.g. a sleep's overshoot, is absorbed by the fixed schedule)."""


class WallClockPacer:
    """Steps every ``period_s`` of wall time (``time.perf_counter``), sleeping in between.

    With ``catch_up`` (the default) the schedule is never reset: when the backend fell behind
    (the simulator was slow, or, with the backend a thread, another thread held the GIL in a
    long C call) the missed steps follow at once, as on the robot, where time runs on; they
    find no fresh action and count as repetitions. Without it, a late step restarts the
    schedule (``RealTimeConfig.catch_up``; only a step later than :data:`REBASE_AFTER_PERIODS`
    periods, so that a sleep's overshoot does not drift the schedule). The lateness of each
    step's start against the schedule in force is returned; :attr:`rebased_s` sums the time
    the schedule was moved by.
    """

    def __init__(self, period_s: float = 0.001, catch_up: bool = True) -> None:
        if not period_s > 0:
            raise ValueError(f"period_s must be > 0, got {period_s!r}")
        self.period_s = float(period_s)
        self.catch_up = bool(catch_up)
        self.rebased_s = 0.0
        self._origin: float | None = None
        self._origin_step = 0

    def now(self) -> float:
        return time.perf_counter()

    def wait_for_step(self, t: int, stop: threading.Event) -> float:
        now = time.perf_counter()
        if self._origin is None:
            self._origin, self._origin_step = now, t
            return 0.0
        deadline = self._origin + (t - self._origin_step) * self.period_s
        if now < deadline:
            # Sleeping releases the GIL; never spin here (a spinning thread would hold it, and
            # a spinning backend process competes with the control loop for the cores).
            time.sleep(deadline - now)
            now = time.perf_counter()
        lateness = max(now - deadline, 0.0)
        if lateness > REBASE_AFTER_PERIODS * self.period_s and not self.catch_up:
            self._origin, self._origin_step = now, t
            self.rebased_s += lateness
        return lateness

    def step_done(self, t: int) -> None:  # noqa: ARG002 - nothing to do
        return None


class ManualPacer:
    """A pacer moved by hand, for tests: :meth:`advance` lets ``n`` steps run and returns when
    they are done. No wall-clock threshold is involved; ``now()`` is a settable number."""

    def __init__(self) -> None:
        self._condition = threading.Condition()
        self._allowed = 0
        self._done = 0
        self.time_s = 0.0

    def now(self) -> float:
        return self.time_s

    def wait_for_step(self, t: int, stop: threading.Event) -> float:
        with self._condition:
            while self._allowed <= t and not stop.is_set():
                self._condition.wait(0.05)
        return 0.0

    def step_done(self, t: int) -> None:
        with self._condition:
            self._done = t + 1
            self._condition.notify_all()

    def advance(self, n: int = 1, backend: RealTimePlatform | None = None) -> None:
        """Allow ``n`` more steps and wait until they were applied (or the backend stopped)."""
        with self._condition:
            self._allowed += n
            target = self._allowed
            self._condition.notify_all()
            while self._done < target:
                if backend is not None and not backend.running:
                    return
                self._condition.wait(0.05)


class _Series:
    """A bounded time series indexed from 0 (the values of the newest ``maxlen`` indices)."""

    def __init__(self, maxlen: int) -> None:
        self._values: deque[Any] = deque(maxlen=maxlen)
        self.newest = -1

    def append(self, value: Any) -> int:
        self._values.append(value)
        self.newest += 1
        return self.newest

    def oldest(self) -> int:
        return self.newest - len(self._values) + 1

    def get(self, t: int, name: str) -> Any:
        if t < self.oldest():
            raise ValueError(
                f"{name} {t} has left the buffer (oldest kept: {self.oldest()}, newest: "
                f"{self.newest})"
            )
        return self._values[t - self.oldest()]


class RealTimePlatform:
    """A simulator stepped at 1 kHz by its own backend thread, behind the frontend interface.

    Args:
        simulator: the platform that is stepped, e.g. a ``CuboidPlatform`` (``Action``,
            ``append_desired_action``, ``get_robot_observation``, ``get_camera_observation``,
            ``get_true_object_pose``, ``time_step_s``). It is owned from now on: only the backend
            thread calls it until :meth:`close`, which closes it.
        config: repetition limit, first-action timeout, buffer.
        pacer: when steps start; default :class:`WallClockPacer` at ``time_step_s``.

    The backend starts at once and waits for the first action.
    """

    is_realtime = True
    """Marks a platform whose time runs on its own (the control loop reads observation t)."""

    def __init__(
        self, simulator: Any, config: RealTimeConfig | None = None, pacer: Pacer | None = None
    ) -> None:
        self.config = config or RealTimeConfig()
        if not isinstance(self.config, RealTimeConfig):
            raise TypeError(f"config must be a RealTimeConfig, got {type(config).__name__}")
        self.simulator = simulator
        self.time_step_s = float(simulator.time_step_s)
        self.Action = simulator.Action
        catch_up = self.config.catch_up is not False  # default: catch up (see RealTimeConfig)
        self.pacer: Pacer = (
            pacer if pacer is not None else WallClockPacer(self.time_step_s, catch_up=catch_up)
        )
        size = self.config.buffer_steps
        self._condition = threading.Condition()
        self._desired = _Series(size)
        self._observations = _Series(size)
        self._cameras = _Series(size)
        self._applied = _Series(size)
        self._stop = threading.Event()
        self._repetitions = RepetitionCounter(self.config.max_action_repetitions)
        self._reason = TerminationReason.NOT_TERMINATED
        self._error: str | None = None
        self._true_pose: Any = simulator.get_true_object_pose()
        self._steps = StepRecorder()
        self._starts_origin = 0.0
        self._closed = False
        self._started = self.pacer.now()  # the first-action timeout runs from here
        self._thread = threading.Thread(target=self._loop, name="realtime-backend", daemon=True)
        self._thread.start()

    # ------------------------------------------------------------------ frontend
    def append_desired_action(self, action: Any) -> int:
        """Queue ``action`` and return the index at which it will be applied (no waiting).

        Raises:
            RealTimeError: the backend has stopped (as the real frontend refuses actions then).
        """
        with self._condition:
            self._raise_if_stopped()
            t = self._desired.append(action)
            self._condition.notify_all()
            return t

    def get_robot_observation(self, t: int) -> Any:
        """Robot observation of step ``t`` (state before action ``t``); blocks until published."""
        return self._wait_get(self._observations, t, "robot observation")

    def get_camera_observation(self, t: int) -> Any:
        """Camera observation visible at step ``t``; blocks until published."""
        return self._wait_get(self._cameras, t, "camera observation")

    def get_desired_action(self, t: int) -> Any:
        """The action applied (or to be applied) at ``t``; a repeated one for a late step."""
        with self._condition:
            return self._desired.get(t, "desired action")

    def get_applied_action(self, t: int) -> Any:
        """The simulator's applied action of step ``t``; blocks until the step was applied."""
        return self._wait_get(self._applied, t, "applied action")

    def get_timestamp_ms(self, t: int) -> float:
        """Platform time of index ``t`` [ms] (``t * time_step_s``: steps are 1 ms apart)."""
        return t * self.time_step_s * 1000.0

    def get_current_timeindex(self) -> int:
        """Index of the newest published observation (raises before step 0)."""
        with self._condition:
            if self._observations.newest < 0:
                raise RuntimeError("no time step has started yet (send the first action)")
            return self._observations.newest

    def get_time_step(self) -> float:
        """Time step [s]."""
        return self.time_step_s

    def wait_until_timeindex(self, t: int) -> None:
        """Block until step ``t`` has been published."""
        self.get_robot_observation(t)

    # ------------------------------------------------------------------ simulation only
    def get_true_object_pose(self) -> Any:
        """True object pose after the newest applied step (simulation only, never control)."""
        with self._condition:
            return self._true_pose

    def status(self) -> RealTimeStatus:
        """Counters after the newest step."""
        with self._condition:
            return RealTimeStatus(
                steps=len(self._steps),
                action_repetitions=self._repetitions.current,
                total_repetitions=self._repetitions.total,
                longest_repetition_run=self._repetitions.longest,
                termination_reason=self._reason,
                error=self._error,
            )

    def record(self) -> RealTimeRecord:
        """Per-step record so far (true poses, torques, repetition flags, start lateness)."""
        with self._condition:
            return self._steps.record()

    @property
    def running(self) -> bool:
        """Whether the backend still steps."""
        return self._thread.is_alive() and self._reason is TerminationReason.NOT_TERMINATED

    # ------------------------------------------------------------------ lifetime
    def stop(self) -> None:
        """Stop the backend (``SHUTDOWN_REQUESTED`` unless it already stopped) and wait for it."""
        self._stop.set()
        with self._condition:
            self._condition.notify_all()
        self._thread.join()

    def close(self) -> None:
        """Stop the backend and close the simulator. Idempotent."""
        if self._closed:
            return
        self._closed = True
        self.stop()
        close = getattr(self.simulator, "close", None)
        if close is not None:
            close()

    def __enter__(self) -> RealTimePlatform:
        return self

    def __exit__(self, *exc_info: object) -> None:
        self.close()

    # ------------------------------------------------------------------ internals
    def _raise_if_stopped(self) -> None:
        if self._error is not None:
            raise RealTimeError(self._reason, self._error)
        if self._reason is not TerminationReason.NOT_TERMINATED:
            reason = self._reason
            raise RealTimeError(reason, f"the real-time backend stopped ({reason.value})")

    def _wait_get(self, series: _Series, t: int, name: str) -> Any:
        if isinstance(t, bool) or not isinstance(t, int | np.integer) or t < 0:
            raise ValueError(f"{name} index must be an int >= 0, got {t!r}")
        with self._condition:
            while series.newest < t:
                if self._reason is not TerminationReason.NOT_TERMINATED:
                    self._raise_if_stopped()
                self._condition.wait(0.1)
            return series.get(int(t), name)

    def _terminate(self, reason: TerminationReason, error: str | None) -> None:
        with self._condition:
            if self._reason is TerminationReason.NOT_TERMINATED:
                self._reason, self._error = reason, error
            self._condition.notify_all()

    def _wait_for_first_action(self) -> bool:
        start = self._started
        timeout = self.config.first_action_timeout_s
        with self._condition:
            while self._desired.newest < 0:
                if self._stop.is_set():
                    return False
                if self.pacer.now() - start > timeout:
                    self._reason = TerminationReason.FIRST_ACTION_TIMEOUT
                    self._error = (
                        f"first action was not provided within {timeout:g} s; backend stopped"
                    )
                    return False
                self._condition.wait(0.01)
        return True

    def _loop(self) -> None:
        try:
            self._run_steps()
        except Exception as exc:  # noqa: BLE001 - the simulator failing is the driver's error
            self._terminate(
                TerminationReason.DRIVER_ERROR, f"simulator error: {type(exc).__name__}: {exc}"
            )
        finally:
            self._terminate(TerminationReason.SHUTDOWN_REQUESTED, None)

    def _run_steps(self) -> None:
        sim, config = self.simulator, self.config
        if not self._wait_for_first_action():
            return
        t = 0
        while not self._stop.is_set():
            lateness = self.pacer.wait_for_step(t, self._stop)
            if self._stop.is_set():
                return
            started = time.perf_counter()
            if t == 0:
                self._starts_origin = started
            robot = sim.get_robot_observation(t)
            camera = sim.get_camera_observation(t)
            with self._condition:
                self._observations.append(robot)
                self._cameras.append(camera)
                self._condition.notify_all()
                if config.max_number_of_actions and t >= config.max_number_of_actions:
                    self._reason = TerminationReason.MAXIMUM_NUMBER_OF_ACTIONS_REACHED
                    self._error = f"maximum number of actions ({t}) reached"
                    return
                repeated = self._desired.newest < t
                if repeated:
                    timeout = self._repetitions.repeat(t)
                    if timeout is not None:
                        self._reason, self._error = TerminationReason.NEXT_ACTION_TIMEOUT, timeout
                        return
                    self._desired.append(self._desired.get(t - 1, "desired action"))
                else:
                    self._repetitions.fresh()
                action = self._desired.get(t, "desired action")
            index = sim.append_desired_action(action)
            if index != t:
                raise RuntimeError(f"simulator applied index {index}, expected {t}")
            applied = sim.get_applied_action(t) if hasattr(sim, "get_applied_action") else action
            pose = sim.get_true_object_pose()
            with self._condition:
                self._applied.append(applied)
                self._true_pose = pose
                self._steps.append(
                    position=pose.position,
                    orientation=pose.orientation,
                    torque=action.torque,
                    repeated=repeated,
                    lateness_s=lateness,
                    duration_s=time.perf_counter() - started,
                    start_s=started - self._starts_origin,
                )
                self._condition.notify_all()
            self.pacer.step_done(t)
            t += 1


def make_realtime_platform(
    make_simulator: Callable[[], Any], config: RealTimeConfig | None = None
) -> RealTimePlatform:
    """Build the simulator with ``make_simulator()`` and put it behind a wall-clock backend."""
    return RealTimePlatform(make_simulator(), config)
