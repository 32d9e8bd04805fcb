"""TriFingerPro kinematics and dynamics terms with pinocchio.

One pinocchio model holds all nine joints (finger 0, 120, 240; three joints each, ordered
upper, middle, lower), built from the URDF that ships with ``robot-properties-fingers``. The
model is static; all per-step scratch lives in one pinocchio ``Data`` and a few preallocated
arrays (pinocchio's "model versus data" split).

Frames: everything is in the world frame, which is the pybullet world of
``trifinger_simulation.SimFinger`` (origin at the arena centre on the table surface, z up).
The tip frames are the URDF links ``finger_tip_link_0/120/240``: the centre of the 10 mm tip
sphere (the official convention, also pybullet's ``worldLinkFramePosition`` of those links).

Per control step call :meth:`TriFingerKinematics.update` once with the measured joint state;
then read :attr:`TriFingerKinematics.state` (no copies) or the copying accessors. ``update``
computes positions, Jacobians and tip velocities with a compiled kernel whose tables are read
from the pinocchio model (:mod:`bt_manip.control.chain_kernels`; equal to pinocchio's own to 1e-16),
and gravity and the acceleration bias with pinocchio.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike, NDArray

from bt_manip.control.chain_kernels import ChainTables, ik_solve, tip_kinematics
from bt_manip.control.robot import (
    DEFAULT_JOINT_POSITION,
    JOINT_LOWER_LIMITS,
    JOINT_UPPER_LIMITS,
    N_FINGERS,
    N_JOINTS,
    TIP_LINK_NAMES,
    TORQUE_LIMIT_NM,
)
from bt_manip.validators import finite_vector

_LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
# Identity checks against these are cheaper than ``==`` (native float64 dtypes are a singleton;
# any other dtype object, e.g. a byte-swapped one, takes the general path).
_FLOAT64 = np.dtype(np.float64)
_SHAPE = (N_JOINTS,)
#: IK stops iterating a finger whose tip error fell by no more than this per iteration [m]
#: (pressed against a joint limit, or a local minimum).
_IK_STALL_M = 1e-9
#: How many seeds' restart streams a TriFingerKinematics keeps for the compiled IK.
_RESTART_STREAMS_KEPT = 64


def trifingerpro_urdf_path() -> Path:
    """Path of the TriFingerPro URDF shipped with ``robot-properties-fingers``."""
    from robot_properties_fingers import get_urdf_base_path

    return get_urdf_base_path("pro") / "trifingerpro.urdf"


@dataclass
class KinematicState:
    """Cached kinematic quantities of one joint state (overwritten by every ``update``).

    Attributes:
        q: (9,) joint positions [rad].
        dq: (9,) joint velocities [rad/s] (zeros when ``update`` got none).
        tip_position: (3, 3) tip-sphere centres, world frame [m], row per finger.
        tip_velocity: (3, 3) tip linear velocities, world frame [m/s].
        jacobian: (9, 9) stacked linear tip Jacobian, world frame [m/rad]: rows 3i..3i+2 are
            d tip_position[i] / d q. Block diagonal (off-finger blocks exactly zero).
        tip_jacobian: (3, 3, 3) view of the diagonal blocks of ``jacobian``:
            ``tip_jacobian[i]`` = d tip_position[i] / d q[3i:3i+3], world frame (pinocchio
            LOCAL_WORLD_ALIGNED, linear rows) [m/rad].
        gravity: (9,) joint torques that hold the arms against gravity, g(q) [N m].
        tip_acceleration_bias: (3, 3) Jdot(q, dq) dq, the tip acceleration at zero joint
            acceleration, world frame [m/s^2]; only filled by ``update(..., with_bias=True)``.
    """

    q: NDArray[np.float64]
    dq: NDArray[np.float64]
    tip_position: NDArray[np.float64]
    tip_velocity: NDArray[np.float64]
    jacobian: NDArray[np.float64]
    tip_jacobian: NDArray[np.float64]
    gravity: NDArray[np.float64]
    tip_acceleration_bias: NDArray[np.float64]


@dataclass(frozen=True)
class IKResult:
    """Result of :meth:`TriFingerKinematics.inverse_kinematics`.

    Attributes:
        q: (9,) joint positions [rad], within the joint limits. Fingers not asked for keep the
            values of ``q0``; fingers that failed hold the best configuration found.
        success: (3,) bool, True where the finger reached its target within tolerance (always
            True for fingers not asked for).
        error_m: (3,) remaining distance tip-to-target [m] (0 for fingers not asked for).
    """

    q: NDArray[np.float64]
    success: NDArray[np.bool_]
    error_m: NDArray[np.float64]

    @property
    def all_success(self) -> bool:
        """True when every requested finger reached its target."""
        return bool(self.success.all())


class TriFingerKinematics:
    """Forward kinematics, tip Jacobians, gravity, mass matrix and IK of the TriFingerPro.

    Args:
        urdf_path: URDF to load; default the TriFingerPro URDF of ``robot-properties-fingers``.
    """

    #: (9,) lower / upper joint limits [rad] (:mod:`bt_manip.control.robot`); the URDF must
    #: agree. IK clamps to them.
    JOINT_LOWER = JOINT_LOWER_LIMITS
    JOINT_UPPER = JOINT_UPPER_LIMITS
    #: Joint torque limit of the TriFingerPro motors [N m].
    TORQUE_LIMIT = TORQUE_LIMIT_NM
    #: Default joint configuration [rad] (:data:`bt_manip.control.robot.DEFAULT_JOINT_POSITION`).
    DEFAULT_Q = DEFAULT_JOINT_POSITION

    def __init__(self, urdf_path: str | os.PathLike[str] | None = None) -> None:
        path = Path(urdf_path) if urdf_path is not None else trifingerpro_urdf_path()
        if not path.is_file():
            raise ValueError(f"urdf_path does not exist: {path}")
        self.model: pin.Model = pin.buildModelFromUrdf(os.fspath(path))
        if self.model.nq != N_JOINTS or self.model.nv != N_JOINTS:
            raise ValueError(f"urdf_path must describe 9 joints, got nq={self.model.nq}")
        self.data: pin.Data = self.model.createData()
        self.tip_frame_ids = tuple(self.model.getFrameId(name) for name in TIP_LINK_NAMES)
        if any(fid >= self.model.nframes for fid in self.tip_frame_ids):
            raise ValueError(f"urdf_path lacks tip frames {TIP_LINK_NAMES}")
        if not (
            np.array_equal(self.model.lowerPositionLimit, JOINT_LOWER_LIMITS)
            and np.array_equal(self.model.upperPositionLimit, JOINT_UPPER_LIMITS)
        ):
            raise ValueError(
                "urdf_path joint limits differ from bt_manip.control.robot's: "
                f"{self.model.lowerPositionLimit.tolist()} / "
                f"{self.model.upperPositionLimit.tolist()}"
            )
        self._ik_data: pin.Data = self.model.createData()
        self._zeros9 = np.zeros(N_JOINTS)
        # The (9, 9) stacked tip Jacobian is block diagonal; tip_jacobian views its blocks.
        jacobian = np.zeros((N_JOINTS, N_JOINTS))
        item = jacobian.itemsize
        self._bias_filled = False
        self.state = KinematicState(
            q=np.full(N_JOINTS, np.nan),
            dq=np.zeros(N_JOINTS),
            tip_position=np.zeros((N_FINGERS, 3)),
            tip_velocity=np.zeros((N_FINGERS, 3)),
            jacobian=jacobian,
            tip_jacobian=np.lib.stride_tricks.as_strided(
                jacobian, shape=(N_FINGERS, 3, 3), strides=(30 * item, 9 * item, item)
            ),
            gravity=np.zeros(N_JOINTS),
            tip_acceleration_bias=np.zeros((N_FINGERS, 3)),
        )
        self._tip_velocity_flat = self.state.tip_velocity.reshape(N_JOINTS)  # a view
        # Tables of the compiled kinematics kernel; None (pinocchio only) for other joint types.
        self._chain_tables = ChainTables.from_model(self.model, self.tip_frame_ids)
        if self._chain_tables is not None:
            self._chain_workspace = self._chain_tables.workspace()
            # IK's own scratch for the kernel: rotations, positions, tips, Jacobian, velocities.
            self._ik_workspace = (
                *self._chain_tables.workspace(),
                np.zeros((N_FINGERS, 3)),
                np.zeros((N_JOINTS, N_JOINTS)),
                np.zeros((N_FINGERS, 3)),
            )
        # The restart generator's stream per seed, for the kernel (see _solve_ik_compiled).
        self._restart_uniforms: dict[int, NDArray[np.float64]] = {}

    # ------------------------------------------------------------------ per-step update
    def update(
        self,
        q: ArrayLike,
        dq: ArrayLike | None = None,
        *,
        with_bias: bool = False,
        with_gravity: bool = True,
    ) -> KinematicState:
        """Compute FK, tip Jacobians, tip velocities and gravity for one joint state.

        Args:
            q: (9,) joint positions [rad].
            dq: (9,) joint velocities [rad/s]; None means zero.
            with_bias: also compute the tip acceleration bias Jdot dq (else it is left zero).
            with_gravity: compute g(q) (skip it, leaving ``state.gravity`` stale, when the caller
                gets gravity elsewhere, e.g. from RNEA).

        Returns:
            :attr:`state`, overwritten in place (valid until the next ``update``).
        """
        if (
            type(q) is np.ndarray
            and type(dq) is np.ndarray
            and q.dtype is _FLOAT64
            and dq.dtype is _FLOAT64
            and q.shape == _SHAPE
            and dq.shape == _SHAPE
            and math.isfinite(q.dot(q) + dq.dot(dq))
        ):
            pass  # fast path: the common case of two float (9,) arrays, checked in one go
        else:
            q = finite_vector(q, N_JOINTS, "q")
            dq = self._zeros9 if dq is None else finite_vector(dq, N_JOINTS, "dq")
        model, data, st = self.model, self.data, self.state
        tables = self._chain_tables
        if tables is not None and not with_bias:
            # Compiled path (bt_manip.control.chain_kernels): positions, Jacobians, velocities in
            # one call.
            tip_kinematics(
                q,
                dq,
                tables.parents,
                tables.velocity_index,
                tables.axes,
                tables.placement_rotation,
                tables.placement_translation,
                tables.tip_joints,
                tables.tip_offsets,
                *self._chain_workspace,
                st.tip_position,
                st.jacobian,
                st.tip_velocity,
            )
        else:
            self._pinocchio_tip_kinematics(q, dq, with_bias)
        if self._bias_filled and not with_bias:
            st.tip_acceleration_bias[:] = 0.0
        self._bias_filled = with_bias
        if with_gravity:
            st.gravity[:] = pin.computeGeneralizedGravity(model, data, q)
        st.q[:] = q
        st.dq[:] = dq
        return st

    def _pinocchio_tip_kinematics(
        self, q: NDArray[np.float64], dq: NDArray[np.float64], with_bias: bool
    ) -> None:
        """Tip positions, Jacobians, velocities (and with ``with_bias`` the acceleration bias)
        into :attr:`state` with pinocchio: the path for ``with_bias`` and for models the compiled
        kernel does not handle."""
        model, data, st = self.model, self.data, self.state
        if with_bias:
            pin.forwardKinematics(model, data, q, dq, self._zeros9)
            pin.computeJointJacobians(model, data)
        else:
            pin.computeJointJacobians(model, data, q)
        # Unrolled over the three tips (faster in the simulation loop, docs/control.md: each
        # Python-level operation costs more there, with the caches cold after a step).
        # Rows 3i..3i+2 of the Jacobian: tip i depends only on finger i's joints, the rest is 0.
        f0, f1, f2 = self.tip_frame_ids
        position, jacobian = st.tip_position, st.jacobian
        placement, frame_jacobian = pin.updateFramePlacement, pin.getFrameJacobian
        position[0] = placement(model, data, f0).translation
        position[1] = placement(model, data, f1).translation
        position[2] = placement(model, data, f2).translation
        jacobian[0:3] = frame_jacobian(model, data, f0, _LWA)[:3]
        jacobian[3:6] = frame_jacobian(model, data, f1, _LWA)[:3]
        jacobian[6:9] = frame_jacobian(model, data, f2, _LWA)[:3]
        np.dot(jacobian, dq, out=self._tip_velocity_flat)
        if with_bias:
            bias, acceleration = st.tip_acceleration_bias, pin.getFrameClassicalAcceleration
            bias[0] = acceleration(model, data, f0, _LWA).linear
            bias[1] = acceleration(model, data, f1, _LWA).linear
            bias[2] = acceleration(model, data, f2, _LWA).linear

    # ------------------------------------------------------------------ copying accessors
    def _ensure(self, q: ArrayLike | None) -> KinematicState:
        if q is not None:
            return self.update(q)
        if not np.isfinite(self.state.q).all():
            raise ValueError("q must be given: update() has not been called yet")
        return self.state

    def tip_positions(self, q: ArrayLike | None = None) -> NDArray[np.float64]:
        """(3, 3) tip-sphere centres, world frame [m]; ``q`` None uses the last ``update``."""
        return self._ensure(q).tip_position.copy()

    def tip_jacobians(self, q: ArrayLike | None = None) -> NDArray[np.float64]:
        """(3, 3, 3) linear tip Jacobians, ``J[i]`` w.r.t. finger i's joints, world [m/rad]."""
        return self._ensure(q).tip_jacobian.copy()

    def gravity_torques(self, q: ArrayLike | None = None) -> NDArray[np.float64]:
        """(9,) gravity-compensation torques g(q) [N m]."""
        return self._ensure(q).gravity.copy()

    def mass_matrix(self, q: ArrayLike | None = None) -> NDArray[np.float64]:
        """(9, 9) joint-space mass matrix M(q) [kg m^2] (block diagonal, one block a finger)."""
        q = self._ensure(q).q
        M = np.array(pin.crba(self.model, self.data, q))
        return np.triu(M) + np.triu(M, 1).T

    def inverse_dynamics(self, q: ArrayLike, dq: ArrayLike, ddq: ArrayLike) -> NDArray[np.float64]:
        """(9,) torques M(q) ddq + C(q, dq) dq + g(q) [N m] (pinocchio RNEA)."""
        q = finite_vector(q, N_JOINTS, "q")
        return np.array(
            pin.rnea(
                self.model,
                self.data,
                q,
                finite_vector(dq, N_JOINTS, "dq"),
                finite_vector(ddq, N_JOINTS, "ddq"),
            )
        )

    # ------------------------------------------------------------------ inverse kinematics
    def inverse_kinematics(
        self,
        targets: ArrayLike,
        q0: ArrayLike | None = None,
        fingers: tuple[int, ...] | list[int] = (0, 1, 2),
        *,
        tolerance_m: float = 1e-4,
        max_iterations: int = 200,
        restarts: int = 8,
        damping: float = 1e-3,
        seed: int = 0,
    ) -> IKResult:
        """Joint positions that put the requested tips on ``targets``, within joint limits.

        Damped least squares per finger (the fingers are independent 3-joint chains and are
        iterated together), with every step clamped to the joint limits. A finger that has not
        converged after ``max_iterations`` restarts from a seeded random configuration inside
        the limits, up to ``restarts`` times; the best configuration found is kept.

        Args:
            targets: (3, 3) tip targets, world frame [m]; rows of fingers not asked for are
                ignored (may be NaN).
            q0: (9,) initial guess [rad], clipped into the limits; default :attr:`DEFAULT_Q`.
            fingers: indices of the fingers to solve for.
            tolerance_m: success when the tip is within this distance of its target [m].
            max_iterations: iterations per attempt.
            restarts: random restarts per unconverged finger.
            damping: DLS damping lambda [m].
            seed: seed of the restart generator (results are deterministic).

        Returns:
            :class:`IKResult`. Unreachable targets come back with ``success`` False and the
            remaining error; the method does not raise for them.
        """
        targets = np.array(targets, dtype=float).reshape(N_FINGERS, 3)
        fingers = tuple(int(f) for f in fingers)
        if any(f not in (0, 1, 2) for f in fingers) or len(set(fingers)) != len(fingers):
            raise ValueError(f"fingers must be distinct indices in (0, 1, 2), got {fingers}")
        if not np.isfinite(targets[list(fingers)]).all():
            raise ValueError("targets must be finite for the requested fingers")
        if tolerance_m <= 0 or max_iterations < 1 or restarts < 0 or damping < 0:
            raise ValueError("tolerance_m, max_iterations must be positive; restarts, damping >= 0")
        q_start = np.clip(
            self.DEFAULT_Q if q0 is None else finite_vector(q0, N_JOINTS, "q0"),
            self.JOINT_LOWER,
            self.JOINT_UPPER,
        )
        active = np.zeros(N_FINGERS, dtype=bool)
        active[list(fingers)] = True
        options = (tolerance_m, max_iterations, restarts, damping, seed)
        result = None
        if self._chain_tables is not None:
            result = self._solve_ik_compiled(targets, q_start, active, *options)
        if result is None:
            # No kernel for this model, or its Cholesky step failed (no damping at a
            # singularity): numpy's solver, which raises for a singular system.
            result = self._solve_ik_numpy(targets, q_start, active, *options)
        return result

    def _solve_ik_numpy(
        self,
        targets: NDArray[np.float64],
        q_start: NDArray[np.float64],
        active: NDArray[np.bool_],
        tolerance_m: float,
        max_iterations: int,
        restarts: int,
        damping: float,
        seed: int,
    ) -> IKResult:
        """:meth:`inverse_kinematics` on checked input (``q_start`` within the limits) with
        pinocchio and numpy."""
        low, high = self.JOINT_LOWER, self.JOINT_UPPER
        q = q_start.copy()
        rng = np.random.default_rng(seed)
        best_q = q.copy()
        best_err = np.where(active, np.inf, 0.0)
        for attempt in range(restarts + 1):
            todo = active & (best_err > tolerance_m)
            if not todo.any():
                break
            if attempt > 0:
                for f in np.flatnonzero(todo):
                    block = slice(3 * f, 3 * f + 3)
                    q[block] = rng.uniform(low[block], high[block])
            q = self._ik_attempt_numpy(
                q, targets, todo, best_q, best_err, tolerance_m, max_iterations, damping
            )
        return self._ik_result(best_q, best_err, active, q_start, tolerance_m)

    def _ik_result(
        self,
        best_q: NDArray[np.float64],
        best_err: NDArray[np.float64],
        active: NDArray[np.bool_],
        q_start: NDArray[np.float64],
        tolerance_m: float,
    ) -> IKResult:
        """The :class:`IKResult`: the active fingers' best joints, the others' from ``q_start``
        (``q0`` clipped into the limits)."""
        return IKResult(
            q=np.where(np.repeat(active, 3), best_q, q_start),
            success=best_err <= tolerance_m,
            error_m=np.where(active, best_err, 0.0),
        )

    def _solve_ik_compiled(
        self,
        targets: NDArray[np.float64],
        q_start: NDArray[np.float64],
        active: NDArray[np.bool_],
        tolerance_m: float,
        max_iterations: int,
        restarts: int,
        damping: float,
        seed: int,
    ) -> IKResult | None:
        """:meth:`inverse_kinematics` on checked input (``q_start`` within the limits) with
        :func:`~bt_manip.control.chain_kernels.ik_solve`; None when its Cholesky step failed."""
        tables = self._chain_tables
        assert tables is not None
        uniforms = self._restart_uniforms.get(seed)
        if uniforms is None or len(uniforms) < N_JOINTS * restarts:
            # Generator.uniform(low, high) per finger is low + (high - low) * random(): the
            # kernel takes the same stream, drawn once per seed.
            uniforms = np.random.default_rng(seed).random(N_JOINTS * max(restarts, 8))
            if len(self._restart_uniforms) >= _RESTART_STREAMS_KEPT:
                self._restart_uniforms.clear()  # bounded: a caller may use many seeds
            self._restart_uniforms[seed] = uniforms
        best_q = np.empty(N_JOINTS)
        best_err = np.empty(N_FINGERS)
        q = q_start.copy()
        solved = ik_solve(
            q,
            targets,
            active,
            uniforms,
            best_q,
            best_err,
            self.JOINT_LOWER,
            self.JOINT_UPPER,
            float(tolerance_m),
            int(max_iterations),
            int(restarts),
            float(damping) ** 2,
            _IK_STALL_M,
            tables.parents,
            tables.velocity_index,
            tables.axes,
            tables.placement_rotation,
            tables.placement_translation,
            tables.tip_joints,
            tables.tip_offsets,
            *self._ik_workspace,
            self._zeros9,
        )
        if not solved:
            return None
        return self._ik_result(best_q, best_err, active, q_start, tolerance_m)

    def _ik_attempt_numpy(
        self,
        q: NDArray[np.float64],
        targets: NDArray[np.float64],
        todo: NDArray[np.bool_],
        best_q: NDArray[np.float64],
        best_err: NDArray[np.float64],
        tolerance_m: float,
        max_iterations: int,
        damping: float,
    ) -> NDArray[np.float64]:
        """One IK attempt with pinocchio and numpy (models the compiled kernel does not handle);
        updates ``todo``, ``best_q``, ``best_err`` in place and returns the last ``q``."""
        low, high = self.JOINT_LOWER, self.JOINT_UPPER
        eye = damping**2 * np.eye(3)
        previous_err = np.full(N_FINGERS, np.inf)
        for _ in range(max_iterations):
            position, J = self._ik_forward(q)
            err_vec = targets - position
            err = np.linalg.norm(err_vec, axis=1)
            for f in np.flatnonzero(todo & (err < best_err)):
                best_err[f] = err[f]
                best_q[3 * f : 3 * f + 3] = q[3 * f : 3 * f + 3]
            # Converged, or stalled (pressed against a limit / local minimum): stop iterating.
            todo &= (err > tolerance_m) & (previous_err - err > _IK_STALL_M)
            previous_err = err
            if not todo.any():
                break
            Jt = J.transpose(0, 2, 1)
            step = (Jt @ np.linalg.solve(J @ Jt + eye, err_vec[..., None]))[..., 0]
            step[~todo] = 0.0
            q = np.clip(q + step.reshape(-1), low, high)
        return q

    def _ik_forward(
        self, q: NDArray[np.float64]
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Tip positions (3, 3) and tip Jacobian blocks (3, 3, 3) on IK's own scratch data."""
        model, data = self.model, self._ik_data
        pin.computeJointJacobians(model, data, q)
        position = np.empty((N_FINGERS, 3))
        jacobian = np.empty((N_FINGERS, 3, 3))
        for i, fid in enumerate(self.tip_frame_ids):
            position[i] = pin.updateFramePlacement(model, data, fid).translation
            jacobian[i] = pin.getFrameJacobian(model, data, fid, _LWA)[:3, 3 * i : 3 * i + 3]
        return position, jacobian
