"""The wall-clock TriFingerPro with its backend in a process of its own.

:class:`ProcessRealTimePlatform` has the frontend of
:class:`~bt_manip.sim.realtime.RealTimePlatform` (robot_interfaces' real-time semantics, see
that module and ``docs/realtime.md``), but the simulator and its 1 kHz backend loop live in a
child process, as robot_interfaces' multi-process ``RobotData`` puts the robot backend in a
process of its own. The two processes share one block of memory:

* time series of the robot observations, the camera observations, the desired and the applied
  actions (``buffer_steps`` each, ring buffers stamped with their time index);
* a header: the newest index of each series, the repetition counters, the termination reason
  and message, the true object pose after the newest step, the stop request.

So the physics never waits for the caller's GIL: the caller's threads (control loop, tree) and
the backend share no interpreter, and time runs on through a long tick exactly as on the robot.

Memory ordering: a writer fills a slot, then its stamp, then the newest index; a reader checks
the stamp after copying the slot. Each of these is a separate C call, and x86-64 keeps stores
in program order (TSO). The desired-action series has two writers (the caller appends, the
backend appends repetitions), so both take one inter-process lock for it (a process-shared
POSIX semaphore in the block), for a few µs.

The caller's side never releases the GIL except to wait: the lock and the wake-up counter are
driven through libc calls that keep it (``ctypes.PyDLL``). Each release would cost the control
loop another wait for the tree thread to hand the GIL back (``sys.getswitchinterval``).

The child is a fresh interpreter (``python -m bt_manip.sim.realtime_process``; not a fork: a
fork of a process with threads and a pybullet client is not safe, and not multiprocessing's
``spawn``, which would re-run the caller's ``__main__``). The simulator is therefore passed as a
picklable factory whose callable lives in an importable module, e.g.
``functools.partial(CuboidPlatform, initial_object_pose=pose, seed=seed)``. The child's start-up
(imports, URDF loading) takes about a second; :class:`ProcessRealTimePlatform` returns once the
simulator is built and waiting for the first action. When the caller goes away, the child sees
its socket close and exits.

Units: SI; indices count ``time_step_s`` periods (1 ms); quaternions xyzw, world frame.
"""

from __future__ import annotations

import contextlib
import ctypes
import math
import mmap
import os
import pickle
import select
import subprocess
import sys
import tempfile
import threading
import time
import traceback
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from multiprocessing.connection import Connection
from typing import Any

import numpy as np
from numpy.typing import NDArray

from bt_manip.child_process import pickle_factory, start_child
from bt_manip.control.estimation import ObjectPose
from bt_manip.control.robot import N_JOINTS
from bt_manip.sim.camera import CameraImage, CameraObservation
from bt_manip.sim.realtime import (
    RealTimeConfig,
    RealTimeError,
    RealTimeRecord,
    RealTimeStatus,
    RepetitionCounter,
    StepRecorder,
    TerminationReason,
    WallClockPacer,
)

STARTUP_TIMEOUT_S = 120.0
"""How long the caller waits for the child to build its simulator [s, wall clock]."""

WAKEUP_FALLBACK_S = 0.001
"""A waiting caller re-checks the shared indices at least this often [s, wall clock]."""

_REASONS = list(TerminationReason)

# Header (int64) slots.
_NEWEST_OBSERVATION = 0
_NEWEST_DESIRED = 1
_NEWEST_APPLIED = 2
_REASON = 3
_REPETITIONS = 4
_TOTAL_REPETITIONS = 5
_LONGEST_RUN = 6
_STOP = 7
_MANUAL_ALLOWED = 8  # manual pacer: steps allowed so far; -1 = wall clock
_POSE_SEQUENCE = 9  # seqlock of the true pose: odd while it is written
_N_INT = 16
# Header (float64) slots.
_ORIGIN_S = 0  # perf_counter at the start of step 0 (nan before): the steps' start times
_MANUAL_TIME_S = 1  # the manual pacer's clock
_TRUE_POSE = slice(2, 9)  # position (3), orientation xyzw (4)
_N_FLOAT = 16
_MESSAGE_BYTES = 1024

_ACTION_FIELDS = ("torque", "position", "position_kp", "position_kd")


@dataclass(frozen=True, eq=False)
class RobotObservation:
    """A robot observation read from the shared buffer (cf. ``robot_interfaces`` TriFinger
    ``Observation``).

    Attributes:
        position (9,) [rad], velocity (9,) [rad/s], torque (9,) [N m]: joint state.
        tip_force (3,): fingertip force sensor readings (zeros when the simulator has none).
    """

    position: NDArray[np.float64]
    velocity: NDArray[np.float64]
    torque: NDArray[np.float64]
    tip_force: NDArray[np.float64]


@dataclass(frozen=True, eq=False)
class SharedAction:
    """A desired or applied action as it crosses the processes (cf. ``robot_interfaces``
    TriFinger ``Action``).

    Attributes:
        torque (9,) [N m]; position (9,) [rad] targets of the simulator's joint PD controller,
        NaN: off; position_kp / position_kd (9,): its gains, NaN: the simulator's defaults.
    """

    torque: NDArray[np.float64]
    position: NDArray[np.float64]
    position_kp: NDArray[np.float64]
    position_kd: NDArray[np.float64]


def make_action(
    torque: Any = None, position: Any = None, position_kp: Any = None, position_kd: Any = None
) -> SharedAction:
    """Build an action like ``trifinger_simulation.Action`` (zero torque, PD off by default)."""

    def field(value: Any, default: float, name: str) -> NDArray[np.float64]:
        if value is None:
            return np.full(N_JOINTS, default)
        array = np.asarray(value, dtype=float).reshape(-1)
        if array.shape != (N_JOINTS,):
            raise ValueError(f"action {name} must have {N_JOINTS} values, got {array.shape}")
        return array.copy()

    return SharedAction(
        torque=field(torque, 0.0, "torque"),
        position=field(position, math.nan, "position"),
        position_kp=field(position_kp, math.nan, "position_kp"),
        position_kd=field(position_kd, math.nan, "position_kd"),
    )


class _Layout:
    """Named numpy views of the shared block (same layout in both processes)."""

    def __init__(self, buffer: memoryview, size: int) -> None:
        self.size = size
        offset = 0

        def take(shape: tuple[int, ...], dtype: Any) -> NDArray[Any]:
            nonlocal offset
            array = np.ndarray(shape, dtype=dtype, buffer=buffer, offset=offset)
            offset += array.nbytes
            return array

        self.ints = take((_N_INT,), np.int64)
        self.floats = take((_N_FLOAT,), np.float64)
        self.message = take((_MESSAGE_BYTES,), np.uint8)
        # Robot observations: stamp, position, velocity, torque, tip force.
        self.observation_stamp = take((size,), np.int64)
        self.observation = take((size, 3 * N_JOINTS + 3), np.float64)
        # Camera observations: stamp, pose (7), confidence, timestamp, filtered pose (7), conf.
        self.camera_stamp = take((size,), np.int64)
        self.camera = take((size, 18), np.float64)
        # Actions: stamp, torque, position, kp, kd.
        self.desired_stamp = take((size,), np.int64)
        self.desired = take((size, 4 * N_JOINTS), np.float64)
        self.applied_stamp = take((size,), np.int64)
        self.applied = take((size, 4 * N_JOINTS), np.float64)
        self.nbytes = offset

    @staticmethod
    def bytes_needed(size: int) -> int:
        ints = 8 * (_N_INT + 4 * size)
        floats = 8 * (_N_FLOAT + size * (3 * N_JOINTS + 3 + 18 + 8 * N_JOINTS))
        return ints + floats + _MESSAGE_BYTES

    def initialise(self) -> None:
        self.ints[:] = 0
        self.ints[[_NEWEST_OBSERVATION, _NEWEST_DESIRED, _NEWEST_APPLIED, _MANUAL_ALLOWED]] = -1
        self.floats[:] = math.nan
        self.floats[_MANUAL_TIME_S] = 0.0
        for stamp in (
            self.observation_stamp,
            self.camera_stamp,
            self.desired_stamp,
            self.applied_stamp,
        ):
            stamp[:] = -1

    # -------------------------------------------------------------- slots
    def write(self, stamps: NDArray[Any], rows: NDArray[Any], t: int, row: NDArray[Any]) -> None:
        slot = t % self.size
        stamps[slot] = -1
        rows[slot] = row
        stamps[slot] = t

    def read(self, stamps: NDArray[Any], rows: NDArray[Any], t: int, name: str) -> NDArray[Any]:
        slot = t % self.size
        if stamps[slot] == t:
            row = rows[slot].copy()
            if stamps[slot] == t:
                return row
        raise ValueError(f"{name} {t} has left the buffer (kept: the newest {self.size} steps)")

    def set_message(self, text: str) -> None:
        data = text.encode("utf-8", "replace")[: _MESSAGE_BYTES - 1]
        self.message[:] = 0
        self.message[: len(data)] = np.frombuffer(data, dtype=np.uint8)

    def get_message(self) -> str:
        data = bytes(self.message)
        return data.split(b"\0", 1)[0].decode("utf-8", "replace")


_LIBC = ctypes.PyDLL(None, use_errno=True)
"""libc through ``PyDLL``: its calls keep the GIL. A call that released it would make the
control loop wait for the tree thread to hand the GIL back (a switch interval) once more."""
_LIBC.sem_init.argtypes = [ctypes.c_void_p, ctypes.c_int, ctypes.c_uint]
_LIBC.sem_trywait.argtypes = [ctypes.c_void_p]
_LIBC.sem_post.argtypes = [ctypes.c_void_p]
_LIBC.sem_destroy.argtypes = [ctypes.c_void_p]
_LIBC.read.argtypes = [ctypes.c_int, ctypes.c_void_p, ctypes.c_size_t]
_LIBC.read.restype = ctypes.c_ssize_t
_SEMAPHORE_BYTES = 64  # glibc's sem_t is 32 bytes on x86-64; the layout starts after it
_SPINS_BEFORE_YIELD = 200


class _SharedFile:
    """The shared block: a file in ``/dev/shm`` (memory) mapped by both processes. Its first
    bytes hold a process-shared POSIX semaphore, the inter-process lock of the desired-action
    series (taken with ``sem_trywait``, which never releases the GIL)."""

    def __init__(self, path: str, size: int, create: bool) -> None:
        self.path = path
        flags = os.O_RDWR | (os.O_CREAT | os.O_EXCL if create else 0)
        self.fd = os.open(path, flags, 0o600)
        if create:
            os.ftruncate(self.fd, _SEMAPHORE_BYTES + size)
        self.map = mmap.mmap(self.fd, _SEMAPHORE_BYTES + size)
        self._semaphore: Any = ctypes.c_char.from_buffer(self.map)
        self._address = ctypes.addressof(self._semaphore)
        if create and _LIBC.sem_init(self._address, 1, 1) != 0:
            raise OSError(ctypes.get_errno(), "sem_init failed for the real-time backend")
        self.view = memoryview(self.map)[_SEMAPHORE_BYTES:]

    @classmethod
    def create(cls, size: int) -> _SharedFile:
        directory = "/dev/shm" if os.path.isdir("/dev/shm") else tempfile.gettempdir()
        handle, path = tempfile.mkstemp(prefix="bt_manip-realtime-", dir=directory)
        os.close(handle)
        os.unlink(path)
        return cls(path, size, create=True)

    @contextlib.contextmanager
    def locked(self) -> Iterator[None]:
        """Hold the lock; the other process holds it for a few µs at most, so spin (yielding
        the CPU now and then: the holder may have been descheduled)."""
        spins = 0
        while _LIBC.sem_trywait(self._address) != 0:
            spins += 1
            if spins % _SPINS_BEFORE_YIELD == 0:
                os.sched_yield()
        try:
            yield
        finally:
            _LIBC.sem_post(self._address)

    def close(self, unlink: bool) -> None:
        """Unmap; ``unlink`` (the creator, once the child has ended): destroy the semaphore
        and remove the file."""
        if unlink:
            _LIBC.sem_destroy(self._address)
        del self._semaphore
        with contextlib.suppress(BufferError):  # a view still exists: freed with the process
            self.view.release()
            self.map.close()
        os.close(self.fd)
        if unlink:
            with contextlib.suppress(FileNotFoundError):
                os.unlink(self.path)


def _drain(eventfd: int) -> None:
    """Reset ``eventfd`` (non-blocking) without releasing the GIL."""
    buffer = ctypes.c_uint64()
    _LIBC.read(eventfd, ctypes.byref(buffer), 8)


def _action_row(action: Any) -> NDArray[np.float64]:
    row = np.full(4 * N_JOINTS, math.nan)
    for i, name in enumerate(_ACTION_FIELDS):
        value = getattr(action, name, None)
        if value is not None:
            values = np.asarray(value, dtype=float).reshape(-1)
            if values.shape == (N_JOINTS,):
                row[i * N_JOINTS : (i + 1) * N_JOINTS] = values
    if not np.isfinite(row[:N_JOINTS]).all():
        raise ValueError(f"action torque must be {N_JOINTS} finite values [N m]")
    return row


def _row_action(row: NDArray[np.float64]) -> SharedAction:
    parts = [row[i * N_JOINTS : (i + 1) * N_JOINTS].copy() for i in range(4)]
    return SharedAction(*parts)


# ====================================================================== the child process
class _SharedStop:
    """The stop request as the pacers expect it (``is_set``)."""

    def __init__(self, layout: _Layout) -> None:
        self._ints = layout.ints

    def is_set(self) -> bool:
        return bool(self._ints[_STOP])


class _SharedManualPacer:
    """The child's side of the manual pacer: step ``t`` starts once the caller allowed it;
    meanwhile the caller's requests are answered (``serve`` returns False on "finish")."""

    def __init__(self, layout: _Layout, serve: Callable[[], bool]) -> None:
        self.layout = layout
        self.serve = serve

    def now(self) -> float:
        return float(self.layout.floats[_MANUAL_TIME_S])

    def wait_for_step(self, t: int, stop: _SharedStop) -> float:
        while self.layout.ints[_MANUAL_ALLOWED] <= t and not stop.is_set():
            if not self.serve():
                self.layout.ints[_STOP] = 1
                self.finish_requested = True
                break
            time.sleep(0.0005)
        return 0.0

    def step_done(self, t: int) -> None:  # noqa: ARG002 - the applied index tells the caller
        return None


class _Backend:
    """The backend loop of the child process (``RobotBackend::loop`` on shared memory)."""

    def __init__(
        self,
        simulator: Any,
        layout: _Layout,
        shared: _SharedFile,
        connection: Connection,
        config: RealTimeConfig,
        manual: bool,
        wakeup: int,
    ) -> None:
        self.sim, self.layout, self.shared, self.connection = simulator, layout, shared, connection
        self.config = config
        self.wakeup = wakeup  # eventfd the caller waits on
        self.stop = _SharedStop(layout)
        self.pacer: Any = (
            _SharedManualPacer(layout, self.serve)
            if manual
            else WallClockPacer(simulator.time_step_s, catch_up=config.catch_up is True)
        )
        self.repetitions = RepetitionCounter(config.max_action_repetitions)
        self.started = self.pacer.now()  # the first-action timeout runs from here
        self.steps = StepRecorder()
        self.publish_true_pose()

    # -------------------------------------------------------------- requests
    def serve(self) -> bool:
        """Answer the caller's pending requests; False once it asked to finish."""
        while self.connection.poll():
            request = self.connection.recv()
            if request == "record":
                self.connection.send(self.steps.record())
            elif request == "camera_report":
                report = getattr(self.sim, "camera_fault_report", None)
                self.connection.send(report() if report is not None else None)
            elif request == "finish":
                return False
        return True

    # -------------------------------------------------------------- state
    def terminate(self, reason: TerminationReason, message: str | None) -> None:
        ints = self.layout.ints
        if ints[_REASON] == 0:
            if message is not None:
                self.layout.set_message(message)
            ints[_REASON] = _REASONS.index(reason)

    def publish_true_pose(self) -> None:
        pose = self.sim.get_true_object_pose()
        ints, floats = self.layout.ints, self.layout.floats
        ints[_POSE_SEQUENCE] += 1
        floats[_TRUE_POSE] = np.concatenate(
            [np.asarray(pose.position, dtype=float), np.asarray(pose.orientation, dtype=float)]
        )
        ints[_POSE_SEQUENCE] += 1

    def publish_counters(self) -> None:
        ints = self.layout.ints
        ints[_REPETITIONS] = self.repetitions.current
        ints[_TOTAL_REPETITIONS] = self.repetitions.total
        ints[_LONGEST_RUN] = self.repetitions.longest

    # -------------------------------------------------------------- loop
    def wait_for_first_action(self) -> bool:
        start, timeout = self.started, self.config.first_action_timeout_s
        while self.layout.ints[_NEWEST_DESIRED] < 0:
            if self.stop.is_set():
                return False
            if self.pacer.now() - start > timeout:
                self.terminate(
                    TerminationReason.FIRST_ACTION_TIMEOUT,
                    f"first action was not provided within {timeout:g} s; backend stopped",
                )
                return False
            if not self.serve():
                self.layout.ints[_STOP] = 1
                return False
            time.sleep(0.001)
        return True

    def run(self) -> bool:
        """Step until stopped or terminated; False when the caller asked to finish."""
        layout, ints, config, sim = self.layout, self.layout.ints, self.config, self.sim
        if not self.wait_for_first_action():
            return not self.stop.is_set()
        t = 0
        while not self.stop.is_set():
            lateness = self.pacer.wait_for_step(t, self.stop)
            if getattr(self.pacer, "finish_requested", False):
                return False
            if self.stop.is_set():
                break
            started = time.perf_counter()
            if t == 0:
                self.layout.floats[_ORIGIN_S] = time.perf_counter()
            robot = sim.get_robot_observation(t)
            camera = sim.get_camera_observation(t)
            layout.write(layout.observation_stamp, layout.observation, t, _observation_row(robot))
            layout.write(layout.camera_stamp, layout.camera, t, _camera_row(camera))
            ints[_NEWEST_OBSERVATION] = t
            os.eventfd_write(self.wakeup, 1)
            if config.max_number_of_actions and t >= config.max_number_of_actions:
                self.terminate(
                    TerminationReason.MAXIMUM_NUMBER_OF_ACTIONS_REACHED,
                    f"maximum number of actions ({t}) reached",
                )
                break
            with self.shared.locked():
                repeated = ints[_NEWEST_DESIRED] < t
                if repeated:
                    timeout = self.repetitions.repeat(t)
                    if timeout is not None:
                        self.terminate(TerminationReason.NEXT_ACTION_TIMEOUT, timeout)
                        break
                    previous = layout.read(layout.desired_stamp, layout.desired, t - 1, "action")
                    layout.write(layout.desired_stamp, layout.desired, t, previous)
                    ints[_NEWEST_DESIRED] = t
                else:
                    self.repetitions.fresh()
                row = layout.read(layout.desired_stamp, layout.desired, t, "desired action")
            self.publish_counters()
            index = sim.append_desired_action(_simulator_action(sim, row))
            if index != t:
                raise RuntimeError(f"simulator applied index {index}, expected {t}")
            applied = sim.get_applied_action(t) if hasattr(sim, "get_applied_action") else None
            applied_row = _action_row(applied) if applied is not None else row
            layout.write(layout.applied_stamp, layout.applied, t, applied_row)
            ints[_NEWEST_APPLIED] = t  # waiters for applied actions poll (tests only)
            self.publish_true_pose()
            pose = layout.floats[_TRUE_POSE]
            self.steps.append(
                position=pose[:3],
                orientation=pose[3:],
                torque=row[:N_JOINTS],
                repeated=repeated,
                lateness_s=lateness,
                duration_s=time.perf_counter() - started,
                start_s=started - self.layout.floats[_ORIGIN_S],
            )
            if not self.serve():
                ints[_STOP] = 1
                return False
            t += 1
        return True


def _observation_row(observation: Any) -> NDArray[np.float64]:
    tip_force = getattr(observation, "tip_force", None)
    tip = np.zeros(3) if tip_force is None or len(tip_force) != 3 else tip_force
    return np.concatenate(
        [
            np.asarray(observation.position, dtype=float),
            np.asarray(observation.velocity, dtype=float),
            np.asarray(getattr(observation, "torque", np.zeros(N_JOINTS)), dtype=float),
            np.asarray(tip, dtype=float),
        ]
    )


def _pose_values(pose: Any) -> list[float]:
    return [
        *np.asarray(pose.position, dtype=float).tolist(),
        *np.asarray(pose.orientation, dtype=float).tolist(),
        float(getattr(pose, "confidence", 1.0)),
        float(getattr(pose, "timestamp", math.nan)),
    ]


def _camera_row(camera: Any) -> NDArray[np.float64]:
    pose = camera.object_pose
    filtered = getattr(camera, "filtered_object_pose", pose)
    return np.array(_pose_values(pose) + _pose_values(filtered), dtype=float)


def _simulator_action(sim: Any, row: NDArray[np.float64]) -> Any:
    torque = row[:N_JOINTS].copy()
    position = row[N_JOINTS : 2 * N_JOINTS]
    gains = {}
    for name, values in (
        ("position_kp", row[2 * N_JOINTS : 3 * N_JOINTS]),
        ("position_kd", row[3 * N_JOINTS :]),
    ):
        if np.isfinite(values).any():
            gains[name] = values.copy()
    if np.isfinite(position).any() or gains:
        return sim.Action(torque=torque, position=position.copy(), **gains)
    return sim.Action(torque=torque)


def _child_main(fd: int, wakeup: int) -> None:
    """The backend process (``python -m bt_manip.sim.realtime_process FD WAKEUP``): receive the
    setup over the socket ``FD``, build the simulator, report ready, step (signalling the eventfd
    ``WAKEUP`` after each publication), answer, finish."""
    connection = Connection(fd)
    setup = connection.recv()
    sys.path[:] = setup["sys_path"]
    shared = _SharedFile(setup["path"], _Layout.bytes_needed(setup["size"]), create=False)
    layout = _Layout(shared.view, setup["size"])
    simulator = None
    try:
        try:
            simulator = pickle.loads(setup["make_simulator"])()
            backend = _Backend(
                simulator, layout, shared, connection, setup["config"], setup["manual"], wakeup
            )
        except Exception as exc:  # noqa: BLE001 - reported to the caller, which raises it
            connection.send(("error", f"{type(exc).__name__}: {exc}", traceback.format_exc()))
            return
        connection.send(("ready", float(simulator.time_step_s)))
        finish_requested = False
        try:
            finish_requested = not backend.run()
        except Exception as exc:  # noqa: BLE001 - the simulator failing is the driver's error
            backend.terminate(
                TerminationReason.DRIVER_ERROR, f"simulator error: {type(exc).__name__}: {exc}"
            )
        backend.terminate(TerminationReason.SHUTDOWN_REQUESTED, None)
        while not finish_requested:  # stopped: keep answering until the caller collects
            if connection.poll(0.05):
                finish_requested = not backend.serve()
        connection.send(("final", backend.steps.record(), _camera_report(simulator)))
    except (EOFError, BrokenPipeError, ConnectionResetError):
        pass  # the caller went away: nothing to report to
    finally:
        if simulator is not None:
            close = getattr(simulator, "close", None)
            if close is not None:
                close()
        del layout
        shared.close(unlink=False)


def _camera_report(simulator: Any) -> Any:
    report = getattr(simulator, "camera_fault_report", None)
    return report() if report is not None else None


# ====================================================================== the caller's side
class ProcessManualPacer:
    """Moves a :class:`ProcessRealTimePlatform` built with ``manual_pacer=True`` by hand, for
    tests: no wall-clock threshold is involved.

    ``time_s`` is the backend's clock for the first-action timeout [s], settable.
    """

    def __init__(self, platform: ProcessRealTimePlatform) -> None:
        self._platform = platform

    @property
    def time_s(self) -> float:
        return float(self._platform._layout.floats[_MANUAL_TIME_S])

    @time_s.setter
    def time_s(self, value: float) -> None:
        self._platform._layout.floats[_MANUAL_TIME_S] = float(value)

    def advance(self, n: int = 1, backend: Any = None) -> None:  # noqa: ARG002 - as ManualPacer
        """Allow ``n`` more steps and wait until they were applied or the backend stopped."""
        ints = self._platform._layout.ints
        allowed = max(int(ints[_MANUAL_ALLOWED]), 0) + n
        ints[_MANUAL_ALLOWED] = allowed
        while ints[_NEWEST_APPLIED] + 1 < allowed:
            if ints[_REASON] != 0 or not self._platform._alive():
                return
            time.sleep(0.0005)


class ProcessRealTimePlatform:
    """A simulator stepped at 1 kHz by a backend in a child process, behind the frontend
    interface of :class:`~bt_manip.sim.realtime.RealTimePlatform`.

    Args:
        make_simulator: a picklable callable that builds the simulator in the child (e.g.
            ``functools.partial(CuboidPlatform, seed=3)``); the child owns it and closes it.
        config: repetition limit, first-action timeout, buffer.
        manual_pacer: step only when :attr:`pacer` ``.advance`` allows (tests); otherwise the
            wall clock at the simulator's ``time_step_s``.

    Raises:
        RuntimeError: the child could not build the simulator (its error in the message), or
            did not report within :data:`STARTUP_TIMEOUT_S`.
    """

    is_realtime = True
    """Marks a platform whose time runs on its own (the control loop reads observation t)."""

    Action = staticmethod(make_action)

    def __init__(
        self,
        make_simulator: Callable[[], Any],
        config: RealTimeConfig | None = None,
        manual_pacer: bool = False,
    ) -> None:
        self.config = config or RealTimeConfig()
        if not isinstance(self.config, RealTimeConfig):
            raise TypeError(f"config must be a RealTimeConfig, got {type(config).__name__}")
        if not hasattr(os, "eventfd"):
            raise RuntimeError(
                "the process backend needs Linux (eventfd); use the thread backend "
                "(realtime_backend='thread', --realtime-backend thread)"
            )
        factory = pickle_factory(make_simulator, "make_simulator")
        size = self.config.buffer_steps
        self._shared = _SharedFile.create(_Layout.bytes_needed(size))
        self._layout = _Layout(self._shared.view, size)
        self._layout.initialise()
        self._append_lock = threading.Lock()
        self._request_lock = threading.Lock()
        self._final: tuple[RealTimeRecord, Any] | None = None
        self._closed = False
        self._closed_status: RealTimeStatus | None = None
        self._wakeup = os.eventfd(0, os.EFD_NONBLOCK | os.EFD_CLOEXEC)
        try:
            self._process, self._connection = start_child(
                "bt_manip.sim.realtime_process", str(self._wakeup), pass_fds=(self._wakeup,)
            )
        except BaseException:
            os.close(self._wakeup)
            self._shared.close(unlink=True)
            raise
        try:
            self._connection.send(
                {
                    "sys_path": list(sys.path),
                    "make_simulator": factory,
                    "path": self._shared.path,
                    "size": size,
                    "config": self.config,
                    "manual": manual_pacer,
                }
            )
            self.time_step_s = self._await_ready()
        except BaseException:
            self._shutdown()
            raise
        self.pacer = ProcessManualPacer(self) if manual_pacer else None

    # ------------------------------------------------------------------ frontend
    def append_desired_action(self, action: Any) -> int:
        """Queue ``action`` and return the index at which it will be applied (no waiting).

        Raises:
            RealTimeError: the backend has stopped.
            ValueError: the torque is not 9 finite values (nothing is queued).
        """
        row = _action_row(action)
        layout, ints = self._layout, self._layout.ints
        with self._append_lock, self._shared.locked():
            self._raise_if_stopped()
            t = int(ints[_NEWEST_DESIRED]) + 1
            layout.write(layout.desired_stamp, layout.desired, t, row)
            ints[_NEWEST_DESIRED] = t
        return t

    def get_robot_observation(self, t: int) -> RobotObservation:
        """Robot observation of step ``t`` (state before action ``t``); blocks until published."""
        layout = self._layout
        self._wait(_NEWEST_OBSERVATION, t, "robot observation")
        row = layout.read(layout.observation_stamp, layout.observation, t, "robot observation")
        n = N_JOINTS
        return RobotObservation(row[:n], row[n : 2 * n], row[2 * n : 3 * n], row[3 * n :])

    def get_camera_observation(self, t: int) -> CameraObservation:
        """Camera observation visible at step ``t``; blocks until published."""
        layout = self._layout
        self._wait(_NEWEST_OBSERVATION, t, "camera observation")
        row = layout.read(layout.camera_stamp, layout.camera, t, "camera observation")
        pose = ObjectPose(row[:3], row[3:7], float(row[7]), float(row[8]))
        filtered = ObjectPose(row[9:12], row[12:16], float(row[16]), float(row[17]))
        image = CameraImage(image=None, timestamp=pose.timestamp)
        return CameraObservation(pose, filtered, pose.timestamp, (image, image, image))

    def get_desired_action(self, t: int) -> SharedAction:
        """The action applied (or to be applied) at ``t``; a repeated one for a late step."""
        layout = self._layout
        if t > layout.ints[_NEWEST_DESIRED]:
            raise ValueError(f"desired action {t} has not been appended yet")
        return _row_action(layout.read(layout.desired_stamp, layout.desired, t, "desired action"))

    def get_applied_action(self, t: int) -> SharedAction:
        """The simulator's applied action of step ``t``; blocks until the step was applied."""
        layout = self._layout
        self._wait(_NEWEST_APPLIED, t, "applied action")
        return _row_action(layout.read(layout.applied_stamp, layout.applied, t, "applied action"))

    def get_timestamp_ms(self, t: int) -> float:
        """Platform time of index ``t`` [ms] (``t * time_step_s``: steps are 1 ms apart)."""
        return t * self.time_step_s * 1000.0

    def get_current_timeindex(self) -> int:
        """Index of the newest published observation (raises before step 0)."""
        newest = int(self._layout.ints[_NEWEST_OBSERVATION])
        if newest < 0:
            raise RuntimeError("no time step has started yet (send the first action)")
        return newest

    def get_time_step(self) -> float:
        """Time step [s]."""
        return self.time_step_s

    def wait_until_timeindex(self, t: int) -> None:
        """Block until step ``t`` has been published."""
        self._wait(_NEWEST_OBSERVATION, t, "time index")

    # ------------------------------------------------------------------ simulation only
    def get_true_object_pose(self) -> ObjectPose:
        """True object pose after the newest applied step (simulation only, never control)."""
        ints, floats = self._layout.ints, self._layout.floats
        while True:
            sequence = int(ints[_POSE_SEQUENCE])
            values = floats[_TRUE_POSE].copy()
            if sequence % 2 == 0 and sequence == int(ints[_POSE_SEQUENCE]):
                return ObjectPose(values[:3], values[3:])

    def status(self) -> RealTimeStatus:
        """Counters after the newest step (the last ones after :meth:`close`)."""
        if self._closed_status is not None:
            return self._closed_status
        ints = self._layout.ints
        reason = _REASONS[int(ints[_REASON])]
        message = self._layout.get_message()
        return RealTimeStatus(
            steps=int(ints[_NEWEST_APPLIED]) + 1,
            action_repetitions=int(ints[_REPETITIONS]),
            total_repetitions=int(ints[_TOTAL_REPETITIONS]),
            longest_repetition_run=int(ints[_LONGEST_RUN]),
            termination_reason=reason,
            error=message or None,
        )

    def record(self) -> RealTimeRecord:
        """Per-step record so far (true poses, torques, repetition flags, start lateness).

        While the backend runs, the child answers between two steps (copying the record takes
        it a few ms for a long episode: call it at the end)."""
        if self._final is not None:
            return self._final[0]
        record = self._request("record")
        return record if record is not None else StepRecorder().record()

    def camera_fault_report(self) -> Any:
        """The simulator's camera fault report (``CuboidPlatform.camera_fault_report``), or
        ``None``; available after :meth:`close` too."""
        if self._final is not None:
            return self._final[1]
        return self._request("camera_report")

    @property
    def running(self) -> bool:
        """Whether the backend still steps."""
        if self._closed:
            return False
        return self._alive() and int(self._layout.ints[_REASON]) == 0

    # ------------------------------------------------------------------ lifetime
    def stop(self) -> None:
        """Stop the backend (``SHUTDOWN_REQUESTED`` unless it already stopped), collect its
        record and wait for the process to end."""
        if self._final is not None or self._closed:
            return
        self._layout.ints[_STOP] = 1
        with self._request_lock:
            try:
                self._connection.send("finish")
                while True:
                    if not self._connection.poll(STARTUP_TIMEOUT_S):
                        raise RuntimeError("the real-time backend process did not finish")
                    message = self._connection.recv()
                    if isinstance(message, tuple) and message and message[0] == "final":
                        break
                _, record, camera_report = message
                self._final = (record, camera_report)
            except (EOFError, BrokenPipeError, OSError):
                self._final = (StepRecorder().record(), None)
        self._join(10.0)

    def close(self) -> None:
        """Stop the backend, let the child close the simulator, free the memory. Idempotent."""
        if self._closed:
            return
        try:
            self.stop()
        finally:
            self._shutdown()

    def __enter__(self) -> ProcessRealTimePlatform:
        return self

    def __exit__(self, *exc_info: object) -> None:
        self.close()

    # ------------------------------------------------------------------ internals
    def _await_ready(self) -> float:
        if not self._connection.poll(STARTUP_TIMEOUT_S):
            raise RuntimeError(
                f"the real-time backend process did not start within {STARTUP_TIMEOUT_S:g} s"
            )
        try:
            message = self._connection.recv()
        except EOFError:
            raise RuntimeError(
                f"the real-time backend process died while starting (exit code "
                f"{self._process.poll()})"
            ) from None
        if message[0] == "error":
            raise RuntimeError(f"the real-time backend could not build its simulator: {message[1]}")
        return float(message[1])

    def _request(self, request: str) -> Any:
        with self._request_lock:
            if not self._alive():
                return None
            self._connection.send(request)
            return self._connection.recv()

    def _raise_if_stopped(self) -> None:
        ints = self._layout.ints
        code = int(ints[_REASON])
        if code == 0 and (ints[_STOP] or not self._alive()):
            code = _REASONS.index(TerminationReason.SHUTDOWN_REQUESTED)
        if code:
            reason = _REASONS[code]
            message = self._layout.get_message()
            raise RealTimeError(
                reason, message or f"the real-time backend stopped ({reason.value})"
            )

    def _wait(self, newest_slot: int, t: int, name: str) -> None:
        if isinstance(t, bool) or not isinstance(t, int | np.integer) or t < 0:
            raise ValueError(f"{name} index must be an int >= 0, got {t!r}")
        ints = self._layout.ints
        checked = time.perf_counter()
        while ints[newest_slot] < t:
            self._raise_if_stopped()
            # The backend signals the eventfd after each observation; select releases the GIL
            # and costs no CPU while waiting. Its counter keeps a signal sent between the check
            # above and the select. With two waiting threads one may take the other's signal:
            # the timeout bounds that wait to WAKEUP_FALLBACK_S.
            ready, _, _ = select.select([self._wakeup], [], [], WAKEUP_FALLBACK_S)
            if ready:
                _drain(self._wakeup)
            now = time.perf_counter()
            if now - checked > 0.1:  # a dead child never publishes: check now and then
                checked = now
                if not self._alive():
                    self._raise_if_stopped()

    def _alive(self) -> bool:
        return self._process.poll() is None

    def _join(self, timeout_s: float) -> None:
        with contextlib.suppress(subprocess.TimeoutExpired):
            self._process.wait(timeout_s)

    def _shutdown(self) -> None:
        self._layout.ints[_STOP] = 1
        self._join(10.0)
        if self._alive():
            self._process.kill()
            self._join(5.0)
        self._closed_status = self.status()
        self._closed = True
        self._connection.close()
        os.close(self._wakeup)
        del self._layout
        self._shared.close(unlink=True)


if __name__ == "__main__":
    _child_main(int(sys.argv[1]), int(sys.argv[2]))
