"""The robot constants' one home (bt_manip.control.robot) agrees with trifinger_simulation and
with the URDF, wherever those have the value."""

from __future__ import annotations

import inspect

import numpy as np
import pinocchio as pin
from trifinger_simulation import trifingerpro_limits
from trifinger_simulation.sim_finger import SimFinger

from bt_manip.control import robot
from bt_manip.control.kinematics import TriFingerKinematics, trifingerpro_urdf_path
from bt_manip.sim.platform import CuboidPlatform


def test_counts_torque_and_velocity_limits_match_trifingerpro_limits():
    assert trifingerpro_limits.n_fingers == robot.N_FINGERS
    assert trifingerpro_limits.n_joints == robot.N_JOINTS
    assert trifingerpro_limits.max_torque_Nm == robot.TORQUE_LIMIT_NM
    assert trifingerpro_limits.max_velocity_radps == robot.MAX_JOINT_VELOCITY_RADPS


def test_joint_limits_and_default_match_trifingerpro_limits_to_float32():
    # trifingerpro_limits stores float32; the home keeps the URDF's float64 decimals.
    official = trifingerpro_limits.robot_position
    for home, theirs in (
        (robot.JOINT_LOWER_LIMITS, official.low),
        (robot.JOINT_UPPER_LIMITS, official.high),
        (robot.DEFAULT_JOINT_POSITION, official.default),
    ):
        assert home.shape == (robot.N_JOINTS,) and not home.flags.writeable
        np.testing.assert_array_equal(home.astype(np.float32), theirs)


def test_joint_limits_and_tip_frames_match_the_urdf():
    model = pin.buildModelFromUrdf(str(trifingerpro_urdf_path()))
    np.testing.assert_array_equal(model.lowerPositionLimit, robot.JOINT_LOWER_LIMITS)
    np.testing.assert_array_equal(model.upperPositionLimit, robot.JOINT_UPPER_LIMITS)
    assert all(model.existFrame(name) for name in robot.TIP_LINK_NAMES)
    kinematics = TriFingerKinematics()
    assert kinematics.JOINT_LOWER is robot.JOINT_LOWER_LIMITS
    assert kinematics.DEFAULT_Q is robot.DEFAULT_JOINT_POSITION


def test_simfinger_constants_match():
    assert inspect.signature(SimFinger).parameters["time_step"].default == robot.TIME_STEP_S
    with CuboidPlatform() as platform:
        sim = platform._sim
        np.testing.assert_array_equal(sim.safety_kd, robot.SAFETY_KD)
        assert sim.max_motor_torque == robot.MAX_MOTOR_TORQUE_NM
        assert tuple(sim.tip_link_names) == robot.TIP_LINK_NAMES
        assert platform.time_step_s == robot.TIME_STEP_S
        # The stock finger links keep pybullet's default friction (SimFinger's is ignored).
        assert set(platform.get_finger_friction()) == {robot.FINGER_LATERAL_FRICTION}
