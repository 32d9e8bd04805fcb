"""``WallDrag``: pinch a cuboid lying against the arena wall by its end faces and drag it inwards.

Near the wall no finger gets behind the cuboid (``Push`` fails) and one long side face may touch
the wall (the side-face pinches of ``Grasp`` fail). Pressing one fingertip on top and dragging
does not work in this simulator: the fingertip-cuboid friction (0.5) is half the table-cuboid
friction (1.0), so the table always holds the cuboid harder than a fingertip pressing on top can
pull it. The end faces (2 x 2 cm, at the ends of the long axis) are free, though, when the long
axis lies along the wall. Two fingertips close on them from outside (one per end, the contacts
shifted ``face_offset_m`` from the face centres towards the arena centre, clear of the wall),
press inwards with ``squeeze_force_n`` feed-forward plus the impedance of a target
``squeeze_m`` inside the faces, lift the cuboid by ``lift_m``, move it ``distance_m`` towards the
arena centre, set it down, open and rise. The third finger parks. No QP, no object feedback: a
short, slow, open-loop pinch-and-slide.

Frames: world frame, metres; the cuboid's long axis is its object y. Fingers: the pair (one per
end) with the least joint travel that reaches every waypoint by IK within the joint limits.
Succeeds when the estimate moved at least half of ``distance_m`` towards the centre.
"""

from __future__ import annotations

import itertools

import numpy as np
from py_trees.common import Status

from bt_manip import FingertipTrajectory, Manifest, MotionLimits, Param, Primitive
from bt_manip.manipulation import parked_tip_position, resting_pose
from bt_manip.manipulation.grasp_geometry import EFFECTIVE_TIP_RADIUS_M
from bt_manip.primitives.params import APPROACH_HEIGHT_PARAM
from bt_manip.task import cuboid

CONTACT_HEIGHT_M = 0.003
"""Contact height above the cuboid's centre [m] (tip centre at z = 13 mm, clear of the table)."""
STANDOFF_M = 0.02
"""The tips come down this far out of the end faces [m]."""
PRE_CONTACT_GAP_M = 0.002
"""The approach ends this far out of the end faces [m]."""
MIN_PROGRESS_FRACTION = 0.5
"""Success needs the estimate to have moved this fraction of ``distance_m`` inwards."""


class WallDrag(Primitive):
    """Pinch the cuboid by its end faces, lift it a few mm and move it towards the centre."""

    manifest = Manifest(
        name="WallDrag",
        summary="Pinch a cuboid at the wall by its end faces and drag it towards the centre.",
        params=(
            Param(
                "distance_m",
                float,
                "how far to move it towards the arena centre",
                default=0.05,
                units="m",
                bounds=(0.01, 0.12),
            ),
            Param(
                "squeeze_force_n",
                float,
                "feed-forward squeeze per fingertip, along the end faces' inward normals",
                default=1.0,
                units="N",
                bounds=(0.1, 2.5),
            ),
            Param(
                "squeeze_m",
                float,
                "tip targets this far inside the end faces while squeezing",
                default=0.004,
                units="m",
                bounds=(0.0, 0.01),
            ),
            Param(
                "lift_m",
                float,
                "lift off the table during the drag",
                default=0.004,
                units="m",
                bounds=(0.0, 0.02),
            ),
            Param(
                "face_offset_m",
                float,
                "contacts shifted from the end-face centres towards the arena centre",
                default=0.004,
                units="m",
                bounds=(0.0, 0.007),
            ),
            Param(
                "speed_mps",
                float,
                "largest tip speed per axis while dragging",
                default=0.05,
                units="m/s",
                bounds=(0.01, 0.3),
            ),
            Param(
                "approach_speed_mps",
                float,
                "largest tip speed per axis during the approach and the retreat",
                default=0.3,
                units="m/s",
                bounds=(0.02, 1.0),
            ),
            APPROACH_HEIGHT_PARAM,
        ),
        reads=("object_pose",),
        failure_reasons=("no_reachable_pinch", "object_not_seen", "object_not_moved"),
        resources=("fingers",),
    )

    def on_start(self) -> None:
        self._phase = "plan"
        self._trajectory: FingertipTrajectory | None = None
        self._start_xy: np.ndarray | None = None

    def on_running(self) -> Status:
        now = self.now()
        if self._phase == "plan":
            return self._plan(now)
        assert self._trajectory is not None
        if not self._trajectory.finished(now):
            return Status.RUNNING
        if self._phase == "approach":
            self._start_phase(now, "drag", self._drag, self.params.speed_mps, self._force)
            return Status.RUNNING
        if self._phase == "drag":
            self._start_phase(now, "open", self._open, self.params.approach_speed_mps, None)
            return Status.RUNNING
        return self._verify()

    # ------------------------------------------------------------------ phases
    def _plan(self, now: float) -> Status:
        estimate = self.read("object_pose")
        if estimate is None:
            return self.fail("object_not_seen", "no object pose estimate yet")
        context = self._require_context()
        position, orientation = resting_pose(
            np.asarray(estimate.position), np.asarray(estimate.orientation)
        )
        self._start_xy = position[:2].copy()
        q = np.asarray(context.robot_observation.position, dtype=float)
        tips = context.tip_positions()
        plan = self._pick_fingers(position, orientation, q, tips)
        if plan is None:
            return self.fail(
                "no_reachable_pinch",
                f"no two fingers reach both end faces of the cuboid at {position.round(3)}",
            )
        approach, self._drag, self._open, self._force = plan
        self._trajectory = FingertipTrajectory(
            tips, approach, now, limits=_limits(self.params.approach_speed_mps)
        )
        self.command(self._trajectory)
        self._phase = "approach"
        self.feedback_message = "approach the end faces"
        return Status.RUNNING

    def _start_phase(self, now, phase, waypoints, speed, force) -> None:  # noqa: ANN001
        tips = self._require_context().tip_positions()
        self._trajectory = FingertipTrajectory(
            tips, waypoints, now, limits=_limits(speed), force=force
        )
        self.command(self._trajectory)
        self._phase = phase
        self.feedback_message = phase

    def _verify(self) -> Status:
        estimate = self.read("object_pose")
        if estimate is None:
            return self.fail("object_not_seen", "no object pose estimate after the drag")
        assert self._start_xy is not None
        inward = -self._start_xy / max(float(np.linalg.norm(self._start_xy)), 1e-9)
        moved = float(np.dot(np.asarray(estimate.position)[:2] - self._start_xy, inward))
        if moved < MIN_PROGRESS_FRACTION * self.params.distance_m:
            return self.fail(
                "object_not_moved",
                f"moved {moved * 1000:.0f} mm inwards (asked {self.params.distance_m * 1000:.0f})",
            )
        self.feedback_message = f"dragged {moved * 1000:.0f} mm inwards"
        return Status.SUCCESS

    # ------------------------------------------------------------------ planning
    def _pick_fingers(self, position, orientation, q, tips):  # noqa: ANN001, ANN202
        """Waypoints and force of the reachable finger pair with the least joint travel."""
        kinematics = self._require_context().kinematics
        geometry = _end_face_geometry(
            position, orientation, self.params.face_offset_m, self.params.distance_m
        )
        best, best_travel = None, np.inf
        for first, second in itertools.permutations(range(3), 2):
            idle = 3 - first - second
            rows = self._waypoints(geometry, (first, second), idle, kinematics, tips)
            travel = _ik_travel(kinematics, q, rows[0] + rows[1] + rows[2], (first, second))
            if travel is not None and travel < best_travel:
                best, best_travel = rows, travel
        return best

    def _waypoints(self, geometry, pair, idle, kinematics, tips):  # noqa: ANN001, ANN202
        """(approach, drag, open) lists of (3, 3) tip rows, and the (3, 3) squeeze force."""
        faces, normal, drag = geometry
        radius = EFFECTIVE_TIP_RADIUS_M
        height = self.params.approach_height_m
        parked = parked_tip_position(kinematics, idle)

        def rows(points: list[np.ndarray]) -> np.ndarray:
            out = np.array(tips, dtype=float)
            out[idle] = parked
            for finger, point in zip(pair, points, strict=True):
                out[finger] = point
            return out

        sides = (1.0, -1.0)  # pair[0] on the +long-axis end, pair[1] on the -long-axis end

        def out_of(distance: float, shift: np.ndarray | None = None) -> list[np.ndarray]:
            delta = np.zeros(3) if shift is None else shift
            return [faces[i] + sides[i] * distance * normal + delta for i in range(2)]

        lifted = np.array(tips, dtype=float)
        lifted[:, 2] = np.maximum(lifted[:, 2], height)
        lifted[idle] = parked
        up = np.array([0.0, 0.0, height - faces[0][2]])
        approach = [
            lifted,
            rows(out_of(radius + STANDOFF_M, up)),
            rows(out_of(radius + STANDOFF_M)),
            rows(out_of(radius + PRE_CONTACT_GAP_M)),
        ]
        squeeze = radius - self.params.squeeze_m
        lift = np.array([0.0, 0.0, self.params.lift_m])
        drag_rows = [
            rows(out_of(squeeze)),
            rows(out_of(squeeze, lift)),
            rows(out_of(squeeze, lift + drag)),
            rows(out_of(squeeze, drag)),
        ]
        opened = out_of(radius + STANDOFF_M, drag)
        open_rows = [rows(opened), rows([p + np.array([0.0, 0.0, height - p[2]]) for p in opened])]
        force = np.zeros((3, 3))
        for i, finger in enumerate(pair):
            force[finger] = -sides[i] * self.params.squeeze_force_n * normal
        return approach, drag_rows, open_rows, force


def _end_face_geometry(position, orientation, face_offset_m, distance_m):  # noqa: ANN001, ANN202
    """Contact points on the two end faces (world), the +end's outward normal, the drag vector."""
    rotation = cuboid.rotation_matrix(np.asarray(orientation, dtype=float))
    normal = rotation[:, 1].copy()  # long axis, horizontal for a cuboid lying flat
    normal[2] = 0.0
    normal /= max(float(np.linalg.norm(normal)), 1e-9)
    inward = np.zeros(3)
    norm = float(np.linalg.norm(position[:2]))
    inward[:2] = -position[:2] / norm if norm > 1e-9 else np.zeros(2)
    across = inward - np.dot(inward, normal) * normal  # inward, within the end faces
    across_norm = float(np.linalg.norm(across))
    shift = face_offset_m * across / across_norm if across_norm > 1e-6 else np.zeros(3)
    half = cuboid.HALF_SIZE_M[1]
    centre = np.asarray(position, dtype=float) + np.array([0.0, 0.0, CONTACT_HEIGHT_M]) + shift
    faces = (centre + half * normal, centre - half * normal)
    return faces, normal, distance_m * inward


def _ik_travel(kinematics, q, waypoints, pair):  # noqa: ANN001, ANN202 - float | None
    """Joint travel through ``waypoints`` for the fingers of ``pair``, None if IK fails."""
    travel, q_seed = 0.0, q
    for targets in waypoints:
        ik = kinematics.inverse_kinematics(targets, q_seed, fingers=pair)
        if not all(ik.success[f] for f in pair):
            return None
        travel += float(np.abs(ik.q - q_seed).sum())
        q_seed = ik.q
    return travel


def _limits(speed: float) -> MotionLimits:
    return MotionLimits(speed, 8.0 * speed, 120.0 * speed)
