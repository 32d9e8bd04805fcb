"""Real-time mode benchmark: one JSON line per level and variant (not a test).

Variants, each a real-time episode on the wall-clock simulator (``bt_manip.sim.realtime``):

* ``floor``: the machine's floor. One thread steps the simulator every 1 ms of wall time with a
  zero torque, nothing else (no backend thread): the late steps a 1 kHz loop cannot avoid here.
  Measured before the episodes and, when there are any, again after them (``"when"``:
  ``"before"``, ``"after"``): a host's noise changes over an hour of episodes.
* ``bare``: the real-time platform's own floor. The simulator stepped every 1 ms of wall time by
  the backend, a dummy control loop (zero torque, no tree, no controller) appending one
  action per observation.
* ``threaded``: the new control path (``RealTimeRunner``: control loop on its own thread), the
  grasp searches in the planning process (``--planning process``, the default) or in the tree's
  ticks (``--planning inline``, as before the planning process), once per entry of
  ``--action-lead`` (the loop's ``action_lead_steps``; default: the loop's default).
* ``inline``: the baseline, the stepped runner's interleaving against the same platform (tick
  and control step in one thread, searches in the ticks), with the repetition limit raised so
  it survives long ticks.

Each of ``bare``, ``threaded`` and ``inline`` runs once per backend of ``--backends``:
``process`` (the default: the simulator in a child process, ``bt_manip.sim.realtime_process``)
and ``thread`` (a backend thread in this process, sharing its GIL).

Prints ``repetitions_per_1000_steps``, ``longest_repetition_run``, ``loop_compute_p99_ms``,
``score``, ``at_goal`` (the final pose within docs/results.md's success criterion) and
``final_errors`` (and more) per line. On a quiet machine::

    python bench/realtime.py --duration 60 --levels 1,2,3,4 --seeds 0,1,2,3,4

Quick check: ``python bench/realtime.py --duration 5 --levels 1``.
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np

from bt_manip.control.loop import MAX_ACTION_LEAD_STEPS, checked_action_lead, repetition_runs
from bt_manip.episodes.episode import run_episode
from bt_manip.episodes.success import final_errors, is_success
from bt_manip.framework.runner import EpisodeResult
from bt_manip.sim.platform import CuboidPlatform
from bt_manip.sim.realtime import RealTimeConfig, RealTimePlatform
from bt_manip.sim.realtime_process import ProcessRealTimePlatform


def bare_loop(duration_s: float, backend: str) -> dict[str, object]:
    """The simulator paced at 1 kHz and a loop that only appends zero torque."""
    config = RealTimeConfig(max_action_repetitions=10**9)
    platform: RealTimePlatform | ProcessRealTimePlatform = (
        ProcessRealTimePlatform(CuboidPlatform, config)
        if backend == "process"
        else RealTimePlatform(CuboidPlatform(), config)
    )
    n = round(duration_s / platform.time_step_s)
    compute: list[float] = []
    with platform:
        index = platform.append_desired_action(platform.Action(torque=np.zeros(9)))
        platform.get_robot_observation(index)
        while index + 1 < n:
            started = time.perf_counter()
            index = platform.append_desired_action(platform.Action(torque=np.zeros(9)))
            compute.append(time.perf_counter() - started)
            platform.get_robot_observation(index)
        platform.stop()
        record = platform.record()
    repeated = record.repeated[:n]
    runs = repetition_runs(repeated)
    return {
        "variant": "bare",
        "backend": backend,
        "steps": int(repeated.size),
        "repetitions_per_1000_steps": 1000.0 * float(repeated.sum()) / max(repeated.size, 1),
        "longest_repetition_run": max(runs, default=0),
        "loop_compute_p99_ms": float(np.percentile(np.asarray(compute) * 1e3, 99)),
        "backend_start_lateness_max_ms": float(record.start_lateness_s.max(initial=0.0) * 1e3),
    }


def paced_floor(duration_s: float) -> dict[str, object]:
    """The machine's floor: one thread steps the simulator every 1 ms of wall time with a
    constant (zero) torque, nothing else; no backend thread, no GIL hand-over.

    A step that starts more than one period after its deadline counts as late (an action the
    robot would have repeated); the deadlines stay fixed, so a stall is caught up back to back
    and every step of it counts, as the real-time backend counts repetitions.
    """
    platform = CuboidPlatform()
    action = platform.Action(torque=np.zeros(9))
    period = platform.time_step_s
    n = round(duration_s / period)
    late = np.zeros(n, dtype=bool)
    gaps: list[float] = []
    start = last = time.perf_counter()
    for step in range(n):
        deadline = start + step * period
        now = time.perf_counter()
        if now < deadline:
            time.sleep(deadline - now)
            now = time.perf_counter()
        late[step] = now - deadline > period
        gaps.append(now - last)
        last = now
        platform.get_robot_observation(platform.append_desired_action(action))
    platform.close()
    runs = repetition_runs(late)
    return {
        "variant": "floor",
        "steps": n,
        "repetitions_per_1000_steps": 1000.0 * float(late.sum()) / n,
        "longest_repetition_run": max(runs, default=0),
        "longest_gap_ms": float(max(gaps) * 1e3),
    }


def _error_message(result: EpisodeResult) -> str | None:
    """The episode's error (e.g. a tree that did not build: 0 steps), or ``None``."""
    return None if result.error is None else result.error.message


def _final(level: int, result: EpisodeResult) -> dict[str, object]:
    """``at_goal`` (the success criterion of docs/results.md) and the final errors [m, deg]."""
    errors = final_errors(result.to_dict())
    return {"at_goal": is_success(level, errors), "final_errors": errors}


def episode(
    level: int,
    seed: int,
    duration_s: float,
    variant: str,
    backend: str,
    planning: str = "process",
    action_lead_steps: int | None = None,
) -> dict[str, object]:
    """One real-time episode (``threaded`` or ``inline``), or a stepped one (``stepped``)."""
    if variant == "stepped":
        result = run_episode(level=level, seed=seed, duration_s=duration_s)
        stepped = {"variant": "stepped", "score": result.score, "steps": result.steps}
        return stepped | _final(level, result) | {"error": _error_message(result)}
    limit = 10**9 if variant == "inline" else RealTimeConfig().max_action_repetitions
    result = run_episode(
        level=level,
        seed=seed,
        duration_s=duration_s,
        realtime=True,
        realtime_inline=variant == "inline",
        realtime_backend=backend,
        realtime_planning="inline" if variant == "inline" else planning,
        realtime_config=RealTimeConfig(max_action_repetitions=limit),
        realtime_action_lead_steps=action_lead_steps if variant == "threaded" else None,
    )
    line: dict[str, object] = {
        "variant": variant,
        "backend": backend,
        "score": result.score,
        "steps": result.steps,
    } | _final(level, result)
    line["error"] = _error_message(result)
    line.update(result.realtime or {})
    return line


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--duration", type=float, default=60.0, help="episode length [s]")
    parser.add_argument("--levels", default="1,2,3,4", help="comma-separated levels")
    parser.add_argument("--seeds", default="0", help="comma-separated seeds")
    parser.add_argument(
        "--variants",
        default="floor,bare,threaded,inline",
        help="floor, bare, threaded, inline, stepped",
    )
    parser.add_argument("--backends", default="process", help="comma-separated: process, thread")
    parser.add_argument(
        "--planning",
        default="process",
        help="comma-separated, where the threaded variant's grasp searches run: process, inline "
        "(each level and seed runs once per entry, back to back)",
    )
    parser.add_argument(
        "--action-lead",
        default=None,
        help="comma-separated, the threaded variant's action_lead_steps (each level and seed "
        "runs once per entry, back to back; default: the control loop's default)",
    )
    args = parser.parse_args()
    variants = args.variants.split(",")
    backends = args.backends.split(",")
    unknown = set(backends) - {"process", "thread"}
    if unknown:
        parser.error(f"--backends: unknown {sorted(unknown)} (process, thread)")
    plannings = args.planning.split(",")
    unknown = set(plannings) - {"process", "inline"}
    if unknown:
        parser.error(f"--planning: unknown {sorted(unknown)} (process, inline)")
    leads: list[int | None] = [None]
    if args.action_lead is not None:
        try:
            leads = [checked_action_lead(int(v)) for v in args.action_lead.split(",")]
        except ValueError:
            parser.error(
                f"--action-lead: expected integers from 1 to {MAX_ACTION_LEAD_STEPS}, "
                f"got {args.action_lead!r}"
            )
    episodes = [variant for variant in variants if variant not in ("floor", "bare")]
    if "floor" in variants:
        print(json.dumps({**paced_floor(args.duration), "when": "before"}), flush=True)
    if "bare" in variants:
        for backend in backends:
            print(json.dumps({"level": None, **bare_loop(args.duration, backend)}), flush=True)
    for level in (int(v) for v in args.levels.split(",")):
        for seed in (int(v) for v in args.seeds.split(",")):
            for variant in episodes:
                for backend in backends if variant != "stepped" else ["-"]:
                    threaded = variant == "threaded"
                    for planning in plannings if threaded else ["inline"]:
                        for lead in leads if threaded else [None]:
                            line = episode(
                                level, seed, args.duration, variant, backend, planning, lead
                            )
                            print(json.dumps({"level": level, "seed": seed, **line}), flush=True)
    if "floor" in variants and episodes:
        print(json.dumps({**paced_floor(args.duration), "when": "after"}), flush=True)


if __name__ == "__main__":
    main()
