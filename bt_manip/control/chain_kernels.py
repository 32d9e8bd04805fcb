"""Compiled kernels: tip kinematics of revolute chains, eq. (1)'s law, and IK's iterations.

Inside the simulation loop every Python-level call costs microseconds (a pybullet step evicts
the caches), and the control law is a few hundred floating-point operations spread over dozens
of pinocchio and numpy calls. These numba kernels do that arithmetic in one call each:

* :func:`tip_kinematics`: forward kinematics of a tree of revolute joints (the TriFingerPro's
  three fingers), tip positions, linear tip Jacobians (pinocchio's ``LOCAL_WORLD_ALIGNED`` linear
  rows) and tip velocities. :class:`ChainTables` reads the joint tree, placements, axes and tip
  frames from the pinocchio model, so the model stays the single source of the kinematics;
  ``tests/control/test_kinematics.py`` checks the kernel against pinocchio and pybullet.
* :func:`cartesian_law`: ``J^T (Kp (x_d - x) + Kv (xd_dot - x_dot) + f)`` per finger and the
  damped least-squares joint acceleration ``J^T (J J^T + lambda^2 I)^-1 a`` of the inertia
  feed-forward (:mod:`bt_manip.control.impedance`).
* :func:`finish_torques`: the sum with the dynamics and damping terms, the joint-limit guard
  and the clip.
* :func:`damped_normal_solve`: ``(J J^T + lambda^2 I)^-1 r`` for one finger by Cholesky, the
  step both the law's feed-forward and IK take.
* :func:`ik_solve`: the damped least-squares IK of
  :meth:`~bt_manip.control.kinematics.TriFingerKinematics.inverse_kinematics` with its random
  restarts, on :func:`tip_kinematics` (:func:`ik_attempt` is one attempt). Not on the 1 kHz
  path: a grasp search runs it a few thousand times.

Dynamics (``M qdd + C qdot + g``) stay with pinocchio's RNEA. No ``fastmath`` and no threads:
the kernels are deterministic, run for run. They are compiled on first use and cached on disk
(numba ``cache=True``; where the package directory is read-only numba compiles per process,
about 2 s).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin
from numba import njit
from numpy.typing import NDArray

#: Joint types the kinematics kernel handles, with their axis in the joint frame.
_REVOLUTE_AXES = {
    "JointModelRX": (1.0, 0.0, 0.0),
    "JointModelRY": (0.0, 1.0, 0.0),
    "JointModelRZ": (0.0, 0.0, 1.0),
}


@dataclass(frozen=True)
class ChainTables:
    """The joint tree of a pinocchio model as arrays for :func:`tip_kinematics`.

    Attributes (joint 0 is pinocchio's universe; arrays have one row per joint):
        parents: (nj,) parent joint index (-1 for the universe).
        velocity_index: (nj,) column of the joint in ``dq`` / the Jacobian (-1 for universe).
        axes: (nj, 3) rotation axis in the joint frame.
        placement_rotation, placement_translation: (nj, 3, 3), (nj, 3): the joint frame in its
            parent's at q = 0.
        tip_joints: (n_tips,) parent joint of each tip frame.
        tip_offsets: (n_tips, 3) tip frame origin in its parent joint's frame [m].
    """

    parents: NDArray[np.int64]
    velocity_index: NDArray[np.int64]
    axes: NDArray[np.float64]
    placement_rotation: NDArray[np.float64]
    placement_translation: NDArray[np.float64]
    tip_joints: NDArray[np.int64]
    tip_offsets: NDArray[np.float64]

    @classmethod
    def from_model(cls, model: pin.Model, tip_frame_ids: tuple[int, ...]) -> ChainTables | None:
        """Tables of ``model``, or None when it has a joint the kernel does not handle."""
        n = model.njoints
        axes = np.zeros((n, 3))
        for i in range(1, n):
            axis = _REVOLUTE_AXES.get(model.joints[i].shortname())
            if axis is None or model.joints[i].nq != 1:
                return None
            axes[i] = axis
        return cls(
            parents=np.array([-1] + [model.parents[i] for i in range(1, n)], dtype=np.int64),
            velocity_index=np.array(
                [-1] + [model.joints[i].idx_v for i in range(1, n)], dtype=np.int64
            ),
            axes=axes,
            placement_rotation=np.array([model.jointPlacements[i].rotation for i in range(n)]),
            placement_translation=np.array(
                [model.jointPlacements[i].translation for i in range(n)]
            ),
            tip_joints=np.array([model.frames[f].parentJoint for f in tip_frame_ids], np.int64),
            tip_offsets=np.array([model.frames[f].placement.translation for f in tip_frame_ids]),
        )

    def workspace(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Scratch arrays (joint rotations (nj, 3, 3), positions (nj, 3)) for the kernel."""
        n = len(self.parents)
        return np.zeros((n, 3, 3)), np.zeros((n, 3))


@njit(cache=True)
def tip_kinematics(
    q: NDArray[np.float64],
    dq: NDArray[np.float64],
    parents: NDArray[np.int64],
    velocity_index: NDArray[np.int64],
    axes: NDArray[np.float64],
    placement_rotation: NDArray[np.float64],
    placement_translation: NDArray[np.float64],
    tip_joints: NDArray[np.int64],
    tip_offsets: NDArray[np.float64],
    rotations: NDArray[np.float64],
    positions: NDArray[np.float64],
    tip_position: NDArray[np.float64],
    jacobian: NDArray[np.float64],
    tip_velocity: NDArray[np.float64],
) -> None:  # pragma: no cover - compiled; tested through TriFingerKinematics
    """World-frame tip positions [m], linear tip Jacobians [m/rad], tip velocities [m/s].

    ``jacobian`` is (3 n_tips, nv), written whole (entries of joints not on a tip's chain are
    0). ``rotations`` / ``positions`` are scratch (see :meth:`ChainTables.workspace`).
    """
    n = parents.shape[0]
    for r in range(3):
        for c in range(3):
            rotations[0, r, c] = 1.0 if r == c else 0.0
        positions[0, r] = 0.0
    for i in range(1, n):
        a = parents[i]
        angle = q[velocity_index[i]]
        cos, sin = np.cos(angle), np.sin(angle)
        kx, ky, kz = axes[i, 0], axes[i, 1], axes[i, 2]
        # Rodrigues: rot = cos I + sin [k]x + (1 - cos) k k^T.
        one = 1.0 - cos
        rot = (
            (cos + one * kx * kx, one * kx * ky - sin * kz, one * kx * kz + sin * ky),
            (one * ky * kx + sin * kz, cos + one * ky * ky, one * ky * kz - sin * kx),
            (one * kz * kx - sin * ky, one * kz * ky + sin * kx, cos + one * kz * kz),
        )
        for r in range(3):
            t = 0.0
            for k in range(3):
                t += rotations[a, r, k] * placement_translation[i, k]
            positions[i, r] = positions[a, r] + t
        for r in range(3):
            m0 = 0.0
            m1 = 0.0
            m2 = 0.0
            for k in range(3):
                m0 += rotations[a, r, k] * placement_rotation[i, k, 0]
                m1 += rotations[a, r, k] * placement_rotation[i, k, 1]
                m2 += rotations[a, r, k] * placement_rotation[i, k, 2]
            for c in range(3):
                rotations[i, r, c] = m0 * rot[0][c] + m1 * rot[1][c] + m2 * rot[2][c]
    jacobian[:, :] = 0.0
    for f in range(tip_joints.shape[0]):
        j = tip_joints[f]
        for r in range(3):
            t = positions[j, r]
            for k in range(3):
                t += rotations[j, r, k] * tip_offsets[f, k]
            tip_position[f, r] = t
        k = j
        while k > 0:
            # World axis w = R_k a_k; column = w x (tip - joint origin).
            wx = rotations[k, 0, 0] * axes[k, 0] + rotations[k, 0, 1] * axes[k, 1]
            wx += rotations[k, 0, 2] * axes[k, 2]
            wy = rotations[k, 1, 0] * axes[k, 0] + rotations[k, 1, 1] * axes[k, 1]
            wy += rotations[k, 1, 2] * axes[k, 2]
            wz = rotations[k, 2, 0] * axes[k, 0] + rotations[k, 2, 1] * axes[k, 1]
            wz += rotations[k, 2, 2] * axes[k, 2]
            dx = tip_position[f, 0] - positions[k, 0]
            dy = tip_position[f, 1] - positions[k, 1]
            dz = tip_position[f, 2] - positions[k, 2]
            col = velocity_index[k]
            jacobian[3 * f, col] = wy * dz - wz * dy
            jacobian[3 * f + 1, col] = wz * dx - wx * dz
            jacobian[3 * f + 2, col] = wx * dy - wy * dx
            k = parents[k]
        for r in range(3):
            v = 0.0
            for c in range(dq.shape[0]):
                v += jacobian[3 * f + r, c] * dq[c]
            tip_velocity[f, r] = v


@njit(cache=True)
def damped_normal_solve(
    j: NDArray[np.float64],
    r0: float,
    r1: float,
    r2: float,
    damping_squared: float,
    pivot_tolerance: float,
) -> tuple[bool, float, float, float]:  # pragma: no cover - compiled; tested through its callers
    """``y = (J J^T + lambda^2 I)^-1 r`` for one finger's (3, 3) Jacobian block ``j``, by Cholesky.

    Returns:
        (solved, y0, y1, y2); ``solved`` is False (and ``y`` zero) when a pivot of the normal
        matrix is not above ``pivot_tolerance`` times its diagonal entry (0: not positive): near
        a singularity with little damping.
    """
    n00 = j[0, 0] * j[0, 0] + j[0, 1] * j[0, 1] + j[0, 2] * j[0, 2] + damping_squared
    n10 = j[1, 0] * j[0, 0] + j[1, 1] * j[0, 1] + j[1, 2] * j[0, 2]
    n20 = j[2, 0] * j[0, 0] + j[2, 1] * j[0, 1] + j[2, 2] * j[0, 2]
    n11 = j[1, 0] * j[1, 0] + j[1, 1] * j[1, 1] + j[1, 2] * j[1, 2] + damping_squared
    n21 = j[2, 0] * j[1, 0] + j[2, 1] * j[1, 1] + j[2, 2] * j[1, 2]
    n22 = j[2, 0] * j[2, 0] + j[2, 1] * j[2, 1] + j[2, 2] * j[2, 2] + damping_squared
    if not n00 > 0.0:
        return False, 0.0, 0.0, 0.0
    l00 = np.sqrt(n00)
    l10 = n10 / l00
    l20 = n20 / l00
    d11 = n11 - l10 * l10
    if not d11 > pivot_tolerance * n11:
        return False, 0.0, 0.0, 0.0
    l11 = np.sqrt(d11)
    l21 = (n21 - l20 * l10) / l11
    d22 = n22 - l20 * l20 - l21 * l21
    if not d22 > pivot_tolerance * n22:
        return False, 0.0, 0.0, 0.0
    l22 = np.sqrt(d22)
    z0 = r0 / l00
    z1 = (r1 - l10 * z0) / l11
    z2 = (r2 - l20 * z0 - l21 * z1) / l22
    y2 = z2 / l22
    y1 = (z1 - l21 * y2) / l11
    y0 = (z0 - l10 * y1 - l20 * y2) / l00
    return True, y0, y1, y2


@njit(cache=True)
def cartesian_law(
    tip_position: NDArray[np.float64],
    tip_velocity: NDArray[np.float64],
    jacobian: NDArray[np.float64],
    position: NDArray[np.float64],
    velocity: NDArray[np.float64],
    force: NDArray[np.float64],
    acceleration: NDArray[np.float64],
    kp: NDArray[np.float64],
    kv: NDArray[np.float64],
    damping_squared: float,
    pivot_tolerance: float,
    cartesian_force: NDArray[np.float64],
    tau: NDArray[np.float64],
    ddq: NDArray[np.float64],
) -> int:  # pragma: no cover - compiled; tested through ImpedanceController
    """Eq. (1)'s Jacobian-transpose term and the inertia feed-forward's joint acceleration.

    Per finger i (joints 3i..3i+2, block ``J_i`` of the block-diagonal ``jacobian``):
    ``cartesian_force[i] = Kp (x_d - x) + Kv (xd_dot - x_dot) + f`` [N] and
    ``tau[3i:3i+3] = J_i^T cartesian_force[i]`` [N m]; ``ddq[3i:3i+3] = J_i^T (J_i J_i^T +
    lambda^2 I)^-1 a_i`` [rad/s^2] by Cholesky (``acceleration`` the setpoint's, (3, 3)).

    Returns:
        0 when ``acceleration`` is all zero (``ddq`` zeroed, no solve), 1 when ``ddq`` was
        solved, -1 when a normal matrix is not safely positive definite (a relative pivot below
        ``pivot_tolerance``: near a singularity with little damping; the caller solves then).
    """
    status = 0
    for i in range(3):
        for r in range(3):
            cartesian_force[i, r] = (
                kp[i, r] * (position[i, r] - tip_position[i, r])
                + kv[i, r] * (velocity[i, r] - tip_velocity[i, r])
                + force[i, r]
            )
            if acceleration[i, r] != 0.0:
                status = 1
        for c in range(3):
            t = 0.0
            for r in range(3):
                t += jacobian[3 * i + r, 3 * i + c] * cartesian_force[i, r]
            tau[3 * i + c] = t
    if status == 0:
        ddq[:] = 0.0
        return 0
    for i in range(3):
        b = 3 * i
        j = jacobian[b : b + 3, b : b + 3]
        solved, y0, y1, y2 = damped_normal_solve(
            j,
            acceleration[i, 0],
            acceleration[i, 1],
            acceleration[i, 2],
            damping_squared,
            pivot_tolerance,
        )
        if not solved:
            return -1
        for c in range(3):
            ddq[b + c] = j[0, c] * y0 + j[1, c] * y1 + j[2, c] * y2
    return 1


@njit(cache=True)
def finish_torques(
    tau: NDArray[np.float64],
    dynamics: NDArray[np.float64],
    damping: NDArray[np.float64],
    q: NDArray[np.float64],
    dq: NDArray[np.float64],
    lower: NDArray[np.float64],
    upper: NDArray[np.float64],
    guard_margin: float,
    guard_stiffness: float,
    guard_damping: float,
    guard_lookahead_s: float,
    limit: float,
) -> bool:  # pragma: no cover - compiled; tested through ImpedanceController
    """``tau += dynamics + damping * dq``, the joint-limit guard, the clip; in place.

    Guard: with ``d`` the distance from the lower limit the joint will have after
    ``guard_lookahead_s`` at its current speed, inside ``guard_margin`` [rad] the torque is at
    least ``guard_stiffness (guard_margin - d) - guard_damping dq`` (mirrored at the upper
    limit): no push towards the limit, and a push away that grows with the depth.
    ``guard_margin <= 0`` disables it. Clips like numpy (+-inf become the limit).

    Returns:
        False if the result is not finite (a NaN stays NaN), else True.
    """
    finite = True
    for i in range(tau.shape[0]):
        t = tau[i] + dynamics[i] + damping[i] * dq[i]
        if guard_margin > 0.0:
            # Distances to the limits where the joint will be in guard_lookahead_s at its speed.
            ahead = dq[i] * guard_lookahead_s
            below = q[i] - lower[i] + ahead
            if below < guard_margin:
                floor = guard_stiffness * (guard_margin - below) - guard_damping * dq[i]
                if t < floor:
                    t = floor
            above = upper[i] - q[i] - ahead
            if above < guard_margin:
                ceiling = -guard_stiffness * (guard_margin - above) - guard_damping * dq[i]
                if t > ceiling:
                    t = ceiling
        if t > limit:
            t = limit
        elif t < -limit:
            t = -limit
        elif np.isnan(t):
            finite = False
        tau[i] = t
    return finite


@njit(cache=True)
def ik_attempt(
    q: NDArray[np.float64],
    targets: NDArray[np.float64],
    todo: NDArray[np.bool_],
    best_q: NDArray[np.float64],
    best_error: NDArray[np.float64],
    lower: NDArray[np.float64],
    upper: NDArray[np.float64],
    tolerance: float,
    max_iterations: int,
    damping_squared: float,
    stall: float,
    parents: NDArray[np.int64],
    velocity_index: NDArray[np.int64],
    axes: NDArray[np.float64],
    placement_rotation: NDArray[np.float64],
    placement_translation: NDArray[np.float64],
    tip_joints: NDArray[np.int64],
    tip_offsets: NDArray[np.float64],
    rotations: NDArray[np.float64],
    positions: NDArray[np.float64],
    tip_position: NDArray[np.float64],
    jacobian: NDArray[np.float64],
    tip_velocity: NDArray[np.float64],
    zero_velocity: NDArray[np.float64],
) -> bool:  # pragma: no cover - compiled; tested through TriFingerKinematics
    """Damped least-squares iterations of the fingers in ``todo``, in place.

    Per iteration and finger i (joints 3i..3i+2): the tip error ``e = target - x`` [m] and its
    norm; a finger whose norm beats ``best_error[i]`` stores it and its joints in ``best_q``; a
    finger within ``tolerance`` [m], or whose error fell by no more than ``stall`` [m] since the
    last iteration (pressed against a limit, a local minimum), leaves ``todo``; the others step
    ``dq = J_i^T (J_i J_i^T + lambda^2 I)^-1 e`` (Cholesky) and are clipped to ``[lower,
    upper]``. Ends when ``todo`` is empty or after ``max_iterations``. ``q`` (9,) [rad] must lie
    within the limits; fingers not in ``todo`` keep their joints.

    ``rotations`` to ``tip_velocity`` are :func:`tip_kinematics`' outputs and scratch (tip
    velocities of ``zero_velocity``, unused).

    Returns:
        True, or False when a normal matrix was not positive definite in floating point (no
        damping at a singularity): the step is not taken and the caller solves otherwise.
    """
    previous = np.full(3, np.inf)
    error = np.empty(3)
    for _ in range(max_iterations):
        tip_kinematics(
            q,
            zero_velocity,
            parents,
            velocity_index,
            axes,
            placement_rotation,
            placement_translation,
            tip_joints,
            tip_offsets,
            rotations,
            positions,
            tip_position,
            jacobian,
            tip_velocity,
        )
        remaining = False
        for i in range(3):
            ex = targets[i, 0] - tip_position[i, 0]
            ey = targets[i, 1] - tip_position[i, 1]
            ez = targets[i, 2] - tip_position[i, 2]
            error[i] = np.sqrt(ex * ex + ey * ey + ez * ez)
            if todo[i] and error[i] < best_error[i]:
                best_error[i] = error[i]
                for c in range(3):
                    best_q[3 * i + c] = q[3 * i + c]
            todo[i] = todo[i] and error[i] > tolerance and previous[i] - error[i] > stall
            previous[i] = error[i]
            remaining = remaining or todo[i]
        if not remaining:
            return True
        for i in range(3):
            if not todo[i]:
                continue
            b = 3 * i
            j = jacobian[b : b + 3, b : b + 3]
            solved, y0, y1, y2 = damped_normal_solve(
                j,
                targets[i, 0] - tip_position[i, 0],
                targets[i, 1] - tip_position[i, 1],
                targets[i, 2] - tip_position[i, 2],
                damping_squared,
                0.0,
            )
            if not solved:
                return False
            for c in range(3):
                value = q[b + c] + j[0, c] * y0 + j[1, c] * y1 + j[2, c] * y2
                if value < lower[b + c]:
                    value = lower[b + c]
                elif value > upper[b + c]:
                    value = upper[b + c]
                q[b + c] = value
    return True


@njit(cache=True)
def ik_solve(
    q: NDArray[np.float64],
    targets: NDArray[np.float64],
    active: NDArray[np.bool_],
    restart_uniforms: NDArray[np.float64],
    best_q: NDArray[np.float64],
    best_error: NDArray[np.float64],
    lower: NDArray[np.float64],
    upper: NDArray[np.float64],
    tolerance: float,
    max_iterations: int,
    restarts: int,
    damping_squared: float,
    stall: float,
    parents: NDArray[np.int64],
    velocity_index: NDArray[np.int64],
    axes: NDArray[np.float64],
    placement_rotation: NDArray[np.float64],
    placement_translation: NDArray[np.float64],
    tip_joints: NDArray[np.int64],
    tip_offsets: NDArray[np.float64],
    rotations: NDArray[np.float64],
    positions: NDArray[np.float64],
    tip_position: NDArray[np.float64],
    jacobian: NDArray[np.float64],
    tip_velocity: NDArray[np.float64],
    zero_velocity: NDArray[np.float64],
) -> bool:  # pragma: no cover - compiled; tested through TriFingerKinematics
    """IK of the ``active`` fingers from ``q`` (within the limits), with restarts; in place.

    Attempt 0 iterates from ``q`` (:func:`ik_attempt`); each later one, up to ``restarts``,
    restarts every active finger not yet within ``tolerance`` [m] at ``lower + (upper - lower)
    u`` joint by joint, ``u`` taken in order from ``restart_uniforms`` (at least 9 ``restarts``
    values in [0, 1): a generator's stream, so that a seeded ``Generator.uniform`` per finger
    gives the same restarts). On return ``best_q`` (9,) [rad] holds each active finger's best
    joints (the others' from ``q`` at entry) and ``best_error`` (3,) their tip errors [m] (0 for
    the others).

    Returns:
        :func:`ik_attempt`'s False when its Cholesky step failed, else True.
    """
    todo = np.empty(3, dtype=np.bool_)
    for k in range(9):
        best_q[k] = q[k]
    for i in range(3):
        best_error[i] = np.inf if active[i] else 0.0
    drawn = 0
    for attempt in range(restarts + 1):
        remaining = False
        for i in range(3):
            todo[i] = active[i] and best_error[i] > tolerance
            remaining = remaining or todo[i]
        if not remaining:
            return True
        if attempt > 0:
            for i in range(3):
                if todo[i]:
                    for c in range(3):
                        k = 3 * i + c
                        q[k] = lower[k] + (upper[k] - lower[k]) * restart_uniforms[drawn]
                        drawn += 1
        if not ik_attempt(
            q,
            targets,
            todo,
            best_q,
            best_error,
            lower,
            upper,
            tolerance,
            max_iterations,
            damping_squared,
            stall,
            parents,
            velocity_index,
            axes,
            placement_rotation,
            placement_translation,
            tip_joints,
            tip_offsets,
            rotations,
            positions,
            tip_position,
            jacobian,
            tip_velocity,
            zero_velocity,
        ):
            return False
    return True
