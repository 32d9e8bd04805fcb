"""Tests of the object-pose estimator on synthetic frame sequences and on the platform."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from bt_manip.control.estimation import EstimatorConfig, ObjectPoseEstimator, as_pose
from bt_manip.control.robot import DEFAULT_JOINT_POSITION
from bt_manip.sim.camera import CameraModel
from bt_manip.sim.platform import CuboidPlatform, PlatformConfig

FRAME_S = 0.1
TRUE_POSITION = np.array([0.05, -0.03, 0.01])
TRUE_ROTATION = Rotation.from_euler("xyz", [0.2, -0.1, 0.7])


def angle_between(orientation, rotation: Rotation) -> float:
    return float((Rotation.from_quat(orientation) * rotation.inv()).magnitude())


def noisy_frame(rng, position, rotation, timestamp, sigma_m=0.002, sigma_rad=0.05236):
    """A frame as the camera model draws it (default 2 mm, 3 deg), with a random quaternion sign."""
    axis = rng.normal(size=3)
    axis /= np.linalg.norm(axis)
    noise = Rotation.from_rotvec(axis * rng.normal(0.0, sigma_rad))
    quaternion = (noise * rotation).as_quat() * rng.choice([-1.0, 1.0])
    return as_pose(position + rng.normal(0.0, sigma_m, 3), quaternion, timestamp)


def feed_constant(estimator, frames, position=(0.0, 0.0, 0.0), quaternion=(0, 0, 0, 1), start=0):
    for k in range(start, start + frames):
        estimator.update(as_pose(position, quaternion, k * FRAME_S), k * FRAME_S)


def test_noise_is_reduced_and_sign_flips_do_not_matter():
    rng = np.random.default_rng(1)
    estimator = ObjectPoseEstimator()
    raw_position, raw_angle, est_position, est_angle = [], [], [], []
    previous = None
    for k in range(1500):
        frame = noisy_frame(rng, TRUE_POSITION, TRUE_ROTATION, k * FRAME_S)
        estimator.update(frame, k * FRAME_S + 0.09)
        if k < 30:  # let the filter converge
            continue
        raw_position.append(frame.position - TRUE_POSITION)
        raw_angle.append(angle_between(frame.orientation, TRUE_ROTATION))
        est_position.append(estimator.position - TRUE_POSITION)
        est_angle.append(angle_between(estimator.orientation, TRUE_ROTATION))
        if previous is not None:
            assert np.dot(previous, estimator.orientation) > 0.99  # sign kept continuous
        previous = estimator.orientation
    position_ratio = np.std(est_position, axis=0) / np.std(raw_position, axis=0)
    angle_ratio = np.sqrt(np.mean(np.square(est_angle)) / np.mean(np.square(raw_angle)))
    # theory for alpha 0.4 / beta 0.05: 0.53; for 0.3 / 0.03: 0.46
    assert np.all(position_ratio < 0.6), position_ratio
    assert angle_ratio < 0.52, angle_ratio
    assert estimator.rejected_frames == 0
    assert np.linalg.norm(estimator.velocity) < 0.01
    assert estimator.age_s == pytest.approx(0.09)


def test_outliers_are_rejected():
    rng = np.random.default_rng(2)
    estimator = ObjectPoseEstimator()
    outlier_frames = {40, 55, 56, 90}
    errors = []
    for k in range(120):
        frame = noisy_frame(rng, TRUE_POSITION, TRUE_ROTATION, k * FRAME_S, 0.001, 0.02)
        if k in outlier_frames:
            if k % 2:
                frame = as_pose(TRUE_POSITION + [0.0, 0.06, 0.0], frame.orientation, k * FRAME_S)
            else:
                flipped = Rotation.from_euler("z", 1.2) * TRUE_ROTATION
                frame = as_pose(frame.position, flipped.as_quat(), k * FRAME_S)
        fused = estimator.update(frame, k * FRAME_S)
        assert fused == (k not in outlier_frames)
        for step in range(1, 5):  # the same frame read again at later control steps
            assert not estimator.update(frame, k * FRAME_S + step * 0.001)
        if k >= 30:
            errors.append(np.linalg.norm(estimator.position - TRUE_POSITION))
            assert angle_between(estimator.orientation, TRUE_ROTATION) < np.radians(2.0)
    assert estimator.rejected_frames == len(outlier_frames)
    assert estimator.reinitialisations == 0
    assert max(errors) < 0.002


def test_step_response_latency_in_frames():
    """A 1 cm step (inside the gate) is filtered; a 5 cm step (a real jump) is re-acquired."""
    estimator = ObjectPoseEstimator()
    feed_constant(estimator, 10)
    response = []
    for k in range(10, 30):
        estimator.update(as_pose([0.01, 0.0, 0.0], [0, 0, 0, 1], k * FRAME_S), k * FRAME_S)
        response.append(estimator.position[0] / 0.01)
    response = np.array(response)
    frames_to_50 = int(np.argmax(response >= 0.5)) + 1
    frames_to_90 = int(np.argmax(response >= 0.9)) + 1
    assert (frames_to_50, frames_to_90) == (2, 4), response.round(3)
    assert response.max() < 1.12  # overshoot from the velocity term
    assert abs(response[-1] - 1.0) < 0.03

    jump = ObjectPoseEstimator()
    feed_constant(jump, 10)
    fused = []
    for k in range(10, 14):
        fused.append(jump.update(as_pose([0.05, 0.0, 0.0], [0, 0, 0, 1], k * FRAME_S), k * FRAME_S))
    assert fused == [False, False, True, True]  # re-initialised on the third consistent frame
    assert jump.position[0] == pytest.approx(0.05)
    assert jump.reinitialisations == 1


def test_constant_motion_is_tracked_without_lag_and_predicted():
    estimator = ObjectPoseEstimator()
    speed, rate = 0.1, 0.5  # m/s along x, rad/s about z
    for k in range(80):
        t = k * FRAME_S
        quaternion = Rotation.from_euler("z", rate * t).as_quat()
        estimator.update(as_pose([speed * t, 0.0, 0.05], quaternion, t), t + 0.09)
    t_last = 79 * FRAME_S
    assert estimator.position[0] == pytest.approx(speed * t_last, abs=1e-5)
    np.testing.assert_allclose(estimator.velocity, [speed, 0.0, 0.0], atol=1e-4)
    np.testing.assert_allclose(estimator.angular_velocity, [0.0, 0.0, rate], atol=1e-4)
    now = t_last + 0.09
    predicted = estimator.predict(now)
    assert predicted.position[0] == pytest.approx(speed * now, abs=1e-5)
    assert angle_between(predicted.orientation, Rotation.from_euler("z", rate * now)) < 1e-4
    assert estimator.predict(now + 10.0).position[0] == pytest.approx(
        speed * (t_last + estimator.config.max_extrapolation_s), abs=1e-5
    )


def test_only_new_frames_are_fused_and_age_grows():
    estimator = ObjectPoseEstimator()
    with pytest.raises(RuntimeError, match="no estimate"):
        estimator.pose  # noqa: B018
    frame = as_pose([0.0, 0.0, 0.01], [0, 0, 0, 1], 0.2)
    assert estimator.update(frame, 0.29)
    for step in range(1, 100):  # the same frame, read at 1 kHz
        assert not estimator.update(frame, 0.29 + step * 0.001)
    assert estimator.fused_frames == 1
    assert estimator.age_s == pytest.approx(0.29 + 0.099 - 0.2)
    assert not estimator.update(as_pose([0.0, 0.0, 0.01], [0, 0, 0, 1], 0.1), 0.4)  # older
    with pytest.raises(ValueError, match="after t_now_s"):
        estimator.update(as_pose([0.0, 0.0, 0.01], [0, 0, 0, 1], 0.5), 0.4)
    assert estimator.update(as_pose([0.0, 0.1, 0.01], [0, 0, 0, 1], 1.5), 1.6)  # after a gap
    assert estimator.reinitialisations == 1
    with pytest.raises(ValueError, match="position_alpha"):
        EstimatorConfig(position_alpha=0.0)


def test_cuboid_symmetry_option_removes_half_turn_flips():
    half_turn_x = (TRUE_ROTATION * Rotation.from_euler("x", np.pi)).as_quat()
    for use_symmetry in (True, False):
        estimator = ObjectPoseEstimator(EstimatorConfig(use_cuboid_symmetry=use_symmetry))
        feed_constant(estimator, 5, TRUE_POSITION, TRUE_ROTATION.as_quat())
        fused = estimator.update(as_pose(TRUE_POSITION, half_turn_x, 0.5), 0.5)
        assert angle_between(estimator.orientation, TRUE_ROTATION) < 1e-9
        assert fused == use_symmetry  # without the option the flip is gated out


def test_estimator_on_the_noisy_platform():
    camera = CameraModel(
        position_noise_m=0.002, orientation_noise_rad=np.radians(3.0), quaternion_sign_flips=True
    )
    estimator = ObjectPoseEstimator()
    raw_errors, est_errors, raw_angles, est_angles = [], [], [], []
    with CuboidPlatform(config=PlatformConfig(camera=camera), seed=5) as platform:
        action = platform.Action(position=DEFAULT_JOINT_POSITION)
        true_pose = platform.get_true_object_pose()
        true_rotation = Rotation.from_quat(true_pose.orientation)
        last_stamp = None
        for _ in range(8000):
            t = platform.append_desired_action(action)
            observation = platform.get_camera_observation(t)
            estimator.update(observation, platform.get_timestamp_ms(t) / 1000.0)
            if observation.timestamp != last_stamp and observation.timestamp >= 2.0:
                raw = observation.object_pose
                raw_errors.append(raw.position - true_pose.position)
                est_errors.append(estimator.position - true_pose.position)
                raw_angles.append(angle_between(raw.orientation, true_rotation))
                est_angles.append(angle_between(estimator.orientation, true_rotation))
            last_stamp = observation.timestamp
        final_true = platform.get_true_object_pose()
    # at rest: Bullet lets it creep by < 0.1 mm, negligible against the 2 mm noise
    np.testing.assert_allclose(final_true.position, true_pose.position, atol=1e-4)
    assert len(raw_errors) == 60  # frames captured at 2.0, 2.1, ..., 7.9 s
    raw_rms = np.sqrt(np.mean(np.square(raw_errors)))
    est_rms = np.sqrt(np.mean(np.square(est_errors)))
    assert 0.0015 < raw_rms < 0.0025  # the configured 2 mm per axis
    assert est_rms < 0.65 * raw_rms, (est_rms, raw_rms)
    assert np.sqrt(np.mean(np.square(est_angles))) < 0.6 * np.sqrt(np.mean(np.square(raw_angles)))
    assert estimator.rejected_frames == 0
    assert 0.09 <= estimator.age_s < 0.19


def test_motion_prior_keeps_a_fast_carry_tracked():
    """A carry that starts at 0.3 m/s (30 mm per frame, beyond the 20 mm gate) while turning:
    without the commanded motion the frames are gated out and the estimate freezes; with it
    every frame is fused and the estimate follows."""
    rng = np.random.default_rng(4)
    speed = np.array([0.3, -0.1, 0.05])  # m/s
    yaw_rate = 1.0  # rad/s

    def pose_at(t: float):
        moving = max(t - 0.5, 0.0)  # at rest for 0.5 s, then the carry starts at full speed
        position = TRUE_POSITION + speed * moving
        rotation = Rotation.from_rotvec([0.0, 0.0, yaw_rate * moving]) * TRUE_ROTATION
        return position, rotation

    def motion(t: float):
        position, rotation = pose_at(t)
        return position, rotation.as_quat()

    results = {}
    for name, prior in (("without", None), ("with", motion)):
        estimator = ObjectPoseEstimator()
        errors = []
        for k in range(16):  # 1.5 s: 0.5 s still, 1 s moving (0.3 m)
            t = k * FRAME_S
            position, rotation = pose_at(t)
            frame = noisy_frame(rng, position, rotation, t, sigma_rad=np.radians(2.0))
            estimator.update(frame, t, motion=prior)
            errors.append(np.linalg.norm(estimator.position - position))
        results[name] = (estimator.rejected_frames, max(errors[6:]) * 1e3)
    rejected_without, error_without = results["without"]
    rejected_with, error_with = results["with"]
    assert rejected_without >= 2 and error_without > 50.0  # frozen behind the cuboid
    assert rejected_with == 0 and error_with < 5.0
