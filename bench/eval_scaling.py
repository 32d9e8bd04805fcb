"""Benchmark: ``evaluate`` throughput with 1 and 2 local workers, in the same run (not a test).

Runs the same episodes (same seeds) twice into fresh temporary directories, first with one
worker process, then with two, and prints one JSON object:

* ``workers_1`` / ``workers_2``: wall time [s] of the whole ``evaluate`` call (process pool start
  included, as a user sees it) and ``episodes_per_min``;
* ``speedup``: ``episodes_per_min`` with 2 workers over 1 (the issue asks >= 1.8 on 2 cores);
* ``speedup_simulated_time``: the same ratio for simulated seconds per wall second (robust when
  episodes end early, e.g. on a node error);
* ``scores_identical``: whether both runs gave bit-identical scores (they must; see
  docs/evaluation.md on the ProxSuite AVX-512 problem).
* ``load_average``: the 1-minute load average before and after, to judge a noisy machine.

Run: ``python bench/eval_scaling.py`` (6 level-1..3 episodes of 10 s each per run; about 1.5
minutes here). ``--episodes``, ``--duration`` and ``--levels`` change the work; ``--tree hold``
runs every episode as a full-length hold (physics + control only), which measures the scaling
of the simulation itself even while the stock trees end episodes early.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time

HOLD_TREE = """\
format: 1
main: hold
description: "Hold the fingertips where they are: physics and control only (benchmark load)."
trees:
  hold:
    Sequence:
      memory: true
      children:
        - YawAligned
"""
"""``--tree hold``: a tree that finishes at once, so every episode is a full-length hold."""


def measure(
    workers: int,
    levels: list[int],
    episodes: int,
    duration_s: float,
    seed: int,
    tree: str | None,
) -> dict:
    """One ``evaluate`` call in a fresh directory; wall time, throughput and the scores."""
    from bt_manip.control.robot import TIME_STEP_S
    from bt_manip.episodes.evaluation import evaluate

    with tempfile.TemporaryDirectory(prefix=f"bt-manip-scaling-w{workers}-") as out:
        start = time.perf_counter()
        summary = evaluate(
            levels=levels,
            episodes=episodes,
            seed=seed,
            workers=workers,
            duration_s=duration_s,
            tree=tree,
            out_dir=out,
            progress=False,
        )
        wall_s = time.perf_counter() - start
    if summary.failed:
        raise RuntimeError(f"{len(summary.failed)} episode(s) failed: {summary.failed[0]}")
    n = len(summary.records)
    return {
        "workers": workers,
        "episodes": n,
        "wall_s": wall_s,
        "episodes_per_min": 60.0 * n / wall_s,
        "mean_episode_wall_s": sum(r["wall_time_s"] for r in summary.records) / n,
        "simulated_s": sum(r["steps"] for r in summary.records) * TIME_STEP_S,
        "simulated_s_per_wall_s": sum(r["steps"] for r in summary.records) * TIME_STEP_S / wall_s,
        "scores": [r["score"] for r in summary.records],
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--levels", default="1,2,3", help="comma-separated levels")
    parser.add_argument("--episodes", type=int, default=2, help="episodes per level")
    parser.add_argument("--duration", type=float, default=10.0, help="episode length [s]")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument(
        "--tree",
        help="tree for every level: a file, a stock name, or 'hold' (a full-length hold); "
        "default the stock level<N> trees",
    )
    parser.add_argument("--out", help="also write the JSON to this file")
    args = parser.parse_args(argv)
    levels = [int(v) for v in args.levels.split(",")]

    with tempfile.TemporaryDirectory(prefix="bt-manip-scaling-tree-") as tree_dir:
        tree = args.tree
        if tree == "hold":
            tree = os.path.join(tree_dir, "hold.yaml")
            with open(tree, "w", encoding="utf-8") as stream:
                stream.write(HOLD_TREE)
        load_before = os.getloadavg()[0]
        one = measure(1, levels, args.episodes, args.duration, args.seed, tree)
        two = measure(2, levels, args.episodes, args.duration, args.seed, tree)
    report = {
        "levels": levels,
        "episodes_per_level": args.episodes,
        "duration_s": args.duration,
        "tree": args.tree,
        "cpu_count": os.cpu_count(),
        "workers_1": {k: v for k, v in one.items() if k != "scores"},
        "workers_2": {k: v for k, v in two.items() if k != "scores"},
        "speedup": two["episodes_per_min"] / one["episodes_per_min"],
        "speedup_simulated_time": two["simulated_s_per_wall_s"] / one["simulated_s_per_wall_s"],
        "scores_identical": one["scores"] == two["scores"],
        "load_average": {"before": load_before, "after": os.getloadavg()[0]},
    }
    text = json.dumps(report, indent=2)
    print(text)
    if args.out:
        with open(args.out, "w", encoding="utf-8") as stream:
            stream.write(text + "\n")
    return 0 if report["scores_identical"] else 1


if __name__ == "__main__":
    sys.exit(main())
