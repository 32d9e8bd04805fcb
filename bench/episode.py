"""Benchmark of one full episode against the bare simulator, in the same run (not a test).

Prints one JSON object. All numbers come from this run, on this machine:

* ``bare``: the simulator alone, ``CuboidPlatform.append_desired_action`` +
  ``get_robot_observation`` with a fixed torque action (``step_us``), and pybullet's
  ``stepSimulation`` alone on the same client (``pybullet_step_us``); ``real_time_factor`` =
  simulated seconds / wall seconds of the platform steps.
* ``episode``: :func:`bt_manip.episodes.episode.run_episode` exactly as ``bt-manip run`` calls it
  (level,
  seed, duration), with timers wrapped around its collaborators' methods: ``real_time_factor``
  (simulated / wall seconds of the runner's loop, i.e. ``result.wall_time_s``), ``step_us`` per
  physics step and its split ``split_us`` into

  - ``physics``: platform calls (``append_desired_action``, ``get_robot_observation``,
    ``get_true_object_pose``, ``get_camera_observation``),
  - ``control``: ``ImpedanceController.torques`` (kinematics + impedance law) and sampling the
    fingertip command (``setpoint`` of every command set through ``Context.set_command``),
  - ``estimation``: the object pose estimator's ``update`` (once per tree tick),
  - ``tree``: ``root.tick_once`` (every tick, primitives' planning included), amortised per step,
  - ``cost``: the task's per-step cost (``bt_manip.task.goals.evaluate``, i.e.
    ``move_cuboid.evaluate_state``),
  - ``other``: the rest of the runner's loop (bookkeeping, trajectory recording);

  plus ``setup_s`` (platform, kinematics, tree building) and the episode's score.
* ``peak_rss_mb``: peak resident memory of this process after the bare run and after the
  episode (``resource.getrusage``, cumulative maximum).

* ``recording`` (with ``--rerun``): the episode ran with the telemetry hook of ``bt-manip run
  --rerun`` (:mod:`bt_manip.episodes.telemetry`, so ``episode.step_us`` includes it), then the
  recording was built from the run directory: ``build_s`` (wall time of
  :func:`bt_manip.episodes.recording.save_recording`), ``rrd_mb``, ``telemetry_samples``.

Run: ``python bench/episode.py`` (a full 120 s level-4 episode; about 2 minutes here) or
``python bench/episode.py --duration 20 --level 1`` for a quick look.
"""

from __future__ import annotations

import argparse
import json
import resource
import sys
import time
from collections import defaultdict
from collections.abc import Callable
from typing import Any

import numpy as np

from bt_manip.control.robot import TIME_STEP_S


def _peak_rss_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0  # kB on Linux


def bare_simulator(steps: int, seed: int) -> dict[str, float]:
    """Step the platform with a constant action; then pybullet alone on the same client."""
    import pybullet

    from bt_manip.sim.platform import CuboidPlatform

    with CuboidPlatform(seed=seed) as platform:
        action = platform.Action(torque=np.array([0.0, 0.05, -0.05] * 3))
        start = time.perf_counter()
        for _ in range(steps):
            t = platform.append_desired_action(action)
            platform.get_robot_observation(t + 1)
        platform_s = time.perf_counter() - start
        client = platform.pybullet_client_id
        start = time.perf_counter()
        for _ in range(steps):
            pybullet.stepSimulation(physicsClientId=client)
        pybullet_s = time.perf_counter() - start
        sim_s = steps * platform.time_step_s
    return {
        "steps": steps,
        "step_us": 1e6 * platform_s / steps,
        "pybullet_step_us": 1e6 * pybullet_s / steps,
        "real_time_factor": sim_s / platform_s,
    }


class _Timers:
    """Accumulated wall time per category [s], filled by wrapped methods."""

    def __init__(self) -> None:
        self.seconds: dict[str, float] = defaultdict(float)
        self.calls: dict[str, int] = defaultdict(int)

    def wrap(self, obj: Any, method: str, category: str) -> None:
        """Replace ``obj.method`` (an instance attribute) by a timed call."""
        inner: Callable[..., Any] = getattr(obj, method)
        seconds, calls = self.seconds, self.calls

        def timed(*args: Any, **kwargs: Any) -> Any:
            start = time.perf_counter()
            try:
                return inner(*args, **kwargs)
            finally:
                seconds[category] += time.perf_counter() - start
                calls[category] += 1

        setattr(obj, method, timed)


def instrumented_episode(
    level: int, seed: int, duration_s: float, tree: str | None, rerun: bool = False
) -> dict:
    """Run ``run_episode`` with timers around platform, controller, estimator and tree (and
    with ``rerun`` the telemetry hook, then build the recording)."""
    import bt_manip.episodes.episode as episode

    timers = _Timers()
    real_make_context, real_build = episode.make_context, episode.build

    def make_context(platform: Any, seed: int) -> Any:
        context = real_make_context(platform, seed)
        for method in (
            "append_desired_action",
            "get_robot_observation",
            "get_true_object_pose",
            "get_camera_observation",
        ):
            timers.wrap(platform, method, "physics")
        timers.wrap(context.controller, "torques", "control")
        if context.estimator is not None:
            timers.wrap(context.estimator, "update", "estimation")
        _time_commands(context, timers)
        return context

    def build(spec: Any, registry: Any, context: Any = None) -> Any:
        built = real_build(spec, registry, context)
        timers.wrap(built.root, "tick_once", "tree")
        return built

    import bt_manip.task.goals as task

    real_evaluate = task.evaluate
    episode.make_context, episode.build = make_context, build
    timers.wrap(task, "evaluate", "cost")
    telemetry = None
    if rerun:
        from bt_manip.episodes.telemetry import Telemetry

        telemetry = Telemetry()
    start = time.perf_counter()
    try:
        result = episode.run_episode(
            level=level, seed=seed, duration_s=duration_s, tree=tree, telemetry=telemetry
        )
    finally:
        episode.make_context, episode.build = real_make_context, real_build
        task.evaluate = real_evaluate
    total_s = time.perf_counter() - start
    loop_s = result.wall_time_s
    steps = max(result.steps, 1)
    split = {k: 1e6 * timers.seconds.get(k, 0.0) / steps for k in ("physics", "control")}
    split["estimation"] = 1e6 * timers.seconds.get("estimation", 0.0) / steps
    split["tree"] = 1e6 * timers.seconds.get("tree", 0.0) / steps
    split["cost"] = 1e6 * timers.seconds.get("cost", 0.0) / steps
    split["other"] = 1e6 * loop_s / steps - sum(split.values())
    recording = _build_recording(result, telemetry) if rerun else None
    return {
        "level": level,
        "seed": seed,
        "duration_s": duration_s,
        "steps": result.steps,
        "ticks": result.ticks,
        "score": result.score,
        "tree_status": result.tree_status,
        "real_time_factor": result.steps * TIME_STEP_S / loop_s,
        "step_us": 1e6 * loop_s / steps,
        "split_us": split,
        "tick_us_mean": 1e6 * timers.seconds.get("tree", 0.0) / max(result.ticks, 1),
        "max_tick_ms": 1e3 * result.max_tick_wall_s,
        "setup_s": total_s - loop_s,
        "untimed_commands": timers.calls.get("untimed_commands", 0),
        "rerun": rerun,
        "recording": recording,
    }


def _build_recording(result: Any, telemetry: Any) -> dict[str, float]:
    """Write the run's files to a temporary directory and time building its ``.rrd``."""
    import tempfile
    from pathlib import Path

    from bt_manip.episodes.episode import write_outputs
    from bt_manip.episodes.recording import save_recording

    with tempfile.TemporaryDirectory(prefix="bench-rerun-") as scratch:
        write_outputs(result, scratch, telemetry=telemetry)
        start = time.perf_counter()
        saved = save_recording(scratch, Path(scratch) / "episode.rrd")
        build_s = time.perf_counter() - start
    return {
        "build_s": build_s,
        "rrd_mb": saved["bytes"] / 1e6,
        "telemetry_samples": len(telemetry),
    }


def _time_commands(context: Any, timers: _Timers) -> None:
    """Time ``setpoint`` of every command written through ``context.set_command`` (control).

    The command object itself is kept (identity matters to primitives); its ``setpoint`` is
    replaced by a timed one on the instance. Commands that refuse instance attributes (slots)
    stay untimed and are counted in ``timers.calls["untimed_commands"]``.
    """
    real_set_command = context.set_command

    def set_command(command: Any, owner: Any = None) -> None:
        if "setpoint" not in getattr(command, "__dict__", {}):
            inner = command.setpoint
            seconds = timers.seconds

            def setpoint(t: float) -> Any:
                start = time.perf_counter()
                try:
                    return inner(t)
                finally:
                    seconds["control"] += time.perf_counter() - start

            try:
                object.__setattr__(command, "setpoint", setpoint)
            except (AttributeError, TypeError):
                timers.calls["untimed_commands"] += 1
        real_set_command(command, owner)

    context.set_command = set_command


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--level", type=int, default=4, choices=(1, 2, 3, 4))
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--duration", type=float, default=120.0, help="episode length [s]")
    parser.add_argument("--bare-steps", type=int, default=20000, help="bare simulator steps")
    parser.add_argument("--tree", help="tree file or stock tree name (default level<N>)")
    parser.add_argument("--out", help="also write the JSON to this file")
    parser.add_argument(
        "--rerun",
        action="store_true",
        help="run with the telemetry of `bt-manip run --rerun` and time building the recording",
    )
    args = parser.parse_args(argv)

    bare = bare_simulator(args.bare_steps, args.seed)
    rss_bare = _peak_rss_mb()
    ep = instrumented_episode(args.level, args.seed, args.duration, args.tree, args.rerun)
    report = {
        "bare": bare,
        "episode": ep,
        "episode_vs_bare_step": ep["step_us"] / bare["step_us"],
        "peak_rss_mb": {"after_bare": rss_bare, "after_episode": _peak_rss_mb()},
        "python": sys.version.split()[0],
    }
    text = json.dumps(report, indent=2)
    print(text)
    if args.out:
        with open(args.out, "w", encoding="utf-8") as stream:
            stream.write(text + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
