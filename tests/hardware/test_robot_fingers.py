"""The robot_fingers adapter against a fake frontend with the documented blocking semantics."""

from __future__ import annotations

import threading

import numpy as np
import pytest

from bt_manip.control.loop import ControlLoop
from bt_manip.control.mailbox import CommandMailbox
from bt_manip.hardware.robot_fingers import MISSING, RobotFingersPlatform
from bt_manip.testing.fake_frontend import FakeFrontend
from bt_manip.testing.fakes import FakeController, FakeKinematics


def test_missing_robot_fingers_is_one_line_naming_its_source():
    try:
        import robot_fingers  # noqa: F401
    except ImportError:
        with pytest.raises(ImportError) as caught:
            RobotFingersPlatform()
        assert str(caught.value) == MISSING and "\n" not in MISSING and "colcon" in MISSING
    else:  # pragma: no cover - on the robot
        pytest.skip("robot_fingers is installed")


def test_camera_stamps_are_mapped_onto_the_platform_clock_and_bad_torques_refused():
    frontend = FakeFrontend(delay_s=0.09)
    platform = RobotFingersPlatform(frontend, action_type=frontend.Action)
    platform.append_desired_action(platform.Action(torque=np.zeros(9)))
    for _ in range(300):
        frontend.tick()
    frame = platform.get_camera_observation(250)
    assert frame.object_pose.timestamp == pytest.approx(0.25 - 0.09)
    assert platform.Action(torque=np.full(9, 5.0)).torque.max() == pytest.approx(0.397)
    with pytest.raises(ValueError, match="finite"):
        platform.Action(torque=[np.nan] * 9)


def test_a_late_action_is_repeated_and_the_next_append_lands_after_it():
    frontend = FakeFrontend()
    platform = RobotFingersPlatform(frontend, action_type=frontend.Action)
    assert platform.append_desired_action(platform.Action(torque=np.full(9, 0.1))) == 0
    frontend.tick()  # step 0 applies action 0
    frontend.tick()  # step 1: no action 1 yet, action 0 repeated
    assert frontend.repetitions == 1
    assert platform.append_desired_action(platform.Action(torque=np.zeros(9))) == 2
    assert platform.get_robot_observation(1) is not None  # happened: returns at once


@pytest.mark.parametrize("lead", [1, 2, 3])
def test_the_control_loop_runs_on_the_fake_robot_in_lockstep(lead):
    """With ``lead - 1`` actions queued ahead too: the frontend applies them in order."""
    frontend = FakeFrontend()
    platform = RobotFingersPlatform(frontend, action_type=frontend.Action)
    loop = ControlLoop(
        platform,
        FakeController(),
        CommandMailbox(),
        kinematics=FakeKinematics(),
        action_lead_steps=lead,
    )
    thread = threading.Thread(target=loop.run, args=(50,))
    thread.start()
    for t in range(50):
        with frontend._condition:  # noqa: SLF001 - the step waits for the loop's action t
            assert frontend._condition.wait_for(lambda: len(frontend.actions) > t, 30)  # noqa: B023
        frontend.tick()
    thread.join(30)
    assert not thread.is_alive() and not loop.faults
    assert frontend.repetitions == 0 and loop.stats.late_steps == 0 and loop.stats.steps == 50
