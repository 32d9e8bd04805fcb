"""Example 4: a plugin package's primitive composed with stock ones, on the simulator.

``examples/bt_manip_wiggle`` is a third-party package written only against the public API. Its
``LiftAndPresent`` lifts the cuboid that stock ``Grasp`` holds to 8 cm and holds it; its named
tree ``lift_and_carry`` then lets stock ``Reposition`` carry it on to the goal. This script runs
that tree on level-3 goals 12 cm from the arena centre, with the cuboid starting within a pinch's
reach, and prints one JSON line per seed: the lift's height, whether the grasp was ever lost, the
final distance to the goal.

Run (after ``pip install -e examples/bt_manip_wiggle``)::

    python examples/04_plugin_package.py --seeds 1,2,3
"""

from __future__ import annotations

import argparse
import json
import math
import tempfile
from pathlib import Path

import numpy as np
from trifinger_simulation.tasks import move_cuboid

from bt_manip import run_episode
from bt_manip.task.goals import Goal, write_goal_file, write_pose_file

TREE = "lift_and_carry"
"""The plugin's tree, by the name its package declares in the ``bt_manip.trees`` entry points."""
GOAL_DISTANCE_M = 0.12
"""Goal distance from the arena centre [m]."""
START_RADIUS_M = 0.05
"""The cuboid starts at most this far from the centre [m] (within a pinch's reach)."""


def task_for(seed: int) -> tuple[Goal, move_cuboid.Pose]:
    """A level-3 goal 12 cm out (random direction and height) and a start near the centre."""
    rng = np.random.default_rng(seed)
    direction = rng.uniform(0.0, 2.0 * math.pi)
    goal_position = [
        GOAL_DISTANCE_M * math.cos(direction),
        GOAL_DISTANCE_M * math.sin(direction),
        rng.uniform(0.03, 0.09),
    ]
    goal = Goal(3, move_cuboid.Pose(np.array(goal_position), np.array([0.0, 0.0, 0.0, 1.0])))
    radius, angle, yaw = (
        rng.uniform(0.0, START_RADIUS_M),
        rng.uniform(0, 2 * math.pi),
        rng.uniform(0, math.pi),
    )
    start = move_cuboid.Pose(
        np.array([radius * math.cos(angle), radius * math.sin(angle), 0.01]),
        np.array([0.0, 0.0, math.sin(yaw / 2.0), math.cos(yaw / 2.0)]),
    )
    return goal, start


def run_seed(seed: int, duration_s: float, work_dir: Path) -> dict[str, object]:
    """One episode of the plugin tree; the figures of the lift and the carry."""
    goal, start = task_for(seed)
    goal_file, init_file = work_dir / f"goal_{seed}.json", work_dir / f"init_{seed}.json"
    write_goal_file(goal_file, goal)
    write_pose_file(init_file, start)
    result = run_episode(
        goal_file=goal_file, init_file=init_file, seed=seed, duration_s=duration_s, tree=TREE
    )
    lifts = [e for e in result.timeline if e.path.endswith("LiftAndPresent")]
    lift_end = lifts[0].end_s if lifts and lifts[0].end_s is not None else None
    heights = result.object_position[:, 2]
    lift_height = float(heights[int(lift_end * 1000) - 1]) if lift_end else None
    failures = [e.reason for e in result.timeline if e.status == "FAILURE"]
    final = np.asarray(result.final_pose["position"]) if result.final_pose else None
    return {
        "seed": seed,
        "goal": [round(v, 4) for v in goal.pose.position.tolist()],
        "lift_succeeded": bool(lifts) and lifts[0].status == "SUCCESS",
        "height_at_lift_end_m": None if lift_height is None else round(lift_height, 4),
        "failures": failures,
        "tree_status": result.tree_status,
        "final_error_m": None
        if final is None
        else round(float(np.linalg.norm(final - goal.pose.position)), 4),
        "score": round(result.score, 1),
    }


def main(argv: list[str] | None = None) -> list[dict[str, object]]:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", default="1,2,3", help="comma-separated seeds")
    parser.add_argument("--duration", type=float, default=20.0, help="episode length [s]")
    args = parser.parse_args(argv)
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for seed in (int(s) for s in args.seeds.split(",")):
            row = run_seed(seed, args.duration, Path(tmp))
            print(json.dumps(row), flush=True)
            rows.append(row)
    return rows


if __name__ == "__main__":
    main()
