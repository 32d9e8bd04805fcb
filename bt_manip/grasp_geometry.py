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
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from bt_manip import cuboid

EFFECTIVE_TIP_RADIUS_M = 0.01098
"""Fingertip sphere radius (10 mm) plus pybullet's 1 mm collision margin [m], measured."""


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
        shaft_clearance_m: minimum distance between a finger's lower-link shaft and the cuboid [m].
    """

    tip_radius_m: float = EFFECTIVE_TIP_RADIUS_M
    pair_offset_m: float = 0.02
    contact_height_m: float = 0.003
    standoff_m: float = 0.035
    approach_height_m: float = 0.06
    shaft_clearance_m: float = 0.002

    def __post_init__(self) -> None:
        checks = {
            "tip_radius_m": 0.0 < self.tip_radius_m < 0.05,
            "pair_offset_m": 0.0 <= self.pair_offset_m < cuboid.HALF_SIZE_M[1],
            "contact_height_m": abs(self.contact_height_m) < cuboid.HALF_SIZE_M[0],
            "standoff_m": 0.0 < self.standoff_m < 0.2,
            "approach_height_m": 0.02 < self.approach_height_m < 0.25,
            "shaft_clearance_m": -0.01 <= self.shaft_clearance_m < 0.02,
        }
        for name, ok in checks.items():
            if not ok:
                raise ValueError(f"GraspConfig.{name} out of range: {getattr(self, name)!r}")


@dataclass(frozen=True)
class PinchGrasp:
    """Three object-frame contacts, one row per finger (finger 0, 120, 240).

    Attributes:
        points_object: (3, 3) contact points on the faces, object frame [m].
        normals_object: (3, 3) unit normals pointing *into* the object, object frame.
        single_finger: index of the finger alone on its face.
        tip_radius_m: fingertip radius used for the tip-centre offsets [m].
    """

    points_object: NDArray[np.float64]
    normals_object: NDArray[np.float64]
    single_finger: int
    tip_radius_m: float = EFFECTIVE_TIP_RADIUS_M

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
    """

    grasp: PinchGrasp
    joint_positions: NDArray[np.float64]
    cost: float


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


SHAFT_RADIUS_M = 0.009
"""Radius of the lower-link shaft just above the tip sphere [m] (8.5-8.8 mm measured)."""
_SHAFT_TOP_IN_LOWER_LINK = np.array([0.019, 0.0, 0.0])
"""Point at the top of the shaft, in the ``finger_lower_link_*`` frame [m] (URDF tip offset)."""
_SHAFT_SAMPLES = np.linspace(0.014, 0.08, 8)
"""Distances from the tip centre along the shaft at which clearance is checked [m]."""


def box_signed_distance(points_object: NDArray[np.float64]) -> NDArray[np.float64]:
    """Signed distance [m] of object-frame points (N, 3) to the cuboid (negative inside)."""
    excess = np.abs(points_object) - cuboid.HALF_SIZE_M
    outside = np.linalg.norm(np.maximum(excess, 0.0), axis=-1)
    inside = np.minimum(excess.max(axis=-1), 0.0)
    return outside + inside


class GraspPlanner:
    """Chooses a reachable, collision-free pinch grasp and its finger assignment.

    Args:
        kinematics: a ``bt_manip.kinematics.TriFingerKinematics``; only its model, IK and joint
            limits are used (its per-step cache is left alone).
        config: grasp geometry.
    """

    def __init__(self, kinematics, config: GraspConfig = GraspConfig()) -> None:  # noqa: ANN001
        import pinocchio as pin  # local: keep module import light for geometry-only users

        self._pin = pin
        self.kinematics = kinematics
        self.config = config
        self._data = kinematics.model.createData()
        model = kinematics.model
        self._lower_ids = tuple(
            model.getFrameId(f"finger_lower_link_{angle}") for angle in (0, 120, 240)
        )
        self._tip_ids = tuple(
            model.getFrameId(f"finger_tip_link_{angle}") for angle in (0, 120, 240)
        )

    def shaft_points(self, q: NDArray[np.float64]) -> NDArray[np.float64]:
        """Return (3, S, 3) world points sampled along each finger's lower shaft [m]."""
        self._pin.framesForwardKinematics(self.kinematics.model, self._data, q)
        points = np.zeros((3, len(_SHAFT_SAMPLES), 3))
        for finger in range(3):
            tip = self._data.oMf[self._tip_ids[finger]].translation
            top = self._data.oMf[self._lower_ids[finger]].act(_SHAFT_TOP_IN_LOWER_LINK)
            direction = (top - tip) / np.linalg.norm(top - tip)
            points[finger] = tip + _SHAFT_SAMPLES[:, None] * direction
        return points

    def shaft_clearance(
        self,
        q: NDArray[np.float64],
        position: NDArray[np.float64],
        orientation_xyzw: NDArray[np.float64],
    ) -> NDArray[np.float64]:
        """Return per finger the smallest shaft-to-cuboid surface gap [m] (negative = overlap)."""
        rot = cuboid.rotation_matrix(orientation_xyzw)
        points_object = (self.shaft_points(q) - position) @ rot
        return box_signed_distance(points_object).min(axis=1) - SHAFT_RADIUS_M

    def plan(
        self,
        position: NDArray[np.float64],
        orientation_xyzw: NDArray[np.float64],
        q_current: NDArray[np.float64],
        carry_poses: tuple[tuple[NDArray[np.float64], NDArray[np.float64]], ...] = (),
    ) -> tuple[GraspCandidate | None, GraspSearchReport]:
        """Find the cheapest feasible pinch grasp for a cuboid lying at the given pose.

        Args:
            position: object centre, world frame [m].
            orientation_xyzw: object orientation.
            q_current: (9,) current joint positions [rad], the start of the approach.
            carry_poses: further object poses ``(position, orientation_xyzw)`` the grasp must
                reach without re-grasping (e.g. the goal of a carry, the end of a rotation).

        Returns:
            The best candidate (or ``None``) and a report of why the others were rejected.
        """
        report = GraspSearchReport()
        best: GraspCandidate | None = None
        kin = self.kinematics
        span = kin.JOINT_UPPER - kin.JOINT_LOWER
        for grasp in pinch_grasps(orientation_xyzw, self.config):
            report.tried += 1
            poses = ((position, orientation_xyzw), *carry_poses)
            standoff = grasp.tip_centres_world(
                position, orientation_xyzw, standoff_m=self.config.standoff_m
            )
            ik_standoff = kin.inverse_kinematics(standoff, q_current)
            if not ik_standoff.all_success:
                report.reject("stand-off unreachable")
                continue
            q_seed = ik_standoff.q
            solutions = []
            reason = None
            for pose_position, pose_orientation in poses:
                targets = grasp.tip_centres_world(pose_position, pose_orientation)
                ik = kin.inverse_kinematics(targets, q_seed)
                if not ik.all_success:
                    reason = "contact unreachable" if not solutions else "carry pose unreachable"
                    break
                gap = self.shaft_clearance(ik.q, pose_position, pose_orientation)
                if gap.min() < self.config.shaft_clearance_m:
                    reason = "shaft hits the cuboid"
                    break
                solutions.append(ik.q)
                q_seed = ik.q
            if reason is not None:
                report.reject(reason)
                continue
            margins = (
                np.minimum(
                    np.array(solutions) - kin.JOINT_LOWER, kin.JOINT_UPPER - np.array(solutions)
                )
                / span
            )
            travel = float(np.abs(ik_standoff.q - q_current).sum())
            limit_penalty = float(np.sum(np.maximum(0.1 - margins, 0.0)) * 10.0)
            cost = travel + limit_penalty
            if best is None or cost < best.cost:
                best = GraspCandidate(grasp, solutions[0], cost)
        return best, report
