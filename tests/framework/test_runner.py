"""Lifecycle, safe commands, sim-time Timeout, and the runner (all with fakes, no simulator)."""

from __future__ import annotations

import json

import numpy as np
import pytest
from py_trees.common import Status

from bt_manip import Condition, Manifest, Primitive
from bt_manip.control.command import HoldPosition
from bt_manip.episodes.episode import write_outputs
from bt_manip.framework import runner as runner_module
from bt_manip.framework.build import build
from bt_manip.framework.clock import FakeClock
from bt_manip.framework.events import EventLog, read_events
from bt_manip.framework.runner import Runner, RunnerConfig
from bt_manip.framework.spec import P, parallel, retry, sequence, timeout, tree
from bt_manip.testing.fake_primitives import Forever, Watch
from bt_manip.testing.fakes import FakeController, FakePose, make_fake_context


def fake_context_with_clock(clock):
    context = make_fake_context()
    context.clock = clock
    return context


def test_timeout_counts_simulation_time_not_wall_time(registry):
    clock = FakeClock()
    context = fake_context_with_clock(clock)
    built = build(tree("t", timeout(P.Forever(), duration_s=1.0)), registry, context)
    forever = built.nodes["t/Forever"]
    Forever.halted = 0
    built.root.tick_once()
    assert built.root.status == Status.RUNNING and context.command_owner is forever
    clock.advance(0.999)
    built.root.tick_once()
    assert built.root.status == Status.RUNNING
    clock.advance(0.001)  # 1.0 s of simulation time: instantly, whatever the wall clock says
    built.root.tick_once()
    assert built.root.status == Status.FAILURE
    assert forever.status == Status.INVALID and Forever.halted == 1
    # the halted primitive left a hold at the current tips, without its force
    assert isinstance(context.command, HoldPosition) and context.command_owner is None
    setpoint = context.command.setpoint(clock.now())
    np.testing.assert_array_equal(setpoint.force, np.zeros((3, 3)))
    np.testing.assert_allclose(setpoint.position, context.tip_positions())


def test_failure_leaves_hold_and_successor_command_is_not_overwritten(registry):
    context = fake_context_with_clock(FakeClock())
    built = build(tree("t", sequence(P.Forever(), P.PushFor(), memory=True)), registry, context)
    first, second = built.nodes["t/Forever"], built.nodes["t/PushFor"]
    built.root.tick_once()
    assert context.command_owner is first
    # the successor takes over first, then the predecessor is halted: no overwrite
    second.tick_once()
    assert context.command_owner is second
    first.stop(Status.INVALID)
    assert context.command_owner is second
    # a primitive that fails while owning the command leaves a zero-force hold
    fails = build(tree("f", P.Fails()), registry, context)
    context.set_command(context.command, owner=fails.root)
    fails.root.tick_once()
    assert fails.root.status == Status.FAILURE and fails.root.failure.reason == "blocked"
    assert context.command_owner is None and not context.command.setpoint(0.0).force.any()


def test_exception_in_hook_is_reported_with_node_path(registry):
    context = fake_context_with_clock(FakeClock(2.5))
    built = build(tree("t", retry(P.Explode(after_ticks=0), attempts=3)), registry, context)
    built.root.tick_once()
    node = built.nodes["t/Explode"]
    assert node.status == Status.FAILURE and node.failure.reason == "exception"
    [error] = context.errors
    assert error.node_path == "t/Explode" and error.hook == "on_running"
    assert error.sim_time_s == 2.5 and isinstance(error.original, RuntimeError)
    assert "t/Explode" in str(error) and "boom" in str(error)
    assert "raise RuntimeError" in error.traceback_text
    assert not context.command.setpoint(0.0).force.any()  # safe: the force is gone


def make_runner(registry, spec, duration_s=0.2, events=None, **config):
    context = make_fake_context()
    built = build(spec, registry, context)
    goal = FakePose(np.array([0.05, 0.0, 0.01]))

    def cost(pose):
        return float(np.linalg.norm(np.asarray(pose.position) - goal.position))

    runner = Runner(
        built,
        goal_pose=goal,
        level=1,
        cost_fn=cost,
        config=RunnerConfig(duration_s=duration_s, **config),
        events=events,
    )
    return runner, context


def test_runner_ticks_at_the_configured_rate_and_records_everything(registry, tmp_path):
    log = EventLog(tmp_path / "events.jsonl")
    spec = tree("t", sequence(P.PushFor(duration_s=0.02), P.HoldStill(), memory=True))
    runner, context = make_runner(registry, spec, events=log)
    result = runner.run()
    log.close()
    assert result.steps == 200 and result.ticks == 50 and result.error is None
    assert result.score == pytest.approx(-200 * 0.05, rel=1e-9)  # object 5 cm from the goal
    timeline = {e.path: e for e in result.timeline}
    push = timeline["t/PushFor"]
    assert (push.start_s, push.end_s, push.status) == (0.0, 0.02, "SUCCESS")
    hold = timeline["t/HoldStill"]
    assert (hold.start_s, hold.end_s, hold.status) == (0.02, None, "RUNNING")
    assert result.tree_status == "RUNNING"
    # the goal reference was resolved from the blackboard when HoldStill started
    assert runner.tree.nodes["t/HoldStill"].params.target is runner.goal_pose
    # between ticks the controller tracked the pushing command every step (200 setpoints)
    controller: FakeController = context.controller
    assert len(controller.setpoints) == 200
    assert controller.setpoints[10].force[0, 0] == 0.3 and not controller.setpoints[30].force.any()
    assert result.torque.shape == (200, 9) and np.abs(result.torque).max() <= 0.397
    assert result.object_position.shape == (200, 3) and result.object_orientation.shape == (200, 4)
    events = read_events(tmp_path / "events.jsonl")
    assert ("t/PushFor", "SUCCESS", 0.02) in [(e.path, e.status, e.t) for e in events]
    assert events[0].status == "START" and events[-1].status == "END"
    result.metadata = {"difficulty": 1, "seed": 0}
    result_path, npz_path = write_outputs(result, tmp_path / "out")
    data = json.loads(result_path.read_text())
    assert data["difficulty"] == 1 and data["steps"] == 200 and len(data["timeline"]) == 3
    assert np.load(npz_path)["torque"].shape == (200, 9)


def test_runner_halts_in_order_holds_and_reports_the_node_on_exception(registry):
    Watch.halted = 0
    spec = tree("t", parallel(P.Explode(after_ticks=3), P.Watch()))
    runner, context = make_runner(registry, spec, duration_s=1.0)
    result = runner.run()
    assert result.error is not None and result.error.node_path == "t/Explode"
    assert result.error.hook == "on_running" and "boom" in result.error.message
    assert result.error.sim_time_s == pytest.approx(0.012)  # 4th tick at 250 Hz
    assert result.tree_status == "HALTED" and result.steps == 12  # stopped at the error
    assert Watch.halted == 1  # the sibling was halted
    assert isinstance(context.command, HoldPosition) and context.command_owner is None
    kinds = [(e.kind, e.path, e.status) for e in runner.events.events]
    assert ("error", "t/Explode", "ERROR") in kinds
    assert ("status", "t/Watch", "HALTED") in kinds
    timeline = {e.path: e for e in result.timeline}
    assert timeline["t/Explode"].reason == "exception"


def test_runner_clips_torques_and_never_sends_nan(registry):
    spec = tree("t", P.HoldStill())
    runner, context = make_runner(registry, spec, duration_s=0.01)
    context.controller.torques = lambda q, dq, sp: np.full(9, 3.0)
    result = runner.run()
    assert np.all(result.torque == 0.397)
    runner, context = make_runner(registry, spec, duration_s=0.01)
    context.controller.torques = lambda q, dq, sp: np.full(9, np.nan)
    result = runner.run()
    assert result.error is not None and "non-finite torques" in result.error.message
    assert context.platform.torques == []  # nothing reached the platform


def test_tick_rate_must_divide_the_control_rate(registry):
    with pytest.raises(ValueError, match="must divide the control rate"):
        make_runner(registry, tree("t", P.HoldStill()), tick_rate_hz=300.0)
    runner, _ = make_runner(registry, tree("t", P.HoldStill()), tick_rate_hz=1000.0)
    assert runner.steps_per_tick == 1


class Undecided(Condition):
    """Answers from ``answers``, one per check (``Status.RUNNING``: not decided yet)."""

    manifest = Manifest(
        name="Undecided", summary="Answer from a list.", failure_reasons=("said_no",)
    )
    answers: list = []

    def check(self) -> bool | Status:
        return self.answers.pop(0)


def test_a_condition_still_deciding_is_running_until_it_answers(registry):
    registry.register(Undecided, distribution="tests")
    context = fake_context_with_clock(FakeClock())
    built = build(tree("t", P.Undecided()), registry, context)
    Undecided.answers = [Status.RUNNING, Status.RUNNING, False, True]
    statuses = []
    for _ in range(4):
        built.root.tick_once()
        statuses.append(built.root.status)
    assert statuses == [Status.RUNNING, Status.RUNNING, Status.FAILURE, Status.SUCCESS]
    Undecided.answers = [Status.FAILURE]  # a status other than RUNNING is a mistake, not "no"
    built.root.tick_once()
    assert built.root.status == Status.FAILURE and built.root.failure.reason == "exception"
    assert "True, False or Status.RUNNING" in built.root.failure.message


class _WallClock:
    """A stand-in for ``time.perf_counter``: wall time passes only when a node says so."""

    now = 0.0

    def __call__(self) -> float:
        return self.now


WALL = _WallClock()


class SlowOnce(Primitive):
    """Runs forever; its third tick takes 1 s of (fake) wall time, the others none."""

    manifest = Manifest(name="SlowOnce", summary="One slow tick.")

    def on_start(self) -> None:
        self.ticks = 0

    def on_running(self) -> Status:
        self.ticks += 1
        if self.ticks == 3:
            WALL.now += 1.0
            SlowOnce.slow_at = self.now()
        return Status.RUNNING


def test_the_slowest_tick_is_attributed_to_its_node_and_time(registry, monkeypatch, tmp_path):
    registry.register(SlowOnce, distribution="tests")
    monkeypatch.setattr(runner_module.time, "perf_counter", WALL)
    spec = tree("t", sequence(P.PushFor(duration_s=0.02), P.SlowOnce(), memory=True))
    runner, _ = make_runner(registry, spec)
    result = runner.run()
    assert result.max_tick_wall_s == 1.0
    assert result.max_tick_node == "t/SlowOnce"
    assert result.max_tick_t_s == pytest.approx(SlowOnce.slow_at)
    assert SlowOnce.slow_at > 0.02  # not the tick that started it
    data = result.to_dict()
    assert (data["max_tick_node"], data["max_tick_t_s"]) == ("t/SlowOnce", result.max_tick_t_s)
