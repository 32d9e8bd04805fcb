"""The episodes of an evaluation as tasks: seeds from (seed, level, index), and what one needs.

Episode ``i`` of level ``L`` in an evaluation seeded with ``S`` runs with
:func:`episode_seed` ``(S, L, i)``, so scores do not depend on the number of workers, the
backend or the order in which episodes finish, and adding episodes or levels keeps the others.
"""

from __future__ import annotations

import json
import os
from collections.abc import Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

from bt_manip.episodes.run_dir import episode_dir, episode_dir_name, episode_relative_dir
from bt_manip.sim.faults import FaultConfig
from bt_manip.validators import integer


def episode_seed(seed: int, level: int, index: int) -> int:
    """The seed of episode ``index`` of ``level`` in an evaluation seeded with ``seed``.

    A pure function of its arguments: ``SeedSequence(seed, spawn_key=(level, index))``, first
    32-bit word, so adding episodes or levels never changes the seeds of the others.
    """
    for name, value in (("seed", seed), ("level", level), ("index", index)):
        integer(value, name, low=0)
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
        return episode_dir_name(self.index, self.seed)

    @property
    def relative_dir(self) -> str:
        """``level{level}/episode{index:03d}-seed{seed}`` (as in ``summary.json``)."""
        return episode_relative_dir(self.level, self.index, self.seed)

    def directory(self, out_dir: str | os.PathLike[str]) -> Path:
        """``out_dir/level{level}/episode{index:03d}-seed{seed}``."""
        return episode_dir(out_dir, self.level, self.index, self.seed)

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
