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
(setpoints are finite by construction, see :class:`bt_manip.control.command.FingertipSetpoint`). It
never returns NaN; the caller (runner) decides how to stop safely.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike, NDArray
from scipy.linalg.lapack import dposv as _dposv

from bt_manip.control.chain_kernels import cartesian_law, finish_torques
from bt_manip.control.command import FingertipSetpoint
from bt_manip.control.kinematics import TriFingerKinematics
from bt_manip.control.robot import (
    JOINT_LIMIT_GUARD_RAD,
    N_FINGERS,
    N_JOINTS,
    SAFETY_KD,
    TORQUE_LIMIT_NM,
)
from bt_manip.validators import finite_array, non_negative_number, positive_number


def _per_finger_gain(value: ArrayLike, name: str) -> NDArray[np.float64]:
    """Broadcast a scalar, (3,) per-axis or (3, 3) per-finger-per-axis gain to (3, 3)."""
    shape = np.shape(value)
    if shape not in ((), (3,), (N_FINGERS, 3)):
        raise ValueError(f"{name} must be a scalar, (3,) or (3, 3), got shape {shape}")
    array = finite_array(value, shape, name)
    if (array < 0).any():
        raise ValueError(f"{name} must be >= 0, got {array.tolist()}")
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
            [N m s/rad]; default :data:`bt_manip.control.robot.SAFETY_KD` (what SimFinger
            subtracts). None disables.
        inertia_feedforward: feed ``M qdd_d + C qdot`` forward from the setpoint acceleration.
        acceleration_bias: include ``Jdot qdot`` in ``qdd_d`` (costs a second-order FK pass per
            tick and cuts the residual free-space error; both measured in docs/control.md). Only
            used with ``inertia_feedforward``.
        torque_limit: symmetric joint torque clip [N m].
        ik_damping: damping lambda of the least-squares ``J^-1`` in the inertia term [m].
        joint_limit_margin: width of the joint-limit guard band inside each joint limit [rad]
            (0 disables the guard). In the band the torque may not push towards the limit;
            at depth ``s`` into the band it pushes away with at least
            ``joint_limit_stiffness * s - joint_limit_damping * dq_towards`` [N m]. Without it a
            target out of reach drives joints into pybullet's soft limits (how far:
            docs/control.md).
        joint_limit_stiffness: guard stiffness [N m/rad] (0.4 N m at the limit by default).
        joint_limit_damping: guard damping [N m s/rad].
        joint_limit_lookahead_s: the guard judges where a joint will be after this long at its
            current speed [s], so that a fast joint starts braking before the band (0.02 s
            still let a joint arriving at 9.8 rad/s overshoot by 0.7-1.8 mrad; 0.04 s kept it
            8.7 mrad inside).
    """

    def __init__(
        self,
        kinematics: TriFingerKinematics,
        gains: ImpedanceGains | None = None,
        *,
        joint_damping_feedforward: ArrayLike | None = SAFETY_KD,
        inertia_feedforward: bool = True,
        acceleration_bias: bool = False,
        torque_limit: float = TORQUE_LIMIT_NM,
        ik_damping: float = 1e-3,
        joint_limit_margin: float = JOINT_LIMIT_GUARD_RAD,
        joint_limit_stiffness: float = 40.0,
        joint_limit_damping: float = 0.02,
        joint_limit_lookahead_s: float = 0.04,
    ) -> None:
        if not isinstance(kinematics, TriFingerKinematics):
            raise TypeError(f"kinematics must be a TriFingerKinematics, got {type(kinematics)}")
        if gains is None:
            gains = ImpedanceGains()
        if not isinstance(gains, ImpedanceGains):
            raise TypeError(f"gains must be ImpedanceGains, got {type(gains)}")
        positive_number(torque_limit, "torque_limit")
        non_negative_number(ik_damping, "ik_damping")
        self.kinematics = kinematics
        self.gains = gains
        self.inertia_feedforward = bool(inertia_feedforward)
        self.acceleration_bias = bool(acceleration_bias) and self.inertia_feedforward
        self.torque_limit = float(torque_limit)
        if joint_damping_feedforward is None:
            self.joint_damping_feedforward = None
        else:
            kd = np.broadcast_to(np.array(joint_damping_feedforward, dtype=float), (N_JOINTS,))
            kd = finite_array(kd, (N_JOINTS,), "joint_damping_feedforward")
            if (kd < 0).any():
                raise ValueError(f"joint_damping_feedforward must be >= 0, got {kd.tolist()}")
            self.joint_damping_feedforward = kd.copy()
            self.joint_damping_feedforward.setflags(write=False)  # reassign to change it
        self._kd_source: object = ()  # never the attribute: the first tick fills the cache
        self._kd_array = np.zeros(N_JOINTS)
        self._kp = np.ascontiguousarray(gains.kp)
        self._kv = np.ascontiguousarray(gains.kv)
        self._damping_squared = ik_damping**2
        self._damping_eye = self._damping_squared * np.eye(N_JOINTS)
        # Per-tick buffers of the compiled kernels (the returned torques are a copy).
        self._force = np.zeros((N_FINGERS, 3))
        self._tau = np.zeros(N_JOINTS)
        self._ddq = np.zeros(N_JOINTS)
        for name, value in (
            ("joint_limit_margin", joint_limit_margin),
            ("joint_limit_stiffness", joint_limit_stiffness),
            ("joint_limit_damping", joint_limit_damping),
            ("joint_limit_lookahead_s", joint_limit_lookahead_s),
        ):
            non_negative_number(value, name)
        self.joint_limit_margin = float(joint_limit_margin)
        self.joint_limit_stiffness = float(joint_limit_stiffness)
        self.joint_limit_damping = float(joint_limit_damping)
        self.joint_limit_lookahead_s = float(joint_limit_lookahead_s)
        self._joint_lower = np.ascontiguousarray(kinematics.JOINT_LOWER, dtype=float)
        self._joint_upper = np.ascontiguousarray(kinematics.JOINT_UPPER, dtype=float)

    @property
    def last_cartesian_force(self) -> NDArray[np.float64]:
        """(3, 3) Cartesian force command of the last tick, world frame [N] (for logging).

        ``Kp (x_d - x) + Kv (xd_dot - x_dot) + f_j`` per finger (a fresh array per access).
        """
        return self._force.copy()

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
        # Implementation note: the arithmetic runs in two compiled kernels
        # (bt_manip.control.chain_kernels) around pinocchio's RNEA: inside the simulation loop every
        # Python-level numpy call is expensive (a pybullet step evicts the caches; docs/control.md,
        # "Performance"), whereas the whole law is a few hundred float operations.
        if not isinstance(setpoint, FingertipSetpoint):
            raise TypeError(f"setpoint must be a FingertipSetpoint, got {type(setpoint)}")
        inertia = self.inertia_feedforward
        with_bias = self.acceleration_bias
        kinematics = self.kinematics
        st = kinematics.update(q, dq, with_bias=with_bias, with_gravity=not inertia)
        acceleration = setpoint.acceleration
        if with_bias:
            acceleration = acceleration - st.tip_acceleration_bias
        tau, ddq = self._tau, self._ddq
        solved = cartesian_law(
            st.tip_position,
            st.tip_velocity,
            st.jacobian,
            _contiguous(setpoint.position),
            _contiguous(setpoint.velocity),
            _contiguous(setpoint.force),
            _contiguous(acceleration),
            self._kp,
            self._kv,
            self._damping_squared,
            _PIVOT_TOLERANCE,
            self._force,
            tau,
            ddq,
        )
        if inertia:
            # qdd_d = J^T (J J^T + lambda^2 I)^-1 (a_d - Jdot qdot); RNEA adds M qdd + C qdot + g.
            if solved < 0:  # ill-conditioned: only with little damping at a singularity
                ddq = self._damped_least_squares_numpy(st.jacobian, acceleration.ravel().tolist())
            dynamics = pin.rnea(kinematics.model, kinematics.data, st.q, st.dq, ddq)
        else:
            dynamics = st.gravity
        kd = self.joint_damping_feedforward
        if kd is not self._kd_source:  # set or reassigned: refresh the cached array
            self._kd_source = kd
            self._kd_array = np.zeros(N_JOINTS) if kd is None else np.array(kd, dtype=float)
        if not finish_torques(
            tau,
            dynamics,
            self._kd_array,
            st.q,
            st.dq,
            self._joint_lower,
            self._joint_upper,
            self.joint_limit_margin,
            self.joint_limit_stiffness,
            self.joint_limit_damping,
            self.joint_limit_lookahead_s,
            self.torque_limit,
        ):
            # cannot happen for finite inputs; never emit NaN
            raise ValueError("torques: non-finite result from finite inputs (check gains)")
        return tau.copy()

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


#: Smallest relative Cholesky pivot the compiled path accepts (ill-conditioned blocks go to
#: LAPACK).
_PIVOT_TOLERANCE = 1e-6


def _contiguous(array: NDArray[np.float64]) -> NDArray[np.float64]:
    """``array`` as a C-contiguous float64 array (no copy when it already is one)."""
    if array.flags.c_contiguous and array.dtype == np.float64:
        return array
    return np.ascontiguousarray(array, dtype=np.float64)
