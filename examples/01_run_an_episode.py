"""Example 1: run one episode of a stock level tree on the simulator and read its result.

Run::

    python examples/01_run_an_episode.py --level 1 --seed 0 --duration 120

``bt-manip run --level 1 --out runs/level1`` does the same from the shell and writes the run
directory (result.json, trajectory.npz, events.jsonl).
"""

from __future__ import annotations

import argparse

from bt_manip import run_episode


def main(argv: list[str] | None = None) -> float:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--level", type=int, default=1, choices=(1, 2, 3, 4))
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--duration", type=float, default=120.0, help="simulated seconds")
    args = parser.parse_args(argv)
    result = run_episode(level=args.level, seed=args.seed, duration_s=args.duration)
    print(f"score {result.score:.0f} over {result.steps} steps, tree {result.tree_status}")
    for entry in result.timeline:  # which node ran when, in simulation time
        end = "..." if entry.end_s is None else f"{entry.end_s:6.2f}"
        print(f"  {entry.start_s:6.2f} - {end}  {entry.status:8s} {entry.path}")
    return result.score


if __name__ == "__main__":
    main()
