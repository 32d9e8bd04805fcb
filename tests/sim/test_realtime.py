"""The real-time platforms' semantics, with a hand-moved pacer (no wall-clock thresholds).

Every test runs against both backends: the thread (:class:`RealTimePlatform`) and the child
process (:class:`ProcessRealTimePlatform`, a FakePlatform built in the child)."""

from __future__ import annotations

import threading

import numpy as np
import pytest

from bt_manip.control.loop import repetition_runs
from bt_manip.sim.realtime import (
    ManualPacer,
    RealTimeConfig,
    RealTimeError,
    RealTimePlatform,
    TerminationReason,
)
from bt_manip.sim.realtime_process import ProcessRealTimePlatform
from bt_manip.testing.fakes import FakePlatform

BACKENDS = ("thread", "process")


def torque(value: float) -> np.ndarray:
    return np.full(9, value)


@pytest.fixture(params=BACKENDS)
def make(request):
    def build(max_repetitions: int = 3, **config):
        realtime_config = RealTimeConfig(max_action_repetitions=max_repetitions, **config)
        if request.param == "thread":
            pacer = ManualPacer()
            return RealTimePlatform(FakePlatform(), realtime_config, pacer=pacer), pacer
        platform = ProcessRealTimePlatform(FakePlatform, realtime_config, manual_pacer=True)
        return platform, platform.pacer

    return build


def test_append_returns_at_once_and_observation_blocks_until_the_step(make):
    platform, pacer = make()
    with platform:
        assert platform.append_desired_action(platform.Action(torque=torque(0.0))) == 0
        assert platform.append_desired_action(platform.Action(torque=torque(0.1))) == 1
        got: list[object] = []
        reader = threading.Thread(target=lambda: got.append(platform.get_robot_observation(1)))
        reader.start()
        pacer.advance(1, platform)  # step 0 only: observation 1 does not exist yet
        reader.join(0.05)
        assert reader.is_alive() and not got
        pacer.advance(1, platform)
        reader.join()
        assert len(got) == 1
        assert platform.status().steps == 2 and platform.status().total_repetitions == 0


def test_a_late_action_is_repeated_counted_and_the_next_one_lands_after_it(make):
    platform, pacer = make(max_repetitions=5)
    with platform:
        platform.append_desired_action(platform.Action(torque=torque(0.1)))
        pacer.advance(3, platform)  # steps 1 and 2 had no action: action 0 repeated twice
        status = platform.status()
        assert (status.total_repetitions, status.action_repetitions) == (2, 2)
        np.testing.assert_allclose(platform.get_desired_action(2).torque, torque(0.1))
        assert platform.append_desired_action(platform.Action(torque=torque(0.2))) == 3
        pacer.advance(1, platform)
        assert platform.status().action_repetitions == 0  # a fresh action ends the run
        pacer.advance(1, platform)  # one more late step: a second run of 1
        record = platform.record()
        assert record.repeated.tolist() == [False, True, True, False, True]
        np.testing.assert_allclose(record.torque[:, 0], [0.1, 0.1, 0.1, 0.2, 0.2])
        assert platform.status().longest_repetition_run == 2
        assert repetition_runs(record.repeated) == [2, 1]
        np.testing.assert_allclose(platform.get_applied_action(4).torque, torque(0.2))


def test_past_the_repetition_limit_the_backend_stops_with_a_clear_error(make):
    platform, pacer = make(max_repetitions=2)
    with platform:
        platform.append_desired_action(platform.Action(torque=torque(0.0)))
        pacer.advance(10, platform)  # step 0 fresh, 1 and 2 repeated, step 3 over the limit
        status = platform.status()
        assert status.termination_reason is TerminationReason.NEXT_ACTION_TIMEOUT
        assert status.steps == 3 and status.total_repetitions == 2
        assert "more than 2 consecutive repetitions" in status.error
        with pytest.raises(RealTimeError, match="not provided in time") as caught:
            platform.append_desired_action(platform.Action(torque=torque(0.0)))
        assert caught.value.reason is TerminationReason.NEXT_ACTION_TIMEOUT
        with pytest.raises(RealTimeError):
            platform.get_robot_observation(5)  # never comes: raises instead of blocking
        assert len(platform.record().torque) == 3  # nothing applied after the stop


def test_first_action_timeout_and_old_indices(make):
    platform, pacer = make(first_action_timeout_s=1.0)
    with platform:
        pacer.time_s = 2.0  # the pacer's clock, moved by hand
        with pytest.raises(RealTimeError, match="first action") as caught:
            platform.get_robot_observation(0)
        assert caught.value.reason is TerminationReason.FIRST_ACTION_TIMEOUT
    platform, pacer = make(buffer_steps=4)
    with platform:
        for _ in range(10):
            platform.append_desired_action(platform.Action(torque=torque(0.0)))
            pacer.advance(1, platform)
        platform.get_robot_observation(9)
        with pytest.raises(ValueError, match="left the buffer"):
            platform.get_robot_observation(2)


def test_shutdown_and_bad_config(make):
    platform, pacer = make()
    platform.append_desired_action(platform.Action(torque=torque(0.0)))
    pacer.advance(2, platform)
    platform.close()
    assert platform.status().termination_reason is TerminationReason.SHUTDOWN_REQUESTED
    platform.close()  # idempotent
    with pytest.raises(ValueError, match="max_action_repetitions"):
        RealTimeConfig(max_action_repetitions=-1)
    with pytest.raises(ValueError, match="first_action_timeout_s"):
        RealTimeConfig(first_action_timeout_s=0)
