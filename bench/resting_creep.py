"""How far a cuboid left alone on the table drifts in the simulator (not a test).

A cuboid that lies on the table, untouched, should stay where it is. In the simulator
(`CuboidPlatform`: pybullet with the task's contact parameters) it slides slowly at a steady
speed that depends on its yaw. Level 1 puts the cuboid down at the goal and lets go, so this
drift is what the cuboid's error does after the release (docs/results.md, "Where the points
go").

For each of ``--poses`` seeded poses (lying on a long face, object z up, at a uniform point within
``--radius`` of the centre and a uniform yaw) the script builds a fresh platform, holds the fingers
where they start (a joint-space PD, tips 5 cm or more above the cuboid), lets the cuboid settle
for ``--settle`` s and then measures its true centre over ``--duration`` s. One JSON line per
pose: yaw [deg], drift speed [um/s] (displacement over the window), direction of travel (world
azimuth [deg]), yaw change [deg], and the drift extrapolated to a 120 s episode [mm]; a last line
with the median and range of the speeds.

Run: ``python bench/resting_creep.py`` (6 poses of 30 s, about 2 min on one core).
"""

from __future__ import annotations

import argparse
import json
import math
from types import SimpleNamespace

import numpy as np
from scipy.spatial.transform import Rotation

from bt_manip.sim.platform import CuboidPlatform
from bt_manip.task import cuboid

HOLD_STIFFNESS_NM_PER_RAD = 3.0
"""Joint-space PD that keeps the fingers where they start [N m / rad]."""
HOLD_DAMPING_NMS_PER_RAD = 0.05
"""Its damping [N m s / rad]."""


def measure(position_xy: np.ndarray, yaw_rad: float, settle_s: float, duration_s: float) -> dict:
    """Drift of one resting cuboid; see the module docstring for the fields."""
    pose = SimpleNamespace(
        position=np.array([position_xy[0], position_xy[1], cuboid.RESTING_HEIGHT_M]),
        orientation=Rotation.from_euler("z", yaw_rad).as_quat(),
    )
    platform = CuboidPlatform(initial_object_pose=pose)
    try:
        dt = platform.get_time_step()
        index = platform.append_desired_action(platform.Action(torque=np.zeros(9)))
        hold = np.array(platform.get_robot_observation(index).position)
        settle_steps, steps = round(settle_s / dt), round(duration_s / dt)
        start = None
        for step in range(settle_steps + steps):
            observation = platform.get_robot_observation(index)
            torque = HOLD_STIFFNESS_NM_PER_RAD * (hold - np.asarray(observation.position))
            torque -= HOLD_DAMPING_NMS_PER_RAD * np.asarray(observation.velocity)
            index = platform.append_desired_action(platform.Action(torque=torque))
            if step == settle_steps:
                start = platform.get_true_object_pose()
        end = platform.get_true_object_pose()
    finally:
        platform.close()
    moved = np.asarray(end.position) - np.asarray(start.position)
    speed = float(np.hypot(moved[0], moved[1])) / duration_s
    turn = Rotation.from_quat(end.orientation) * Rotation.from_quat(start.orientation).inv()
    return {
        "x_m": round(float(position_xy[0]), 4),
        "y_m": round(float(position_xy[1]), 4),
        "yaw_deg": round(math.degrees(yaw_rad), 1),
        "drift_um_per_s": round(speed * 1e6, 2),
        "direction_deg": round(math.degrees(math.atan2(moved[1], moved[0])), 1),
        "yaw_change_deg": round(math.degrees(turn.magnitude()), 3),
        "drift_in_120_s_mm": round(speed * 120.0 * 1e3, 2),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--poses", type=int, default=6, help="number of poses (default 6)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the poses (default 0)")
    parser.add_argument(
        "--radius", type=float, default=0.12, help="largest distance from the centre [m]"
    )
    parser.add_argument(
        "--settle", type=float, default=1.0, help="settling time before measuring [s]"
    )
    parser.add_argument("--duration", type=float, default=30.0, help="measured window [s]")
    args = parser.parse_args()
    if args.poses < 1 or not args.duration > 0 or args.settle < 0 or not 0 <= args.radius <= 0.15:
        parser.error("need --poses >= 1, --duration > 0, --settle >= 0, 0 <= --radius <= 0.15")
    rng = np.random.default_rng(args.seed)
    speeds = []
    for _ in range(args.poses):
        radius = args.radius * math.sqrt(rng.uniform())
        azimuth, yaw = rng.uniform(0.0, 2.0 * math.pi, size=2)
        xy = radius * np.array([math.cos(azimuth), math.sin(azimuth)])
        line = measure(xy, yaw, args.settle, args.duration)
        speeds.append(line["drift_um_per_s"])
        print(json.dumps(line), flush=True)
    print(
        json.dumps(
            {
                "poses": args.poses,
                "drift_um_per_s_median": float(np.median(speeds)),
                "drift_um_per_s_min": float(np.min(speeds)),
                "drift_um_per_s_max": float(np.max(speeds)),
            }
        )
    )


if __name__ == "__main__":
    main()
