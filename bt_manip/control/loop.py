"""The 1 kHz control step: observation -> active command's setpoint -> torque -> action.

:class:`ControlLoop` owns the per-step state: its controller (and with it the controller's
:class:`~bt_manip.control.kinematics.TriFingerKinematics`, whose ``state`` every ``torques`` call
rewrites) and the :class:`~bt_manip.control.mailbox.ActiveCommand`. The tree side has a
kinematics of its own (``context.kinematics``, for planning and ``tip_positions``), so the two
never share scratch state, whichever thread each runs on. It knows no tree: commands are opaque
objects with ``setpoint(t)``.

Two ways to drive it:

* **Stepped** (the default, deterministic): :class:`bt_manip.framework.runner.Runner` calls
  :meth:`ControlLoop.compute` once per physics step, between tree ticks, and appends the action
  itself.
* **Real-time**: :meth:`ControlLoop.run` is the loop of its own (a thread beside the tree),
  robot_interfaces' user loop::

      t = platform.append_desired_action(action)     # returns at once
      observation = platform.get_robot_observation(t)  # blocks until step t starts
      action = torque(setpoint((t + 1) * dt), observation)   # for step t + 1, within ~1 ms

  or, with ``action_lead_steps = L`` > 1, for step ``t + L`` with ``L - 1`` actions queued
  ahead of it (more time for each, more latency); the impedance law sees the joint positions
  predicted ``L dt`` ahead, to the step the torque is applied at (``predict_positions``).
  Nothing the tree does blocks it except the GIL (``docs/realtime.md``). Each step, once the
  action is sent, it fuses a new camera frame (when it owns the estimator), lets the newest
  command prepare its next setpoint (:meth:`ControlLoop.prepare`: a held object's force QP)
  and publishes a :class:`LoopState` (index, observation and estimate, one whole value) for
  the tree.

Safety: torques are clipped to ``+- torque_limit_nm``; a non-finite torque is never sent (the
loop stops sending and reports it); a non-finite observation stops it too; a ``setpoint`` that
raises is reported with the command's owner and replaced by a hold at the current tips.
"""

from __future__ import annotations

import math
import threading
import time
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from bt_manip.control.command import FingertipSetpoint, HoldPosition, ObjectCommand
from bt_manip.control.mailbox import ActiveCommand, CommandMailbox
from bt_manip.control.robot import N_JOINTS, TORQUE_LIMIT_NM
from bt_manip.validators import integer, positive_int

if TYPE_CHECKING:  # the estimator module imports the simulator's task package
    from bt_manip.control.estimation import EstimateSnapshot


ACTION_LEAD_STEPS = 3
"""Default ``ControlLoop.action_lead_steps``: the action computed from observation t is applied
at step t + 3, two actions always queued ahead (``docs/realtime.md``, "Actions queued
ahead", where lead 3 is measured against lead 2)."""

MAX_ACTION_LEAD_STEPS = 4
"""The largest ``ControlLoop.action_lead_steps``: each step of lead is a period of latency
between the observation and the torque it gives (4 ms at 1 kHz)."""


def checked_action_lead(value: object, name: str = "action_lead_steps") -> int:
    """``value`` as an action lead, an ``int`` from 1 to :data:`MAX_ACTION_LEAD_STEPS`.

    Raises:
        TypeError, ValueError: naming ``name``.
    """
    return integer(value, name, low=1, high=MAX_ACTION_LEAD_STEPS)


@dataclass(frozen=True)
class ControlFault:
    """Something the control step could not do.

    Attributes:
        stage: ``"setpoint"`` (the command raised or returned no setpoint), ``"controller"``
            (non-finite torque) or ``"observation"`` (non-finite joint state).
        index: time index of the step [steps].
        owner: the owner of the active command (a node), or ``None``.
        error: the exception.
    """

    stage: str
    index: int
    owner: Any
    error: BaseException


@dataclass(frozen=True)
class LoopState:
    """What the loop publishes each step for the tree: a whole value.

    Attributes:
        index: time index of ``observation`` (the state before action ``index``).
        observation: the robot observation (``position``, ``velocity`` (9,) ...).
        estimate: the newest object-pose estimate (:class:`EstimateSnapshot`) when the loop
            owns the estimator, else ``None``.
    """

    index: int
    observation: Any
    estimate: EstimateSnapshot | None = None


@dataclass
class LoopStats:
    """Per-episode timing of the real-time loop (wall clock; reporting only).

    Attributes:
        compute_s: per step, from the observation's arrival to the action's append [s].
        late_steps: steps the backend had to fill (the loop's action came after its step).
        steps: actions sent.
    """

    compute_s: list[float] = field(default_factory=list)
    late_steps: int = 0
    steps: int = 0

    def summary(self) -> dict[str, float | int]:
        """``compute_p50_ms``, ``compute_p99_ms``, ``compute_max_ms``, ``late_steps``, ``steps``."""
        values = np.asarray(self.compute_s, dtype=float) * 1e3
        if values.size == 0:
            values = np.zeros(1)
        return {
            "compute_p50_ms": float(np.percentile(values, 50)),
            "compute_p99_ms": float(np.percentile(values, 99)),
            "compute_max_ms": float(values.max()),
            "late_steps": self.late_steps,
            "steps": self.steps,
        }


def finite_observation(observation: Any) -> bool:
    """Whether the joint position and velocity are finite."""
    q = np.asarray(observation.position, dtype=float).reshape(-1)
    dq = np.asarray(observation.velocity, dtype=float).reshape(-1)
    return math.isfinite(sum(q.tolist()) + sum(dq.tolist())) or bool(
        np.isfinite(q).all() and np.isfinite(dq).all()
    )


def finite_pose(pose: Any) -> bool:
    """Whether ``pose`` (``position`` (3,), ``orientation`` (4,)) exists and is finite."""
    if pose is None:
        return False
    try:
        values = np.concatenate(
            [
                np.asarray(pose.position, dtype=float).reshape(-1),
                np.asarray(pose.orientation, dtype=float).reshape(-1),
            ]
        )
    except (TypeError, ValueError, AttributeError):
        return False
    return bool(np.isfinite(values).all())


class ControlLoop:
    """One control step, and the real-time loop that repeats it.

    Args:
        platform: the frontend (``Action``, ``append_desired_action``, ``get_robot_observation``,
            ``time_step_s``); a platform with ``is_realtime = True`` runs on its own clock.
        controller: impedance controller, ``torques(q, dq, setpoint)`` -> (9,) [N m]; owned by
            the loop from now on (with its kinematics).
        mailbox: where the tree posts commands.
        kinematics: tip positions for the loop's own holds; default ``controller.kinematics``.
        torque_limit_nm: every torque sent is clipped to +- this [N m].
        estimator: in real-time mode, the object-pose estimator the loop owns: each step whose
            camera observation carries a new frame fuses it (with the active command's
            ``commanded_pose`` as motion prior) and the loop publishes an
            :class:`EstimateSnapshot` with its :class:`LoopState`. ``None``: the tree side
            keeps the estimator (stepped mode).
        camera_poll_steps: with an estimator, the camera observation is read every this many
            steps (frames come at 10 Hz; on the robot an observation carries the images, too
            much to fetch at 1 kHz). 4: the rate the tree's ticks read it in stepped mode.
        action_lead_steps: in :meth:`run`, the action computed from observation ``t`` is
            applied at step ``t + action_lead_steps`` (its setpoint sampled at that step's
            time). 1: robot_interfaces' basic user loop, one period to compute each action.
            ``L > 1``: ``L - 1`` actions stay queued in the desired-action time series, so a
            loop that loses the CPU for up to ``L - 1`` more periods repeats nothing, at
            ``L - 1`` more periods of latency; the first ``L`` actions are zero torque.
        predict_positions: in :meth:`run`, the impedance law sees the joint positions
            predicted to the step the torque is applied at, ``L dt`` after the observation
            (``compute(..., horizon_s)``); ``False``: the observed positions.
    """

    def __init__(
        self,
        platform: Any,
        controller: Any,
        mailbox: CommandMailbox,
        *,
        kinematics: Any = None,
        torque_limit_nm: float = TORQUE_LIMIT_NM,
        estimator: Any = None,
        camera_poll_steps: int = 4,
        action_lead_steps: int = ACTION_LEAD_STEPS,
        predict_positions: bool = True,
    ) -> None:
        if not 0 < torque_limit_nm <= TORQUE_LIMIT_NM:
            raise ValueError(f"torque_limit_nm must be in (0, {TORQUE_LIMIT_NM}]")
        self.platform = platform
        self.controller = controller
        self.kinematics = kinematics if kinematics is not None else controller.kinematics
        self.mailbox = mailbox
        self.active = ActiveCommand(mailbox)
        self.torque_limit_nm = float(torque_limit_nm)
        self.time_step_s = float(platform.time_step_s)
        self.realtime = bool(getattr(platform, "is_realtime", False))
        self.stats = LoopStats()
        self.faults: list[ControlFault] = []
        self.state: LoopState | None = None
        self.estimator = estimator
        self.estimate: EstimateSnapshot | None = None if estimator is None else estimator.snapshot()
        self.bad_camera_frames = 0
        self.bad_camera_stamp = math.nan  # capture time of the newest non-finite frame [s]
        self.camera_poll_steps = positive_int(camera_poll_steps, "camera_poll_steps")
        self.action_lead_steps = checked_action_lead(action_lead_steps)
        if not isinstance(predict_positions, bool):
            raise TypeError(f"predict_positions must be a bool, got {predict_positions!r}")
        self.predict_positions = predict_positions
        self._camera_stamp = -math.inf
        self.finished = False
        self._published = threading.Condition()
        self._wanted_index: int | None = None  # the step a waiter waits for (wait_for)

    # ------------------------------------------------------------------ one step
    def hold_at(self, q: Any) -> HoldPosition:
        """A zero-force hold at the tips of joint position ``q`` (the loop's kinematics)."""
        tips = np.asarray(self.kinematics.tip_positions(np.asarray(q, dtype=float)), dtype=float)
        return HoldPosition(tips.reshape(3, 3).copy())

    def sanitize(self, tau: Any) -> NDArray[np.float64] | None:
        """``tau`` as (9,) floats clipped to the limit, or ``None`` if any is not finite."""
        tau = np.asarray(tau, dtype=float).reshape(N_JOINTS)
        if not math.isfinite(sum(tau.tolist())) and not np.isfinite(tau).all():
            return None
        return np.clip(tau, -self.torque_limit_nm, self.torque_limit_nm)

    def compute(
        self, index: int, t: float, observation: Any, horizon_s: float = 0.0
    ) -> tuple[NDArray[np.float64] | None, ControlFault | None]:
        """The torque for step ``index`` (setpoint sampled at ``t`` [s]) from ``observation``.

        ``horizon_s`` [s]: how long before the torque is applied the observation was taken.
        The impedance law then sees the joint positions predicted to that moment,
        ``q + horizon_s * dq`` (the measured velocities as they are): without it, each period of
        delay acts as negative damping, and the tips overshoot and ring (measured in
        ``docs/realtime.md``, "Actions queued ahead"). 0 (stepped mode): as observed.

        Returns:
            ``(tau, None)``; ``(None, fault)`` when the setpoint failed (``"setpoint"``) or the
            controller returned a non-finite torque (``"controller"``): nothing may be sent.
        """
        posted = self.active.take(index)
        command = None if posted is None else posted.command
        owner = None if posted is None else posted.owner
        if command is None:
            command = self.hold_at(observation.position)
        try:
            setpoint = command.setpoint(t)
            if not isinstance(setpoint, FingertipSetpoint):
                raise TypeError(f"setpoint() returned {type(setpoint).__name__}")
        except Exception as exc:  # noqa: BLE001 - a broken trajectory is its owner's error
            return None, ControlFault("setpoint", index, owner, exc)
        position, velocity = observation.position, observation.velocity
        if horizon_s:
            position = np.asarray(position, dtype=float) + horizon_s * np.asarray(velocity)
        tau = self.sanitize(self.controller.torques(position, velocity, setpoint))
        if tau is None:
            error = FloatingPointError(
                "the impedance controller returned non-finite torques for this node's command; "
                "none was sent"
            )
            return None, ControlFault("controller", index, owner, error)
        return tau, None

    # ------------------------------------------------------------------ real-time loop
    def run(self, end_index: int, stop: threading.Event | None = None) -> None:
        """Run until the action of ``end_index - 1`` was sent and every step before it was
        published, ``stop`` is set or a fault.

        The first action is zero torque (nothing is known before observation 0; the backend
        waits for it), sent after :meth:`warm_up`, and so are the ``action_lead_steps - 1``
        queued behind it. Exceptions of the platform (e.g. the backend's repetition limit) end
        the loop and are kept in :attr:`faults` as stage ``"platform"``.
        """
        stop = stop or threading.Event()
        platform = self.platform
        lead = self.action_lead_steps
        try:
            self.warm_up()
            index = platform.append_desired_action(platform.Action(torque=np.zeros(N_JOINTS)))
            queued = min(lead, end_index) - 1  # zero torque until the first computed action
            for _ in range(queued):
                platform.append_desired_action(platform.Action(torque=np.zeros(N_JOINTS)))
            self.stats.steps += 1 + queued
            observation = platform.get_robot_observation(index)
            while not stop.is_set():
                if not finite_observation(observation):
                    self._fault("observation", index, None, FloatingPointError("non-finite"))
                    return
                target = index + lead
                # None: past the episode's last step, or a fault (recorded; nothing was sent).
                sent = self._send(target, observation) if target < end_index else None
                # Off the action's path: woken after the append, the tree's tick takes the GIL
                # in the rest of the period, not while the action is being computed.
                if self.estimator is not None and index % self.camera_poll_steps == 0:
                    self.update_estimate(index)
                if sent is not None and sent + 1 < end_index:
                    self.prepare(sent + 1, observation)
                self._publish(LoopState(index, observation, self.estimate))
                if sent is not None:
                    index = sent - lead + 1  # the observation the next target is computed from
                elif target < end_index or index + 1 >= end_index:
                    return  # a fault, or the last step was published
                else:
                    index += 1  # every action was sent: publish the steps that remain
                observation = platform.get_robot_observation(index)
        except Exception as exc:  # noqa: BLE001 - reported to the tree side, which ends the run
            self._fault("platform", self.state.index if self.state else 0, None, exc)
        finally:
            with self._published:
                self.finished = True
                self._published.notify_all()

    def _send(self, target: int, observation: Any) -> int | None:
        """Compute and append the action of step ``target`` from ``observation``; the index
        the backend will apply it at, or ``None`` after a fault that sends nothing."""
        platform = self.platform
        started = time.perf_counter()
        t = target * self.time_step_s
        horizon = self.action_lead_steps * self.time_step_s if self.predict_positions else 0.0
        tau, fault = self.compute(target, t, observation, horizon)
        if fault is not None and fault.stage == "setpoint":
            self._fault(fault.stage, target, fault.owner, fault.error)
            self.mailbox.post(self.hold_at(observation.position), None)
            tau, fault = self.compute(target, t, observation, horizon)
        if fault is not None or tau is None:
            assert fault is not None
            self._fault(fault.stage, target, fault.owner, fault.error)
            return None
        index = int(platform.append_desired_action(platform.Action(torque=tau)))
        self.stats.compute_s.append(time.perf_counter() - started)
        self.stats.steps += 1
        if index > target:
            self.stats.late_steps += index - target
        return index

    def prepare(self, target: int, observation: Any) -> None:
        """Let the newest posted command prepare the setpoint of step ``target`` (sampled at
        ``target * dt``) now, off the action's path (``prepare(t)``, see
        :class:`~bt_manip.control.command.PreparedCommand`).

        Called after an action was sent and before the step is published, so that the tree's
        tick, woken by the publication, does not contend with it. An exception is the command's
        setpoint fault: recorded for its owner, and the tips (at ``observation``) are held from
        the next step on.
        """
        posted = self.mailbox.latest
        prepare = None if posted is None else getattr(posted.command, "prepare", None)
        if prepare is None:
            return
        try:
            prepare(target * self.time_step_s)
        except Exception as exc:  # noqa: BLE001 - a broken command is its owner's error
            self._fault("setpoint", target, posted.owner, exc)
            self.mailbox.post(self.hold_at(observation.position), None)

    def update_estimate(self, index: int) -> None:
        """Fuse the camera frame of step ``index`` if it is new (cheap otherwise).

        A frame whose pose is not finite is counted in :attr:`bad_camera_frames` and skipped (the
        previous estimate stays).
        """
        camera = self.platform.get_camera_observation(index)
        pose = getattr(camera, "object_pose", camera)
        stamp = float(getattr(camera, "timestamp", getattr(pose, "timestamp", -math.inf)))
        if stamp <= self._camera_stamp:
            return
        self._camera_stamp = stamp
        if not finite_pose(pose):
            self.bad_camera_frames += 1
            self.bad_camera_stamp = stamp
            return
        posted = self.active.posted
        command = None if posted is None else posted.command
        motion = command.commanded_pose if isinstance(command, ObjectCommand) else None
        self.estimator.update(camera, index * self.time_step_s, motion=motion)
        self.estimate = self.estimator.snapshot()

    def warm_up(self, q: Any = None) -> None:
        """Compute one torque before the first action (loads compiled kernels, fills caches),
        so that the first real step is not late; nothing is sent."""
        q = np.zeros(N_JOINTS) if q is None else np.asarray(q, dtype=float)
        self.controller.torques(q, np.zeros(N_JOINTS), self.hold_at(q).setpoint(0.0))

    def wait_for(self, index: int, timeout_s: float = 0.1) -> LoopState | None:
        """Block until the loop published a step >= ``index`` or finished; the newest state.

        The loop wakes the waiter only once that step is published (not at every step): a
        thread woken at 1 kHz would take the GIL from the loop mid-step each time."""
        with self._published:
            deadline = time.monotonic() + timeout_s
            while not self.finished and (self.state is None or self.state.index < index):
                remaining = deadline - time.monotonic()
                if remaining <= 0:
                    break
                self._wanted_index = index
                self._published.wait(remaining)
            self._wanted_index = None
            return self.state

    def _publish(self, state: LoopState) -> None:
        with self._published:
            self.state = state
            wanted = self._wanted_index
            if wanted is not None and state.index >= wanted:
                self._published.notify_all()

    def _fault(self, stage: str, index: int, owner: Any, error: BaseException) -> None:
        self.faults.append(ControlFault(stage, index, owner, error))


def repetition_runs(repeated: NDArray[np.bool_]) -> list[int]:
    """Lengths of the runs of consecutive ``True`` in ``repeated`` (repeated-action runs)."""
    runs: list[int] = []
    count = 0
    for flag in np.asarray(repeated, dtype=bool).tolist():
        if flag:
            count += 1
        elif count:
            runs.append(count)
            count = 0
    if count:
        runs.append(count)
    return runs
