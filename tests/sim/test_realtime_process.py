"""The process backend with the real simulator: a short real-time episode end to end, and a
simulator that cannot be built. No wall-clock thresholds: the repetition limit is lifted, and
only what the run produced is checked."""

from __future__ import annotations

import functools

import numpy as np
import pytest

from bt_manip.episodes.episode import run_episode
from bt_manip.sim.platform import CuboidPlatform
from bt_manip.sim.realtime import RealTimeConfig
from bt_manip.sim.realtime_process import ProcessRealTimePlatform


def test_a_real_time_episode_on_the_process_backend_records_every_step():
    result = run_episode(
        level=1,
        seed=3,
        duration_s=0.5,
        realtime=True,
        realtime_backend="process",
        realtime_config=RealTimeConfig(max_action_repetitions=10**9),
    )
    assert result.error is None
    report = result.realtime
    assert report["termination_reason"] == "shutdown_requested"
    assert result.steps == report["steps"] == 500
    assert result.object_position.shape == (500, 3)
    assert np.isfinite(result.torque).all() and np.abs(result.torque).max() > 0
    assert report["action_repetitions"] == round(report["repetitions_per_1000_steps"] / 2)
    assert result.score < 0  # the true poses crossed the processes and were scored
    camera = result.metadata["faults"]["camera"]
    assert camera is not None and camera["captured_frames"] > 0  # collected at close
    assert report["planning"] == "process"  # the searches went to the planning process


def test_an_unknown_planning_place_is_refused_before_anything_starts():
    with pytest.raises(ValueError, match="realtime_planning must be 'process' or 'inline'"):
        run_episode(level=1, duration_s=0.1, realtime=True, realtime_planning="gpu")


@pytest.mark.parametrize(
    ("arguments", "message"),
    [
        ({"realtime_action_lead_steps": 0}, "realtime_action_lead_steps must be in"),
        ({"realtime_action_lead_steps": 2.0}, "realtime_action_lead_steps must be an int"),
        (
            {"realtime_action_lead_steps": 2, "realtime_inline": True},
            "the inline baseline",
        ),
    ],
)
def test_a_bad_action_lead_is_refused_before_anything_starts(arguments, message):
    with pytest.raises((ValueError, TypeError), match=message):
        run_episode(level=1, duration_s=0.1, realtime=True, **arguments)


def test_a_simulator_that_cannot_be_built_is_reported_in_one_line():
    with pytest.raises(RuntimeError, match="could not build its simulator: .*seed") as caught:
        ProcessRealTimePlatform(functools.partial(CuboidPlatform, seed="not a seed"))
    assert "\n" not in str(caught.value)


def test_a_factory_the_child_cannot_rebuild_is_refused_before_any_process_starts():
    with pytest.raises(TypeError, match="make_simulator must be picklable"):
        ProcessRealTimePlatform(lambda: CuboidPlatform())
