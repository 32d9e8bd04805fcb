"""Tests of the Ruckig motion module (bt_manip.control.motion) and the quaternion helpers."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from bt_manip.control.command import FingertipCommand
from bt_manip.control.motion import (
    FingertipTrajectory,
    MotionLimits,
    ObjectTrajectory,
)
from bt_manip.control.rotations import geodesic, quaternion_multiply

DT = 1e-3  # 1 kHz sampling
TOL = 1e-9

START = np.array([[0.0, 0.08, 0.1], [0.07, -0.04, 0.1], [-0.07, -0.04, 0.1]])
CONTACT = np.array([[0.0, 0.021, 0.012], [0.02, -0.011, 0.012], [-0.02, -0.011, 0.012]])


def approach_waypoints() -> list[np.ndarray]:
    """Lift, over, stand-off and contact waypoints for three tips (different distances per
    finger, so that unsynchronised fingers would arrive at different times)."""
    lift = START + [[0.0, 0.0, 0.03], [0.0, 0.0, 0.02], [0.0, 0.0, 0.045]]
    standoff = CONTACT * [1.0, 1.0, 0.0] * 2.0 + [0.0, 0.0, 0.012]
    over = standoff + [[0.0, 0.0, 0.06], [0.0, 0.0, 0.05], [0.0, 0.0, 0.075]]
    return [lift, over, standoff, CONTACT]


def sample(trajectory: FingertipTrajectory, t0: float, t1: float):
    times = np.arange(t0, t1 + DT / 2, DT)
    states = [trajectory.state(t) for t in times]
    return times, *(np.array(column) for column in zip(*states, strict=True))


@pytest.mark.parametrize("synchronization", ["phase", "time"])
def test_fingertip_limits_waypoints_and_synchronisation(synchronization):
    limits = MotionLimits(max_velocity=0.3, max_acceleration=3.0, max_jerk=50.0)
    waypoints = approach_waypoints()
    t0 = 1.234
    trajectory = FingertipTrajectory(
        START, waypoints, t0=t0, limits=limits, synchronization=synchronization
    )
    assert isinstance(trajectory, FingertipCommand)
    assert trajectory.plan_time_us > 0
    assert trajectory.end_time == pytest.approx(t0 + trajectory.duration)
    times, position, velocity, acceleration = sample(trajectory, t0, trajectory.end_time)
    # Limits hold on every sample and on the finite-difference jerk.
    assert np.abs(velocity).max() <= limits.max_velocity + TOL
    assert np.abs(acceleration).max() <= limits.max_acceleration + TOL
    jerk = np.diff(acceleration, axis=0) / DT
    assert np.abs(jerk).max() <= limits.max_jerk * (1 + 1e-6)
    # Velocity is consistent with the positions (central differences).
    finite = (position[2:] - position[:-2]) / (2 * DT)
    assert np.abs(finite - velocity[1:-1]).max() < 1e-4
    # Every waypoint is reached, at rest, at its segment end time; all fingers together.
    previous = START
    for end, waypoint in zip(trajectory.segment_end_times, waypoints, strict=True):
        reached, v, a = trajectory.state(end)
        np.testing.assert_allclose(reached, waypoint, atol=TOL)
        np.testing.assert_allclose(v, 0.0, atol=TOL)
        np.testing.assert_allclose(a, 0.0, atol=TOL)
        before, v_before, _ = trajectory.state(end - 0.01)
        moving = np.linalg.norm(waypoint - previous, axis=1) > 1e-6
        remaining = np.linalg.norm(before - waypoint, axis=1)
        assert np.all(remaining[moving] > 1e-7), "a finger arrived early: not synchronised"
        assert np.all(np.linalg.norm(v_before[moving], axis=1) > 1e-5)
        previous = waypoint
    # Clamping: before t0 the start, after the end the last waypoint at rest.
    np.testing.assert_allclose(trajectory.setpoint(t0 - 1.0).position, START, atol=TOL)
    late = trajectory.setpoint(trajectory.end_time + 1.0)
    np.testing.assert_allclose(late.position, CONTACT, atol=TOL)
    assert not np.any(late.velocity) and not np.any(late.force)
    assert trajectory.finished(trajectory.end_time) and not trajectory.finished(t0 + 0.1)


def test_phase_synchronised_segments_are_straight_lines():
    waypoints = approach_waypoints()
    trajectory = FingertipTrajectory(START, waypoints, t0=0.0)
    starts = (0.0, *trajectory.segment_end_times[:-1])
    previous = START
    for start, end, waypoint in zip(starts, trajectory.segment_end_times, waypoints, strict=True):
        for t in np.linspace(start, end, 40):
            position = trajectory.state(t)[0]
            for finger in range(3):
                direction = waypoint[finger] - previous[finger]
                offset = position[finger] - previous[finger]
                deviation = np.linalg.norm(np.cross(offset, direction)) / max(
                    np.linalg.norm(direction), 1e-12
                )
                assert deviation < 1e-9
        previous = waypoint


def test_replan_mid_motion_is_continuous():
    limits = MotionLimits()
    trajectory = FingertipTrajectory(START, approach_waypoints(), t0=0.5, limits=limits)
    t_switch = 0.5 + 0.5 * (trajectory.segment_end_times[0] - 0.5)  # mid first segment
    old = trajectory.state(t_switch)
    assert np.linalg.norm(old[1]) > 0.05, "switch while moving fast"
    new_goal = START + [[0.02, -0.03, 0.01], [-0.04, 0.0, 0.05], [0.0, 0.03, -0.02]]
    replanned = trajectory.replan(t_switch, [new_goal])
    assert replanned.t0 == t_switch
    new = replanned.state(t_switch)
    for old_part, new_part in zip(old, new, strict=True):
        np.testing.assert_allclose(new_part, old_part, atol=1e-12)
    # One step later the change is bounded by the limits (no jump).
    before = trajectory.state(t_switch - DT)
    after = replanned.state(t_switch + DT)
    assert np.abs(after[0] - before[0]).max() <= 2 * DT * limits.max_velocity + TOL
    assert np.abs(after[1] - before[1]).max() <= 2 * DT * limits.max_acceleration + TOL
    assert np.abs(after[2] - before[2]).max() <= 2 * DT * limits.max_jerk + TOL
    # The new motion respects the limits and ends at the new goal.
    _, _, velocity, acceleration = sample(replanned, t_switch, replanned.end_time)
    assert np.abs(velocity).max() <= limits.max_velocity + TOL
    assert np.abs(acceleration).max() <= limits.max_acceleration + TOL
    np.testing.assert_allclose(replanned.state(replanned.end_time)[0], new_goal, atol=TOL)


def test_setpoint_forces_constant_and_callback():
    waypoints = [START + 0.01]
    assert not np.any(FingertipTrajectory(START, waypoints).setpoint(0.1).force)
    constant = np.arange(9.0).reshape(3, 3) / 10
    np.testing.assert_allclose(
        FingertipTrajectory(START, waypoints, force=constant).setpoint(0.05).force, constant
    )
    ramp = FingertipTrajectory(START, waypoints, force=lambda t: np.full((3, 3), t))
    np.testing.assert_allclose(ramp.setpoint(0.25).force, 0.25)


def test_object_trajectory_geodesic_limits_and_goal():
    rng = np.random.default_rng(5)
    linear = MotionLimits(0.1, 0.5, 5.0)
    angular = MotionLimits(0.6, 3.0, 30.0)
    for _ in range(3):
        start_q = Rotation.random(random_state=rng).as_quat()
        goal_q = Rotation.random(random_state=rng).as_quat()
        start_p = rng.uniform(-0.1, 0.1, 3) + [0, 0, 0.1]
        goal_p = rng.uniform(-0.1, 0.1, 3) + [0, 0, 0.1]
        trajectory = ObjectTrajectory(
            start_p, start_q, goal_p, goal_q, t0=2.0, linear_limits=linear, angular_limits=angular
        )
        end = trajectory.end_time
        final = trajectory.sample(end)
        np.testing.assert_allclose(final.position, goal_p, atol=TOL)
        np.testing.assert_allclose(final.orientation, goal_q / np.linalg.norm(goal_q), atol=1e-12)
        np.testing.assert_allclose(final.angular_velocity, 0.0, atol=TOL)
        # Just before the end the quaternion is already next to the goal (no sign jump).
        assert np.linalg.norm(trajectory.sample(end - 1e-6).orientation - final.orientation) < 1e-6
        expected_angle = (
            Rotation.from_quat(goal_q) * Rotation.from_quat(start_q).inv()
        ).magnitude()
        assert trajectory.angle == pytest.approx(expected_angle, abs=1e-9)

        times = np.arange(2.0, end, DT)
        states = [trajectory.sample(t) for t in times]
        start_rotation = Rotation.from_quat(start_q)
        previous_angle = 0.0
        for state in states:
            assert np.abs(state.linear_velocity).max() <= linear.max_velocity + TOL
            assert np.abs(state.linear_acceleration).max() <= linear.max_acceleration + TOL
            assert np.linalg.norm(state.angular_velocity) <= angular.max_velocity + TOL
            assert np.linalg.norm(state.angular_acceleration) <= angular.max_acceleration + TOL
            # On the geodesic: the rotation from the start is about the constant axis.
            rotvec = (Rotation.from_quat(state.orientation) * start_rotation.inv()).as_rotvec()
            assert np.linalg.norm(np.cross(rotvec, trajectory.axis)) < 1e-9
            angle = float(rotvec @ trajectory.axis)
            assert -1e-9 <= angle <= trajectory.angle + 1e-9
            assert angle >= previous_angle - 1e-9  # monotone from rest to rest
            previous_angle = angle
        # Angular velocity matches central finite differences of the orientation.
        for t in times[10:-10:50]:
            ahead = Rotation.from_quat(trajectory.sample(t + DT).orientation)
            behind = Rotation.from_quat(trajectory.sample(t - DT).orientation)
            finite = (ahead * behind.inv()).as_rotvec() / (2 * DT)
            np.testing.assert_allclose(finite, trajectory.sample(t).angular_velocity, atol=1e-5)
        assert trajectory.finished(end) and not trajectory.finished(end - 0.01)


def test_object_trajectory_special_rotations():
    q = Rotation.from_euler("z", 30, degrees=True).as_quat()
    # Same orientation (even given as -q): pure translation, orientation constant.
    still = ObjectTrajectory([0, 0, 0.05], q, [0.05, 0, 0.05], -q)
    assert still.angle == pytest.approx(0.0, abs=1e-9)
    mid = still.sample(still.t0 + still.duration / 2)
    assert Rotation.from_quat(mid.orientation).approx_equal(Rotation.from_quat(q), atol=1e-9)
    np.testing.assert_allclose(still.sample(still.end_time).orientation, -q, atol=1e-12)
    # A half turn about the long axis.
    half = Rotation.from_euler("y", 180, degrees=True).as_quat()
    flip = ObjectTrajectory([0, 0, 0.05], [0, 0, 0, 1], [0, 0, 0.05], half)
    assert flip.angle == pytest.approx(np.pi)
    np.testing.assert_allclose(abs(flip.axis @ [0, 1, 0]), 1.0, atol=1e-9)
    np.testing.assert_allclose(flip.sample(flip.end_time).orientation, half, atol=1e-12)
    # Starting with a linear velocity is continuous.
    moving = ObjectTrajectory(
        [0, 0, 0.05], [0, 0, 0, 1], [0.05, 0, 0.05], half, start_linear_velocity=[0.05, 0, 0]
    )
    np.testing.assert_allclose(moving.sample(0.0).linear_velocity, [0.05, 0, 0], atol=1e-12)


def test_geodesic_matches_scipy():
    rng = np.random.default_rng(9)
    for _ in range(50):
        a, b = Rotation.random(2, random_state=rng)
        axis, angle = geodesic(a.as_quat(), b.as_quat())
        relative = b * a.inv()
        assert angle == pytest.approx(relative.magnitude(), abs=1e-9)
        np.testing.assert_allclose(axis * angle, relative.as_rotvec(), atol=1e-9)
        product = quaternion_multiply(b.as_quat(), a.as_quat())
        assert Rotation.from_quat(product).approx_equal(b * a, atol=1e-12)


def test_bad_input_raises_clear_errors():
    with pytest.raises(ValueError, match="max_velocity"):
        MotionLimits(max_velocity=0.0)
    with pytest.raises(ValueError, match="max_jerk"):
        MotionLimits(max_jerk=float("inf"))
    with pytest.raises(TypeError, match="max_acceleration"):
        MotionLimits(max_acceleration="fast")
    with pytest.raises(ValueError, match="waypoints"):
        FingertipTrajectory(START, [])
    with pytest.raises(ValueError, match=r"waypoints\[1\]"):
        FingertipTrajectory(START, [START, np.zeros((2, 3))])
    with pytest.raises(ValueError, match="start_position"):
        FingertipTrajectory(np.zeros(3), [START])
    with pytest.raises(ValueError, match="synchronization"):
        FingertipTrajectory(START, [START], synchronization="sometimes")
    with pytest.raises(ValueError, match="goal_orientation"):
        ObjectTrajectory(np.zeros(3), [0, 0, 0, 1], np.zeros(3), [0, 0, 0, 0])
