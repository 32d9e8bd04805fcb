"""Tests of the simulated platform and its camera model (headless, pybullet DIRECT)."""

from __future__ import annotations

import gc
import tracemalloc

import numpy as np
import pybullet
import pytest
from scipy.spatial.transform import Rotation
from trifinger_simulation import collision_objects
from trifinger_simulation.sim_finger import SimFinger
from trifinger_simulation.tasks import move_cuboid

from bt_manip.control.robot import DEFAULT_JOINT_POSITION, MAX_MOTOR_TORQUE_NM, SAFETY_KD
from bt_manip.sim.camera import CameraModel, DelayedPoseCamera
from bt_manip.sim.platform import CuboidPlatform, PlatformConfig

HOLD = np.array(DEFAULT_JOINT_POSITION)


def hold_action(platform: CuboidPlatform):
    """Keep the fingers at the default joint position with SimFinger's PD controller."""
    return platform.Action(position=HOLD)


@pytest.fixture(scope="module")
def platform():
    with CuboidPlatform(seed=0) as shared:
        yield shared


def test_steps_follow_the_frontend_time_index_semantics(platform):
    with pytest.raises(ValueError):
        platform.get_current_timeindex()
    action = platform.Action(torque=np.full(9, 0.05))
    first_t = platform.append_desired_action(action)
    assert first_t == 0
    for expected_t in range(1, 50):
        t = platform.append_desired_action(action)
        assert t == expected_t
    assert platform.get_current_timeindex() == 49
    assert platform.get_timestamp_ms(49) == pytest.approx(49.0)
    observation = platform.get_robot_observation(49)
    after = platform.get_robot_observation(50)
    assert observation.position.shape == observation.velocity.shape == (9,)
    assert observation.torque.shape == (9,)
    assert not np.allclose(observation.position, after.position)
    with pytest.raises(ValueError, match="current time index"):
        platform.get_camera_observation(10)


def test_applied_torque_is_clipped_and_damped_by_safety_kd(platform):
    rng = np.random.default_rng(4)
    for _ in range(20):
        torque = rng.uniform(-0.6, 0.6, 9)
        t = platform.append_desired_action(platform.Action(torque=torque))
        velocity = platform.get_robot_observation(t).velocity
        applied = platform.get_applied_action(t).torque
        clipped = np.clip(torque, -MAX_MOTOR_TORQUE_NM, MAX_MOTOR_TORQUE_NM)
        expected = np.clip(
            clipped - SAFETY_KD * velocity, -MAX_MOTOR_TORQUE_NM, MAX_MOTOR_TORQUE_NM
        )
        np.testing.assert_allclose(applied, expected, atol=1e-12)
    assert np.any(np.abs(velocity) > 0.1)  # the damping term was exercised


def test_camera_rate_and_delay_measured_from_observations():
    """Encode the capture index in the object position and read it back from the camera."""
    with CuboidPlatform(config=PlatformConfig(settle_time_s=0.0)) as platform:
        action = hold_action(platform)
        seen: list[tuple[int, float, float]] = []
        for step in range(450):
            platform.set_object_pose([1e-5 * step, 0.0, 0.05], [0, 0, 0, 1])
            t = platform.append_desired_action(action)
            frame = platform.get_camera_observation(t)
            seen.append((t, frame.timestamp, frame.object_pose.position[0] / 1e-5))
            true_pose = platform.get_true_object_pose()
        # the true pose is live: it left its set value during the step (gravity)
        assert true_pose.position[2] < 0.05
    capture_index = np.array([round(encoded) for _, _, encoded in seen])
    timestamps = np.array([stamp for _, stamp, _ in seen])
    np.testing.assert_allclose(timestamps, capture_index * 0.001, atol=1e-9)
    changes = [i for i in range(1, len(seen)) if capture_index[i] != capture_index[i - 1]]
    # frames captured at 100, 200, 300 become visible 90 steps later
    assert [seen[i][0] for i in changes] == [190, 290, 390]
    assert [capture_index[i] for i in changes] == [100, 200, 300]
    assert capture_index[0] == 0  # the t = 0 frame is visible at once


def test_camera_with_delay_longer_than_the_frame_period():
    camera = DelayedPoseCamera(CameraModel(rate_hz=20.0, delay_s=0.125), time_step_s=0.001)
    camera.reset([0.0, 0.0, 0.0], [0, 0, 0, 1])
    visible_capture = []
    for t in range(400):
        if camera.is_capture_step(t):
            camera.capture(t, [t * 1e-3, 0.0, 0.0], [0, 0, 0, 1])
        visible_capture.append(round(camera.observation_at(t).object_pose.position[0] * 1e3))
    # captures every 50 steps, each visible 125 steps later, three in flight at a time
    assert visible_capture[174] == 0
    assert visible_capture[175] == 50
    assert visible_capture[225] == 100
    assert visible_capture[399] == 250
    with pytest.raises(ValueError, match="rate_hz"):
        CameraModel(rate_hz=0.0)
    with pytest.raises(ValueError, match="delay_s"):
        DelayedPoseCamera(CameraModel(delay_s=0.0905), time_step_s=0.001)


def test_camera_noise_statistics():
    model = CameraModel(position_noise_m=0.002, orientation_noise_rad=np.deg2rad(3.0))
    camera = DelayedPoseCamera(model, time_step_s=0.001, seed=7)
    true_orientation = Rotation.from_euler("xyz", [0.3, -0.2, 1.0]).as_quat()
    true_position = np.array([0.05, -0.02, 0.03])
    camera.reset(true_position, true_orientation)
    position_errors, angle_errors = [], []
    n_frames = 3000
    for k in range(1, n_frames + 1):
        camera.capture(100 * k, true_position, true_orientation)
        frame = camera.observation_at(100 * k + 90).object_pose
        position_errors.append(frame.position - true_position)
        relative = (
            Rotation.from_quat(frame.orientation) * Rotation.from_quat(true_orientation).inv()
        )
        angle_errors.append(relative.magnitude())
    position_errors = np.array(position_errors)
    np.testing.assert_allclose(position_errors.std(axis=0), 0.002, rtol=0.06)
    assert np.all(np.abs(position_errors.mean(axis=0)) < 0.0002)
    # |angle| of a N(0, sigma) draw: RMS equals sigma
    rms_angle = np.sqrt(np.mean(np.square(angle_errors)))
    assert rms_angle == pytest.approx(np.deg2rad(3.0), rel=0.06)
    # the same seed gives the same noise
    replay = DelayedPoseCamera(model, time_step_s=0.001, seed=7)
    replay.reset(true_position, true_orientation)
    replay.capture(100, true_position, true_orientation)
    first = replay.observation_at(190).object_pose.position - true_position
    np.testing.assert_array_equal(first, position_errors[0])


def test_camera_quaternion_sign_flips_keep_the_rotation():
    camera = DelayedPoseCamera(CameraModel(quaternion_sign_flips=True), time_step_s=0.001, seed=1)
    camera.reset([0.0, 0.0, 0.01], [0, 0, 0, 1])
    signs = []
    for k in range(1, 201):
        camera.capture(100 * k, [0.0, 0.0, 0.01], [0, 0, 0, 1])
        quaternion = camera.observation_at(100 * k + 90).object_pose.orientation
        assert abs(quaternion[3]) == pytest.approx(1.0)
        signs.append(np.sign(quaternion[3]))
    assert 70 < signs.count(-1.0) < 130


def test_camera_pose_matches_true_pose_without_noise_and_not_with_noise():
    noisy = PlatformConfig(camera=CameraModel(position_noise_m=0.001))
    for config, expect_equal in ((PlatformConfig(), True), (noisy, False)):
        with CuboidPlatform(config=config, seed=3) as platform:
            action = hold_action(platform)
            for _ in range(200):
                t = platform.append_desired_action(action)
            seen = platform.get_camera_observation(t).object_pose
            true_pose = platform.get_true_object_pose()
            error = np.linalg.norm(seen.position - true_pose.position)
            assert (error < 1e-6) == expect_equal, error
            assert seen.timestamp == pytest.approx(0.1)


def test_friction_is_applied_where_simfinger_fails():
    # SimFinger asks for lateralFriction=0.1 but pybullet ignores that call: links keep 0.5
    sim = SimFinger("trifingerpro")
    stock = [
        pybullet.getDynamicsInfo(sim.finger_id, link, physicsClientId=sim._pybullet_client_id)[1]
        for link in sim.pybullet_link_indices
    ]
    sim._disconnect_from_pybullet()
    assert stock == [0.5] * 9
    with CuboidPlatform(config=PlatformConfig(fingertip_friction=0.8)) as platform:
        assert platform.get_finger_friction() == pytest.approx([0.8] * 12)


@pytest.mark.parametrize("object_friction", [1.0, 0.5])
def test_sliding_deceleration_shows_bullet_multiplies_friction(object_friction):
    """A cuboid pushed along the table (mu_table = 1) decelerates at object_friction * g."""
    config = PlatformConfig(object_friction=object_friction)
    with CuboidPlatform(config=config) as platform:
        action = hold_action(platform)
        platform.apply_object_impulse([0.016 * 0.2, 0.0, 0.0])
        speeds = []
        for _ in range(60):
            platform.append_desired_action(action)
            speeds.append(platform.get_true_object_velocity()[0][0])
    speeds = np.array(speeds)
    assert speeds[0] == pytest.approx(0.2, abs=0.015)
    sliding = np.flatnonzero(speeds > 0.02)
    deceleration = -np.polyfit(sliding * 0.001, speeds[sliding], 1)[0]
    assert deceleration == pytest.approx(object_friction * 9.81, rel=0.03)


def test_cuboid_settles_on_the_table_and_inputs_are_validated():
    dropped = move_cuboid.Pose([0.05, 0.02, 0.025], [0, 0, 0.3826834, 0.9238795])
    with CuboidPlatform(initial_object_pose=dropped) as platform:
        pose = platform.get_true_object_pose()
        assert pose.position[2] == pytest.approx(0.01, abs=2e-4)
        np.testing.assert_allclose(pose.position[:2], [0.05, 0.02], atol=1e-3)
        tips = platform.get_tip_positions()
        assert tips.shape == (3, 3) and np.all(tips[:, 2] > 0.05)
    with pytest.raises(ValueError, match="initial_object_pose.orientation"):
        CuboidPlatform(initial_object_pose=move_cuboid.Pose([0, 0, 0.01], [0, 0, 0, 0]))
    with pytest.raises(ValueError, match="initial_robot_position"):
        CuboidPlatform(initial_robot_position=np.zeros(8))
    with pytest.raises(ValueError, match="object_mass_kg"):
        PlatformConfig(object_mass_kg=0.0)


def test_the_client_id_reuse_hazard_is_real():
    """Why close() matters: a stray Cuboid deletes a body of the *next* simulation."""
    first = pybullet.connect(pybullet.DIRECT)
    stray = collision_objects.Cuboid(
        [0, 0, 0.01], [0, 0, 0, 1], [0.01] * 3, 0.01, pybullet_client_id=first
    )
    pybullet.disconnect(first)
    second = pybullet.connect(pybullet.DIRECT)
    assert second == first
    bodies = [pybullet.createMultiBody(baseMass=1.0, physicsClientId=second) for _ in range(8)]
    assert stray._object_id in bodies
    del stray
    gc.collect()
    assert pybullet.getNumBodies(physicsClientId=second) == 7  # one of them is gone
    pybullet.disconnect(second)


def test_platforms_in_sequence_do_not_disturb_each_other():
    first = CuboidPlatform()
    stray_cuboid = first._cuboid  # someone still holds a reference
    stray_sim = first._sim
    first.close()
    second = CuboidPlatform(initial_object_pose=move_cuboid.Pose([0.05, 0, 0.01], [0, 0, 0, 1]))
    assert second.pybullet_client_id == first.pybullet_client_id  # id reused
    bodies = pybullet.getNumBodies(physicsClientId=second.pybullet_client_id)
    del first, stray_cuboid, stray_sim
    gc.collect()
    assert pybullet.isConnected(second.pybullet_client_id)
    assert pybullet.getNumBodies(physicsClientId=second.pybullet_client_id) == bodies
    for _ in range(20):
        t = second.append_desired_action(hold_action(second))
    assert second.get_camera_observation(t).object_pose.position[0] == pytest.approx(0.05, 1e-3)
    second.close()
    second.close()  # idempotent
    with pytest.raises(RuntimeError, match="closed"):
        second.append_desired_action(second.Action())


def test_two_platforms_at_once():
    left = CuboidPlatform(initial_object_pose=move_cuboid.Pose([-0.05, 0, 0.01], [0, 0, 0, 1]))
    right = CuboidPlatform(initial_object_pose=move_cuboid.Pose([0.05, 0, 0.01], [0, 0, 0, 1]))
    assert left.pybullet_client_id != right.pybullet_client_id
    right.apply_object_impulse([0.0, 0.016 * 0.2, 0.0])
    for _ in range(100):
        left.append_desired_action(hold_action(left))
        right.append_desired_action(hold_action(right))
    assert left.get_true_object_pose().position[0] == pytest.approx(-0.05, abs=1e-4)
    assert left.get_true_object_pose().position[1] == pytest.approx(0.0, abs=1e-4)
    assert right.get_true_object_pose().position[1] > 1e-3  # only the pushed one moved
    del left  # garbage collected while the other runs
    gc.collect()
    for _ in range(10):
        t = right.append_desired_action(hold_action(right))
    assert right.get_current_timeindex() == t == 109
    right.close()


def test_no_memory_grows_per_step(platform):
    action = hold_action(platform)
    for _ in range(200):
        platform.append_desired_action(action)
    tracemalloc.start()
    before = tracemalloc.take_snapshot()
    for _ in range(3000):
        t = platform.append_desired_action(action)
        platform.get_robot_observation(t)
        platform.get_camera_observation(t)
    after = tracemalloc.take_snapshot()
    tracemalloc.stop()
    growth = sum(stat.size_diff for stat in after.compare_to(before, "filename"))
    assert growth < 50_000, growth  # a per-step log would add > 1 MB here
