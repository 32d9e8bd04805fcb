"""The evaluation directory as a store of finished episodes: atomic writes, resuming.

* :func:`write_episode` writes an episode's files into a hidden staging directory beside the
  final one and renames it into place (``os.replace``), so a reader, or an interrupted run,
  never sees a half-written episode.
* :func:`read_finished` gives the record of an episode whose directory is complete, so a rerun
  skips it; one made with other settings (duration, tree, faults) is an error, not a silent mix.
* :func:`remove_leftovers` deletes the staging directories an interrupted run left behind.
"""

from __future__ import annotations

import json
import os
import shutil
import tempfile
from collections.abc import Iterable
from pathlib import Path
from typing import Any

from bt_manip.episodes.record import episode_record
from bt_manip.episodes.run_dir import (
    RESULT_FILE,
    TASK_FILE,
    is_staging,
    level_dir_name,
    staging_prefix,
    write_json,
)
from bt_manip.episodes.tasks import EpisodeTask
from bt_manip.episodes.worker import EpisodeOutput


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
    staging = Path(tempfile.mkdtemp(prefix=staging_prefix(final.name), dir=final.parent))
    try:
        for name, data in output.files.items():
            (staging / name).write_bytes(data)
        write_json(staging / TASK_FILE, output.task.to_dict())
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
        level_dir = Path(out_dir) / level_dir_name(level)
        if not level_dir.is_dir():
            continue
        for entry in level_dir.iterdir():
            if is_staging(entry.name) and entry.is_dir():
                shutil.rmtree(entry, ignore_errors=True)
                removed += 1
    return removed
