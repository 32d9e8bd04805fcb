"""The carry-goal search per call, with the compiled IK and with the numpy IK (not a test).

``HoldableGoal`` runs :func:`bt_manip.manipulation.nearest_holdable_goal` at the start of every
level-4 episode and again after drops; in real time the fingers wait for it (docs/realtime.md).
This benchmark draws ``--goals`` goals of ``--level`` from ``--seed``
(:func:`bt_manip.task.goals.sample_goal`) and times that search on each, from the default joint
position, with the parameters of the stock tree's ``HoldableGoal`` node (the tree file's values,
the manifest's defaults for the rest), twice per goal, alternating:

* ``compiled``: :meth:`TriFingerKinematics.inverse_kinematics` as shipped (numba,
  ``chain_kernels.ik_solve``);
* ``numpy``: the same planner with the kernel turned off (pinocchio's Jacobians and
  ``numpy.linalg.solve``, the path for models the kernel does not handle).

Both variants are warmed up on one goal first (the compiled kernel loads from numba's cache).
Prints one JSON line: per variant the wall time per call [s] (median, p90, max, total), the IK
calls and the wall time inside them, the number of goals whose answers differ between the two
(position, orientation, shift, holdability; 1e-12 tolerance), and the ratio of the totals.

Run: ``python bench/planning.py`` (60 level-4 goals, about 15 s on one core).
"""

from __future__ import annotations

import argparse
import json
import statistics
import time
from typing import Any

import numpy as np

from bt_manip.control.kinematics import TriFingerKinematics
from bt_manip.framework.spec import NodeSpec
from bt_manip.framework.tree_catalogue import load_tree
from bt_manip.manipulation import GraspPlanner, NearGoal, nearest_holdable_goal
from bt_manip.primitives.holdable_goal import HoldableGoal
from bt_manip.task.goals import sample_goal


def holdable_goal_params(tree: str) -> dict[str, Any]:
    """The first ``HoldableGoal`` node's parameters in ``tree``, the manifest's defaults filled
    in (raises ``LookupError`` when the tree has none)."""
    spec = load_tree(tree)
    stack: list[NodeSpec] = list(spec.trees.values())
    while stack:
        node = stack.pop(0)
        if node.type == "HoldableGoal":
            params = {p.name: p.default for p in HoldableGoal.manifest.params if not p.required}
            params.update(node.params)
            return params
        stack.extend(node.children)
    raise LookupError(f"{tree}: no HoldableGoal node")


class TimedKinematics(TriFingerKinematics):
    """The shipped kinematics, counting IK calls and their wall time; ``compiled=False`` turns
    the kernel off (the numpy path)."""

    def __init__(self, compiled: bool) -> None:
        super().__init__()
        self.compiled = compiled
        self.calls = 0
        self.seconds = 0.0

    def _solve_ik_compiled(self, *args: Any) -> Any:
        return super()._solve_ik_compiled(*args) if self.compiled else None

    def inverse_kinematics(self, *args: Any, **kwargs: Any) -> Any:
        start = time.perf_counter()
        try:
            return super().inverse_kinematics(*args, **kwargs)
        finally:
            self.calls += 1
            self.seconds += time.perf_counter() - start


def answer_key(answer: Any) -> tuple[Any, ...]:
    """What the search decided, for comparing the two variants."""
    return (
        answer.holdable,
        answer.shift_m,
        answer.height_offset_m,
        answer.tilt_rad,
        *np.asarray(answer.position).tolist(),
        *np.asarray(answer.orientation).tolist(),
    )


def same(a: tuple[Any, ...], b: tuple[Any, ...]) -> bool:
    return a[0] == b[0] and np.allclose(a[1:], b[1:], rtol=0.0, atol=1e-12)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--level", type=int, default=4, help="task level of the goals")
    parser.add_argument("--goals", type=int, default=60, help="how many goals")
    parser.add_argument("--seed", type=int, default=20261225, help="seed of the goals")
    parser.add_argument("--tree", default=None, help="tree whose HoldableGoal to use (level<N>)")
    args = parser.parse_args()
    params = holdable_goal_params(args.tree or f"level{args.level}")
    near = None
    if params["near_shift_m"] or params["near_height_m"] or params["near_tilt_rad"]:
        near = NearGoal(
            shift_m=params["near_shift_m"],
            height_m=params["near_height_m"],
            tilt_rad=params["near_tilt_rad"],
            max_poses=params["near_poses"],
        )
    rng = np.random.default_rng(args.seed)
    goals = [sample_goal(args.level, rng).pose for _ in range(args.goals)]
    q = np.array(TriFingerKinematics.DEFAULT_Q, dtype=float)
    variants = {
        name: TimedKinematics(compiled=name == "compiled") for name in ("compiled", "numpy")
    }
    planners = {name: GraspPlanner(k) for name, k in variants.items()}

    def search(name: str, goal: Any) -> Any:
        return nearest_holdable_goal(
            planners[name],
            goal,
            q,
            args.level,
            params["fingers"],
            tuple(params["pair_offsets_m"]),
            params["max_shift_m"],
            params["step_m"],
            params["min_orientations"],
            0.0,
            near,
        )

    for name in variants:  # warm-up: imports, the kernel's load, pybullet's collision client
        search(name, goals[0])
        variants[name].calls, variants[name].seconds = 0, 0.0
    seconds: dict[str, list[float]] = {name: [] for name in variants}
    answers: dict[str, list[tuple[Any, ...]]] = {name: [] for name in variants}
    for index, goal in enumerate(goals):
        order = list(variants) if index % 2 == 0 else list(reversed(variants))
        for name in order:
            start = time.perf_counter()
            answer = search(name, goal)
            seconds[name].append(time.perf_counter() - start)
            answers[name].append(answer_key(answer))
    report: dict[str, Any] = {
        "level": args.level,
        "goals": args.goals,
        "seed": args.seed,
        "holdable_goal": params,
    }
    for name, times in seconds.items():
        ordered = sorted(times)
        report[name] = {
            "median_s": round(statistics.median(times), 4),
            "p90_s": round(ordered[int(0.9 * (len(ordered) - 1))], 4),
            "max_s": round(ordered[-1], 4),
            "total_s": round(sum(times), 3),
            "ik_calls": variants[name].calls,
            "ik_s": round(variants[name].seconds, 3),
        }
    report["answers_differ"] = sum(
        not same(a, b) for a, b in zip(answers["compiled"], answers["numpy"], strict=True)
    )
    report["numpy_over_compiled"] = round(
        report["numpy"]["total_s"] / report["compiled"]["total_s"], 2
    )
    print(json.dumps(report))


if __name__ == "__main__":
    main()
