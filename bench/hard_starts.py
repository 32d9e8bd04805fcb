"""Hard starts: the cuboid far out on one side, the goal far out on the other (not a test).

For each level and episode index, a seed (``--seed`` + 100 * level + index) draws, with
``numpy.random.default_rng(seed)``:

* the start: lying on a long face (object z or object x up), centre 13-15 cm from the arena
  centre at a uniform azimuth, uniform yaw;
* the goal, on the other side (azimuth of the start + pi +- 0.5 rad): 11-15 cm out at levels 1
  and 3 (13-15 cm at level 4), height as the level samples it (0.01 m at level 1, uniform
  [0.01, 0.10] m at level 3, uniform [0.0424, 0.10] m at level 4), a uniform random orientation
  at level 4. Level 2's goal is always (0, 0, 0.06) m (the task defines no other), so its
  episodes are hard starts with the standard goal.

Each episode runs sequentially as ``bt-manip run --level N --init init.json --goal goal.json
--seed S --duration D --out DIR`` (one process each, one at a time), and prints one JSON line:
level, seed, start / goal distances from the centre [m], final position errors [m] and long-axis
error [deg], ``at_goal`` (:func:`bt_manip.episodes.success.is_success`), score, tree status,
and the slowest tick [s] (``max_tick_wall_s``, wall time: inflated when the machine is busy).

Run: ``python bench/hard_starts.py --seed 1000 --out runs/hard`` (20 episodes, about 40 min on
one core); ``--dry-run`` only writes the init and goal files.
"""

from __future__ import annotations

import argparse
import json
import math
import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np
from scipy.spatial.transform import Rotation

from bt_manip.episodes.success import final_errors, is_success
from bt_manip.task import cuboid

START_RADIUS_M = (0.13, 0.15)
"""Range of the start's distance from the arena centre [m]."""
GOAL_RADIUS_M = {1: (0.11, 0.15), 3: (0.11, 0.15), 4: (0.13, 0.15)}
"""Range of the goal's distance from the arena centre per level [m] (level 2: the centre)."""
GOAL_SPREAD_RAD = 0.5
"""The goal's azimuth is the start's + pi +- this [rad]."""


def draw(level: int, seed: int) -> tuple[dict[str, Any], dict[str, Any]]:
    """The initial pose mapping ``{position, orientation}`` and the goal.json mapping.

    Args:
        level: 1..4.
        seed: the episode's seed.

    Returns:
        (init, goal): world frame, metres, xyzw quaternions.
    """
    rng = np.random.default_rng(seed)
    radius = rng.uniform(*START_RADIUS_M)
    azimuth = rng.uniform(0.0, 2.0 * math.pi)
    base = Rotation.identity() if rng.integers(2) == 0 else Rotation.from_euler("y", math.pi / 2)
    orientation = Rotation.from_euler("z", rng.uniform(0.0, 2.0 * math.pi)) * base
    start = [radius * math.cos(azimuth), radius * math.sin(azimuth), cuboid.RESTING_HEIGHT_M]
    goal_orientation = [0.0, 0.0, 0.0, 1.0]
    if level == 2:
        goal_position = [0.0, 0.0, 0.06]
    else:
        goal_radius = rng.uniform(*GOAL_RADIUS_M[level])
        goal_azimuth = azimuth + math.pi + rng.uniform(-GOAL_SPREAD_RAD, GOAL_SPREAD_RAD)
        height = {1: 0.01, 3: rng.uniform(0.01, 0.10), 4: rng.uniform(0.0424, 0.10)}[level]
        goal_position = [
            goal_radius * math.cos(goal_azimuth),
            goal_radius * math.sin(goal_azimuth),
            height,
        ]
        if level == 4:
            goal_orientation = Rotation.random(random_state=rng).as_quat().tolist()
    init = {"position": start, "orientation": orientation.as_quat().tolist()}
    goal = {
        "difficulty": level,
        "goal": {"position": goal_position, "orientation": goal_orientation},
    }
    return init, goal


def run_one(level: int, seed: int, out: Path, duration_s: float, dry_run: bool) -> dict[str, Any]:
    """Write the episode's files, run it (unless ``dry_run``) and summarise it."""
    directory = out / f"level{level}-seed{seed}"
    directory.mkdir(parents=True, exist_ok=True)
    init, goal = draw(level, seed)
    (directory / "init.json").write_text(json.dumps(init))
    (directory / "goal.json").write_text(json.dumps(goal))
    line: dict[str, Any] = {
        "level": level,
        "seed": seed,
        "start_r_m": round(float(np.hypot(*init["position"][:2])), 4),
        "goal_r_m": round(float(np.hypot(*goal["goal"]["position"][:2])), 4),
        "goal_z_m": round(goal["goal"]["position"][2], 4),
    }
    if dry_run:
        return line
    run_dir = directory / "run"
    command = [
        str(Path(sys.executable).with_name("bt-manip")),
        "run",
        "--level",
        str(level),
        "--init",
        str(directory / "init.json"),
        "--goal",
        str(directory / "goal.json"),
        "--seed",
        str(seed),
        "--duration",
        str(duration_s),
        "--out",
        str(run_dir),
        "--overwrite",
    ]
    done = subprocess.run(command, capture_output=True, text=True)
    result_path = run_dir / "result.json"
    if done.returncode != 0 or not result_path.is_file():
        line["error"] = (done.stderr or done.stdout)[-400:]
        return line
    result = json.loads(result_path.read_text())
    errors = final_errors(result)
    line.update(
        {
            "xy_error_mm": round(errors["xy_error_m"] * 1000, 1) if errors else None,
            "z_error_mm": round(errors["z_error_m"] * 1000, 1) if errors else None,
            "axis_error_deg": round(errors["axis_error_deg"], 1) if errors and level == 4 else None,
            "at_goal": is_success(level, errors),
            "score": round(result["score"]),
            "tree_status": result["tree_status"],
            "max_tick_wall_s": round(result["max_tick_wall_s"], 3),
            "max_tick_node": result.get("max_tick_node"),
        }
    )
    return line


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--seed", type=int, default=1000, help="base seed (default 1000)")
    parser.add_argument("--levels", default="1,2,3,4", help="comma-separated levels")
    parser.add_argument("--per-level", type=int, default=5, help="episodes per level")
    parser.add_argument(
        "--first-index", type=int, default=0, help="first episode index (to resume a series)"
    )
    parser.add_argument("--duration", type=float, default=120.0, help="episode length [s]")
    parser.add_argument("--out", type=Path, default=Path("runs/hard_starts"))
    parser.add_argument("--dry-run", action="store_true", help="write the files, run nothing")
    args = parser.parse_args(argv)
    for level in (int(v) for v in args.levels.split(",")):
        for index in range(args.first_index, args.per_level):
            seed = args.seed + 100 * level + index
            line = run_one(level, seed, args.out, args.duration, args.dry_run)
            print(json.dumps(line), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
