"""The worker side of an evaluation: run one episode and send back its files and record.

A worker runs its episode in a private temporary directory and returns the files' bytes, so
the driver alone writes into the evaluation directory (atomically, see
:mod:`bt_manip.episodes.store`) and a Ray cluster needs no shared file system.
"""

from __future__ import annotations

import json
import shutil
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from bt_manip.episodes.record import episode_record
from bt_manip.episodes.run_dir import EVENTS_FILE, RESULT_FILE
from bt_manip.episodes.tasks import EpisodeTask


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
            events_path=scratch / EVENTS_FILE,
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
