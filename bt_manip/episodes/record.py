"""An episode's record: the summary's view of one episode, from its ``result.json``."""

from __future__ import annotations

from typing import Any

from bt_manip.control.robot import TIME_STEP_S
from bt_manip.episodes.success import final_errors, is_success
from bt_manip.episodes.tasks import EpisodeTask


def episode_record(result: dict[str, Any], task: EpisodeTask) -> dict[str, Any]:
    """The summary's view of one episode, from its result.json mapping.

    Keys: ``level``, ``index``, ``seed``, ``score``, ``steps``, ``full_length`` (ran all
    ``task.duration_s``), ``tree_status``, ``node_error`` (message or ``None``), ``success``
    (:func:`bt_manip.episodes.success.is_success`), ``final_errors``, ``wall_time_s`` [s] and
    ``dir`` (relative to the evaluation directory).
    """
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
        "dir": task.relative_dir,
    }
