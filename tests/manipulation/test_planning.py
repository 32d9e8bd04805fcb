"""Planning jobs: at once in the caller (stepped mode) and in the planning process (real time).

The process tests start the real worker interpreter. They wait for answers with a hang guard
only: nothing here depends on how fast the machine is.
"""

from __future__ import annotations

import math
import os
import signal
import time
from types import SimpleNamespace

import numpy as np
import pytest

from bt_manip.control.kinematics import TriFingerKinematics
from bt_manip.control.robot import DEFAULT_JOINT_POSITION
from bt_manip.control.rotations import axis_angle_quaternion
from bt_manip.manipulation import (
    PLANNING_KEY,
    GraspConfig,
    GraspPlanner,
    InlinePlanning,
    PlanningError,
    PlanTicket,
    ProcessPlanning,
    planning_service,
    resting_pose,
    submit_plan,
)
from bt_manip.primitives.grasp import GraspQuery, search_grasp
from bt_manip.task import cuboid
from bt_manip.task.goals import Pose as TaskPose
from bt_manip.testing.planning_jobs import (
    SMALL_PLANNER,
    broken_planner,
    echo,
    exiting_planner,
    fail,
    sleep_then,
    small_planner,
)

HANG_GUARD_S = 120.0
"""Longest wait for an answer before the test fails (a hung worker, not a slow one)."""


def _wait(ticket: PlanTicket) -> PlanTicket:
    deadline = time.monotonic() + HANG_GUARD_S
    while not ticket.done():
        assert time.monotonic() < deadline, f"no answer to {ticket.description}"
        time.sleep(0.01)
    return ticket


@pytest.fixture(scope="module")
def service():
    with ProcessPlanning(small_planner) as planning:
        yield planning


def test_inline_planning_answers_at_once_with_the_contexts_planner():
    planner = object()
    context = SimpleNamespace(extras={"grasp_planner": planner})
    ticket = submit_plan(context, echo, 1, "two")
    assert isinstance(planning_service(context), InlinePlanning)
    assert context.extras[PLANNING_KEY] is planning_service(context)
    assert ticket.done() and ticket.result() == (planner, (1, "two"))
    assert ticket.compute_s is not None and ticket.compute_s >= 0.0
    with pytest.raises(ValueError, match="in place"):  # raised as is, as before the service
        submit_plan(context, fail, "in place")
    assert planning_service(context).report()["planning_jobs"] == 1


def test_the_planning_process_answers_with_its_own_planner(service):
    first = service.submit(echo, np.arange(3.0), {"key": "value"})
    second = service.submit(echo, 2)
    planner, args = _wait(first).result()
    assert planner == SMALL_PLANNER
    np.testing.assert_array_equal(args[0], np.arange(3.0))
    assert args[1] == {"key": "value"}
    assert _wait(second).result() == (SMALL_PLANNER, (2,))
    assert service.pid != os.getpid()


@pytest.mark.skipif(not hasattr(os, "SCHED_IDLE"), reason="Linux scheduling policies")
def test_the_planning_process_can_run_its_jobs_under_the_idle_policy(service):
    """Every thread of the worker, a library's thread pool too: a waking control loop preempts
    it at once (docs/realtime.md). Niced in any case; the idle policy only when asked."""
    assert os.sched_getscheduler(service.pid) == os.SCHED_OTHER
    assert os.getpriority(os.PRIO_PROCESS, service.pid) >= min(os.nice(0) + 10, 19)
    with ProcessPlanning(small_planner, idle_policy=True) as idle:
        threads = [int(tid) for tid in os.listdir(f"/proc/{idle.pid}/task")]
        assert threads
        for tid in threads:
            assert os.sched_getscheduler(tid) == os.SCHED_IDLE
        assert _wait(idle.submit(echo, 4)).result()[1] == (4,)


def test_a_failing_job_fails_its_ticket_and_the_worker_goes_on(service):
    ticket = _wait(service.submit(fail, "no grasp today"))
    with pytest.raises(PlanningError, match="ValueError: no grasp today"):
        ticket.result()
    assert _wait(service.submit(echo, 3)).result()[1] == (3,)


def test_a_result_asked_for_too_early_is_an_error(service):
    ticket = service.submit(sleep_then, 0.5, "late")
    if not ticket.done():  # nothing waits for it: the question is answered at once
        with pytest.raises(RuntimeError, match="not done"):
            ticket.result()
    assert _wait(ticket).result() == "late"


def test_a_cancelled_job_is_dropped_and_the_next_one_answered(service):
    cancelled = service.submit(sleep_then, 0.2, "dropped")
    cancelled.cancel()
    assert cancelled.done()
    with pytest.raises(PlanningError, match="cancelled"):
        cancelled.result()
    assert _wait(service.submit(echo, "after")).result()[1] == ("after",)


def test_jobs_the_worker_cannot_import_are_refused_in_the_caller(service):
    with pytest.raises(TypeError, match="importable module"):
        service.submit(lambda planner: planner)
    main_job = SimpleNamespace(__module__="__main__", __qualname__="job")
    with pytest.raises(TypeError, match="__main__"):
        service.submit(main_job)
    with pytest.raises(TypeError, match="picklable"):
        service.submit(echo, lambda: None)


def test_a_planner_that_cannot_be_built_is_reported():
    with pytest.raises(PlanningError, match="did not start: RuntimeError: no model here"):
        ProcessPlanning(broken_planner)
    with pytest.raises(TypeError, match="make_planner must be picklable"):
        ProcessPlanning(lambda: None)
    with pytest.raises(PlanningError, match="did not start: .* exited with code 3"):
        ProcessPlanning(exiting_planner)
    with pytest.raises(PlanningError, match="did not start: ModuleNotFoundError: .*no_such_mod"):
        ProcessPlanning(small_planner, preload=["no_such_module_here"])


def test_a_worker_that_dies_fails_the_pending_jobs():
    planning = ProcessPlanning(small_planner)
    try:
        ticket = planning.submit(sleep_then, 60.0, "never")
        os.kill(planning.pid, signal.SIGKILL)
        with pytest.raises(PlanningError, match=r"exited with code -9"):
            _wait(ticket).result()
    finally:
        planning.close()
    planning.close()  # idempotent
    with pytest.raises(PlanningError, match="closed"):
        planning.submit(echo)


def test_the_grasp_search_in_the_planning_process_matches_the_inline_one():
    """The stock Grasp's job, its query and its answer cross the process boundary intact."""
    position = np.array([0.03, -0.04, cuboid.RESTING_HEIGHT_M])
    orientation = axis_angle_quaternion([0.0, 0.0, 1.0], math.radians(30.0))
    goal = TaskPose(position=np.array([-0.05, 0.02, 0.05]), orientation=orientation)
    queries = [
        GraspQuery(
            purpose=purpose,
            config=GraspConfig(),
            pose=resting_pose(position, orientation),
            joint_positions=np.array(DEFAULT_JOINT_POSITION, dtype=float),
            goal=goal,
            level=4,
            fingers="auto",
        )
        for purpose in ("carry", "rotate")
    ]
    inline = [search_grasp(GraspPlanner(TriFingerKinematics()), q) for q in queries]
    with ProcessPlanning() as planning:
        remote = [_wait(planning.submit(search_grasp, q)).result() for q in queries]
        assert planning.report()["planning_jobs"] == 2
    for here, there in zip(inline, remote, strict=True):
        assert (here.candidate is None) == (there.candidate is None)
        assert here.writes.keys() == there.writes.keys()
        if here.candidate is not None:
            assert here.candidate.grasp.active_fingers == there.candidate.grasp.active_fingers
            np.testing.assert_allclose(
                here.candidate.grasp.tip_centres_object(),
                there.candidate.grasp.tip_centres_object(),
                atol=1e-12,
            )
            np.testing.assert_allclose(
                here.candidate.joint_positions, there.candidate.joint_positions, atol=1e-9
            )
    assert any(answer.candidate is not None for answer in inline)
