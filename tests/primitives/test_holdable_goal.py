"""``HoldableGoal`` as a node, on the fake platform: RUNNING while its search runs, one search per
goal however many cycles ask, and what it writes and says in each case. The search itself
(``nearest_holdable_goal``) is tested on the real kinematics in tests/manipulation."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest
from py_trees.blackboard import Blackboard

import bt_manip.primitives.holdable_goal as holdable_goal
from bt_manip.framework.build import build
from bt_manip.framework.registry import Registry
from bt_manip.framework.runner import Runner, RunnerConfig
from bt_manip.framework.spec_yaml import parse_tree
from bt_manip.manipulation import MAX_GOAL_SHIFT_M, PLANNING_KEY, CarryGoal, NearGoal
from bt_manip.testing.fakes import FakePose, make_fake_context

GOAL = FakePose(position=np.array([0.10, 0.0, 0.08]))
CYCLES = """
format: 1
main: cycles
trees:
  cycles:
    Repeat:
      count: 3
      child:
        Sequence:
          memory: true
          children:
            - HoldableGoal: {PARAMS}
            - Wait: {duration_s: 0.02}
"""


class _Ticket:
    def __init__(self, value: Any, ready_after_polls: int) -> None:
        self.value, self.polls_left = value, ready_after_polls

    def done(self) -> bool:
        self.polls_left -= 1
        return self.polls_left < 0

    def result(self) -> Any:
        return self.value

    def cancel(self) -> None:
        pass


class _SlowService:
    """A planning service whose jobs finish on the third poll; records what was asked."""

    def __init__(self) -> None:
        self.jobs: list[tuple[Any, tuple]] = []

    def submit(self, job: Any, *args: Any) -> _Ticket:
        self.jobs.append((job, args))
        return _Ticket(job(None, *args), ready_after_polls=2)


def _build(monkeypatch, answer: CarryGoal, params: str = "{}"):
    """The cycles tree on the fake platform, every search answering ``answer``."""
    monkeypatch.setattr(holdable_goal, "nearest_holdable_goal", lambda planner, *args: answer)
    spec, issues = parse_tree(CYCLES.replace("{PARAMS}", params))
    assert issues == [] and spec is not None
    context = make_fake_context()
    service = context.extras[PLANNING_KEY] = _SlowService()
    return build(spec, Registry.from_entry_points(), context), service


def _episode(built, goal: FakePose):
    """One 0.2 s episode of ``built``; the HoldableGoal runs of its timeline."""
    result = Runner(built, goal_pose=goal, level=4, config=RunnerConfig(duration_s=0.2)).run()
    assert result.error is None, result.error
    return [e for e in result.timeline if e.path.endswith("/HoldableGoal")]


def _run(monkeypatch, answer: CarryGoal, params: str = "{}"):
    built, service = _build(monkeypatch, answer, params)
    entries = _episode(built, GOAL)
    return service, entries, Blackboard.get(f"{built.namespace}/carry_goal")


def test_moved_goal_is_searched_once_and_written(monkeypatch) -> None:
    moved = CarryGoal(np.array([0.088, 0.0, 0.08]), np.array([0.0, 0.0, 0.0, 1.0]), 0.012, True)
    service, entries, carry_goal = _run(monkeypatch, moved)
    assert len(service.jobs) == 1  # three cycles, one search
    ((_, args),) = service.jobs
    assert args[0] is GOAL and args[2] == 4  # the goal and the level
    # the defaults, in order: no box about the goal (NearGoal) unless the parameters set one
    assert args[3:] == ("three", (0.02, 0.03), 0.03, 0.003, 3, 0.0, None)
    # the first start waits for the search (RUNNING), the later ones answer at once
    assert [e.status for e in entries] == ["SUCCESS"] * 3
    assert entries[0].end_s > entries[0].start_s and entries[1].end_s == entries[1].start_s
    assert all(e.message == "the goal moved 12 mm inwards" for e in entries)
    np.testing.assert_array_equal(carry_goal.position, moved.position)
    np.testing.assert_array_equal(carry_goal.orientation, moved.orientation)


@pytest.mark.parametrize(
    ("answer", "message"),
    [
        (CarryGoal(GOAL.position, GOAL.orientation, 0.0, True), "the goal itself"),
        (
            CarryGoal(GOAL.position, GOAL.orientation, 0.0, False),
            "no pinch holds within 30 mm of the search's start: aiming at the goal",
        ),
    ],
)
def test_the_goal_itself_is_written_when_it_holds_or_nothing_does(
    monkeypatch, answer: CarryGoal, message: str
) -> None:
    _, entries, carry_goal = _run(monkeypatch, answer)
    assert entries[0].status == "SUCCESS" and entries[0].message == message
    np.testing.assert_array_equal(carry_goal.position, GOAL.position)


def _start_shifts(service: _SlowService) -> list[float]:
    return [args[-2] for _, args in service.jobs]


@pytest.mark.parametrize(
    ("params", "starts"),
    [
        ("{shift_per_cycle_m: 0.01}", [0.0, 0.022, 0.032]),  # the first answer, 12 mm, + 1 cm
        ("{shift_per_cycle_m: 0.01, max_cycle_shift_m: 0.015}", [0.0, 0.022, 0.027]),
    ],
)
def test_later_cycles_search_further_in_when_the_goal_itself_is_not_holdable(
    monkeypatch, params: str, starts: list[float]
) -> None:
    moved = CarryGoal(np.array([0.088, 0.0, 0.08]), np.array([0.0, 0.0, 0.0, 1.0]), 0.012, True)
    service, entries, _ = _run(monkeypatch, moved, params)
    assert len(entries) == 3  # three cycles
    assert _start_shifts(service) == pytest.approx(starts)  # one search per cycle, each further in


@pytest.mark.parametrize(
    ("answer", "starts"),
    [
        (CarryGoal(GOAL.position, GOAL.orientation, 0.0, True), [0.0]),  # the goal holds: kept
        # nothing held within max_shift_m (3 cm): the later searches start beyond it
        (CarryGoal(GOAL.position, GOAL.orientation, 0.0, False), [0.0, 0.04, 0.05]),
    ],
)
def test_only_a_goal_no_pinch_holds_is_moved_by_the_cycles(
    monkeypatch, answer: CarryGoal, starts: list[float]
) -> None:
    service, entries, _ = _run(monkeypatch, answer, "{shift_per_cycle_m: 0.01}")
    assert len(entries) == 3
    assert _start_shifts(service) == pytest.approx(starts)


def test_the_search_never_starts_past_the_largest_shift(monkeypatch) -> None:
    """A first answer far in plus the cycles' shifts is capped at ``MAX_GOAL_SHIFT_M``, where
    ``nearest_holdable_goal`` would refuse the start."""
    far = CarryGoal(np.array([0.02, 0.0, 0.08]), np.array([0.0, 0.0, 0.0, 1.0]), 0.08, True)
    service, _, _ = _run(monkeypatch, far, "{shift_per_cycle_m: 0.05, max_shift_m: 0.1}")
    assert _start_shifts(service) == pytest.approx([0.0, MAX_GOAL_SHIFT_M])


def test_another_goal_starts_the_count_again(monkeypatch) -> None:
    moved = CarryGoal(np.array([0.088, 0.0, 0.08]), np.array([0.0, 0.0, 0.0, 1.0]), 0.012, True)
    built, service = _build(monkeypatch, moved, "{shift_per_cycle_m: 0.01}")
    other = FakePose(position=np.array([0.0, 0.11, 0.08]))
    for goal in (GOAL, other):  # the same nodes, a second episode with another goal
        assert len(_episode(built, goal)) == 3
    assert [args[0] for _, args in service.jobs] == [GOAL] * 3 + [other] * 3
    assert _start_shifts(service) == pytest.approx([0.0, 0.022, 0.032] * 2)


@pytest.mark.parametrize(
    ("reached", "starts"),
    [
        ([0.088, 0.0, 0.08], [0.0]),  # the carry goal was reached: every cycle keeps it
        ([0.05, 0.02, 0.0325], [0.0, 0.022, 0.032]),  # only another target (a staging spot)
    ],
)
def test_a_carry_goal_a_carry_reached_is_kept_by_later_cycles(
    monkeypatch, reached: list[float], starts: list[float]
) -> None:
    moved = CarryGoal(np.array([0.088, 0.0, 0.08]), np.array([0.0, 0.0, 0.0, 1.0]), 0.012, True)
    built, service = _build(monkeypatch, moved, "{shift_per_cycle_m: 0.01}")
    # as Reposition writes it once a carry got there (a cycle after it began after a knock)
    Blackboard.set(f"{built.namespace}/reached_targets", (np.array(reached),))
    assert len(_episode(built, GOAL)) == 3
    assert _start_shifts(service) == pytest.approx(starts)


def test_the_near_parameters_ask_for_a_box_about_the_goal(monkeypatch) -> None:
    lower = CarryGoal(
        GOAL.position - np.array([0.0, 0.0, 0.004]), GOAL.orientation, 0.0, True, -0.004, 0.035
    )
    params = "{near_shift_m: 0.009, near_height_m: 0.008, near_tilt_rad: 0.21, near_poses: 10}"
    service, entries, carry_goal = _run(monkeypatch, lower, params)
    ((_, args),) = service.jobs
    assert args[-1] == NearGoal(shift_m=0.009, height_m=0.008, tilt_rad=0.21, max_poses=10)
    assert entries[0].message == "the goal moved 4 mm lower, its long axis tilted 2.0 deg"
    np.testing.assert_array_equal(carry_goal.position, lower.position)


@pytest.mark.parametrize(
    ("shift", "offset", "tilt", "message"),
    [
        (0.009, 0.004, 0.0, "the goal moved 9 mm inwards, 4 mm higher"),
        (0.0, 0.0, 0.03, "the goal's long axis tilted 1.7 deg"),
    ],
)
def test_a_near_pose_says_how_it_differs(
    monkeypatch, shift: float, offset: float, tilt: float, message: str
) -> None:
    answer = CarryGoal(GOAL.position, GOAL.orientation, shift, True, offset, tilt)
    _, entries, _ = _run(monkeypatch, answer, "{near_height_m: 0.008}")
    assert entries[0].message == message


def test_a_near_pose_is_not_the_goal_so_later_cycles_move_in(monkeypatch) -> None:
    """A first answer that held the cuboid 4 mm lower, nowhere inwards: each later cycle's search
    starts ``shift_per_cycle_m`` further in, as for any goal the pinch does not hold itself."""
    lower = CarryGoal(
        GOAL.position - np.array([0.0, 0.0, 0.004]), GOAL.orientation, 0.0, True, -0.004, 0.0
    )
    assert not lower.is_goal
    service, _, _ = _run(monkeypatch, lower, "{shift_per_cycle_m: 0.01, near_height_m: 0.008}")
    assert _start_shifts(service) == pytest.approx([0.0, 0.01, 0.02])
