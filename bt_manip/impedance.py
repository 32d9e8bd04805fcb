"""Cartesian impedance control of the three fingertips, eq. (1) of the seed report.

For finger j with tip position x, tip velocity x_dot and linear tip Jacobian J_vj (world frame)::

    tau_j = J_vj^T (Kp (x_d - x) + Kv (xd_dot - x_dot) + f_j) + G_j      (1)

with G_j the exact gravity torques from pinocchio, and the result clipped to +-0.397 N m. Two
optional feed-forward terms (both on by default) make the fingertip track a planned
trajectory closely in the simulator:

* **Joint damping compensation** ``+ k_d * qdot``. ``trifinger_simulation.SimFinger`` (and the
  real robot's driver) subtracts a safety damping ``safety_kd * qdot`` (0.08, 0.08, 0.04
  N m s/rad per finger) from every command. In Cartesian terms this damping is several times the
  seed's Kv, so it drags the tip behind a moving setpoint. Adding it back cancels it exactly.
* **Inertia feed-forward** ``M(q) qdd_d + C(q, qdot) qdot``, with
  ``qdd_d = J^-1 (a_d - Jdot qdot)`` (damped least squares) and ``a_d`` the setpoint's tip
  acceleration. Implemented with pinocchio's RNEA, which also returns the gravity term. The
  ``Jdot qdot`` term is optional (``acceleration_bias``, off by default: it costs a second-order
  FK pass per tick and only matters below 0.3 mm of error). When ``a_d`` is zero the solve is
  skipped.

Measured numbers and the commands that reproduce them: ``docs/control.md``.

Non-finite inputs are rejected: ``torques`` raises ``ValueError`` for non-finite ``q``/``dq``
(setpoints are finite by construction, see :class:`bt_manip.command.FingertipSetpoint`). It
never returns NaN; the caller (runner) decides how to stop safely.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike, NDArray
from scipy.linalg.lapack import dposv as _dposv

from bt_manip.command import FingertipSetpoint
from bt_manip.kinematics import N_FINGERS, N_JOINTS, TriFingerKinematics

# numpy's ufunc clip skips np.clip's argument handling (about 1 us less per call).
_clip = getattr(getattr(np, "_core", getattr(np, "core", None)), "umath", np).clip

#: Hidden joint damping that ``SimFinger`` subtracts from every torque command [N m s/rad].
SIM_SAFETY_KD = np.array([0.08, 0.08, 0.04] * N_FINGERS)


def _per_finger_gain(value: ArrayLike, name: str) -> NDArray[np.float64]:
    """Broadcast a scalar, (3,) per-axis or (3, 3) per-finger-per-axis gain to (3, 3)."""
    array = np.array(value, dtype=float)
    if array.shape not in ((), (3,), (N_FINGERS, 3)):
        raise ValueError(f"{name} must be a scalar, (3,) or (3, 3), got shape {array.shape}")
    if not np.isfinite(array).all() or (array < 0).any():
        raise ValueError(f"{name} must be finite and >= 0, got {array.tolist()}")
    array = np.broadcast_to(array, (N_FINGERS, 3)).copy()
    array.setflags(write=False)
    return array


@dataclass(frozen=True)
class ImpedanceGains:
    """Diagonal Cartesian impedance gains, world axes (x, y, z).

    Each gain is a scalar, a (3,) per-axis vector shared by all fingers, or a (3, 3) array with
    one row per finger. Defaults are the seed team's values.

    Attributes:
        kp: stiffness [N/m].
        kv: damping [N s/m].
    """

    kp: NDArray[np.float64] = field(default=(300.0, 300.0, 400.0))  # type: ignore[assignment]
    kv: NDArray[np.float64] = field(default=(0.7, 0.7, 0.8))  # type: ignore[assignment]

    def __post_init__(self) -> None:
        object.__setattr__(self, "kp", _per_finger_gain(self.kp, "kp"))
        object.__setattr__(self, "kv", _per_finger_gain(self.kv, "kv"))


class ImpedanceController:
    """Joint torques from fingertip setpoints, eq. (1) plus optional feed-forward terms.

    Args:
        kinematics: the shared :class:`TriFingerKinematics` (its ``state`` is updated by
            every :meth:`torques` call).
        gains: Cartesian gains; default :class:`ImpedanceGains` ().
        joint_damping_feedforward: (9,) or scalar joint damping to add back, ``+ kd * qdot``
            [N m s/rad]; default :data:`SIM_SAFETY_KD` (what SimFinger subtracts). None disables.
        inertia_feedforward: feed ``M qdd_d + C qdot`` forward from the setpoint acceleration.
        acceleration_bias: include ``Jdot qdot`` in ``qdd_d`` (costs a second-order FK pass,
            about 5-10 us per tick; cuts the residual free-space error about 3x, see
            docs/control.md). Only used with ``inertia_feedforward``.
        torque_limit: symmetric joint torque clip [N m].
        ik_damping: damping lambda of the least-squares ``J^-1`` in the inertia term [m].
    """

    def __init__(
        self,
        kinematics: TriFingerKinematics,
        gains: ImpedanceGains | None = None,
        *,
        joint_damping_feedforward: ArrayLike | None = SIM_SAFETY_KD,
        inertia_feedforward: bool = True,
        acceleration_bias: bool = False,
        torque_limit: float = TriFingerKinematics.TORQUE_LIMIT,
        ik_damping: float = 1e-3,
    ) -> None:
        if not isinstance(kinematics, TriFingerKinematics):
            raise TypeError(f"kinematics must be a TriFingerKinematics, got {type(kinematics)}")
        if gains is None:
            gains = ImpedanceGains()
        if not isinstance(gains, ImpedanceGains):
            raise TypeError(f"gains must be ImpedanceGains, got {type(gains)}")
        if not (torque_limit > 0 and math.isfinite(torque_limit)):
            raise ValueError(f"torque_limit must be a positive finite number, got {torque_limit}")
        if not (ik_damping >= 0 and math.isfinite(ik_damping)):
            raise ValueError(f"ik_damping must be finite and >= 0, got {ik_damping}")
        self.kinematics = kinematics
        self.gains = gains
        self.inertia_feedforward = bool(inertia_feedforward)
        self.acceleration_bias = bool(acceleration_bias) and self.inertia_feedforward
        self.torque_limit = float(torque_limit)
        if joint_damping_feedforward is None:
            self.joint_damping_feedforward = None
        else:
            kd = np.broadcast_to(np.array(joint_damping_feedforward, dtype=float), (N_JOINTS,))
            if not np.isfinite(kd).all() or (kd < 0).any():
                raise ValueError(f"joint_damping_feedforward must be finite, >= 0: {kd.tolist()}")
            self.joint_damping_feedforward = kd.copy()
            self.joint_damping_feedforward.setflags(write=False)  # reassign to change it
        self._kd_source: object = ()  # never the attribute: the first tick fills the cache
        self._kd_list: list[float] = []
        self._kp_rows = gains.kp.tolist()
        self._kv_rows = gains.kv.tolist()
        self._damping_squared = ik_damping**2
        self._damping_eye = self._damping_squared * np.eye(N_JOINTS)
        self._zeros = np.zeros(N_JOINTS)
        self._last_force = [0.0] * N_JOINTS

    @property
    def last_cartesian_force(self) -> NDArray[np.float64]:
        """(3, 3) Cartesian force command of the last tick, world frame [N] (for logging).

        ``Kp (x_d - x) + Kv (xd_dot - x_dot) + f_j`` per finger (a fresh array per access).
        """
        return np.array(self._last_force).reshape(N_FINGERS, 3)

    def torques(
        self, q: ArrayLike, dq: ArrayLike, setpoint: FingertipSetpoint
    ) -> NDArray[np.float64]:
        """Joint torques [N m], (9,), clipped to +-``torque_limit``, for one control step.

        Args:
            q: (9,) measured joint positions [rad].
            dq: (9,) measured joint velocities [rad/s].
            setpoint: desired tip positions, velocities, accelerations and contact forces.

        Raises:
            ValueError: ``q`` or ``dq`` has the wrong size or is not finite.
            TypeError: ``setpoint`` is not a FingertipSetpoint.
        """
        # Implementation note: after pinocchio, the law runs on Python floats. Every numpy call
        # on a (3, 3) array costs 1-3 us inside the simulation loop (a pybullet step evicts the
        # caches), whereas the whole law below is a few hundred float operations.
        if not isinstance(setpoint, FingertipSetpoint):
            raise TypeError(f"setpoint must be a FingertipSetpoint, got {type(setpoint)}")
        inertia = self.inertia_feedforward
        with_bias = self.acceleration_bias
        kinematics = self.kinematics
        st = kinematics.update(q, dq, with_bias=with_bias, with_gravity=not inertia)
        kp, kv = self._kp_rows, self._kv_rows
        blocks = st.tip_jacobian.tolist()
        force: list[float] = []
        tau: list[float] = []
        for (
            (x0, x1, x2),
            (v0, v1, v2),
            (xd0, xd1, xd2),
            (vd0, vd1, vd2),
            (fd0, fd1, fd2),
            (kp0, kp1, kp2),
            (kv0, kv1, kv2),
            ((j00, j01, j02), (j10, j11, j12), (j20, j21, j22)),
        ) in zip(
            st.tip_position.tolist(),
            st.tip_velocity.tolist(),
            setpoint.position.tolist(),
            setpoint.velocity.tolist(),
            setpoint.force.tolist(),
            kp,
            kv,
            blocks,
            strict=True,
        ):
            # Same operation order as the array form, Kp (x_d - x) + Kv (xd_dot - x_dot) + f.
            f0 = kp0 * (xd0 - x0) + kv0 * (vd0 - v0) + fd0
            f1 = kp1 * (xd1 - x1) + kv1 * (vd1 - v1) + fd1
            f2 = kp2 * (xd2 - x2) + kv2 * (vd2 - v2) + fd2
            force += (f0, f1, f2)
            # J is block diagonal: finger i's joint torques are J_i^T f_i.
            tau += (
                f0 * j00 + f1 * j10 + f2 * j20,
                f0 * j01 + f1 * j11 + f2 * j21,
                f0 * j02 + f1 * j12 + f2 * j22,
            )
        self._last_force = force
        if inertia:
            # qdd_d = J^T (J J^T + lambda^2 I)^-1 (a_d - Jdot qdot); RNEA adds M qdd + C qdot + g.
            accel = setpoint.acceleration.ravel().tolist()
            if with_bias:
                bias = st.tip_acceleration_bias.ravel().tolist()
                accel = [a - b for a, b in zip(accel, bias, strict=True)]
            if any(accel):
                ddq = _damped_least_squares(blocks, accel, self._damping_squared)
                if ddq is None:  # ill-conditioned: only with little damping at a singularity
                    ddq = self._damped_least_squares_numpy(st.jacobian, accel)
                else:
                    ddq = np.array(ddq)
            else:  # holding still or cruising: skip the solve
                ddq = self._zeros
            dynamics = pin.rnea(kinematics.model, kinematics.data, st.q, st.dq, ddq).tolist()
        else:
            dynamics = st.gravity.tolist()
        kd = self.joint_damping_feedforward
        if kd is not self._kd_source:  # set or reassigned: refresh the cached floats
            self._kd_source = kd
            self._kd_list = [0.0] * N_JOINTS if kd is None else np.asarray(kd, float).tolist()
        limit = self.torque_limit
        result = []
        for t, d, k, w in zip(tau, dynamics, self._kd_list, st.dq.tolist(), strict=True):
            t = t + d + k * w  # (+ 0 * w, exactly nothing, when the damping term is off)
            # Clip like numpy (NaN stays NaN and is caught below; +-inf become the limit).
            result.append(limit if t > limit else (-limit if t < -limit else t))
        tau = result
        if not math.isfinite(sum(tau)):  # cannot happen for finite inputs; never emit NaN
            raise ValueError("torques: non-finite result from finite inputs (check gains)")
        return np.array(tau)

    def _damped_least_squares_numpy(
        self, jacobian: NDArray[np.float64], accel: list[float]
    ) -> NDArray[np.float64]:
        """``J^T (J J^T + lambda^2 I)^-1 a`` with LAPACK, least squares if not definite."""
        a = np.array(accel)
        normal = jacobian @ jacobian.T
        normal += self._damping_eye
        _, y, info = _dposv(normal, a)
        if info != 0:
            y = np.linalg.lstsq(normal, a, rcond=None)[0]
        return y @ jacobian


#: Smallest relative Cholesky pivot the float path accepts (ill-conditioned blocks go to LAPACK).
_PIVOT_TOLERANCE = 1e-6


def _damped_least_squares(
    blocks: list[list[list[float]]], accel: list[float], damping_squared: float
) -> list[float] | None:
    """``J_i^T (J_i J_i^T + lambda^2 I)^-1 a_i`` per finger, on Python floats (Cholesky).

    Args:
        blocks: per finger the (3, 3) tip Jacobian block as nested lists [m/rad].
        accel: (9,) tip accelerations, finger-major [m/s^2].
        damping_squared: lambda^2 [m^2].

    Returns:
        (9,) joint accelerations [rad/s^2], or None when a block is not safely positive definite
        (a relative pivot below :data:`_PIVOT_TOLERANCE`, only possible near a singularity with
        little or no damping): the caller then uses the LAPACK path, as before this fast path.
    """
    ddq: list[float] = []
    for i in range(N_FINGERS):
        (j00, j01, j02), (j10, j11, j12), (j20, j21, j22) = blocks[i]
        a0, a1, a2 = accel[3 * i : 3 * i + 3]
        # Normal matrix A = J J^T + lambda^2 I (symmetric), then A = L L^T.
        n00 = j00 * j00 + j01 * j01 + j02 * j02 + damping_squared
        n10 = j10 * j00 + j11 * j01 + j12 * j02
        n20 = j20 * j00 + j21 * j01 + j22 * j02
        n11 = j10 * j10 + j11 * j11 + j12 * j12 + damping_squared
        n21 = j20 * j10 + j21 * j11 + j22 * j12
        n22 = j20 * j20 + j21 * j21 + j22 * j22 + damping_squared
        if not n00 > 0.0:
            return None
        l00 = math.sqrt(n00)
        l10 = n10 / l00
        l20 = n20 / l00
        d11 = n11 - l10 * l10
        if not d11 > _PIVOT_TOLERANCE * n11:
            return None
        l11 = math.sqrt(d11)
        l21 = (n21 - l20 * l10) / l11
        d22 = n22 - l20 * l20 - l21 * l21
        if not d22 > _PIVOT_TOLERANCE * n22:
            return None
        l22 = math.sqrt(d22)
        # Solve L z = a, then L^T y = z.
        z0 = a0 / l00
        z1 = (a1 - l10 * z0) / l11
        z2 = (a2 - l20 * z0 - l21 * z1) / l22
        y2 = z2 / l22
        y1 = (z1 - l21 * y2) / l11
        y0 = (z0 - l10 * y1 - l20 * y2) / l00
        ddq += (
            j00 * y0 + j10 * y1 + j20 * y2,
            j01 * y0 + j11 * y1 + j21 * y2,
            j02 * y0 + j12 * y1 + j22 * y2,
        )
    return ddq
