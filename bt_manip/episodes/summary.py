"""The summary of an evaluation: per-level statistics, the weighted total, ``summary.json``.

Per level: episodes, mean / median / min / max score, success rate
(:mod:`bt_manip.episodes.success`), node errors, short episodes, the seeds and the scores in
episode order; plus ``weighted_total`` = sum over levels of level x median score, the RRC 2020
Phase 3 ranking number. Missing statistics are ``nan`` in memory and ``null`` in JSON.
"""

from __future__ import annotations

import math
import os
import statistics
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from bt_manip.episodes.run_dir import SUMMARY_FILE, read_json_object
from bt_manip.episodes.success import SUCCESS_CRITERION

SUMMARY_SCHEMA_VERSION = 1
"""``schema_version`` of the ``summary.json`` written here."""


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
    """The result of :func:`bt_manip.episodes.evaluation.evaluate`.

    Attributes:
        levels: per level statistics, in the order evaluated.
        weighted_total: sum over levels of level x median score (RRC 2020 Phase 3 ranking).
        records: every finished episode's record
            (:func:`bt_manip.episodes.record.episode_record`).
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
                "success_criterion": SUCCESS_CRITERION,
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
