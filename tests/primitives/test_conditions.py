"""ObjectAtGoal's hysteresis (``confirm_s``), on the fake platform: a watching tree checks it once a
cycle while a test moves the camera's cuboid."""

from __future__ import annotations

import numpy as np

from bt_manip.framework.build import build
from bt_manip.framework.registry import Registry
from bt_manip.framework.runner import Runner, RunnerConfig
from bt_manip.framework.spec_yaml import parse_tree
from bt_manip.testing.fakes import FakePlatform, FakePose, make_fake_context

GOAL = np.array([0.05, 0.0, 0.01])
WATCH = """
format: 1
main: watch
trees:
  watch:
    Repeat:
      count: -1
      child:
        Sequence:
          memory: true
          children:
            - ForceSuccess:
                child:
                  ObjectAtGoal:
                    xy_tolerance_m: 0.003
                    confirm_s: {confirm_s}
            - Wait:
                duration_s: 0.5
"""


def _checks(confirm_s: float, offsets_mm: dict[float, float], duration_s: float = 6.0):
    """ObjectAtGoal's timeline: (time [s], status) at each change of its status; ``offsets_mm``
    maps a time [s] to the cuboid's x offset from the goal from then on [mm]."""
    spec, issues = parse_tree(WATCH.format(confirm_s=confirm_s))
    assert issues == [] and spec is not None
    platform = FakePlatform(object_pose=FakePose(position=GOAL.copy()))
    context = make_fake_context(platform)
    built = build(spec, Registry.from_entry_points(), context)
    changes = sorted(offsets_mm.items())

    def move(step: int, t: float) -> None:  # noqa: ARG001
        offset = [mm for start, mm in changes if start <= t]
        if offset:
            platform.object_pose.position = GOAL + [offset[-1] / 1000.0, 0.0, 0.0]

    result = Runner(
        built,
        goal_pose=FakePose(position=GOAL.copy()),
        level=1,
        config=RunnerConfig(duration_s=duration_s),
        step_hooks=[move],
    ).run()
    assert result.error is None
    return [(e.start_s, e.status) for e in result.timeline if e.path.endswith("/ObjectAtGoal")]


def _first_failure(checks: list[tuple[float, str]]) -> float | None:
    return next((t for t, status in checks if status == "FAILURE"), None)


def test_a_departure_counts_only_when_every_check_over_confirm_s_sees_it():
    # Out of tolerance (5 mm) at one check only, then back: a noisy frame, never reported.
    assert _first_failure(_checks(1.0, {0.0: 0.0, 1.9: 5.0, 2.2: 0.0})) is None
    # Out for good from 3 s: reported 1 s (two more checks, 0.5 s apart) after a node without
    # hysteresis reports it, and from then on at every check.
    at_once = _first_failure(_checks(0.0, {0.0: 0.0, 3.0: 5.0}))
    checks = _checks(1.0, {0.0: 0.0, 3.0: 5.0})
    confirmed = _first_failure(checks)
    assert at_once is not None and confirmed is not None
    assert 1.0 <= confirmed - at_once < 1.5
    assert checks[-1] == (confirmed, "FAILURE")


def test_without_confirm_s_or_before_the_goal_each_check_decides_alone():
    assert _first_failure(_checks(0.0, {0.0: 0.0, 1.9: 5.0, 2.2: 0.0})) is not None
    # Never seen at the goal: the first check already says not at the goal.
    assert _checks(1.0, {0.0: 5.0}, duration_s=1.0)[0][1] == "FAILURE"
