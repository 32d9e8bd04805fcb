"""Carrying a grasped cuboid: object reference to fingertip setpoints and contact forces.

:class:`HeldObjectCommand` is a :class:`~bt_manip.control.command.FingertipCommand`. At every
control
step it maps the desired object state (a pose trajectory sampled on simulation time) through the
rigid pinch grasp to fingertip targets, velocities and accelerations, and asks the ProxSuite
allocator for contact forces that produce the object's required wrench inside the friction cones
(gravity plus the trajectory's feed-forward acceleration). The impedance springs then correct
small tracking errors, and :meth:`HeldObjectCommand.correct` closes a slow outer loop on the
(delayed) camera pose: an integral offset of the commanded object pose that removes steady-state
error without fighting the camera latency.

**Two sides, messages between them.** The command is written by tree ticks and read by the
control loop, which in real-time mode run on different threads. The tick side never changes the
command's state directly: :meth:`HeldObjectCommand.follow` (a new object path) and
:meth:`HeldObjectCommand.correct` (a camera correction) post messages, and the control side
applies them, in order, at the start of its next :meth:`~HeldObjectCommand.prepare` or
:meth:`~HeldObjectCommand.setpoint` call. The control side owns the per-step state (reference,
offsets, QP warm start); a setpoint is never computed from half a change. In stepped mode the
next setpoint comes right after the tick, so the result is the same as an immediate change. In
real time the loop calls :meth:`~HeldObjectCommand.prepare` after each action it sends, so the
force QP is solved outside the time between an observation and the action that follows it.

Frames: world frame for everything the command returns, object centre as the torque reference
point; quaternions xyzw. The force QP itself is posed in the object frame (its contacts are
constant there) and its answer rotated back to the world.
"""

from __future__ import annotations

import dataclasses
import math
from collections import deque
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from functools import partial

import numpy as np
from numpy.typing import ArrayLike, NDArray

from bt_manip.control.command import N_FINGERS, FingertipSetpoint
from bt_manip.control.forces import ContactForceAllocator, ForceAllocation
from bt_manip.control.motion import (
    DEFAULT_OBJECT_ANGULAR_LIMITS,
    DEFAULT_OBJECT_LINEAR_LIMITS,
    MotionLimits,
    ObjectPath,
    ObjectState,
)
from bt_manip.manipulation.grasp_geometry import PinchGrasp
from bt_manip.task import cuboid
from bt_manip.validators import finite_number, non_negative_number

ObjectReference = Callable[[float], ObjectState]
"""A desired object state as a function of simulation time [s], e.g. a
:class:`~bt_manip.control.motion.ObjectPath`."""


@dataclass(frozen=True)
class FeedbackGains:
    """Gains and bounds of the outer loop on the camera pose.

    Attributes:
        position_rate: integral gain on the position error [1/s]; keep well below
            1 / camera delay (about 11 1/s for 90 ms).
        orientation_rate: integral gain on the long-axis direction error [1/s].
        max_position_offset_m: bound on the accumulated position offset [m].
        max_orientation_offset_rad: bound on the accumulated orientation offset [rad].
        moving_fraction: the rates are scaled by this while the reference moves (the
            estimator lags during accelerations; 0 freezes the loop during motions). 1 by
            default: see :meth:`HeldObjectCommand.correct` for the measured trade-off.
        settle_s: once the reference stands still, the full rates act for this long [s]
            (the stop's transient and the estimator's lag are corrected quickly) ...
        min_rate_fraction: ... and then the rates fall as ``rate / (1 + rate (tau -
            settle_s))`` (``tau``: time the reference has stood still [s]) down to this
            fraction of the full rate. The offset then converges to the *mean* of the camera
            error instead of following its noise (an integrator at a constant rate ``k`` is a
            low-pass of the estimate's noise with bandwidth ``k``: at 2 1/s it left the held
            cuboid about 1 mm off under 2 mm / 2 deg camera noise). 1 keeps the full rate.
        noise_reference_m: ... but never below ``r^2 / (r^2 + s^2)`` of the full rate, ``r``
            this value [m] and ``s`` the RMS change of the observed position from one camera
            frame to the next while the reference stands still (a running mean over about 10
            frames): a clean camera (``s`` of microns) keeps the full rate, so a real slow
            drift is still followed at once, and only a noisy one is averaged.
    """

    position_rate: float = 2.0
    orientation_rate: float = 1.0
    max_position_offset_m: float = 0.02
    max_orientation_offset_rad: float = 0.35
    moving_fraction: float = 1.0
    settle_s: float = 1.0
    min_rate_fraction: float = 0.02
    noise_reference_m: float = 0.0001

    def __post_init__(self) -> None:
        for name in (
            "position_rate",
            "orientation_rate",
            "max_position_offset_m",
            "max_orientation_offset_rad",
            "settle_s",
            "noise_reference_m",
        ):
            non_negative_number(getattr(self, name), f"FeedbackGains.{name}")
        for name in ("moving_fraction", "min_rate_fraction"):
            finite_number(getattr(self, name), f"FeedbackGains.{name}", low=0.0, high=1.0)

    def rate_scale(self, still_s: float | None, jitter_m: float = 0.0) -> float:
        """Factor on the rates after the reference has stood still for ``still_s`` [s]
        (``None``: it moves, giving ``moving_fraction``) with frame-to-frame jitter
        ``jitter_m`` [m] of the observed position (see the attributes)."""
        if still_s is None:
            return self.moving_fraction
        averaging_s = still_s - self.settle_s
        if averaging_s <= 0.0 or self.min_rate_fraction >= 1.0:
            return 1.0
        reference = self.noise_reference_m**2
        clean = reference / (reference + jitter_m**2) if reference > 0.0 else 0.0
        averaging = 1.0 / (1.0 + self.position_rate * averaging_s)
        return max(averaging, self.min_rate_fraction, clean)


JITTER_WEIGHT = 0.1
"""Weight of a new frame in the running mean square of the frame-to-frame jitter (about 10
frames, 1 s at 10 Hz)."""

ON_TABLE_MARGIN_M = 0.001
"""A reference this close to the resting height counts as lying on the table [m]."""


class HeldObjectCommand:
    """Fingertip command that carries a pinched cuboid along an object reference.

    Args:
        grasp: the pinch grasp, contacts in the object frame.
        reference: desired object state as a function of simulation time [s] (change it later
            with :meth:`follow`).
        allocator: contact-force QP.
        object_mass_kg: mass used for the gravity and acceleration feed-forward [kg].
        squeeze_depth_m: how far the tip targets sit inside the faces [m]; the QP's minimum
            normal force already provides the squeeze, so 0 is the usual choice.
        force_period_s: the QP is re-solved when the sample time moved by at least this much [s];
            in between the last forces are reused.
        feedback: outer-loop gains (:meth:`correct`).
        parked_tip: (3,) world position [m] where the idle finger of a two-finger grasp waits
            (no force); required exactly when ``grasp.idle_finger`` is set.

    A two-finger grasp needs an allocator for two contacts (``ContactForceAllocator(...,
    n_contacts=2)``).
    """

    def __init__(
        self,
        grasp: PinchGrasp,
        reference: Callable[[float], ObjectState],
        allocator: ContactForceAllocator,
        *,
        object_mass_kg: float = cuboid.MASS_KG,
        squeeze_depth_m: float = 0.0,
        force_period_s: float = 0.004,
        feedback: FeedbackGains = FeedbackGains(),
        parked_tip: ArrayLike | None = None,
    ) -> None:
        if object_mass_kg <= 0:
            raise ValueError(f"object_mass_kg must be positive, got {object_mass_kg}")
        active = list(grasp.active_fingers)
        if allocator.n_contacts != len(active):
            raise ValueError(
                f"allocator has {allocator.n_contacts} contacts, the grasp touches with "
                f"{len(active)} fingers"
            )
        if (grasp.idle_finger is None) != (parked_tip is None):
            raise ValueError("parked_tip is required for, and only for, a two-finger grasp")
        self._active = list(active)
        self._idle = grasp.idle_finger
        self._parked = None if parked_tip is None else _vector3(parked_tip, "parked_tip").tolist()
        if not callable(reference):
            raise TypeError(
                f"reference must be callable reference(t) -> ObjectState, got {reference!r}"
            )
        self.grasp = grasp
        self._reference = reference
        self._posted_reference = reference  # the tick side's view: the newest posted
        self._inbox: deque[Callable[[], None]] = deque()  # tick side -> control side
        self.allocator = allocator
        self.mass_kg = object_mass_kg
        self.inertia_object = cuboid.inertia_matrix(object_mass_kg)
        self.squeeze_depth_m = squeeze_depth_m
        self.force_period_s = force_period_s
        self.feedback = feedback
        self.position_offset = np.zeros(3)
        self.orientation_offset = np.zeros(3)
        self._still_since: float | None = None  # capture time the reference came to rest [s]
        self._last_frame: tuple[float, NDArray[np.float64]] | None = None  # (capture t, position)
        self._jitter_square = 0.0  # running mean square of the frame-to-frame change [m^2]
        self.last_allocation: ForceAllocation | None = None
        self._last_force_time = -np.inf
        self._tip_centres_object = grasp.tip_centres_object(squeeze_depth_m)
        # Python-float copies of the constant object-frame data for the 1 kHz path.
        self._tips_object_rows = self._tip_centres_object.tolist()
        self._points_object = np.asarray(grasp.points_object, dtype=float)[active]
        self._normals_object = np.asarray(grasp.normals_object, dtype=float)[active]
        self._up_object: tuple[float, float, float] | None = None  # set at the first allocation
        self._inertia_diagonal = np.diag(self.inertia_object).tolist()
        self._gravity = cuboid.GRAVITY.tolist()
        self._forces: NDArray[np.float64] | None = None  # read-only copy of the last QP forces

    @property
    def reference(self) -> ObjectReference:
        """The object reference the control side follows now (read-only: use :meth:`follow`)."""
        return self._reference

    def follow(self, reference: ObjectReference) -> None:
        """Follow ``reference`` from the next control step on (a message; see the module doc).

        Args:
            reference: desired object state as a function of simulation time [s], world frame,
                e.g. ``ObjectPath(now, start, waypoints, linear_limits, angular_limits)``. The
                outer-loop offsets carry over, so the object does not jump.
        """
        if not callable(reference):
            raise TypeError(
                f"follow() needs a callable reference(t) -> ObjectState, got {reference!r}"
            )
        self._posted_reference = reference
        self._inbox.append(partial(self._set_reference, reference))

    def _set_reference(self, reference: ObjectReference) -> None:
        """Control side of :meth:`follow`: a new reference starts at the full outer-loop rate."""
        self._reference = reference
        self._still_since = None

    def follow_waypoints(
        self,
        now: float,
        waypoints: Sequence[tuple[ArrayLike, ArrayLike]],
        linear_limits: MotionLimits = DEFAULT_OBJECT_LINEAR_LIMITS,
        angular_limits: MotionLimits = DEFAULT_OBJECT_ANGULAR_LIMITS,
    ) -> ObjectPath:
        """Carry the object from where it is commanded to be at ``now`` through ``waypoints``.

        Builds the :class:`~bt_manip.control.motion.ObjectPath` (Ruckig segments, at rest at each
        waypoint) from the reference pose at ``now`` (the newest one posted, so a path posted
        earlier in the same tick is continued, not skipped) and posts it with :meth:`follow`.

        Args:
            now: simulation time the path starts at [s].
            waypoints: object poses (position (3,) [m], orientation (4,) xyzw), world frame.
            linear_limits: Ruckig limits of the object centre's motion, per axis.
            angular_limits: Ruckig limits of the rotation angle.

        Returns:
            The path, e.g. for ``path.finished(t)`` and ``path.end_time`` [s].
        """
        start = self._posted_reference(now)
        path = ObjectPath(
            now,
            (np.asarray(start.position, dtype=float), np.asarray(start.orientation, dtype=float)),
            waypoints,
            linear_limits,
            angular_limits,
        )
        self.follow(path)
        return path

    @property
    def pending_messages(self) -> int:
        """Messages posted by the tick side that the control side has not applied yet."""
        return len(self._inbox)

    def apply_messages(self) -> None:
        """Apply the posted messages in order (control side; :meth:`setpoint` calls it)."""
        inbox = self._inbox
        while inbox:
            inbox.popleft()()

    @property
    def position_offset(self) -> NDArray[np.float64]:
        """(3,) outer-loop offset added to the reference position, world frame [m] (read-only;
        assign a new vector to change it)."""
        return self._position_offset

    @position_offset.setter
    def position_offset(self, value: ArrayLike) -> None:
        offset = _vector3(value, "position_offset")
        self._position_offset = offset
        self._position_offset_list = offset.tolist()

    @property
    def orientation_offset(self) -> NDArray[np.float64]:
        """(3,) outer-loop rotation vector, world frame [rad]: the commanded orientation is
        ``exp(offset) * reference`` (read-only; assign a new vector to change it)."""
        return self._orientation_offset

    @orientation_offset.setter
    def orientation_offset(self, value: ArrayLike) -> None:
        offset = _vector3(value, "orientation_offset")
        self._orientation_offset = offset
        # Cached as a unit quaternion (None for the identity); the 1 kHz path composes with it.
        self._offset_quaternion = _rotvec_quaternion(offset.tolist())

    def commanded_pose(self, t: float) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Return the commanded object pose (reference plus outer-loop offset) at time ``t``.

        Returns:
            ``(position, orientation)``: (3,) world frame [m] and (4,) unit quaternion xyzw.
        """
        state = self._reference(t)
        position, quaternion = self._offset_pose(state.position, state.orientation)
        return np.array(position), np.array(quaternion)

    def _offset_pose(
        self, position: ArrayLike, orientation: ArrayLike
    ) -> tuple[list[float], list[float]]:
        """Reference pose plus the offset: position [m] and unit quaternion xyzw, Python floats.

        The quaternion is ``offset * normalise(orientation)`` (the offset acts in the world frame).
        """
        px, py, pz = _floats(position)
        ox, oy, oz = self._position_offset_list
        x, y, z, w = _floats(orientation)
        norm = math.sqrt(x * x + y * y + z * z + w * w)
        if not (norm > 0.0 and math.isfinite(norm)):
            raise ValueError(
                f"reference orientation must be a finite non-zero quaternion (x, y, z, w), "
                f"got {[x, y, z, w]}"
            )
        x, y, z, w = x / norm, y / norm, z / norm, w / norm
        offset = self._offset_quaternion
        if offset is not None:  # Hamilton product offset * q
            ax, ay, az, aw = offset
            x, y, z, w = (
                aw * x + w * ax + (ay * z - az * y),
                aw * y + w * ay + (az * x - ax * z),
                aw * z + w * az + (ax * y - ay * x),
                aw * w - ax * x - ay * y - az * z,
            )
            norm = math.sqrt(x * x + y * y + z * z + w * w)
            x, y, z, w = x / norm, y / norm, z / norm, w / norm
        return [px + ox, py + oy, pz + oz], [x, y, z, w]

    def setpoint(self, t: float) -> FingertipSetpoint:
        """Fingertip targets, velocities, accelerations and contact forces at time ``t`` [s].

        World frame: tip centres [m], velocities [m/s], accelerations [m/s^2] of the rigidly
        carried grasp, and the contact forces [N] of the last QP solve (re-solved every
        ``force_period_s``).
        """
        # Runs at 1 kHz: rigid-body kinematics on Python floats (numpy and scipy calls on (3,)
        # and (3, 3) arrays are slow inside the simulation loop: docs/performance.md).
        if self._inbox:
            self.apply_messages()
        state = self._reference(t)
        position, quaternion = self._offset_pose(state.position, state.orientation)
        rotation = _quaternion_matrix(quaternion)
        (r00, r01, r02), (r10, r11, r12), (r20, r21, r22) = rotation
        px, py, pz = position
        vx, vy, vz = _floats(state.linear_velocity)
        wx, wy, wz = omega = _floats(state.angular_velocity)
        ax, ay, az = _floats(state.linear_acceleration)
        bx, by, bz = alpha = _floats(state.angular_acceleration)
        spinning = wx != 0.0 or wy != 0.0 or wz != 0.0
        turning = bx != 0.0 or by != 0.0 or bz != 0.0
        # Flat finger-major rows: tips (9), velocities (9), accelerations (9).
        tips: list[float] = []
        velocity: list[float] = []
        acceleration: list[float] = []
        for cx, cy, cz in self._tips_object_rows:
            # lever = R c: tip centre minus object centre, world frame.
            lx = r00 * cx + r01 * cy + r02 * cz
            ly = r10 * cx + r11 * cy + r12 * cz
            lz = r20 * cx + r21 * cy + r22 * cz
            tips += (lx + px, ly + py, lz + pz)
            tip_ax, tip_ay, tip_az = ax, ay, az
            if spinning:  # v + w x l, and the centripetal w x (w x l)
                ux, uy, uz = wy * lz - wz * ly, wz * lx - wx * lz, wx * ly - wy * lx
                velocity += (vx + ux, vy + uy, vz + uz)
                tip_ax, tip_ay, tip_az = (
                    wy * uz - wz * uy,
                    wz * ux - wx * uz,
                    wx * uy - wy * ux,
                )
                if turning:
                    tip_ax = ax + (by * lz - bz * ly) + tip_ax
                    tip_ay = ay + (bz * lx - bx * lz) + tip_ay
                    tip_az = az + (bx * ly - by * lx) + tip_az
                else:
                    tip_ax, tip_ay, tip_az = ax + tip_ax, ay + tip_ay, az + tip_az
            else:
                velocity += (vx, vy, vz)
                if turning:  # a + alpha x l
                    tip_ax = ax + (by * lz - bz * ly)
                    tip_ay = ay + (bz * lx - bx * lz)
                    tip_az = az + (bx * ly - by * lx)
            acceleration += (tip_ax, tip_ay, tip_az)
        if self._idle is not None:  # the idle finger waits at its parked position
            i = 3 * self._idle
            tips[i : i + 3] = self._parked
            velocity[i : i + 3] = (0.0, 0.0, 0.0)
            acceleration[i : i + 3] = (0.0, 0.0, 0.0)
        if self._forces_due(t):
            self._solve_forces(t, position, rotation, state, omega, alpha)
        values = tips + velocity + acceleration
        if not math.isfinite(sum(values)):  # NaN/inf in the reference (or an overflow)
            # The validating constructor raises the usual ValueError naming the field.
            return FingertipSetpoint(tips, velocity, self._forces, acceleration)
        rows = np.array(values).reshape(3, N_FINGERS, 3)  # one array, three (3, 3) views
        return FingertipSetpoint.trusted(rows[0], rows[1], self._forces, rows[2])

    def prepare(self, t: float) -> None:
        """Off the action's path: apply the posted messages and, when the force QP is due at
        ``t`` [s], solve it now (the real-time loop calls this after it has sent an action, with
        the sample time of its next :meth:`setpoint`; see
        :class:`~bt_manip.control.command.PreparedCommand`).

        The QP then sees the offsets of the messages applied here; a correction posted between
        this call and the setpoint moves the tips at once and the forces at the next solve,
        ``force_period_s`` later, as between any two solves.
        """
        if self._inbox:
            self.apply_messages()
        if not self._forces_due(t):
            return
        state = self._reference(t)
        position, quaternion = self._offset_pose(state.position, state.orientation)
        rotation = _quaternion_matrix(quaternion)
        omega, alpha = _floats(state.angular_velocity), _floats(state.angular_acceleration)
        self._solve_forces(t, position, rotation, state, omega, alpha)

    def _forces_due(self, t: float) -> bool:
        """True when the sample time ``t`` [s] needs a new QP solve."""
        return t - self._last_force_time >= self.force_period_s or self.last_allocation is None

    def _solve_forces(
        self,
        t: float,
        position: list[float],
        rotation: list[list[float]],
        state: ObjectState,
        omega: list[float],
        alpha: list[float],
    ) -> None:
        """Solve the QP for the commanded pose at ``t`` [s] and keep its forces, (3, 3) world
        frame [N] (zero rows for an idle finger), for the setpoints until the next solve."""
        self.last_allocation = self._allocate(position, rotation, state, omega, alpha)
        forces = np.zeros((N_FINGERS, 3))
        forces[self._active] = self.last_allocation.forces
        forces.setflags(write=False)  # shared by the setpoints until the next solve
        self._forces = forces
        self._last_force_time = t

    def _allocate(
        self,
        position: list[float],
        rotation: list[list[float]],
        state: ObjectState,
        omega: list[float],
        alpha: list[float],
    ) -> ForceAllocation:
        """QP forces for the wrench of the reference motion: gravity, linear and angular
        acceleration (``I_w alpha + omega x I_w omega``, ``I_w = R I R^T``), world frame."""
        m = self.mass_kg
        ax, ay, az = _floats(state.linear_acceleration)
        gx, gy, gz = self._gravity
        wrench = [m * (ax - gx), m * (ay - gy), m * (az - gz), 0.0, 0.0, 0.0]
        if any(omega) or any(alpha):
            diagonal = self._inertia_diagonal  # I_w[r][c] = sum_k R[r][k] I_k R[c][k]
            inertia_world = [
                [
                    sum(rotation[r][k] * diagonal[k] * rotation[c][k] for k in range(3))
                    for c in range(3)
                ]
                for r in range(3)
            ]
            (i00, i01, i02), (i10, i11, i12), (i20, i21, i22) = inertia_world
            wx, wy, wz = omega
            bx, by, bz = alpha
            hx = i00 * wx + i01 * wy + i02 * wz  # angular momentum / 1 s: I_w omega
            hy = i10 * wx + i11 * wy + i12 * wz
            hz = i20 * wx + i21 * wy + i22 * wz
            wrench[3] = i00 * bx + i01 * by + i02 * bz + (wy * hz - wz * hy)
            wrench[4] = i10 * bx + i11 * by + i12 * bz + (wz * hx - wx * hz)
            wrench[5] = i20 * bx + i21 * by + i22 * bz + (wx * hy - wy * hx)
        # The QP is posed in the object frame, where the contacts are constant for the whole
        # grasp, so its explicit active-set laws (bt_manip.control.active_set) stay valid from tick
        # to
        # tick. The pyramids' first edge is turned towards the world's up direction as it was
        # at the first allocation and then turns with the object.
        if self._up_object is None:
            self._up_object = (rotation[2][0], rotation[2][1], rotation[2][2])  # R^T e_z
        (r00, r01, r02), (r10, r11, r12), (r20, r21, r22) = rotation
        fx, fy, fz, tx, ty, tz = wrench  # world -> object: R^T F, R^T tau (about the centre)
        wrench_object = [
            r00 * fx + r10 * fy + r20 * fz,
            r01 * fx + r11 * fy + r21 * fz,
            r02 * fx + r12 * fy + r22 * fz,
            r00 * tx + r10 * ty + r20 * tz,
            r01 * tx + r11 * ty + r21 * tz,
            r02 * tx + r12 * ty + r22 * tz,
        ]
        allocation = self.allocator.allocate(
            self._points_object,
            self._normals_object,
            wrench_object,
            _ORIGIN,
            up=self._up_object,
        )
        # Back to the world frame: the forces and the wrench error (force and torque parts).
        rotation_array = np.array(rotation)
        error = allocation.wrench_error.reshape(2, 3) @ rotation_array.T
        return dataclasses.replace(
            allocation,
            forces=allocation.forces @ rotation_array.T,
            wrench_error=error.reshape(6),
        )

    def correct(
        self,
        capture_time_s: float,
        observed_position: NDArray[np.float64],
        observed_orientation: NDArray[np.float64],
        dt_s: float,
    ) -> None:
        """Integrate the camera-pose error into the commanded-pose offset (a message: applied by
        the control side at its next step, see the module doc).

        The observation is compared with the reference *at the time the frame was captured*, so
        the camera delay does not show up as an error. Frames captured while the reference moves
        count at ``feedback.moving_fraction`` of the rate (default 1), as the estimator's own
        filter lag then reads as an error too. Once the reference stands still the full rate
        acts for ``feedback.settle_s`` and then falls like ``1 / time`` (a running mean of the
        error) to ``feedback.min_rate_fraction`` of it (:meth:`FeedbackGains.rate_scale`), so
        camera noise is averaged out of the hold instead of being integrated into it.

        Args:
            capture_time_s: simulation time at which the camera frame was taken [s].
            observed_position: estimated object centre, world frame [m].
            observed_orientation: estimated orientation, xyzw.
            dt_s: time since the previous correction [s].
        """
        # The reference-dependent part (scipy rotations) is computed here, on the tick side,
        # against the newest posted reference; the control side only integrates (cheap).
        state = self._posted_reference(capture_time_s)
        observed_position = np.array(observed_position, dtype=float)
        position_error = np.asarray(state.position) - observed_position
        desired_axis = cuboid.long_axis(state.orientation)
        observed_axis = cuboid.long_axis(np.asarray(observed_orientation, dtype=float))
        axis_error = cuboid.rotation_between(observed_axis, desired_axis).as_rotvec()
        if self._idle is not None:
            # Two contacts cannot turn the cuboid about the line between them: do not wind up.
            pinch = cuboid.rotation_matrix(state.orientation) @ np.asarray(self._normals_object[0])
            axis_error = axis_error - np.dot(axis_error, pinch) * pinch
        self._inbox.append(
            partial(
                self._apply_correction,
                _CameraError(
                    capture_time_s=float(capture_time_s),
                    observed_position=observed_position,
                    position_error=position_error,
                    axis_error=axis_error,
                    moving=_is_moving(state),
                    on_table=bool(state.position[2] <= cuboid.RESTING_HEIGHT_M + ON_TABLE_MARGIN_M),
                ),
                float(dt_s),
            )
        )

    def _track_jitter(self, capture_time_s: float, observed_position: NDArray[np.float64]) -> None:
        """Running mean square of the observed position's change between camera frames (new
        capture times only), while the reference stands still."""
        last = self._last_frame
        if last is not None and capture_time_s > last[0]:
            change = float(np.sum((observed_position - last[1]) ** 2))
            self._jitter_square += JITTER_WEIGHT * (change - self._jitter_square)
        if last is None or capture_time_s > last[0]:
            self._last_frame = (capture_time_s, observed_position)

    def _apply_correction(self, error: _CameraError, dt_s: float) -> None:
        """Control side of :meth:`correct`: integrate ``error`` over ``dt_s`` [s].

        The rate while the reference moves, and after it stops, is the trade-off measured in
        ``docs/control.md`` (camera outer loop): the estimator's lag reads as an error during
        motions, but a lower rate leaves the lift's rolling offset to the hold.
        """
        gains = self.feedback
        if error.moving:
            self._still_since = None
            self._last_frame = None
            still_s = None
        else:
            if self._still_since is None:
                self._still_since = error.capture_time_s
                self._jitter_square = 0.0
            still_s = max(error.capture_time_s - self._still_since, 0.0)
            self._track_jitter(error.capture_time_s, error.observed_position)
        dt_s *= gains.rate_scale(still_s, math.sqrt(self._jitter_square))
        offset = self.position_offset + gains.position_rate * dt_s * error.position_error
        if error.on_table:
            # On the table the table sets the height: integrating z would press the cuboid
            # into it and tip it over. Let the z offset relax instead.
            offset[2] = self.position_offset[2] * max(0.0, 1.0 - gains.position_rate * dt_s)
        self.position_offset = _clip_norm(offset, gains.max_position_offset_m)
        self.orientation_offset = _clip_norm(
            self.orientation_offset + gains.orientation_rate * dt_s * error.axis_error,
            gains.max_orientation_offset_rad,
        )


@dataclass(frozen=True)
class _CameraError:
    """One camera correction as the tick side measured it (world frame).

    Attributes:
        capture_time_s: capture time of the camera frame [s].
        observed_position: (3,) the estimate's centre [m].
        position_error: (3,) reference minus estimate, at the capture time [m].
        axis_error: (3,) rotation vector turning the observed long axis onto the reference's
            [rad] (its component about the pinch line removed for a two-finger grasp).
        moving: the reference moved at the capture time.
        on_table: the reference lay on the table at the capture time.
    """

    capture_time_s: float
    observed_position: NDArray[np.float64]
    position_error: NDArray[np.float64]
    axis_error: NDArray[np.float64]
    moving: bool
    on_table: bool


#: The object-frame origin, the torque reference point of the object-frame force QP [m].
_ORIGIN = np.zeros(3)


def _is_moving(state: ObjectState, tolerance: float = 1e-6) -> bool:
    """True when the reference has a linear [m/s] or angular [rad/s] velocity."""
    return bool(
        np.abs(state.linear_velocity).max(initial=0.0) > tolerance
        or np.abs(state.angular_velocity).max(initial=0.0) > tolerance
    )


def _floats(value: ArrayLike) -> list[float]:
    """A flat vector as a list of Python floats (fast for a float ndarray)."""
    if type(value) is np.ndarray and value.dtype == np.float64:
        return value.tolist()
    return np.asarray(value, dtype=float).ravel().tolist()


def _vector3(value: ArrayLike, name: str) -> NDArray[np.float64]:
    """A finite (3,) float vector, read-only, or a ValueError naming ``name``."""
    array = np.array(value, dtype=float)
    if array.shape != (3,) or not np.isfinite(array).all():
        raise ValueError(f"{name} must be 3 finite numbers, got {value!r}")
    array.setflags(write=False)
    return array


def _rotvec_quaternion(rotvec: list[float]) -> tuple[float, float, float, float] | None:
    """Unit quaternion xyzw of a rotation vector [rad] (as scipy's ``from_rotvec``), None for 0."""
    x, y, z = rotvec
    angle = math.sqrt(x * x + y * y + z * z)
    if angle == 0.0:
        return None
    if angle <= 1e-3:  # Taylor series of sin(angle / 2) / angle
        angle2 = angle * angle
        scale = 0.5 - angle2 / 48.0 + angle2 * angle2 / 3840.0
    else:
        scale = math.sin(angle / 2.0) / angle
    return (x * scale, y * scale, z * scale, math.cos(angle / 2.0))


def _quaternion_matrix(quaternion: list[float]) -> list[list[float]]:
    """(3, 3) rotation matrix (object to world, nested lists) of a unit quaternion xyzw."""
    x, y, z, w = quaternion
    x2, y2, z2, w2 = x * x, y * y, z * z, w * w
    xy, zw, xz, yw, yz, xw = x * y, z * w, x * z, y * w, y * z, x * w
    return [
        [x2 - y2 - z2 + w2, 2.0 * (xy - zw), 2.0 * (xz + yw)],
        [2.0 * (xy + zw), -x2 + y2 - z2 + w2, 2.0 * (yz - xw)],
        [2.0 * (xz - yw), 2.0 * (yz + xw), -x2 - y2 + z2 + w2],
    ]


def _clip_norm(vector: NDArray[np.float64], bound: float) -> NDArray[np.float64]:
    norm = float(np.linalg.norm(vector))
    return vector if norm <= bound else vector * (bound / norm)
