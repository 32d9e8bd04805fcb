"""Pinch grasps on the cuboid: contact points, finger assignment and fingertip targets.

A pinch grasp puts one fingertip on the centre of one long side face and two fingertips on the
opposite side face, at +-``pair_offset_m`` along the long axis (object y). The squeeze runs along
the *pinch axis*: the horizontal short axis of a cuboid lying on the table.

Frames: contact points and inward normals are stored in the object frame (origin at the cuboid's
centre); helpers map them to the world frame for a given object pose (position [m], orientation
xyzw). Fingertip *centres* sit ``tip_radius_m`` outward from the contact points.
"""

from __future__ import annotations

import itertools
from collections.abc import Iterable
from dataclasses import dataclass, field, replace

import numpy as np
from numpy.typing import NDArray

from bt_manip.control.robot import EFFECTIVE_TIP_RADIUS_M, JOINT_LIMIT_GUARD_RAD
from bt_manip.task import cuboid


@dataclass(frozen=True)
class GraspConfig:
    """Geometry of the pinch grasp.

    Attributes:
        tip_radius_m: effective fingertip radius [m]; tip centres sit this far out of the faces.
        pair_offset_m: offset of the two paired fingertips from the face centre along the long
            axis [m] (the seed team used 0.02).
        contact_height_m: height of the contacts above the cuboid's centre, along world up while
            it lies on the table [m]. 0.003 puts the tip centres at z = 0.013 m, clear of the
            table (a centre at z = 0.010 presses into it).
        standoff_m: distance of the approach stand-off point from the face, along the outward
            normal [m].
        approach_height_m: world height of the tips while they travel over the object [m].
    """

    tip_radius_m: float = EFFECTIVE_TIP_RADIUS_M
    pair_offset_m: float = 0.02
    contact_height_m: float = 0.003
    standoff_m: float = 0.035
    approach_height_m: float = 0.06

    def __post_init__(self) -> None:
        checks = {
            "tip_radius_m": 0.0 < self.tip_radius_m < 0.05,
            "pair_offset_m": 0.0 <= self.pair_offset_m < cuboid.HALF_SIZE_M[1],
            "contact_height_m": abs(self.contact_height_m) < cuboid.HALF_SIZE_M[0],
            "standoff_m": 0.0 < self.standoff_m < 0.2,
            "approach_height_m": 0.02 < self.approach_height_m < 0.25,
        }
        for name, ok in checks.items():
            if not ok:
                raise ValueError(f"GraspConfig.{name} out of range: {getattr(self, name)!r}")


PARKED_JOINT_POSITION = np.array([0.0, 1.2, -2.0])
"""Joint positions (upper, middle, lower) of a finger that takes no part in a grasp [rad]: its
tip rests about 12 cm up and out, above every goal height."""


def parked_tip_position(kinematics, finger: int) -> NDArray[np.float64]:  # noqa: ANN001
    """World position [m] of ``finger``'s tip at :data:`PARKED_JOINT_POSITION`."""
    q = np.array(kinematics.DEFAULT_Q, dtype=float)
    q[3 * finger : 3 * finger + 3] = PARKED_JOINT_POSITION
    return np.array(kinematics.tip_positions(q)[finger])


@dataclass(frozen=True)
class PinchGrasp:
    """Object-frame contacts, one row per finger (finger 0, 120, 240).

    Three-finger pinch: one tip on one long side face, two on the opposite face. Two-finger
    (antipodal) pinch: one tip at the centre of each long side face; ``idle_finger`` then names
    the finger that does not touch (its rows are zero and must be ignored). A two-finger pinch
    cannot resist a turn about the line between its contacts: with the contacts above the
    centre the cuboid hangs from them like a pendulum, fine for carrying, not for tilting.

    Attributes:
        points_object: (3, 3) contact points on the faces, object frame [m].
        normals_object: (3, 3) unit normals pointing *into* the object, object frame.
        single_finger: index of the finger alone on its face.
        tip_radius_m: fingertip radius used for the tip-centre offsets [m].
        idle_finger: the finger without a contact, or ``None`` for a three-finger pinch.
    """

    points_object: NDArray[np.float64]
    normals_object: NDArray[np.float64]
    single_finger: int
    tip_radius_m: float = EFFECTIVE_TIP_RADIUS_M
    idle_finger: int | None = None

    @property
    def active_fingers(self) -> tuple[int, ...]:
        """Indices of the fingers that touch the object."""
        return tuple(f for f in range(3) if f != self.idle_finger)

    def contacts_world(
        self, position: NDArray[np.float64], orientation_xyzw: NDArray[np.float64]
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Return contact points (3, 3) [m] and inward normals (3, 3), world frame."""
        rot = cuboid.rotation_matrix(orientation_xyzw)
        return self.points_object @ rot.T + position, self.normals_object @ rot.T

    def tip_centres_object(self, depth_m: float = 0.0) -> NDArray[np.float64]:
        """Return fingertip centres in the object frame [m].

        Args:
            depth_m: how far the centres are pushed past the contact, into the object [m]
                (positive squeezes; the impedance spring then presses the face).
        """
        return self.points_object - (self.tip_radius_m - depth_m) * self.normals_object

    def tip_centres_world(
        self,
        position: NDArray[np.float64],
        orientation_xyzw: NDArray[np.float64],
        depth_m: float = 0.0,
        standoff_m: float = 0.0,
    ) -> NDArray[np.float64]:
        """Return fingertip centres (3, 3) in the world frame [m].

        Args:
            position: object centre, world frame [m].
            orientation_xyzw: object orientation.
            depth_m: squeeze depth past the contact [m].
            standoff_m: extra distance out of the face along the outward normal [m].
        """
        rot = cuboid.rotation_matrix(orientation_xyzw)
        local = self.tip_centres_object(depth_m - standoff_m)
        return local @ rot.T + position


@dataclass(frozen=True)
class GraspCandidate:
    """A pinch grasp with its finger assignment checked at one or more object poses.

    Attributes:
        grasp: the contacts.
        joint_positions: (9,) IK solution at the contact, first checked pose.
        cost: lower is better (joint travel from the current configuration plus limit margins).
        standoff_m: reachable stand-off distance out of the faces for the approach [m].
    """

    grasp: PinchGrasp
    joint_positions: NDArray[np.float64]
    cost: float
    standoff_m: float = 0.035


@dataclass
class GraspSearchReport:
    """Why each assignment was rejected, for failure messages."""

    tried: int = 0
    rejected: dict[str, int] = field(default_factory=dict)

    def reject(self, reason: str) -> None:
        self.rejected[reason] = self.rejected.get(reason, 0) + 1

    def summary(self) -> str:
        parts = ", ".join(f"{count} {reason}" for reason, count in sorted(self.rejected.items()))
        return f"{self.tried} finger assignments tried: {parts or 'none rejected'}"


def pinch_grasps(
    orientation_xyzw: NDArray[np.float64], config: GraspConfig = GraspConfig()
) -> list[PinchGrasp]:
    """Enumerate the 12 pinch grasps of a cuboid lying on the table.

    Two choices of which side face holds the single finger times six permutations of the fingers.
    Contacts sit ``config.contact_height_m`` above the centre along the object axis that points
    most nearly up, so they stay at one world height for a cuboid lying flat.
    """
    vertical_axis, up_sign = cuboid.vertical_short_axis(orientation_xyzw)
    pinch_axis = 2 if vertical_axis == 0 else 0
    up = np.zeros(3)
    up[vertical_axis] = up_sign
    half_width = cuboid.HALF_SIZE_M[pinch_axis]
    grasps = []
    for side in (1.0, -1.0):
        pinch = np.zeros(3)
        pinch[pinch_axis] = side
        height = config.contact_height_m * up
        single_point = half_width * pinch + height
        pair_points = [
            -half_width * pinch + height + offset * np.array([0.0, 1.0, 0.0])
            for offset in (config.pair_offset_m, -config.pair_offset_m)
        ]
        for single, first, second in itertools.permutations(range(3)):
            points = np.zeros((3, 3))
            normals = np.zeros((3, 3))
            points[single], normals[single] = single_point, -pinch
            points[first], normals[first] = pair_points[0], pinch
            points[second], normals[second] = pair_points[1], pinch
            grasps.append(PinchGrasp(points, normals, single, config.tip_radius_m))
    return grasps


def antipodal_grasps(
    orientation_xyzw: NDArray[np.float64], config: GraspConfig = GraspConfig()
) -> list[PinchGrasp]:
    """Enumerate the 6 two-finger pinches: one tip at the centre of each long side face.

    Ordered pairs of fingers times nothing else: the first finger of each pair takes the face
    whose outward normal is the object's +pinch axis. Contact height as in :func:`pinch_grasps`.
    """
    vertical_axis, up_sign = cuboid.vertical_short_axis(orientation_xyzw)
    pinch_axis = 2 if vertical_axis == 0 else 0
    up = np.zeros(3)
    up[vertical_axis] = up_sign
    pinch = np.zeros(3)
    pinch[pinch_axis] = 1.0
    half_width = cuboid.HALF_SIZE_M[pinch_axis]
    height = config.contact_height_m * up
    grasps = []
    for first, second in itertools.permutations(range(3), 2):
        points = np.zeros((3, 3))
        normals = np.zeros((3, 3))
        points[first], normals[first] = half_width * pinch + height, -pinch
        points[second], normals[second] = -half_width * pinch + height, pinch
        idle = 3 - first - second
        grasps.append(PinchGrasp(points, normals, first, config.tip_radius_m, idle_finger=idle))
    return grasps


class GraspPlanner:
    """Chooses a reachable, collision-free pinch grasp and its finger assignment.

    For each of the 12 pinch grasps it checks, in order: a stand-off point out of each face is
    reachable (``config.standoff_m``, else 60 % or 30 % of it), the contact is reachable by IK
    within the joint limits, and with the tips ``CHECK_GAP_M`` off the faces no arm link comes
    closer than ``arm_clearance_m`` to the cuboid and no tip link (sphere and neck) closer than
    ``tip_clearance_m`` (pybullet distance queries on the real meshes; in contact the arm links
    are about ``CHECK_GAP_M`` closer), and no two fingers closer to each other than
    ``finger_clearance_m``; then the same for every carry pose, where the cuboid
    is held and the touching fingers' joints must also stay ``HOLD_JOINT_MARGIN_RAD`` inside
    their limits. The cheapest survivor wins: joint travel from the current configuration plus
    a penalty near the joint limits.

    Args:
        kinematics: a ``bt_manip.control.kinematics.TriFingerKinematics`` (IK and joint limits).
        config: grasp geometry.
        collision_checker: a ``bt_manip.manipulation.collision.FingerCollisionChecker``; created if
        omitted.
        arm_clearance_m: least distance of an arm link to the cuboid [m].
        tip_clearance_m: least distance of a tip link to the cuboid [m].
        finger_clearance_m: least distance between links of two fingers [m]: the arm clearance's
            few millimetres for tracking errors (in the level-4 carries where two fingers met,
            the impedance law pressed one into the other at the torque limit and the cuboid
            slipped or fell: docs/results.md).
        ik_restarts: seeded random restarts per finger an IK has not reached
            (``TriFingerKinematics.inverse_kinematics``'s ``restarts``).
    """

    #: Tip-to-face gap at which link clearances are checked [m]: the tip spheres are then this
    #: far from the faces, so a tip link closer than ``tip_clearance_m`` touches with its neck.
    CHECK_GAP_M = 0.002

    #: Where the cuboid is held (every pose after the grasp's own: a carry's, a turn's, a held
    #: goal), each touching finger's joints must stay this far inside their limits [rad]: the
    #: controller's guard band (:data:`JOINT_LIMIT_GUARD_RAD`), in which a joint cannot press
    #: towards its limit, plus 0.02 rad (a few mm of tip travel) for the tips to press into the
    #: faces and for tracking errors. The 0.02 is a choice, not a fitted value: what it keeps
    #: and what it costs is in docs/results.md.
    HOLD_JOINT_MARGIN_RAD = JOINT_LIMIT_GUARD_RAD + 0.02

    def __init__(
        self,
        kinematics,  # noqa: ANN001 - TriFingerKinematics (import kept lazy)
        config: GraspConfig = GraspConfig(),
        collision_checker=None,  # noqa: ANN001 - FingerCollisionChecker
        *,
        arm_clearance_m: float = 0.004,
        tip_clearance_m: float = 0.001,
        finger_clearance_m: float = 0.004,
        ik_restarts: int = 2,
    ) -> None:
        if collision_checker is None:
            from bt_manip.manipulation.collision import FingerCollisionChecker

            collision_checker = FingerCollisionChecker()
        self.kinematics = kinematics
        self.config = config
        self.collision_checker = collision_checker
        self.arm_clearance_m = arm_clearance_m
        self.tip_clearance_m = tip_clearance_m
        self.finger_clearance_m = finger_clearance_m
        self.ik_restarts = ik_restarts

    def _ik(self, grasp: PinchGrasp, targets: NDArray[np.float64], q0: NDArray[np.float64]):  # noqa: ANN202 - an IKResult
        """IK for the grasp's touching fingers; an idle finger is parked."""
        q0 = np.array(q0, dtype=float)
        if grasp.idle_finger is not None:
            q0[3 * grasp.idle_finger : 3 * grasp.idle_finger + 3] = PARKED_JOINT_POSITION
        return self.kinematics.inverse_kinematics(
            targets, q0, fingers=grasp.active_fingers, restarts=self.ik_restarts
        )

    def with_config(self, config: GraspConfig) -> GraspPlanner:
        """A planner for other grasp geometry, sharing this one's kinematics, collision checker
        and clearances (no new pybullet client); this planner is left unchanged."""
        return GraspPlanner(
            self.kinematics,
            config,
            self.collision_checker,
            arm_clearance_m=self.arm_clearance_m,
            tip_clearance_m=self.tip_clearance_m,
            finger_clearance_m=self.finger_clearance_m,
            ik_restarts=self.ik_restarts,
        )

    def with_pair_offsets(self, pair_offsets_m: Iterable[float]) -> list[GraspPlanner]:
        """This planner, then one (:meth:`with_config`) for each other pair offset
        (``GraspConfig.pair_offset_m``, [m]) in ``pair_offsets_m``, each once."""
        own = self.config.pair_offset_m
        return [self] + [
            self.with_config(replace(self.config, pair_offset_m=offset))
            for offset in dict.fromkeys(pair_offsets_m)
            if offset != own
        ]

    def _limit_margins(self, q: NDArray[np.float64]) -> NDArray[np.float64]:
        """Each joint's distance to its nearer limit [rad], for joint positions ``q`` (..., 9)."""
        kin = self.kinematics
        return np.minimum(q - kin.JOINT_LOWER, kin.JOINT_UPPER - q)

    def holds(
        self,
        position: NDArray[np.float64],
        orientation_xyzw: NDArray[np.float64],
        q_seed: NDArray[np.float64],
        fingers: str = "three",
    ) -> bool:
        """Whether some pinch of this geometry can hold the cuboid at this pose.

        The contact checks of :meth:`plan` at one pose only (no approach, no carry): the tips
        ``CHECK_GAP_M`` off the faces are reachable by IK with the touching fingers' joints
        ``HOLD_JOINT_MARGIN_RAD`` inside their limits, and no link comes closer to the cuboid,
        or to another finger, than the clearances. For a pose in the air (a goal), where no
        approach stand-off applies.

        Args:
            position: object centre, world frame [m].
            orientation_xyzw: object orientation.
            q_seed: (9,) joint positions to start the IK from [rad].
            fingers: ``"three"`` (pinch grasps) or ``"two"`` (antipodal).
        """
        if fingers not in ("three", "two"):
            raise ValueError(f"fingers must be 'three' or 'two', got {fingers!r}")
        enumerate_grasps = pinch_grasps if fingers == "three" else antipodal_grasps
        return any(
            self._contact_at(grasp, position, orientation_xyzw, q_seed, held=True)[1] is None
            for grasp in enumerate_grasps(orientation_xyzw, self.config)
        )

    def _contact_at(
        self,
        grasp: PinchGrasp,
        position: NDArray[np.float64],
        orientation_xyzw: NDArray[np.float64],
        q_seed: NDArray[np.float64],
        held: bool = False,
    ) -> tuple[NDArray[np.float64] | None, str | None]:
        """The contact check at one pose: IK for the tips ``CHECK_GAP_M`` off the faces, then the
        link clearances there; where the cuboid is ``held``, the touching fingers' joints
        :data:`HOLD_JOINT_MARGIN_RAD` inside their limits; and the fingers apart from each other.
        Returns ``(q, None)`` when it passes, else ``(None, reason)`` with reason
        ``"unreachable"``, ``"joint at its limit"``, ``"finger link hits the cuboid"`` or
        ``"fingers hit each other"``."""
        targets = grasp.tip_centres_world(position, orientation_xyzw, standoff_m=self.CHECK_GAP_M)
        ik = self._ik(grasp, targets, q_seed)
        if not ik.all_success:
            return None, "unreachable"
        if held:
            joints = np.concatenate([np.arange(3 * f, 3 * f + 3) for f in grasp.active_fingers])
            if self._limit_margins(ik.q)[joints].min() < self.HOLD_JOINT_MARGIN_RAD:
                return None, "joint at its limit"
        gap = self.collision_checker.clearance(ik.q, position, orientation_xyzw)
        if gap[:, 0].min() < self.arm_clearance_m or gap[:, 1].min() < self.tip_clearance_m:
            return None, "finger link hits the cuboid"
        if self.collision_checker.finger_clearance(ik.q).min() < self.finger_clearance_m:
            return None, "fingers hit each other"
        return ik.q, None

    def plan(
        self,
        position: NDArray[np.float64],
        orientation_xyzw: NDArray[np.float64],
        q_current: NDArray[np.float64],
        carry_poses: tuple[tuple[NDArray[np.float64], NDArray[np.float64]], ...] = (),
        fingers: str = "three",
    ) -> tuple[GraspCandidate | None, GraspSearchReport]:
        """Find the cheapest feasible pinch grasp for a cuboid lying at the given pose.

        Args:
            position: object centre, world frame [m].
            orientation_xyzw: object orientation.
            q_current: (9,) current joint positions [rad], the start of the approach.
            carry_poses: further object poses ``(position, orientation_xyzw)`` the grasp must
                reach without re-grasping (e.g. the goal of a carry, the end of a rotation).
            fingers: ``"three"`` (pinch grasps only), ``"two"`` (antipodal only) or ``"auto"``
                (three-finger pinches first; two-finger ones only if none is feasible).

        Returns:
            The best candidate (or ``None``) and a report of why the others were rejected.
        """
        if fingers not in ("three", "two", "auto"):
            raise ValueError(f"fingers must be 'three', 'two' or 'auto', got {fingers!r}")
        if fingers == "auto":
            best, report = self.plan(position, orientation_xyzw, q_current, carry_poses, "three")
            if best is not None:
                return best, report
            best, second = self.plan(position, orientation_xyzw, q_current, carry_poses, "two")
            second.tried += report.tried
            for reason, count in report.rejected.items():
                second.rejected[reason] = second.rejected.get(reason, 0) + count
            return best, second
        report = GraspSearchReport()
        best: GraspCandidate | None = None
        kin = self.kinematics
        span = kin.JOINT_UPPER - kin.JOINT_LOWER
        poses = ((position, orientation_xyzw), *carry_poses)
        enumerate_grasps = pinch_grasps if fingers == "three" else antipodal_grasps
        for grasp in enumerate_grasps(orientation_xyzw, self.config):
            report.tried += 1
            standoff = None
            for distance in self.config.standoff_m * np.array([1.0, 0.6, 0.3]):
                ik = self._ik(
                    grasp,
                    grasp.tip_centres_world(position, orientation_xyzw, standoff_m=distance),
                    q_current,
                )
                if ik.all_success:
                    standoff = (distance, ik)
                    break
            if standoff is None:
                report.reject("stand-off unreachable")
                continue
            q_seed = standoff[1].q
            solutions = []
            reason = None
            for index, (pose_position, pose_orientation) in enumerate(poses):
                q, failure = self._contact_at(
                    grasp, pose_position, pose_orientation, q_seed, held=index > 0
                )
                if failure == "unreachable":
                    reason = "contact unreachable" if index == 0 else "carry pose unreachable"
                    break
                if failure == "joint at its limit":
                    reason = "carry pose at a joint limit"
                    break
                if failure is not None:
                    reason = failure
                    break
                solutions.append(q)
                q_seed = q
            if reason is not None:
                report.reject(reason)
                continue
            margins = self._limit_margins(np.array(solutions)) / span
            travel = float(np.abs(standoff[1].q - q_current).sum())
            limit_penalty = float(np.sum(np.maximum(0.1 - margins, 0.0)) * 10.0)
            cost = travel + limit_penalty
            if best is None or cost < best.cost:
                best = GraspCandidate(grasp, solutions[0], cost, float(standoff[0]))
        return best, report
