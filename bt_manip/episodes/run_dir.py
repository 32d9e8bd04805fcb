"""The run and evaluation directory format: every file name, and reading and writing them.

This module is the one place that knows what the directories written by ``bt-manip run`` and
``bt-manip eval`` look like; every other module, bench script and test names their files
through it.

A **run directory** (one episode, ``bt-manip run --out DIR``)::

    DIR/result.json      the episode's result (score, goal, timeline, ...; RESULT_FILE)
    DIR/trajectory.npz   one row per 1 kHz step (TRAJECTORY_FILE)
    DIR/events.jsonl     the status-change log (EVENTS_FILE)
    DIR/errors.png       ``bt-manip plot DIR`` (ERRORS_PLOT_FILE)

A video (``bt-manip run --video PATH.gif``) goes where ``--video`` says; ``result.json`` records
that path under ``"video"``.

An **evaluation directory** (``bt-manip eval --out DIR``)::

    DIR/summary.json                                  the summary (SUMMARY_FILE)
    DIR/scores.png                                    ``bt-manip plot DIR`` (SCORES_PLOT_FILE)
    DIR/level{L}/episode{i:03d}-seed{s}/              a run directory, plus
    DIR/level{L}/episode{i:03d}-seed{s}/eval_episode.json   the episode's task (TASK_FILE)
    DIR/level{L}/.episode{i:03d}-seed{s}.tmp-XXXX/    staging (STAGING_MARK), never complete

Staging directories and temporary files carry :data:`STAGING_MARK` in their names behind a
leading dot; an interrupted evaluation may leave them, the next one deletes them.
"""

from __future__ import annotations

import json
import os
import tempfile
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

# --------------------------------------------------------------------------- run directory

RESULT_FILE = "result.json"
"""An episode's result mapping (``EpisodeResult.to_dict()`` plus the episode's metadata)."""
TRAJECTORY_FILE = "trajectory.npz"
"""An episode's per-step arrays (see ``bt_manip.episodes.episode.write_outputs``)."""
EVENTS_FILE = "events.jsonl"
"""An episode's status-change log, one JSON object a line."""
ERRORS_PLOT_FILE = "errors.png"
"""Default name of a run directory's error-against-time plot."""
TELEMETRY_FILE = "telemetry.npz"
"""An episode's 100 Hz telemetry (tips, targets, forces, estimates; written with ``--rerun``,
see ``bt_manip.episodes.telemetry``)."""
RRD_FILE = "episode.rrd"
"""The Rerun recording's name in an episode directory of ``bt-manip eval --rerun``."""
RUN_FILES = (RESULT_FILE, TRAJECTORY_FILE, EVENTS_FILE)
"""The files every finished run directory holds."""

# --------------------------------------------------------------------------- evaluation directory

SUMMARY_FILE = "summary.json"
"""An evaluation's summary (``bt_manip.episodes.summary.Summary.to_dict()``)."""
SCORES_PLOT_FILE = "scores.png"
"""Default name of an evaluation directory's score-distribution plot."""
TASK_FILE = "eval_episode.json"
"""An evaluation episode's task (``EpisodeTask.to_dict()``), compared when resuming."""
STAGING_MARK = ".tmp-"
"""Part of the name of every staging directory and temporary file (after a leading dot)."""


def level_dir_name(level: int) -> str:
    """``level{level}``: the folder of one level's episodes in an evaluation directory."""
    return f"level{level}"


def episode_dir_name(index: int, seed: int) -> str:
    """``episode{index:03d}-seed{seed}``: one evaluation episode's run directory name."""
    return f"episode{index:03d}-seed{seed}"


def episode_relative_dir(level: int, index: int, seed: int) -> str:
    """``level{L}/episode{i:03d}-seed{s}``: an episode's directory relative to the evaluation's
    (with ``/`` on every OS, as stored in ``summary.json``)."""
    return f"{level_dir_name(level)}/{episode_dir_name(index, seed)}"


def episode_dir(eval_dir: str | os.PathLike[str], level: int, index: int, seed: int) -> Path:
    """``eval_dir/level{L}/episode{i:03d}-seed{s}``."""
    return Path(eval_dir) / level_dir_name(level) / episode_dir_name(index, seed)


def staging_prefix(name: str) -> str:
    """Name prefix of a staging directory or temporary file standing in for ``name``."""
    return f".{name}{STAGING_MARK}"


def is_staging(name: str) -> bool:
    """Whether a file or directory name is a staging leftover (see :func:`staging_prefix`)."""
    return name.startswith(".") and STAGING_MARK in name


def is_run_dir(directory: str | os.PathLike[str]) -> bool:
    """Whether ``directory`` holds a run's ``result.json``."""
    return (Path(directory) / RESULT_FILE).is_file()


def is_eval_dir(directory: str | os.PathLike[str]) -> bool:
    """Whether ``directory`` holds an evaluation's ``summary.json``."""
    return (Path(directory) / SUMMARY_FILE).is_file()


# --------------------------------------------------------------------------- reading and writing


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


def json_text(data: Any) -> str:
    """The text every JSON file of these directories holds: indented by 2, newline-terminated."""
    return json.dumps(data, indent=2) + "\n"


def write_json(path: str | os.PathLike[str], data: Any) -> None:
    """Write ``data`` to ``path`` as :func:`json_text` (for files inside a staging directory)."""
    Path(path).write_text(json_text(data), encoding="utf-8")


def write_json_atomic(path: str | os.PathLike[str], data: Any) -> None:
    """Write ``data`` to ``path`` as :func:`json_text`, atomically: a reader sees the old file or
    the new one, never a part (a temporary file beside it, renamed with ``os.replace``)."""
    path = Path(path)
    handle, tmp = tempfile.mkstemp(prefix=staging_prefix(path.name), dir=path.parent)
    try:
        with os.fdopen(handle, "w", encoding="utf-8") as stream:
            stream.write(json_text(data))
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def read_result(run_dir: str | os.PathLike[str]) -> dict[str, Any]:
    """``run_dir/result.json`` as a mapping.

    Raises:
        ValueError: missing, unreadable or not a JSON object (one line naming the file).
    """
    return read_json_object(Path(run_dir) / RESULT_FILE)


def load_trajectory(run_dir: str | os.PathLike[str]) -> dict[str, NDArray]:
    """The arrays of ``run_dir/trajectory.npz``, each at least ``object_position`` (N, 3) [m]
    and ``object_orientation`` (N, 4) xyzw.

    Raises:
        ValueError: missing, unreadable or without those two arrays (one line naming the file).
    """
    trajectory_path = Path(run_dir) / TRAJECTORY_FILE
    try:
        with np.load(trajectory_path) as data:
            arrays = {name: np.asarray(data[name]) for name in data.files}
    except (OSError, ValueError) as exc:
        raise ValueError(f"{trajectory_path}: cannot read ({exc})") from None
    for name, width in (("object_position", 3), ("object_orientation", 4)):
        array = arrays.get(name)
        if array is None or array.ndim != 2 or array.shape[1] != width:
            raise ValueError(f"{trajectory_path}: missing or malformed '{name}'")
    return arrays


def load_run(run_dir: str | os.PathLike[str]) -> tuple[dict[str, Any], dict[str, NDArray]]:
    """``(result.json mapping, trajectory arrays)`` of a run directory.

    Raises:
        ValueError: a file is missing or unreadable, or the result has no goal.
    """
    directory = Path(run_dir)
    result = read_result(directory)
    if not result.get("goal"):
        raise ValueError(f"{directory / RESULT_FILE}: no 'goal' to measure errors against")
    return result, load_trajectory(directory)
