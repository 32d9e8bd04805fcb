"""Evaluation at scale: many episodes per level, in parallel, resumable, summarised as RRC ranked.

:func:`evaluate` runs ``episodes`` episodes of every level in ``levels``::

    summary = evaluate(levels=(1, 2, 3, 4), episodes=20, seed=7, out_dir="evals/run1")
    print(summary.table())

What it guarantees:

* **Seeds from (seed, level, index) only** (:mod:`bt_manip.episodes.tasks`): episode ``i`` of
  level ``L`` runs with :func:`episode_seed` ``(seed, L, i)``, so scores do not depend on the
  number of workers, the backend or the order in which episodes finish. Every episode runs in a
  fresh :class:`~bt_manip.sim.platform.CuboidPlatform`.
* **Same outputs as** ``bt-manip run``: each episode gets
  ``out_dir/level{L}/episode{i:03d}-seed{s}/`` with ``result.json``, ``trajectory.npz`` and
  ``events.jsonl`` (plus ``eval_episode.json``, the episode's task, used when resuming); the
  layout is :mod:`bt_manip.episodes.run_dir`'s.
* **Atomic and resumable** (:mod:`bt_manip.episodes.store`): a worker
  (:mod:`bt_manip.episodes.worker`) runs its episode in a private temporary directory and
  returns the files' bytes; the driver writes them into a hidden staging directory beside the
  final one and renames it into place (``os.replace``). An interrupted run therefore leaves only
  complete episode directories (and hidden leftovers, removed on the next run); rerunning with
  the same ``out_dir`` skips every episode whose directory is complete and runs the rest. A
  finished episode made with other settings (duration, tree) is an error, not a silent mix.
* **Backends** (:mod:`bt_manip.episodes.batch`): ``"local"``, a ``spawn`` process pool;
  ``"ray"``, the same episodes as Ray tasks. Because the files travel back to the driver, a
  cluster needs no shared file system, only bt_manip installed on every node.

``out_dir/summary.json`` (:mod:`bt_manip.episodes.summary`) holds the per-level statistics, the
success rate (:mod:`bt_manip.episodes.success`) and ``weighted_total`` = sum over levels of
level x median score, the RRC 2020 Phase 3 ranking number.

This module is the documented entry point: the names of the modules above that users and the
CLI need are importable from here too.

Wall-clock time is used here for progress and ETA only, never in an episode.
"""

from __future__ import annotations

import json
import os
import sys
import time
from collections.abc import Callable, Iterable, Sequence
from dataclasses import asdict
from pathlib import Path
from typing import IO, Any

import numpy as np

from bt_manip.episodes.batch import BACKENDS, Outcome, run_local, run_ray
from bt_manip.episodes.progress import Progress
from bt_manip.episodes.record import episode_record
from bt_manip.episodes.run_dir import (
    RESULT_FILE,
    SUMMARY_FILE,
    TASK_FILE,
    read_json_object,
    write_json_atomic,
)
from bt_manip.episodes.store import read_finished, remove_leftovers, write_episode
from bt_manip.episodes.success import (
    SUCCESS_AXIS_TOLERANCE_DEG,
    SUCCESS_POSITION_TOLERANCE_M,
    final_errors,
    is_success,
)
from bt_manip.episodes.summary import SUMMARY_SCHEMA_VERSION, LevelSummary, Summary, read_summary
from bt_manip.episodes.tasks import EpisodeTask, episode_seed, make_tasks
from bt_manip.episodes.worker import EpisodeOutput, run_episode_task
from bt_manip.sim.faults import FaultConfig
from bt_manip.validators import integer, positive_int, positive_number

__all__ = [
    "BACKENDS",
    "RESULT_FILE",
    "SUCCESS_AXIS_TOLERANCE_DEG",
    "SUCCESS_POSITION_TOLERANCE_M",
    "SUMMARY_FILE",
    "SUMMARY_SCHEMA_VERSION",
    "TASK_FILE",
    "EpisodeOutput",
    "EpisodeTask",
    "LevelSummary",
    "Outcome",
    "Progress",
    "Summary",
    "episode_record",
    "episode_seed",
    "evaluate",
    "final_errors",
    "is_success",
    "make_tasks",
    "read_finished",
    "read_json_object",
    "read_summary",
    "remove_leftovers",
    "run_episode_task",
    "write_episode",
]


def _check_levels(levels: Iterable[int]) -> list[int]:
    try:
        values = list(levels)
    except TypeError:
        raise TypeError(f"levels must be a sequence of ints, got {levels!r}") from None
    if not values:
        raise ValueError("levels must name at least one level")
    for level in values:
        if (
            isinstance(level, bool)
            or not isinstance(level, int | np.integer)
            or level not in (1, 2, 3, 4)
        ):
            raise ValueError(f"levels must be 1, 2, 3 or 4, got {level!r}")
    if len(set(values)) != len(values):
        raise ValueError(f"levels must not repeat, got {values}")
    return [int(v) for v in values]


def _validate_trees(levels: Sequence[int], tree: str | None) -> None:
    """Fail before starting workers if a tree does not load or validate."""
    from bt_manip.framework.errors import ValidationError
    from bt_manip.framework.registry import default_registry
    from bt_manip.framework.tree_catalogue import load_tree
    from bt_manip.framework.validation import validate

    registry = default_registry()
    names = {tree} if tree is not None else {f"level{level}" for level in levels}
    for name in sorted(names):
        issues = validate(load_tree(name), registry)
        if issues:
            raise ValidationError(issues)


def evaluate(
    levels: Sequence[int] = (1, 2, 3, 4),
    episodes: int = 10,
    seed: int = 0,
    workers: int | None = None,
    backend: str = "local",
    ray_address: str | None = None,
    duration_s: float = 120.0,
    tree: str | os.PathLike[str] | None = None,
    out_dir: str | os.PathLike[str] = "evals",
    progress: bool | IO[str] = True,
    on_result: Callable[[dict[str, Any]], None] | None = None,
    faults: FaultConfig | None = None,
    rerun: bool = False,
) -> Summary:
    """Run ``episodes`` episodes of each level, skipping those already finished in ``out_dir``.

    Args:
        levels: task levels to evaluate, e.g. ``(1, 2, 3, 4)``.
        episodes: episodes per level.
        seed: evaluation seed; episode seeds are :func:`episode_seed` ``(seed, level, index)``.
        workers: parallel episodes (local processes, or CPUs of a local Ray); default
            ``os.cpu_count()``. Ignored with ``ray_address`` (the cluster decides).
        backend: ``"local"`` (process pool) or ``"ray"``.
        ray_address: address of an existing Ray cluster (``backend="ray"`` only).
        duration_s: episode length [s] of simulation time (the task: 120).
        tree: tree file or stock tree name used at every level; default ``level<N>`` per level.
        out_dir: evaluation directory (created; reused to resume).
        progress: print a progress line to stderr (``True``), to a given stream, or not.
        on_result: called in the driver with each record as soon as it is written (for
            monitoring; an exception raised there interrupts the evaluation, leaving every
            finished episode on disk).
        faults: fault injection for every episode (:class:`bt_manip.sim.faults.FaultConfig`; the
            drawn values come from each episode's seed, so clean and faulty evaluations with
            the same ``seed`` run the same goals and initial poses).
        rerun: also write each episode's Rerun recording (``episode.rrd``) and
            ``telemetry.npz`` into its directory (needs rerun-sdk; not part of the settings a
            resumed evaluation must match).

    Returns:
        The :class:`Summary`, also written to ``out_dir/summary.json``.

    Raises:
        ValueError / TypeError: bad arguments (the message names the parameter), an invalid tree,
            or an ``out_dir`` holding episodes made with other settings.
    """
    wall_start = time.monotonic()
    levels = _check_levels(levels)
    episodes = positive_int(episodes, "episodes")
    integer(seed, "seed", low=0)
    if workers is None:
        workers = os.cpu_count() or 1
    workers = positive_int(workers, "workers")
    if backend not in BACKENDS:
        raise ValueError(f"backend must be one of {', '.join(BACKENDS)}, got {backend!r}")
    if ray_address is not None and backend != "ray":
        raise ValueError("ray_address is only used with backend='ray'")
    positive_number(duration_s, "duration_s")
    tree_name = None if tree is None else os.fspath(tree)
    _validate_trees(levels, tree_name)

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    remove_leftovers(out, levels)
    tasks = make_tasks(levels, episodes, int(seed), float(duration_s), tree_name, faults)
    records: list[dict[str, Any]] = []
    pending: list[EpisodeTask] = []
    for task in tasks:
        record = read_finished(task, out)
        if record is None:
            pending.append(task)
        else:
            records.append(record)
    skipped = len(records)
    stream = None if progress is False else (sys.stderr if progress is True else progress)
    bar = Progress(len(tasks), skipped, stream) if stream is not None else None
    failed: list[dict[str, Any]] = []
    ran = 0
    config = {
        "levels": levels,
        "episodes": episodes,
        "seed": int(seed),
        "duration_s": float(duration_s),
        "tree": tree_name,
        "faults": None if faults is None else json.loads(json.dumps(asdict(faults))),
        "backend": backend,
        "workers": workers,
        "ray_address": ray_address,
    }

    def summarise() -> Summary:
        summary = Summary.build(
            levels,
            records,
            failed=failed,
            ran=ran,
            skipped=skipped,
            config=config,
            wall_time_s=time.monotonic() - wall_start,
        )
        write_json_atomic(out / SUMMARY_FILE, summary.to_dict())
        return summary

    if pending:
        n_workers = min(workers, len(pending))
        outcomes = (
            run_local(pending, n_workers, rerun)
            if backend == "local"
            else run_ray(pending, n_workers, ray_address, rerun)
        )
        try:
            for task, output, error in outcomes:
                if output is None:
                    failed.append(
                        {
                            "level": task.level,
                            "index": task.index,
                            "seed": task.seed,
                            "error": f"{type(error).__name__}: {error}",
                        }
                    )
                    if bar is not None:
                        bar.update(None, failed=True)
                    continue
                write_episode(output, out)
                records.append(output.record)
                ran += 1
                if bar is not None:
                    bar.update(output.record)
                if on_result is not None:
                    on_result(output.record)
        except BaseException:
            outcomes.close()
            summarise()  # what finished so far, marked by ran / skipped
            raise
        finally:
            if bar is not None:
                bar.close()
    elif bar is not None:
        bar.close()
    return summarise()
