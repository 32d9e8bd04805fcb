"""``WallRoll``: press one fingertip on top of the cuboid near its inner edge and pull it inwards,
so the cuboid rolls over its inner bottom edge: up to 2 cm towards the arena centre per roll
(measured: 10-12 mm, see docs/primitives.md).

For a cuboid lying against the arena wall where no finger gets behind it (``Push`` fails) and no
two fingers reach its end faces (``WallDrag`` fails). Sliding it by pressing on top cannot work
here: the fingertip-cuboid friction (0.5) is half the table-cuboid friction (1.0). Rolling it
can: with the tip pressing with ``N`` at ``edge_offset_m`` from the inner top edge, friction
pulling inwards with up to ``0.5 N`` at the 2 cm height tips it over the inner bottom edge once
``0.5 N * 0.02 > N * edge_offset_m + m g * 0.01`` (for 3 mm, N > 0.22 N), while sliding would
need more than ``1.0 (N + m g)``. The cross-section is 2 x 2 cm, so after a quarter turn the
cuboid lies on its next long face, 2 cm further in (the long axis is the roll axis and stays).

The tip comes down above the contact point, presses (target ``press_m`` below the top face plus
a feed-forward force ``press_force_n`` along the inward face normal) and follows the contact
point on an arc of ``roll_angle_rad`` about the inner bottom edge, then rises. The other fingers
hold still. The finger is the one with the least joint travel that reaches every point by IK.

Frames: world frame, metres, radians; the roll axis is the cuboid's long axis (object y).
Succeeds when the estimate moved at least ``MIN_PROGRESS_M`` towards the centre.
"""

from __future__ import annotations

import numpy as np
from py_trees.common import Status
from scipy.spatial.transform import Rotation

from bt_manip import FingertipTrajectory, Manifest, MotionLimits, Param, Primitive
from bt_manip.manipulation import resting_pose
from bt_manip.manipulation.grasp_geometry import EFFECTIVE_TIP_RADIUS_M
from bt_manip.primitives.params import APPROACH_HEIGHT_PARAM
from bt_manip.task import cuboid

ARC_STEPS = 6
"""Waypoints along the roll arc."""
MIN_PROGRESS_M = 0.01
"""Success needs the estimate to have moved this far towards the centre [m] (a roll: 20 mm)."""


class WallRoll(Primitive):
    """Roll the cuboid one quarter turn towards the arena centre with one fingertip on top."""

    manifest = Manifest(
        name="WallRoll",
        summary="Press a fingertip on top near the inner edge and roll the cuboid inwards (2 cm).",
        params=(
            Param(
                "edge_offset_m",
                float,
                "contact distance from the inner top edge",
                default=0.003,
                units="m",
                bounds=(0.0, 0.009),
            ),
            Param(
                "press_m",
                float,
                "tip target this far below the top face while rolling",
                default=0.003,
                units="m",
                bounds=(0.0, 0.01),
            ),
            Param(
                "press_force_n",
                float,
                "feed-forward press along the face's inward normal",
                default=1.0,
                units="N",
                bounds=(0.0, 2.0),
            ),
            Param(
                "roll_angle_rad",
                float,
                "arc the contact point follows about the inner bottom edge",
                default=2.2,
                units="rad",
                bounds=(0.5, 2.5),
            ),
            Param(
                "speed_mps",
                float,
                "largest tip speed per axis while rolling",
                default=0.1,
                units="m/s",
                bounds=(0.01, 0.3),
            ),
            APPROACH_HEIGHT_PARAM,
        ),
        reads=("object_pose",),
        failure_reasons=("no_reachable_roll", "object_not_seen", "object_not_moved"),
        resources=("fingers",),
    )

    def on_start(self) -> None:
        self._trajectory: FingertipTrajectory | None = None
        self._segment_ends: tuple[float, ...] = ()
        self._forces: list[np.ndarray] = []
        self._start_xy: np.ndarray | None = None

    def on_running(self) -> Status:
        now = self.now()
        if self._trajectory is not None:
            if not self._trajectory.finished(now):
                return Status.RUNNING
            return self._verify()
        estimate = self.read("object_pose")
        if estimate is None:
            return self.fail("object_not_seen", "no object pose estimate yet")
        context = self._require_context()
        position, orientation = resting_pose(
            np.asarray(estimate.position), np.asarray(estimate.orientation)
        )
        self._start_xy = position[:2].copy()
        arc = _roll_arc(
            position,
            orientation,
            self.params.edge_offset_m,
            self.params.press_m,
            self.params.roll_angle_rad,
        )
        q = np.asarray(context.robot_observation.position, dtype=float)
        tips = context.tip_positions()
        height = self.params.approach_height_m
        above = arc[0][0] + np.array([0.0, 0.0, height - arc[0][0][2]])
        end_up = arc[-1][0] + np.array([0.0, 0.0, max(0.0, height - arc[-1][0][2])])
        points = [above] + [p for p, _ in arc] + [end_up]
        finger = _pick_finger(context.kinematics, q, tips, points)
        if finger is None:
            return self.fail(
                "no_reachable_roll",
                f"no finger reaches the top of the cuboid at {position.round(3)}",
            )
        lifted = tips[finger].copy()
        lifted[2] = max(lifted[2], height)
        waypoints, forces = [], []
        for point, normal in [(lifted, None), (above, None)] + arc + [(end_up, None)]:
            rows = np.array(tips)
            rows[finger] = point
            waypoints.append(rows)
            force = np.zeros((3, 3))
            if normal is not None:
                force[finger] = -self.params.press_force_n * normal
            forces.append(force)
        self._forces = forces
        speed = self.params.speed_mps
        self._trajectory = FingertipTrajectory(
            tips,
            waypoints,
            now,
            limits=MotionLimits(speed, 8.0 * speed, 120.0 * speed),
            force=self._force_at,
        )
        self._segment_ends = tuple(self._trajectory.segment_end_times)
        self.command(self._trajectory)
        self.feedback_message = f"rolling with finger {finger}"
        return Status.RUNNING

    def _force_at(self, t: float) -> np.ndarray:
        """Feed-forward force of the waypoint segment ``t`` lies in (zero off the cuboid)."""
        ends = self._segment_ends
        index = int(np.searchsorted(ends, t, side="right")) if ends else 0
        return self._forces[min(index, len(self._forces) - 1)]

    def _verify(self) -> Status:
        estimate = self.read("object_pose")
        if estimate is None:
            return self.fail("object_not_seen", "no object pose estimate after the roll")
        assert self._start_xy is not None
        inward = -self._start_xy / max(float(np.linalg.norm(self._start_xy)), 1e-9)
        moved = float(np.dot(np.asarray(estimate.position)[:2] - self._start_xy, inward))
        if moved < MIN_PROGRESS_M:
            return self.fail("object_not_moved", f"moved {moved * 1000:.0f} mm inwards")
        self.feedback_message = f"rolled {moved * 1000:.0f} mm inwards"
        return Status.SUCCESS


def _roll_arc(position, orientation, edge_offset_m, press_m, angle_rad):  # noqa: ANN001, ANN202
    """Tip targets (world) along the roll and the top face's outward normal at each."""
    rotation = cuboid.rotation_matrix(np.asarray(orientation, dtype=float))
    axis = rotation[:, 1].copy()
    axis[2] = 0.0
    axis /= max(float(np.linalg.norm(axis)), 1e-9)
    norm = float(np.linalg.norm(position[:2]))
    inward = np.zeros(3)
    inward[:2] = -position[:2] / norm if norm > 1e-9 else np.array([1.0, 0.0])
    across = inward - np.dot(inward, axis) * axis  # horizontal, perpendicular to the roll axis
    across /= max(float(np.linalg.norm(across)), 1e-9)
    half_w = cuboid.HALF_SIZE_M[0]  # the cross-section is square (2 x 2 cm)
    pivot = np.asarray(position, dtype=float) + half_w * across
    pivot[2] = 0.0
    up = np.array([0.0, 0.0, 1.0])
    contact = pivot + 2.0 * half_w * up - edge_offset_m * across
    tip = contact + (EFFECTIVE_TIP_RADIUS_M - press_m) * up
    # Sign of the turn about `axis` that moves the top towards the centre.
    sign = 1.0 if np.dot(np.cross(axis, up), across) > 0 else -1.0
    arc = []
    for k in range(ARC_STEPS + 1):
        turn = Rotation.from_rotvec(sign * angle_rad * k / ARC_STEPS * axis)
        arc.append((pivot + turn.apply(tip - pivot), turn.apply(up)))
    return arc


def _pick_finger(kinematics, q, tips, points):  # noqa: ANN001, ANN202 - int | None
    """The finger with the least joint travel that reaches every point by IK."""
    best, best_travel = None, np.inf
    for finger in range(3):
        q_seed, travel = q, 0.0
        for point in points:
            targets = np.array(tips)
            targets[finger] = point
            ik = kinematics.inverse_kinematics(targets, q_seed, fingers=(finger,))
            if not ik.success[finger]:
                break
            travel += float(np.abs(ik.q - q_seed).sum())
            q_seed = ik.q
        else:
            if travel < best_travel:
                best, best_travel = finger, travel
    return best
