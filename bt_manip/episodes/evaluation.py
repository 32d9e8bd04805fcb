"""Evaluation at scale: many episodes per level, in parallel, resumable, summarised as RRC ranked.

:func:`evaluate` runs ``episodes`` episodes of every level in ``levels``::

    summary = evaluate(levels=(1, 2, 3, 4), episodes=20, seed=7, out_dir="evals/run1")
    print(summary.table())

What it guarantees:

* **Seeds from (seed, level, index) only.** Episode ``i`` of level ``L`` runs with
  :func:`episode_seed` ``(seed, L, i)`` (a :class:`numpy.random.SeedSequence` with spawn key
  ``(L, i)``), so scores do not depend on the number of workers, the backend or the order in
  which episodes finish. Every episode runs in a fresh
  :class:`~bt_manip.sim.platform.CuboidPlatform`.
* **Same outputs as** ``bt-manip run``: each episode gets
  ``out_dir/level{L}/episode{i:03d}-seed{s}/`` with ``result.json``, ``trajectory.npz`` and
  ``events.jsonl`` (plus ``eval_episode.json``, the episode's task, used when resuming).
* **Atomic and resumable.** A worker runs its episode in a private temporary directory and
  returns the files' bytes; the driver writes them into a hidden temporary directory beside the
  final one and renames it into place (``os.replace``). An interrupted run therefore leaves only
  complete episode directories (and hidden leftovers, removed on the next run); rerunning with
  the same ``out_dir`` skips every episode whose directory is complete and runs the rest. A
  finished episode made with other settings (duration, tree) is an error, not a silent mix.
* **Backends.** ``"local"``: a process pool with the ``spawn`` start method (pybullet and
  ``fork`` do not mix well; each worker process keeps its own pybullet client). ``"ray"``: the
  same episodes as Ray tasks on a cluster (``ray_address``) or a local Ray with ``workers`` CPUs.
  Because the files travel back to the driver, a cluster needs no shared file system, only
  bt_manip installed on every node.

``out_dir/summary.json`` holds, per level: episodes, mean / median / min / max score, success
rate (final position within 1 cm in xy and in z, and at level 4 the long axis within 15 deg),
the seeds and the scores in episode order; plus ``weighted_total`` = sum over levels of
level x median score, the RRC 2020 Phase 3 ranking number.

Wall-clock time is used here for progress and ETA only, never in an episode.
"""

from __future__ import annotations

import json
import math
import multiprocessing
import os
import shutil
import statistics
import sys
import tempfile
import time
from collections.abc import Callable, Iterable, Iterator, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import IO, Any

import numpy as np

from bt_manip.sim.faults import FaultConfig

BACKENDS = ("local", "ray")
"""Names accepted by :func:`evaluate`'s ``backend``."""

SUCCESS_POSITION_TOLERANCE_M = 0.01
"""Success: final xy distance and final |z| error each below this [m]."""
SUCCESS_AXIS_TOLERANCE_DEG = 15.0
"""Success at level 4: final long-axis angle error below this [deg]."""

TIME_STEP_S = 0.001
"""Physics step of an episode [s] (1 kHz), to tell full-length episodes from cut-short ones."""

RESULT_FILE = "result.json"
TASK_FILE = "eval_episode.json"
SUMMARY_FILE = "summary.json"
SUMMARY_SCHEMA_VERSION = 1
_TMP_MARK = ".tmp-"


# --------------------------------------------------------------------------- episodes as tasks


def episode_seed(seed: int, level: int, index: int) -> int:
    """The seed of episode ``index`` of ``level`` in an evaluation seeded with ``seed``.

    A pure function of its arguments: ``SeedSequence(seed, spawn_key=(level, index))``, first
    32-bit word, so adding episodes or levels never changes the seeds of the others.
    """
    for name, value in (("seed", seed), ("level", level), ("index", index)):
        if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < 0:
            raise ValueError(f"{name} must be an int >= 0, got {value!r}")
    sequence = np.random.SeedSequence(int(seed), spawn_key=(int(level), int(index)))
    return int(sequence.generate_state(1, dtype=np.uint32)[0])


@dataclass(frozen=True)
class EpisodeTask:
    """One episode of an evaluation: everything a worker needs to run it.

    Attributes:
        level: task level 1..4.
        index: episode number within the level, from 0.
        seed: the episode's seed (:func:`episode_seed`).
        duration_s: episode length [s] of simulation time.
        tree: tree file or stock tree name as given (``None``: the stock ``level<N>``).
        faults: fault injection for the episode (``None``: none), as ``bt-manip run`` takes it.
    """

    level: int
    index: int
    seed: int
    duration_s: float
    tree: str | None = None
    faults: FaultConfig | None = None

    @property
    def dir_name(self) -> str:
        """``episode{index:03d}-seed{seed}``."""
        return f"episode{self.index:03d}-seed{self.seed}"

    def directory(self, out_dir: str | os.PathLike[str]) -> Path:
        """``out_dir/level{level}/episode{index:03d}-seed{seed}``."""
        return Path(out_dir) / f"level{self.level}" / self.dir_name

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready (as stored in, and compared with, the episode directory's task file)."""
        return json.loads(json.dumps(asdict(self)))


def make_tasks(
    levels: Sequence[int],
    episodes: int,
    seed: int,
    duration_s: float,
    tree: str | None = None,
    faults: FaultConfig | None = None,
) -> list[EpisodeTask]:
    """All episodes of an evaluation, level by level, in index order."""
    return [
        EpisodeTask(level, index, episode_seed(seed, level, index), float(duration_s), tree, faults)
        for level in levels
        for index in range(episodes)
    ]


@dataclass
class EpisodeOutput:
    """What a worker sends back: the episode's files (name -> bytes) and its record."""

    task: EpisodeTask
    files: dict[str, bytes]
    record: dict[str, Any]


def run_episode_task(task: EpisodeTask, rerun: bool = False) -> EpisodeOutput:
    """Run one episode in this process and return its files and record (the worker function).

    The files are those ``bt-manip run`` writes (``result.json``, ``trajectory.npz``,
    ``events.jsonl``), produced in a private temporary directory that is removed afterwards.
    With ``rerun`` also ``telemetry.npz`` and the Rerun recording ``episode.rrd``
    (:mod:`bt_manip.episodes.recording`).
    """
    from bt_manip.episodes.episode import run_episode, write_outputs

    scratch = Path(tempfile.mkdtemp(prefix="bt-manip-episode-"))
    telemetry = None
    if rerun:
        from bt_manip.episodes.telemetry import Telemetry

        telemetry = Telemetry()
    try:
        result = run_episode(
            level=task.level,
            seed=task.seed,
            duration_s=task.duration_s,
            tree=task.tree,
            events_path=scratch / "events.jsonl",
            faults=task.faults,
            telemetry=telemetry,
        )
        write_outputs(result, scratch, telemetry=telemetry)
        if rerun:
            from bt_manip.episodes.recording import RRD_FILE, save_recording

            save_recording(scratch, scratch / RRD_FILE)
        files = {path.name: path.read_bytes() for path in sorted(scratch.iterdir())}
    finally:
        shutil.rmtree(scratch, ignore_errors=True)
    record = episode_record(json.loads(files[RESULT_FILE]), task)
    return EpisodeOutput(task=task, files=files, record=record)


# --------------------------------------------------------------------------- one episode's record


def final_errors(result: dict[str, Any]) -> dict[str, float] | None:
    """Final pose errors of a result.json mapping, or ``None`` without a final pose or goal.

    Returns:
        ``xy_error_m`` (horizontal distance), ``z_error_m`` (absolute height error) [m] and
        ``axis_error_deg`` (long-axis angle, :func:`bt_manip.task.goals.long_axis_angle_error`)
        [deg].
    """
    from bt_manip.task.goals import long_axis_angle_error

    final, goal = result.get("final_pose"), result.get("goal")
    if not final or not goal:
        return None
    delta = np.asarray(final["position"], dtype=float) - np.asarray(goal["position"], dtype=float)
    axis = long_axis_angle_error(goal["orientation"], final["orientation"])
    return {
        "xy_error_m": float(np.linalg.norm(delta[:2])),
        "z_error_m": float(abs(delta[2])),
        "axis_error_deg": math.degrees(axis),
    }


def is_success(level: int, errors: dict[str, float] | None) -> bool:
    """The success criterion (see the module docstring) for final ``errors`` at ``level``."""
    if errors is None:
        return False
    ok = (
        errors["xy_error_m"] < SUCCESS_POSITION_TOLERANCE_M
        and errors["z_error_m"] < SUCCESS_POSITION_TOLERANCE_M
    )
    if level == 4:
        ok = ok and errors["axis_error_deg"] < SUCCESS_AXIS_TOLERANCE_DEG
    return ok


def episode_record(result: dict[str, Any], task: EpisodeTask) -> dict[str, Any]:
    """The summary's view of one episode, from its result.json mapping."""
    errors = final_errors(result)
    error = result.get("error")
    expected_steps = round(task.duration_s / TIME_STEP_S)
    return {
        "level": task.level,
        "index": task.index,
        "seed": task.seed,
        "score": float(result["score"]),
        "steps": int(result.get("steps", 0)),
        "full_length": int(result.get("steps", 0)) >= expected_steps,
        "tree_status": result.get("tree_status"),
        "node_error": None if not error else error.get("message"),
        "success": is_success(task.level, errors),
        "final_errors": errors,
        "wall_time_s": result.get("wall_time_s"),
        "dir": f"level{task.level}/{task.dir_name}",
    }


# --------------------------------------------------------------------------- files on disk


def read_finished(task: EpisodeTask, out_dir: str | os.PathLike[str]) -> dict[str, Any] | None:
    """The record of ``task`` if its directory in ``out_dir`` is complete, else ``None``.

    Raises:
        ValueError: the directory holds the same episode made with other settings.
    """
    directory = task.directory(out_dir)
    try:
        result = json.loads((directory / RESULT_FILE).read_text(encoding="utf-8"))
        stored = json.loads((directory / TASK_FILE).read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    if not isinstance(result, dict) or "score" not in result:
        return None
    if stored != task.to_dict():
        different = sorted(k for k, v in task.to_dict().items() if stored.get(k) != v)
        raise ValueError(
            f"out_dir {directory} was made with other settings "
            f"({', '.join(f'{k}={stored.get(k)!r}' for k in different)}); use another out_dir"
        )
    return episode_record(result, task)


def write_episode(output: EpisodeOutput, out_dir: str | os.PathLike[str]) -> Path:
    """Write an episode's files atomically into its directory under ``out_dir``; return it.

    The files go into a hidden temporary directory beside the final one, which is then renamed
    into place, so a reader (or an interrupted run) never sees a half-written episode.
    """
    final = output.task.directory(out_dir)
    final.parent.mkdir(parents=True, exist_ok=True)
    staging = Path(tempfile.mkdtemp(prefix=f".{final.name}{_TMP_MARK}", dir=final.parent))
    try:
        for name, data in output.files.items():
            (staging / name).write_bytes(data)
        (staging / TASK_FILE).write_text(
            json.dumps(output.task.to_dict(), indent=2) + "\n", encoding="utf-8"
        )
        if final.exists():  # an incomplete leftover (a complete one is never rerun)
            shutil.rmtree(final)
        os.replace(staging, final)
    except BaseException:
        shutil.rmtree(staging, ignore_errors=True)
        raise
    return final


def remove_leftovers(out_dir: str | os.PathLike[str], levels: Iterable[int]) -> int:
    """Delete hidden staging directories an interrupted run left behind; return how many."""
    removed = 0
    for level in levels:
        level_dir = Path(out_dir) / f"level{level}"
        if not level_dir.is_dir():
            continue
        for entry in level_dir.iterdir():
            if entry.name.startswith(".") and _TMP_MARK in entry.name and entry.is_dir():
                shutil.rmtree(entry, ignore_errors=True)
                removed += 1
    return removed


def _write_json_atomic(path: Path, data: Any) -> None:
    handle, tmp = tempfile.mkstemp(prefix=f".{path.name}{_TMP_MARK}", dir=path.parent)
    try:
        with os.fdopen(handle, "w", encoding="utf-8") as stream:
            stream.write(json.dumps(data, indent=2) + "\n")
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


# --------------------------------------------------------------------------- summary


@dataclass
class LevelSummary:
    """Statistics of one level's finished episodes (scores: higher is better).

    Attributes:
        level: 1..4.
        episodes: finished episodes.
        mean / median / min / max: of the scores (``nan`` without episodes).
        success_rate: fraction of episodes meeting the success criterion, in [0, 1].
        node_errors: episodes in which a node raised (they are scored like any other).
        short_episodes: episodes that ended before ``duration_s`` (the runner stops an episode
            when a node raises): their score sums fewer steps, so it is not comparable.
        seeds / scores: per episode, in index order.
    """

    level: int
    episodes: int
    mean: float
    median: float
    min: float
    max: float
    success_rate: float
    node_errors: int
    short_episodes: int
    seeds: list[int]
    scores: list[float]

    @classmethod
    def from_records(cls, level: int, records: Sequence[dict[str, Any]]) -> LevelSummary:
        """Summarise ``records`` (any order; sorted by index here)."""
        ordered = sorted(records, key=lambda r: r["index"])
        scores = [float(r["score"]) for r in ordered]
        nan = float("nan")
        return cls(
            level=level,
            episodes=len(scores),
            mean=statistics.fmean(scores) if scores else nan,
            median=statistics.median(scores) if scores else nan,
            min=min(scores) if scores else nan,
            max=max(scores) if scores else nan,
            success_rate=(sum(bool(r["success"]) for r in ordered) / len(ordered))
            if ordered
            else nan,
            node_errors=sum(r.get("node_error") is not None for r in ordered),
            short_episodes=sum(not r.get("full_length", True) for r in ordered),
            seeds=[int(r["seed"]) for r in ordered],
            scores=scores,
        )


@dataclass
class Summary:
    """The result of :func:`evaluate`.

    Attributes:
        levels: per level statistics, in the order evaluated.
        weighted_total: sum over levels of level x median score (RRC 2020 Phase 3 ranking).
        records: every finished episode's record (:func:`episode_record`).
        failed: episodes that could not run (``level``, ``index``, ``seed``, ``error``); rerun
            the same evaluation to retry them.
        ran / skipped: episodes run by this call / found finished in ``out_dir``.
        config: the evaluation's arguments (seed, episodes, duration_s, tree, backend, workers).
        wall_time_s: wall-clock time of this call [s].
    """

    levels: dict[int, LevelSummary]
    weighted_total: float
    records: list[dict[str, Any]]
    failed: list[dict[str, Any]] = field(default_factory=list)
    ran: int = 0
    skipped: int = 0
    config: dict[str, Any] = field(default_factory=dict)
    wall_time_s: float = 0.0

    @classmethod
    def build(
        cls,
        levels: Sequence[int],
        records: Sequence[dict[str, Any]],
        **extra: Any,
    ) -> Summary:
        """Summarise ``records`` level by level."""
        per_level = {
            level: LevelSummary.from_records(level, [r for r in records if r["level"] == level])
            for level in levels
        }
        total = sum(level * stats.median for level, stats in per_level.items())
        ordered = sorted(records, key=lambda r: (r["level"], r["index"]))
        return cls(levels=per_level, weighted_total=total, records=ordered, **extra)

    @property
    def complete(self) -> bool:
        """True when no episode failed to run."""
        return not self.failed

    def to_dict(self) -> dict[str, Any]:
        """The summary.json mapping (NaN written as ``null``)."""
        return _json_safe(
            {
                "schema_version": SUMMARY_SCHEMA_VERSION,
                "config": self.config,
                "levels": {str(level): asdict(stats) for level, stats in self.levels.items()},
                "weighted_total": self.weighted_total,
                "weighted_total_formula": "sum(level * median score)",
                "success_criterion": (
                    f"final xy and |z| error < {SUCCESS_POSITION_TOLERANCE_M * 100:g} cm; "
                    f"level 4 also long-axis error < {SUCCESS_AXIS_TOLERANCE_DEG:g} deg"
                ),
                "ran": self.ran,
                "skipped": self.skipped,
                "failed": self.failed,
                "wall_time_s": self.wall_time_s,
                "episodes": self.records,
            }
        )

    def table(self) -> str:
        """A plain-text table of the per-level statistics and the weighted total."""
        header = (
            f"{'level':>5}  {'episodes':>8}  {'mean':>10}  {'median':>10}  {'min':>10}  "
            f"{'max':>10}  {'success':>7}"
        )
        lines = [header, "-" * len(header)]
        for level, s in self.levels.items():
            success = "-" if s.episodes == 0 else f"{100 * s.success_rate:.0f}%"
            lines.append(
                f"{level:>5}  {s.episodes:>8}  {s.mean:>10.1f}  {s.median:>10.1f}  "
                f"{s.min:>10.1f}  {s.max:>10.1f}  {success:>7}"
            )
        lines.append(f"weighted total sum(level x median): {self.weighted_total:.1f}")
        short = sum(s.short_episodes for s in self.levels.values())
        if short:
            lines.append(
                f"warning: {short} episode(s) ended early (a node raised); their scores cover "
                "fewer steps and are not comparable"
            )
        if self.failed:
            lines.append(f"{len(self.failed)} episode(s) failed to run; rerun to retry them")
        return "\n".join(lines)


def _json_safe(value: Any) -> Any:
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {k: _json_safe(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_json_safe(v) for v in value]
    return value


def read_json_object(path: str | os.PathLike[str]) -> dict[str, Any]:
    """Load a JSON object from ``path``; a one-line ValueError naming the file otherwise."""
    path = Path(path)
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except OSError as exc:
        raise ValueError(f"{path}: cannot read ({exc.strerror})") from None
    except json.JSONDecodeError as exc:
        raise ValueError(f"{path}: invalid JSON at line {exc.lineno}: {exc.msg}") from None
    if not isinstance(data, dict):
        raise ValueError(f"{path}: expected a JSON object")
    return data


def read_summary(eval_dir: str | os.PathLike[str]) -> dict[str, Any]:
    """Load ``eval_dir/summary.json``.

    Raises:
        ValueError: no readable summary.json there.
    """
    path = Path(eval_dir) / SUMMARY_FILE
    data = read_json_object(path)
    if "levels" not in data:
        raise ValueError(f"{path}: not an evaluation summary (no 'levels')")
    return data


# --------------------------------------------------------------------------- progress


class Progress:
    """A one-line progress report on a text stream: done / total, rate, elapsed, ETA.

    On a terminal the line is rewritten in place; otherwise one line per finished episode.
    The ETA extrapolates the rate of the episodes run in this call (finished ones found on disk
    do not count).
    """

    def __init__(self, total: int, skipped: int, stream: IO[str] | None = None) -> None:
        self.total, self.skipped = total, skipped
        self.done = 0
        self.stream = stream if stream is not None else sys.stderr
        self.start = time.monotonic()
        self.tty = bool(getattr(self.stream, "isatty", lambda: False)())
        self._write("")

    def update(self, record: dict[str, Any] | None, failed: bool = False) -> None:
        """Count one finished (or failed) episode and redraw."""
        self.done += 1
        if failed or record is None:
            last = "last: FAILED"
        else:
            last = f"last: L{record['level']} #{record['index']} score {record['score']:.1f}"
        self._write(last)

    def close(self) -> None:
        """End the line."""
        if self.tty:
            self.stream.write("\n")
            self.stream.flush()

    def _write(self, last: str) -> None:
        finished = self.skipped + self.done
        remaining = self.total - finished
        elapsed = time.monotonic() - self.start
        eta = "--:--" if self.done == 0 else _clock(elapsed / self.done * remaining)
        width = 20
        filled = round(width * finished / self.total) if self.total else width
        bar = "#" * filled + "." * (width - filled)
        skipped = f" ({self.skipped} already done)" if self.skipped else ""
        line = (
            f"eval [{bar}] {finished}/{self.total}{skipped} "
            f"elapsed {_clock(elapsed)} ETA {eta} {last}".rstrip()
        )
        if self.tty:
            self.stream.write("\r\x1b[2K" + line)
        elif last or finished == 0:
            self.stream.write(line + "\n")
        self.stream.flush()


def _clock(seconds: float) -> str:
    seconds = max(0, round(seconds))
    hours, rest = divmod(seconds, 3600)
    minutes, secs = divmod(rest, 60)
    return f"{hours}:{minutes:02d}:{secs:02d}" if hours else f"{minutes:02d}:{secs:02d}"


# --------------------------------------------------------------------------- backends

Outcome = tuple[EpisodeTask, EpisodeOutput | None, BaseException | None]
"""What a backend yields per episode: the task, its output or the exception it raised."""


def _run_local(
    tasks: Sequence[EpisodeTask], workers: int, rerun: bool = False
) -> Iterator[Outcome]:
    """Episodes on a ``spawn`` process pool of ``workers`` processes, yielded as they finish."""
    context = multiprocessing.get_context("spawn")
    executor = ProcessPoolExecutor(max_workers=workers, mp_context=context)
    clean = False
    try:
        futures = {executor.submit(run_episode_task, task, rerun): task for task in tasks}
        for future in as_completed(futures):
            task = futures[future]
            try:
                yield task, future.result(), None
            except GeneratorExit:
                raise
            except Exception as exc:  # noqa: BLE001 - reported per episode, the rest go on
                yield task, None, exc
        clean = True
    finally:
        if not clean:  # interrupted: stop running episodes now (their staging is discarded)
            for process in list(getattr(executor, "_processes", {}).values()):
                process.terminate()
        executor.shutdown(wait=True, cancel_futures=True)


def _run_ray(
    tasks: Sequence[EpisodeTask], workers: int, address: str | None, rerun: bool = False
) -> Iterator[Outcome]:
    """Episodes as Ray tasks (one CPU each), yielded as they finish."""
    try:
        import ray
    except ImportError:
        raise ValueError(
            "backend 'ray' needs the ray package: pip install 'bt-manip[ray]'"
        ) from None
    started = False
    if not ray.is_initialized():
        if address is not None:
            ray.init(address=address, log_to_driver=False)
        else:
            ray.init(num_cpus=workers, include_dashboard=False, log_to_driver=False)
        started = True
    remote = ray.remote(num_cpus=1, max_retries=0)(run_episode_task)
    refs = {remote.remote(task, rerun): task for task in tasks}
    pending = list(refs)
    try:
        while pending:
            done, pending = ray.wait(pending, num_returns=1)
            for ref in done:
                try:
                    output = ray.get(ref)
                except Exception as exc:  # noqa: BLE001 - reported per episode
                    yield refs[ref], None, exc
                else:
                    yield refs[ref], output, None
    finally:
        for ref in pending:
            ray.cancel(ref, force=True)
        if started:
            ray.shutdown()


# --------------------------------------------------------------------------- evaluate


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
            or level
            not in (
                1,
                2,
                3,
                4,
            )
        ):
            raise ValueError(f"levels must be 1, 2, 3 or 4, got {level!r}")
    if len(set(values)) != len(values):
        raise ValueError(f"levels must not repeat, got {values}")
    return [int(v) for v in values]


def _check_positive_int(name: str, value: object) -> int:
    if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < 1:
        raise ValueError(f"{name} must be an int >= 1, got {value!r}")
    return int(value)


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
    episodes = _check_positive_int("episodes", episodes)
    if isinstance(seed, bool) or not isinstance(seed, int | np.integer) or seed < 0:
        raise ValueError(f"seed must be an int >= 0, got {seed!r}")
    if workers is None:
        workers = os.cpu_count() or 1
    workers = _check_positive_int("workers", workers)
    if backend not in BACKENDS:
        raise ValueError(f"backend must be one of {', '.join(BACKENDS)}, got {backend!r}")
    if ray_address is not None and backend != "ray":
        raise ValueError("ray_address is only used with backend='ray'")
    if (
        isinstance(duration_s, bool)
        or not isinstance(duration_s, int | float)
        or not math.isfinite(duration_s)
        or duration_s <= 0
    ):
        raise ValueError(f"duration_s must be a finite number > 0, got {duration_s!r}")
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
        _write_json_atomic(out / SUMMARY_FILE, summary.to_dict())
        return summary

    if pending:
        n_workers = min(workers, len(pending))
        outcomes = (
            _run_local(pending, n_workers, rerun)
            if backend == "local"
            else _run_ray(pending, n_workers, ray_address, rerun)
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
