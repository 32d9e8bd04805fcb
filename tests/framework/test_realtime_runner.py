"""Real-time mode with fakes: the command switch is atomic, a planning tick does not stop the loop.

The platform is a RealTimePlatform over the FakePlatform, paced by hand (ManualPacer), or, for
the planning test, also the process backend over a FakePlatform built in its child; the
planning primitive blocks on an Event the test releases. No wall-clock threshold: waits below
only guard against a hang.
"""

from __future__ import annotations

import threading
import time
from types import SimpleNamespace

import numpy as np
import pytest
from py_trees.common import Status

from bt_manip.control.command import FingertipSetpoint, HoldPosition
from bt_manip.control.loop import ControlLoop
from bt_manip.control.mailbox import ActiveCommand, CommandMailbox
from bt_manip.control.robot import TIME_STEP_S, TORQUE_LIMIT_NM
from bt_manip.framework.build import build
from bt_manip.framework.events import EventLog, read_events
from bt_manip.framework.manifest import Manifest
from bt_manip.framework.primitive import Primitive
from bt_manip.framework.realtime_runner import RealTimeRunner
from bt_manip.framework.runner import RunnerConfig
from bt_manip.framework.spec import P, tree
from bt_manip.sim.realtime import ManualPacer, RealTimeConfig, RealTimePlatform
from bt_manip.sim.realtime_process import ProcessRealTimePlatform
from bt_manip.testing.fakes import (
    FakeController,
    FakeKinematics,
    FakePlatform,
    FakePose,
    make_fake_context,
)

HANG_GUARD_S = 30.0  # only a broken implementation waits this long


class _Tagged:
    def __init__(self, tag: int) -> None:
        self.tag = tag

    def setpoint(self, t: float) -> FingertipSetpoint:
        return FingertipSetpoint(position=np.full((3, 3), self.tag * 1e-3))


def test_the_loop_sees_whole_commands_and_records_the_switch_index():
    mailbox = CommandMailbox()
    active = ActiveCommand(mailbox)
    owners = [object() for _ in range(2000)]
    seen: list[tuple[int, object]] = []
    done = threading.Event()

    def poster() -> None:
        for i, owner in enumerate(owners):
            mailbox.post(_Tagged(i), owner)
        done.set()

    thread = threading.Thread(target=poster)
    thread.start()
    index = 0
    while not done.is_set() or active.posted is not mailbox.latest:
        posted = active.take(index)
        if posted is not None:
            seen.append((posted.command.tag, posted.owner))
            assert active.switched_at is not None
        index += 1
    thread.join()
    assert seen and all(owners[tag] is owner for tag, owner in seen)  # never half a command
    assert seen[-1][0] == len(owners) - 1


def test_control_loop_switches_at_the_step_after_the_post():
    context = make_fake_context()
    loop = ControlLoop(
        context.platform, FakeController(), context.mailbox, kinematics=FakeKinematics()
    )
    observation = context.platform.get_robot_observation(0)
    loop.compute(0, 0.0, observation)  # no command yet: a hold at the current tips
    context.set_command(_Tagged(7), owner="node")
    tau, fault = loop.compute(1, 0.001, observation)
    assert fault is None and loop.active.switched_at == 1 and loop.active.posted.owner == "node"
    np.testing.assert_allclose(loop.controller.setpoints[-1].position, np.full((3, 3), 7e-3))


def _run_loop_in_lockstep(
    steps: int, before_run, estimator=None, action_lead_steps: int = 1, drive=None
) -> tuple[ControlLoop, RealTimePlatform]:
    """Run a ControlLoop over a hand-paced RealTimePlatform for ``steps`` steps, each advanced
    once the loop has queued its action (or as ``drive(platform, pacer, steps)`` advances
    them); ``before_run(platform, loop, context)`` runs before the loop starts. Returns the
    loop and the (closed) platform."""
    pacer = ManualPacer()
    platform = RealTimePlatform(FakePlatform(), RealTimeConfig(), pacer=pacer)
    context = make_fake_context()
    loop = ControlLoop(
        platform,
        FakeController(),
        context.mailbox,
        kinematics=FakeKinematics(),
        estimator=estimator,
        action_lead_steps=action_lead_steps,
    )
    before_run(platform, loop, context)
    thread = threading.Thread(target=loop.run, args=(steps,), daemon=True)
    try:
        thread.start()
        (drive or _step_in_lockstep)(platform, pacer, steps)
        thread.join(HANG_GUARD_S)
        assert not thread.is_alive()
    finally:
        platform.stop()
        platform.close()
    return loop, platform


@pytest.mark.parametrize("lead", [1, 2, 3])
def test_the_loop_sends_the_next_action_before_it_publishes_the_step(lead):
    """Fusing a frame and waking the tree come after the action (docs/realtime.md): when the
    loop publishes step t, the action of step t + lead is already queued; every step is
    published, the last ones after the last action was sent."""
    from bt_manip.control.estimation import ObjectPoseEstimator

    queued_at_publish: list[tuple[int, int]] = []

    def watch_publish(platform, loop, _context) -> None:
        publish = loop._publish  # noqa: SLF001 - the test watches the hand-over

        def watched(state) -> None:
            queued_at_publish.append((state.index, _newest_desired(platform)))
            publish(state)

        loop._publish = watched  # type: ignore[method-assign] # noqa: SLF001

    steps = 40
    loop, platform = _run_loop_in_lockstep(
        steps, watch_publish, estimator=ObjectPoseEstimator(), action_lead_steps=lead
    )
    assert not loop.faults
    assert [index for index, _ in queued_at_publish] == list(range(steps))
    for index, queued in queued_at_publish:
        # the last steps: every action of the episode was sent already
        assert queued == min(index + lead, steps - 1), f"step {index} published too early"
    assert platform.status().total_repetitions == 0


@pytest.mark.parametrize("lead", [1, 2, 3])
def test_the_action_computed_from_observation_t_is_applied_at_t_plus_the_lead(lead):
    """``action_lead_steps``: the first ``lead`` actions are zero torque, then the action of
    step t + lead is the controller's torque at observation t with the positions predicted
    ``lead dt`` ahead (``q + lead dt dq``), its setpoint sampled at (t + lead) dt."""
    steps = 12
    loop, command = _run_with_command(
        lambda platform, loop: _Preparing(platform, loop), steps=steps, action_lead_steps=lead
    )
    platform, dt = loop.platform, loop.time_step_s
    assert not loop.faults and platform.status().total_repetitions == 0
    for t in range(lead):
        np.testing.assert_array_equal(platform.get_desired_action(t).torque, np.zeros(9))
    for t in range(steps - lead):
        torque = platform.get_desired_action(t + lead).torque
        np.testing.assert_allclose(torque, _hold_torque(loop, t, lead * dt))
    assert [round(t / dt) for t in command.sampled] == list(range(lead, steps))


def _hold_torque(loop: ControlLoop, t: int, horizon_s: float) -> np.ndarray:
    """The FakeController's torque towards zero from observation ``t`` of the loop's platform,
    the positions predicted ``horizon_s`` ahead."""
    observation = loop.platform.get_robot_observation(t)
    q = np.asarray(observation.position) + horizon_s * np.asarray(observation.velocity)
    return np.clip(-loop.controller.kp * q, -TORQUE_LIMIT_NM, TORQUE_LIMIT_NM)


def test_compute_predicts_the_positions_over_the_horizon_and_the_loop_may_be_told_not_to():
    context = make_fake_context()
    observation = SimpleNamespace(position=np.full(9, 0.01), velocity=np.full(9, 2.0))
    context.set_command(_Tagged(0), owner="node")  # the setpoint: all zeros
    for predict in (True, False):
        loop = ControlLoop(
            context.platform,
            FakeController(kp=5.0),
            context.mailbox,
            kinematics=FakeKinematics(),
            predict_positions=predict,
        )
        tau, _ = loop.compute(3, 0.003, observation, horizon_s=0.002)
        np.testing.assert_allclose(tau, np.full(9, -5.0 * (0.01 + 0.002 * 2.0)))
        tau, _ = loop.compute(4, 0.004, observation)
        np.testing.assert_allclose(tau, np.full(9, -5.0 * 0.01))  # stepped mode: as observed
    with pytest.raises(TypeError, match="predict_positions"):
        ControlLoop(
            context.platform,
            FakeController(),
            context.mailbox,
            kinematics=FakeKinematics(),
            predict_positions=1,
        )


class _Stalling:
    """A zero setpoint that blocks at ``stall_at`` [s] until ``release`` is set."""

    def __init__(self, stall_at: float) -> None:
        self.stall_at = stall_at
        self.stalled, self.release = threading.Event(), threading.Event()

    def setpoint(self, t: float) -> FingertipSetpoint:
        if abs(t - self.stall_at) < 1e-9:
            self.stalled.set()
            assert self.release.wait(HANG_GUARD_S), "test never released the setpoint"
        return FingertipSetpoint(position=np.zeros((3, 3)))


def test_with_an_action_queued_a_late_action_lands_after_the_repetitions_and_the_loop_catches_up():
    """Lead 2: the loop stalls on the action of step 6 (from observation 4); steps 5 (queued),
    6 and 7 (repeated) run meanwhile. The late action lands at 8, the loop then computes the
    action of step 9 from observation 7, and every later step is fresh."""
    lead, steps = 2, 20
    command = _Stalling(stall_at=6 * TIME_STEP_S)

    def post(_platform, _loop, context) -> None:
        context.set_command(command, owner="node")

    def stall_at_six(platform, pacer, steps: int) -> None:
        _step_in_lockstep(platform, pacer, 5)  # steps 0-4
        assert command.stalled.wait(HANG_GUARD_S)
        pacer.advance(3, platform)  # steps 5-7 while the loop computes the action of step 6
        command.release.set()
        _step_in_lockstep(platform, pacer, steps - 8)

    loop, platform = _run_loop_in_lockstep(steps, post, action_lead_steps=lead, drive=stall_at_six)
    assert not loop.faults
    status = platform.status()
    assert (status.total_repetitions, loop.stats.late_steps) == (2, 2)
    assert [bool(r) for r in platform.record().repeated[:steps]] == [
        t in (6, 7) for t in range(steps)
    ]
    horizon = lead * loop.time_step_s  # the planned lead, also for the late action
    late = platform.get_desired_action(8).torque
    np.testing.assert_allclose(late, _hold_torque(loop, 4, horizon))
    for t in range(9, steps):
        torque = platform.get_desired_action(t).torque
        np.testing.assert_allclose(torque, _hold_torque(loop, t - 2, horizon))


@pytest.mark.parametrize("lead", [0, 5, 1.0])
def test_an_action_lead_out_of_range_names_the_parameter(lead):
    context = make_fake_context()
    with pytest.raises((ValueError, TypeError), match="action_lead_steps"):
        ControlLoop(
            context.platform,
            FakeController(),
            context.mailbox,
            kinematics=FakeKinematics(),
            action_lead_steps=lead,
        )


class _Preparing:
    """A command that records its prepare / setpoint calls (and raises in prepare on request)."""

    def __init__(self, platform, loop, fail_at: float | None = None) -> None:
        self.platform, self.loop, self.fail_at = platform, loop, fail_at
        self.prepared: list[tuple[float, int, int]] = []  # (t, newest desired, newest published)
        self.sampled: list[float] = []

    def prepare(self, t: float) -> None:
        published = -1 if self.loop.state is None else self.loop.state.index
        self.prepared.append((t, _newest_desired(self.platform), published))
        if self.fail_at is not None and t >= self.fail_at:
            raise RuntimeError("prepare broke")

    def setpoint(self, t: float) -> FingertipSetpoint:
        self.sampled.append(t)
        return FingertipSetpoint(position=np.zeros((3, 3)))


def _run_with_command(
    make_command, steps: int = 30, action_lead_steps: int = 1
) -> tuple[ControlLoop, _Preparing]:
    """Run the loop in lockstep with ``make_command(platform, loop)`` posted by ``"node"``
    before the first action; returns ``(loop, command)`` (the loop's platform is closed)."""
    made: list[_Preparing] = []

    def post(platform, loop, context) -> None:
        made.append(make_command(platform, loop))
        context.set_command(made[0], owner="node")

    loop, _ = _run_loop_in_lockstep(steps, post, action_lead_steps=action_lead_steps)
    return loop, made[0]


@pytest.mark.parametrize("lead", [1, 2, 3])
def test_the_loop_prepares_the_next_setpoint_after_the_action_and_before_publishing(lead):
    """After sending the action of step t + lead (from observation t) the loop calls
    ``prepare((t + lead + 1) dt)`` on the posted command, before it publishes step t
    (docs/realtime.md); the setpoint that follows is sampled at the prepared time."""
    steps = 30
    loop, command = _run_with_command(
        lambda platform, loop: _Preparing(platform, loop), action_lead_steps=lead
    )
    dt = loop.time_step_s
    assert not loop.faults
    assert [round(t / dt) for t, _, _ in command.prepared] == list(range(lead + 1, steps))
    for t, queued, published in command.prepared:
        step = round(t / dt)
        assert queued == step - 1, f"prepare({step}) came before the action of step {step - 1}"
        observed = step - 1 - lead  # the observation the action of step - 1 came from
        assert published == observed - 1, f"step {observed} was published before prepare({step})"
    prepared_times = {t for t, _, _ in command.prepared}
    assert all(t in prepared_times for t in command.sampled[1:])  # the first: step 1


def test_a_prepare_that_raises_is_its_owners_setpoint_fault_and_the_tips_are_held():
    dt = 0.001
    loop, command = _run_with_command(
        lambda platform, loop: _Preparing(platform, loop, fail_at=10 * dt)
    )
    assert [(f.stage, f.index, f.owner) for f in loop.faults] == [("setpoint", 10, "node")]
    assert str(loop.faults[0].error) == "prepare broke"
    assert max(command.sampled) < 10 * dt - 1e-9  # never sampled after its prepare broke
    assert isinstance(loop.active.posted.command, HoldPosition) and loop.active.posted.owner is None


class Planning(Primitive):
    """Plans (blocks on ``gate``) in on_start, then commands a hold 1 mm higher."""

    manifest = Manifest(name="Planning", summary="Block while planning, then command.")
    gate = threading.Event()
    started = threading.Event()

    def on_start(self) -> None:
        Planning.started.set()
        assert Planning.gate.wait(HANG_GUARD_S), "test never released the planner"
        tips = self.context.tip_positions() + np.array([0.0, 0.0, 0.001])
        self.command(HoldPosition(tips))

    def on_running(self) -> Status:
        return Status.RUNNING


def _newest_desired(platform) -> int:
    if isinstance(platform, ProcessRealTimePlatform):
        return int(platform._layout.ints[1])  # noqa: SLF001 - the shared newest desired index
    return platform._desired.newest  # noqa: SLF001 - test looks at the queue


def _step_in_lockstep(platform, pacer, steps: int) -> None:
    """Advance one step at a time, each once the loop has queued the action for it."""
    for _ in range(steps):
        target = platform.status().steps  # the next step to apply
        deadline = time.monotonic() + HANG_GUARD_S
        while _newest_desired(platform) < target:
            assert time.monotonic() < deadline, "the control loop stopped sending actions"
            time.sleep(0.0005)
        pacer.advance(1, platform)


def _start_planning_run(
    registry, estimator=None, backend="thread", simulator=FakePlatform, events=None
):
    """A RealTimeRunner of the one-node Planning tree over a hand-paced real-time platform
    (``backend``: thread or process, over ``simulator()``), running on its own thread; returns
    ``(runner, platform, pacer, context, thread, results)``."""
    registry.register(Planning, distribution="tests")
    Planning.gate.clear()
    Planning.started.clear()
    config = RealTimeConfig(max_action_repetitions=0)
    if backend == "process":
        platform = ProcessRealTimePlatform(simulator, config, manual_pacer=True)
        pacer = platform.pacer
    else:
        pacer = ManualPacer()
        platform = RealTimePlatform(simulator(), config, pacer=pacer)
    context = make_fake_context(platform=FakePlatform())
    context.platform = platform
    if estimator is not None:
        context.estimator = estimator
    built = build(tree("rt", P.Planning()), registry, context)
    runner = RealTimeRunner(
        built,
        goal_pose=None,
        level=1,
        config=RunnerConfig(duration_s=0.2, tick_rate_hz=250.0),
        events=events,
    )
    results: list[object] = []
    thread = threading.Thread(target=lambda: results.append(runner.run()))
    thread.start()
    return runner, platform, pacer, context, thread, results


@pytest.mark.parametrize("backend", ["thread", "process"])
def test_a_planning_primitive_does_not_stop_the_control_loop(registry, backend):
    runner, platform, pacer, _, thread, result = _start_planning_run(registry, backend=backend)
    try:
        _step_in_lockstep(platform, pacer, 1)
        assert Planning.started.wait(HANG_GUARD_S)
        _step_in_lockstep(platform, pacer, 100)  # 100 ms of platform time while it plans
        status = platform.status()
        assert status.steps == 101 and status.total_repetitions == 0  # every action was fresh
        assert runner.loop.wait_for(100, HANG_GUARD_S).index == 100  # the loop read it
        Planning.gate.set()
        _step_in_lockstep(platform, pacer, 60)
        assert platform.status().total_repetitions == 0
    finally:
        Planning.gate.set()
        platform.stop()
        thread.join(HANG_GUARD_S)
        platform.close()
    (episode,) = result
    assert episode.realtime["action_repetitions"] == 0
    planner = next(node for node in runner.tree.nodes.values() if isinstance(node, Planning))
    assert runner.loop.active.posted.owner is planner
    assert runner.loop.active.switched_at > 100  # switched after the plan finished


def test_the_control_loop_owns_the_estimator_and_ticks_see_snapshots(registry):
    from bt_manip.control.estimation import EstimateSnapshot, ObjectPoseEstimator

    estimator = ObjectPoseEstimator()
    updates: list[str] = []
    fuse = estimator.update

    def counted_update(*args, **kwargs):
        updates.append(threading.current_thread().name)
        return fuse(*args, **kwargs)

    estimator.update = counted_update  # type: ignore[method-assign]
    runner, platform, pacer, context, thread, _ = _start_planning_run(registry, estimator)
    try:
        _step_in_lockstep(platform, pacer, 1)
        assert Planning.started.wait(HANG_GUARD_S)
        seen_by_the_tick = context.estimator
        before = len(updates)
        _step_in_lockstep(platform, pacer, 100)  # the tree is blocked in planning meanwhile
        assert runner.loop.wait_for(100, HANG_GUARD_S).index == 100
        # the loop kept fusing the camera's frames (a new one every step here, read every
        # camera_poll_steps) while the tree planned
        assert len(updates) - before >= 100 // runner.loop.camera_poll_steps - 1
        assert set(updates) == {"control-loop"}
        assert isinstance(seen_by_the_tick, EstimateSnapshot) and seen_by_the_tick.has_estimate
        newest = runner.loop.state.estimate
        assert newest.timestamp > seen_by_the_tick.timestamp  # published, not shared
        Planning.gate.set()
        _step_in_lockstep(platform, pacer, 60)
    finally:
        Planning.gate.set()
        platform.stop()
        thread.join(HANG_GUARD_S)
    assert context.estimator is estimator  # the live estimator again after the run


def _blind_platform() -> FakePlatform:
    """A FakePlatform whose camera sees a non-finite pose."""
    return FakePlatform(object_pose=FakePose(position=np.full(3, np.nan)))


def test_a_non_finite_camera_frame_in_real_time_is_a_warning_event(registry, tmp_path):
    from bt_manip.control.estimation import ObjectPoseEstimator

    events = EventLog(tmp_path / "events.jsonl")
    runner, platform, pacer, _, thread, results = _start_planning_run(
        registry, ObjectPoseEstimator(), simulator=_blind_platform, events=events
    )
    try:
        _step_in_lockstep(platform, pacer, 1)
        assert Planning.started.wait(HANG_GUARD_S)
        Planning.gate.set()
        _step_in_lockstep(platform, pacer, 40)
    finally:
        Planning.gate.set()
        platform.stop()
        thread.join(HANG_GUARD_S)
        events.close()
    (episode,) = results
    assert episode.realtime["bad_camera_frames"] > 0
    warnings = [e for e in read_events(tmp_path / "events.jsonl") if e.kind == "warning"]
    assert warnings and all("non-finite pose" in e.message for e in warnings)
