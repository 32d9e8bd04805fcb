"""Impedance control in the real simulator: fingertips follow Ruckig trajectories in free space."""

from __future__ import annotations

import numpy as np
import pytest

from bt_manip.control.command import FingertipSetpoint
from bt_manip.control.impedance import ImpedanceController, ImpedanceGains
from bt_manip.control.kinematics import TriFingerKinematics
from bt_manip.control.motion import FingertipTrajectory, MotionLimits
from bt_manip.sim.platform import CuboidPlatform

# Fast for a fingertip: 0.5 m/s, 5 m/s^2, 50 m/s^3 (an 8 cm move takes 0.37 s).
LIMITS = MotionLimits(max_velocity=0.5, max_acceleration=5.0, max_jerk=50.0)


def _rotation_z(angle: float) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _track(controller: ImpedanceController, moves: np.ndarray) -> tuple[np.ndarray, float]:
    """Run the move in the simulator; return per-step tip errors (steps, 3) [m] and duration [s].

    The error at step k compares the tip after action k with the setpoint of that instant.
    """
    kinematics = controller.kinematics
    with CuboidPlatform() as platform:
        dt = platform.time_step_s
        q = kinematics.DEFAULT_Q.copy()
        dq = np.zeros(9)
        start = kinematics.tip_positions(q)
        trajectory = FingertipTrajectory(start, [start + moves], 0.0, limits=LIMITS)
        duration = trajectory.duration
        n_steps = int(np.ceil(duration / dt)) + 100  # the move plus 0.1 s at the goal
        sample = trajectory.setpoint
        errors = np.zeros((n_steps, 3))
        for k in range(n_steps):
            torque = controller.torques(q, dq, sample(k * dt))
            t = platform.append_desired_action(platform.Action(torque=torque))
            observation = platform.get_robot_observation(t + 1)
            q, dq = observation.position, observation.velocity
            tips = kinematics.tip_positions(q)
            errors[k] = np.linalg.norm(tips - sample((k + 1) * dt).position, axis=1)
    return errors, duration


def _rms(errors: np.ndarray) -> float:
    return float(np.sqrt(np.mean(errors**2)))


@pytest.fixture(scope="module")
def kinematics() -> TriFingerKinematics:
    return TriFingerKinematics()


def test_three_fingertips_follow_8cm_ruckig_moves(kinematics: TriFingerKinematics) -> None:
    # Each tip moves 8 cm horizontally towards the arena centre (finger i's frame is finger 0's
    # turned by -120 deg * i).
    moves = np.array([_rotation_z(-np.deg2rad(120 * i)) @ (-0.08, 0.0, 0.0) for i in range(3)])
    start = kinematics.tip_positions(kinematics.DEFAULT_Q)
    assert kinematics.inverse_kinematics(start + moves).all_success
    errors, duration = _track(ImpedanceController(kinematics), moves)
    moving = errors[: int(duration / 0.001)]
    print(f"3 fingers, 8 cm: RMS {_rms(moving) * 1e3:.3f} mm, max {errors.max() * 1e3:.3f} mm")
    assert _rms(moving) < 2e-3
    assert errors.max() < 5e-3
    assert errors[-1].max() < 0.5e-3  # settled on the goal


def test_feedforward_terms_cut_the_tracking_error(kinematics: TriFingerKinematics) -> None:
    """Damping compensation and inertia feed-forward vs. plain eq. (1), one finger, 8 cm."""
    moves = np.zeros((3, 3))
    moves[0] = (-0.08, 0.0, 0.0)
    gains = ImpedanceGains()
    plain = ImpedanceController(
        kinematics, gains, joint_damping_feedforward=None, inertia_feedforward=False
    )
    errors_plain, duration = _track(plain, moves)
    errors_ff, _ = _track(ImpedanceController(kinematics, gains), moves)
    n = int(duration / 0.001)
    rms_plain, rms_ff = _rms(errors_plain[:n, 0]), _rms(errors_ff[:n, 0])
    print(f"plain eq. (1): {rms_plain * 1e3:.3f} mm RMS, with feed-forward {rms_ff * 1e3:.3f} mm")
    assert rms_ff < 2e-3 and errors_ff.max() < 5e-3
    assert rms_ff < rms_plain / 5.0


def test_torques_are_clipped_and_inputs_checked(kinematics: TriFingerKinematics) -> None:
    controller = ImpedanceController(kinematics)
    q = kinematics.DEFAULT_Q.copy()
    far = FingertipSetpoint(position=kinematics.tip_positions(q) + 0.5)
    torque = controller.torques(q, np.zeros(9), far)
    assert np.abs(torque).max() == pytest.approx(kinematics.TORQUE_LIMIT)
    # At rest on target without forces only gravity remains.
    here = FingertipSetpoint(position=kinematics.tip_positions(q))
    assert np.allclose(controller.torques(q, np.zeros(9), here), kinematics.gravity_torques(q))
    bad_q = q.copy()
    bad_q[4] = np.nan
    with pytest.raises(ValueError, match="q must be finite"):
        controller.torques(bad_q, np.zeros(9), here)
    with pytest.raises(ValueError, match="dq must be finite"):
        controller.torques(q, np.full(9, np.inf), here)
    with pytest.raises(TypeError, match="setpoint"):
        controller.torques(q, np.zeros(9), np.zeros((3, 3)))


def test_gain_shapes() -> None:
    per_finger = ImpedanceGains(kp=[[100, 200, 300]] * 3, kv=0.5)
    assert per_finger.kp.shape == (3, 3) and np.all(per_finger.kv == 0.5)
    assert np.array_equal(ImpedanceGains().kp[2], (300.0, 300.0, 400.0))
    with pytest.raises(ValueError, match="kp"):
        ImpedanceGains(kp=(1.0, 2.0))
    with pytest.raises(ValueError, match="kv"):
        ImpedanceGains(kv=-1.0)


def test_torques_equal_the_array_form_of_eq1(kinematics: TriFingerKinematics) -> None:
    """The compiled law equals eq. (1) plus feed-forward written with numpy and pinocchio."""
    import pinocchio as pin

    gains = ImpedanceGains(kp=[[300, 300, 400], [250, 260, 270], [100, 200, 300]], kv=0.7)
    controller = ImpedanceController(kinematics, gains, torque_limit=10.0, joint_limit_margin=0.0)
    rng = np.random.default_rng(3)
    for case in range(100):
        q = rng.uniform(kinematics.JOINT_LOWER, kinematics.JOINT_UPPER)
        dq = rng.normal(0.0, 1.0, 9)
        x = kinematics.tip_positions(q)
        acceleration = rng.normal(0.0, 2.0, (3, 3)) if case % 2 else np.zeros((3, 3))
        setpoint = FingertipSetpoint(
            position=x + rng.normal(0.0, 0.01, (3, 3)),
            velocity=rng.normal(0.0, 0.1, (3, 3)),
            force=rng.normal(0.0, 0.5, (3, 3)),
            acceleration=acceleration,
        )
        torque = controller.torques(q, dq, setpoint)
        state = kinematics.update(q, dq)
        jacobian = state.jacobian.copy()
        force = (
            gains.kp * (setpoint.position - state.tip_position)
            + gains.kv * (setpoint.velocity - state.tip_velocity)
            + setpoint.force
        )
        normal = jacobian @ jacobian.T + 1e-6 * np.eye(9)
        ddq = jacobian.T @ np.linalg.solve(normal, acceleration.ravel())
        dynamics = pin.rnea(kinematics.model, kinematics.data, q, dq, ddq)
        expected = jacobian.T @ force.ravel() + dynamics + controller.joint_damping_feedforward * dq
        assert np.abs(torque - expected).max() < 1e-10, case
        assert np.allclose(controller.last_cartesian_force, force, atol=1e-12)


def test_joint_limit_guard_keeps_joints_inside_their_limits(
    kinematics: TriFingerKinematics,
) -> None:
    """Targets out of reach past a joint limit: pybullet's limits are soft, so the plain law
    pushes the joints beyond them; the guard keeps every joint inside at every step."""
    worst = {}
    for margin, past in ((0.0, 0.3), (0.01, 0.3), (0.01, 0.05)):
        beyond = kinematics.DEFAULT_Q.copy()
        beyond[[1, 4, 7]] = -past  # middle joints past their lower limit (0)
        beyond[3] = -0.33 - past  # and finger 120's upper joint past its -0.33
        target = FingertipSetpoint(position=kinematics.tip_positions(beyond))
        controller = ImpedanceController(kinematics, joint_limit_margin=margin)
        with CuboidPlatform() as platform:
            q, dq = kinematics.DEFAULT_Q.copy(), np.zeros(9)
            depth = 0.0
            for _ in range(1500):
                t = platform.append_desired_action(
                    platform.Action(torque=controller.torques(q, dq, target))
                )
                observation = platform.get_robot_observation(t + 1)
                q, dq = observation.position, observation.velocity
                outside = np.maximum(kinematics.JOINT_LOWER - q, q - kinematics.JOINT_UPPER)
                depth = max(depth, float(outside.max()))
        worst[margin, past] = depth
    # Without the guard the joints go past the limits (measured 3.3 mrad); with it, never
    # (measured 8.7 mrad inside at the worst step, joints arriving at up to 9.8 rad/s).
    assert worst[0.0, 0.3] > 1e-3
    assert worst[0.01, 0.3] <= 0.0 and worst[0.01, 0.05] <= 0.0
