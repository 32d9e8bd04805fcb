"""Kinematics against the real simulator: FK, Jacobians, gravity, IK."""

from __future__ import annotations

import numpy as np
import pybullet
import pytest

from bt_manip.control.kinematics import TriFingerKinematics
from bt_manip.sim.platform import CuboidPlatform


@pytest.fixture(scope="module")
def kinematics() -> TriFingerKinematics:
    return TriFingerKinematics()


def _pybullet_joint_indices(platform: CuboidPlatform, names: list[str]) -> list[int]:
    """Map pinocchio joint names to pybullet joint indices (checks the joint order agrees)."""
    client, body = platform.pybullet_client_id, platform.finger_id
    by_name = {
        pybullet.getJointInfo(body, j, physicsClientId=client)[1].decode(): j
        for j in range(pybullet.getNumJoints(body, physicsClientId=client))
    }
    return [by_name[name] for name in names]


def test_fk_and_tip_velocity_match_pybullet(kinematics: TriFingerKinematics) -> None:
    rng = np.random.default_rng(0)
    joint_names = list(kinematics.model.names)[1:]
    with CuboidPlatform() as platform:
        client, body = platform.pybullet_client_id, platform.finger_id
        joints = _pybullet_joint_indices(platform, joint_names)
        position_errors, velocity_errors = [], []
        for _ in range(100):
            q = rng.uniform(kinematics.JOINT_LOWER, kinematics.JOINT_UPPER)
            dq = rng.uniform(-3.0, 3.0, 9)
            for j, qj, dqj in zip(joints, q, dq, strict=True):
                pybullet.resetJointState(body, j, qj, dqj, physicsClientId=client)
            state = kinematics.update(q, dq)
            position_errors.append(np.abs(state.tip_position - platform.get_tip_positions()).max())
            links = pybullet.getLinkStates(
                body,
                platform.tip_link_indices,
                computeLinkVelocity=True,
                computeForwardKinematics=True,
                physicsClientId=client,
            )
            # pybullet reports the velocity of the link's centre of mass (link[0]), not of
            # the link frame (link[4]): shift it with the angular velocity.
            velocity = np.array(
                [
                    np.add(link[6], np.cross(link[7], np.subtract(link[4], link[0])))
                    for link in links
                ]
            )
            velocity_errors.append(np.abs(state.tip_velocity - velocity).max())
    assert max(position_errors) < 0.5e-3, max(position_errors)
    assert max(position_errors) < 1e-6  # in fact identical up to float error
    assert max(velocity_errors) < 1e-6, max(velocity_errors)


def test_jacobian_matches_finite_differences(kinematics: TriFingerKinematics) -> None:
    rng = np.random.default_rng(1)
    eps = 1e-6
    for _ in range(20):
        q = rng.uniform(kinematics.JOINT_LOWER, kinematics.JOINT_UPPER)
        jacobian = kinematics.tip_jacobians(q)
        numeric = np.zeros((3, 3, 3))
        for k in range(9):
            step = np.zeros(9)
            step[k] = eps
            diff = (kinematics.tip_positions(q + step) - kinematics.tip_positions(q - step)) / (
                2 * eps
            )
            finger, joint = divmod(k, 3)
            numeric[finger, :, joint] = diff[finger]
            others = [f for f in range(3) if f != finger]
            assert np.abs(diff[others]).max() < 1e-9  # tips depend on their own finger only
        assert np.abs(jacobian - numeric).max() < 1e-7
        full = kinematics.update(q).jacobian
        assert np.allclose(full[3:6, 3:6], jacobian[1]) and not full[0:3, 3:9].any()


def test_acceleration_bias_matches_finite_differences(kinematics: TriFingerKinematics) -> None:
    """Jdot qdot: tip acceleration along q(t) = q + dq t (zero joint acceleration)."""
    rng = np.random.default_rng(2)
    q = rng.uniform(kinematics.JOINT_LOWER + 0.2, kinematics.JOINT_UPPER - 0.2)
    dq = rng.uniform(-2.0, 2.0, 9)
    h = 1e-4
    numeric = (
        kinematics.tip_positions(q + dq * h)
        - 2 * kinematics.tip_positions(q)
        + kinematics.tip_positions(q - dq * h)
    ) / h**2
    bias = kinematics.update(q, dq, with_bias=True).tip_acceleration_bias
    assert np.abs(bias - numeric).max() < 1e-4 * max(1.0, np.abs(numeric).max())
    assert np.abs(bias).max() > 0.1  # not trivially zero


def test_gravity_torques_hold_the_fingers_still(kinematics: TriFingerKinematics) -> None:
    # Three different poses, all tips well clear of the table and the cuboid.
    q0 = np.array([0.2, 0.9, -1.9, -0.1, 1.1, -2.0, 0.5, 0.9, -2.2])
    start = kinematics.tip_positions(q0)
    assert start[:, 2].min() > 0.05
    drift = {}
    for mode in ("gravity", "zero"):
        with CuboidPlatform(initial_robot_position=q0) as platform:
            q = q0
            for _ in range(1000 if mode == "gravity" else 200):
                torque = kinematics.gravity_torques(q) if mode == "gravity" else np.zeros(9)
                t = platform.append_desired_action(platform.Action(torque=torque))
                q = platform.get_robot_observation(t + 1).position
            end = kinematics.tip_positions(q)
            drift[mode] = np.linalg.norm(end - start, axis=1).max()
    assert drift["gravity"] < 1e-4, drift  # < 0.1 mm in 1 s
    assert drift["zero"] > 1e-2, drift  # without it the fingers fall > 1 cm in 0.2 s


def test_mass_matrix_is_symmetric_block_diagonal(kinematics: TriFingerKinematics) -> None:
    M = kinematics.mass_matrix(kinematics.DEFAULT_Q)
    assert np.allclose(M, M.T)
    assert not M[0:3, 3:9].any() and np.all(np.linalg.eigvalsh(M) > 0)
    ddq = np.linspace(-1, 1, 9)
    q = kinematics.DEFAULT_Q
    tau = kinematics.inverse_dynamics(q, np.zeros(9), ddq)
    assert np.allclose(tau, M @ ddq + kinematics.gravity_torques(q))


def test_ik_reaches_reachable_targets_within_limits(kinematics: TriFingerKinematics) -> None:
    rng = np.random.default_rng(3)
    for _ in range(30):
        q_true = rng.uniform(kinematics.JOINT_LOWER, kinematics.JOINT_UPPER)
        targets = kinematics.tip_positions(q_true)
        result = kinematics.inverse_kinematics(targets)
        assert result.all_success, result
        assert np.all(result.q >= kinematics.JOINT_LOWER)
        assert np.all(result.q <= kinematics.JOINT_UPPER)
        reached = np.linalg.norm(kinematics.tip_positions(result.q) - targets, axis=1)
        assert reached.max() < 0.5e-3 and np.allclose(reached, result.error_m, atol=1e-9)


def test_ik_reports_unreachable_targets(kinematics: TriFingerKinematics) -> None:
    reachable = kinematics.tip_positions(kinematics.DEFAULT_Q)
    targets = reachable.copy()
    targets[0] = (0.5, 0.0, 0.1)  # 50 cm out: far beyond the arm's reach
    q0 = kinematics.DEFAULT_Q.copy()
    result = kinematics.inverse_kinematics(targets, q0, fingers=(0, 2))
    assert list(result.success) == [False, True, True]
    assert result.error_m[0] > 0.1 and result.error_m[2] < 1e-4
    assert np.array_equal(result.q[3:6], q0[3:6])  # finger 1 was not asked for
    assert np.all(result.q >= kinematics.JOINT_LOWER) and np.all(result.q <= kinematics.JOINT_UPPER)


def test_bad_input_raises(kinematics: TriFingerKinematics) -> None:
    with pytest.raises(ValueError, match="q must be finite"):
        kinematics.update(np.full(9, np.nan))
    with pytest.raises(ValueError, match="dq"):
        kinematics.update(np.zeros(9), np.zeros(8))
    with pytest.raises(ValueError, match="fingers"):
        kinematics.inverse_kinematics(np.zeros((3, 3)), fingers=(3,))


def test_compiled_kinematics_equal_pinocchio(kinematics: TriFingerKinematics) -> None:
    """The numba kernel (bt_manip.control.chain_kernels) and pinocchio's own FK/Jacobians agree."""
    reference = TriFingerKinematics()
    reference._chain_tables = None  # pinocchio-only path
    assert kinematics._chain_tables is not None, "the TriFingerPro must use the compiled path"
    rng = np.random.default_rng(7)
    for _ in range(200):
        q = rng.uniform(kinematics.JOINT_LOWER - 0.5, kinematics.JOINT_UPPER + 0.5)
        dq = rng.normal(0.0, 3.0, 9)
        fast = kinematics.update(q, dq)
        slow = reference.update(q, dq)
        assert np.abs(fast.tip_position - slow.tip_position).max() < 1e-12
        assert np.abs(fast.jacobian - slow.jacobian).max() < 1e-12
        assert np.abs(fast.tip_velocity - slow.tip_velocity).max() < 1e-11
        assert np.array_equal(fast.gravity, slow.gravity)


def test_compiled_ik_equals_the_numpy_ik(kinematics: TriFingerKinematics) -> None:
    """The numba IK (chain_kernels.ik_solve) takes the numpy path's iterates and restarts:
    reachable and unreachable targets, from the default and from random starts."""
    reference = TriFingerKinematics()
    reference._chain_tables = None  # pinocchio and numpy only
    rng = np.random.default_rng(5)
    failed = 0
    for i in range(300):
        targets = kinematics.tip_positions(
            rng.uniform(kinematics.JOINT_LOWER, kinematics.JOINT_UPPER)
        )
        if i % 3 == 0:
            targets += rng.normal(0.0, 0.03, (3, 3))  # some beyond reach: restarts, failures
        q0 = (
            kinematics.DEFAULT_Q
            if i % 2
            else rng.uniform(kinematics.JOINT_LOWER, kinematics.JOINT_UPPER)
        )
        fingers = [(0, 1, 2), (0,), (1, 2), (2,)][i % 4]
        options = {"fingers": fingers, "restarts": 2 + i % 3, "seed": i % 5}
        fast = kinematics.inverse_kinematics(targets, q0, **options)
        slow = reference.inverse_kinematics(targets, q0, **options)
        assert np.array_equal(fast.success, slow.success)
        # Different restarts would differ by far more than rounding.
        assert np.abs(fast.q - slow.q).max() < 1e-9
        assert np.abs(fast.error_m - slow.error_m).max() < 1e-12
        failed += not slow.all_success
    assert failed > 30  # some needed every restart


def test_ik_falls_back_to_numpy_when_the_kernel_cannot_solve(
    kinematics: TriFingerKinematics, monkeypatch: pytest.MonkeyPatch
) -> None:
    """A failed Cholesky step in the kernel (no damping at a singularity) hands the whole call
    to numpy's solver, with the same answer."""
    import bt_manip.control.kinematics as module

    q_true = 0.3 * kinematics.JOINT_LOWER + 0.7 * kinematics.JOINT_UPPER
    targets = kinematics.tip_positions(q_true)
    expected = kinematics.inverse_kinematics(targets)
    monkeypatch.setattr(module, "ik_solve", lambda *args: False)
    fallback = kinematics.inverse_kinematics(targets)
    assert expected.all_success and fallback.all_success
    assert np.allclose(fallback.q, expected.q, atol=1e-9)
