"""Events and the timeline: what each node did, and when, in simulation time.

After every tick the runner asks a :class:`StatusTracker` to compare every node's status with the
previous tick. Each change becomes an :class:`Event` (written as one JSON line to the event log)
and opens or closes a :class:`TimelineEntry`. Statuses are py_trees' ``RUNNING``, ``SUCCESS``,
``FAILURE``, plus ``HALTED`` for a node preempted while running. A condition re-evaluated with the
same result every tick produces no new event; a primitive restarted (e.g. by ``Retry``) does.

Event log line::

    {"t": 1.204, "kind": "status", "path": "level1/Retry/Sequence/Grasp", "status": "FAILURE",
     "reason": "not_implemented", "message": "..."}

``kind`` is ``status``, ``error`` (a node raised, or the runner stopped on a non-finite torque or
observation; ``message`` holds the reason), ``warning`` (something was ignored, e.g. a camera
frame with a non-finite pose; ``path`` is ``<camera>``) or ``episode`` (start / end of the run).
"""

from __future__ import annotations

import json
import os
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import IO, Any

from py_trees.common import Status

from bt_manip.framework.decorators import SimTimeout
from bt_manip.framework.primitive import Leaf, Primitive

HALTED = "HALTED"


@dataclass(frozen=True)
class Event:
    """One status change.

    Attributes:
        t: simulation time [s].
        kind: ``status``, ``error``, ``warning`` or ``episode``.
        path: node path (the tree name for ``episode`` events).
        status: ``RUNNING``, ``SUCCESS``, ``FAILURE``, ``HALTED`` (or ``START`` / ``END``).
        reason: failure reason (enum-like string) or ``None``.
        message: human-readable detail.
    """

    t: float
    kind: str
    path: str
    status: str
    reason: str | None = None
    message: str = ""

    def to_json(self) -> str:
        """One JSON line (no newline)."""
        data = asdict(self)
        data["t"] = round(self.t, 6)
        return json.dumps(data, separators=(", ", ": "))


@dataclass
class TimelineEntry:
    """One run of one node.

    Attributes:
        path: node path.
        start_s: simulation time of the tick it started in [s].
        end_s: time it ended [s] (``None`` while still running at the end of the episode).
        status: final status (``RUNNING`` if still running).
        reason: failure reason, if it failed.
        message: detail.
    """

    path: str
    start_s: float
    end_s: float | None
    status: str
    reason: str | None = None
    message: str = ""

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready."""
        return {
            "path": self.path,
            "start_s": round(self.start_s, 6),
            "end_s": None if self.end_s is None else round(self.end_s, 6),
            "status": self.status,
            "reason": self.reason,
            "message": self.message,
        }


class EventLog:
    """Collects events, and writes them as JSON lines to ``path`` when given.

    Args:
        path: JSONL file to write (created/truncated), or ``None`` to keep events in memory only.
        echo: a text stream to print each event to (e.g. ``sys.stderr``), or ``None``.
    """

    def __init__(self, path: str | os.PathLike[str] | None = None, echo: IO[str] | None = None):
        self.events: list[Event] = []
        self.path = Path(path) if path is not None else None
        self._file = self.path.open("w", encoding="utf-8") if self.path is not None else None
        self._echo = echo

    def emit(self, event: Event) -> None:
        """Record ``event`` (and write / echo it)."""
        self.events.append(event)
        if self._file is not None:
            self._file.write(event.to_json() + "\n")
        if self._echo is not None:
            reason = f" ({event.reason})" if event.reason else ""
            self._echo.write(f"[{event.t:8.3f} s] {event.status:<8} {event.path}{reason}\n")

    def close(self) -> None:
        """Flush and close the file."""
        if self._file is not None:
            self._file.close()
            self._file = None


def read_events(path: str | os.PathLike[str]) -> list[Event]:
    """Read an event log written by :class:`EventLog`."""
    with Path(path).open(encoding="utf-8") as stream:
        return [Event(**json.loads(line)) for line in stream if line.strip()]


def failure_reason(behaviour: Any) -> tuple[str | None, str]:
    """Reason and message of a finished behaviour.

    A leaf gives its own :class:`~bt_manip.framework.primitive.Failure`; a timeout gives
    ``timeout``; a
    failed composite or decorator gives the reason of the latest failed leaf beneath it.
    """
    if isinstance(behaviour, Leaf):
        if behaviour.failure is not None:
            return behaviour.failure.reason, behaviour.failure.message
        return None, behaviour.feedback_message or ""
    if isinstance(behaviour, SimTimeout) and behaviour.timed_out:
        return "timeout", behaviour.feedback_message
    if behaviour.status == Status.FAILURE:
        failed = [
            node
            for node in behaviour.iterate()
            if isinstance(node, Leaf) and node.failure is not None and node.status == Status.FAILURE
        ]
        if failed:
            latest = max(failed, key=lambda n: n.failure.sim_time_s or 0.0)
            return latest.failure.reason, f"{latest.node_path}: {latest.failure.message}"
        timeouts = [n for n in behaviour.iterate() if isinstance(n, SimTimeout) and n.timed_out]
        if timeouts:
            return "timeout", timeouts[0].feedback_message
    return None, getattr(behaviour, "feedback_message", "") or ""


class StatusTracker:
    """Turns per-tick node statuses into events and a timeline.

    Args:
        nodes: node path -> behaviour (``BuiltTree.nodes``).
        log: where events go.
    """

    def __init__(self, nodes: dict[str, Any], log: EventLog) -> None:
        self.nodes = nodes
        self.log = log
        self._entries: list[TimelineEntry] = []
        self._tick_order = {path: index for index, path in enumerate(nodes)}
        self._state: dict[str, tuple[Status, int]] = {}
        self._open: dict[str, TimelineEntry] = {}

    @property
    def timeline(self) -> list[TimelineEntry]:
        """Every run of every node in time order: by start time, then parents before children
        (depth-first tick order) among runs that started in the same tick."""
        last = len(self._tick_order)
        return sorted(self._entries, key=lambda e: (e.start_s, self._tick_order.get(e.path, last)))

    @staticmethod
    def _key(behaviour: Any) -> tuple[Status, int]:
        restarts = behaviour.start_count if isinstance(behaviour, Primitive) else 0
        return behaviour.status, restarts

    def _close(self, path: str, t: float, status: str, reason: str | None, message: str) -> None:
        entry = self._open.pop(path, None)
        if entry is None:
            entry = TimelineEntry(path, t, t, status, reason, message)
            self._entries.append(entry)
        entry.end_s, entry.status, entry.reason, entry.message = t, status, reason, message

    def observe(self, t: float) -> list[Event]:
        """Compare statuses with the previous call at simulation time ``t`` [s].

        Events of one call are ordered: nodes that finished or were halted, children before
        parents; then nodes that started, parents before children.
        """
        changes = []
        for path, behaviour in self.nodes.items():
            key = self._key(behaviour)
            previous = self._state.get(path, (Status.INVALID, 0))
            if key != previous:
                self._state[path] = key
                changes.append((path, behaviour, key, previous))
        ends = [c for c in reversed(changes) if c[2][0] != Status.RUNNING]
        starts = [c for c in changes if c[2][0] == Status.RUNNING]
        new_events = []
        for path, behaviour, key, previous in ends + starts:
            event = self._transition(t, path, behaviour, key, previous)
            if event is not None:
                self.log.emit(event)
                new_events.append(event)
        return new_events

    def _transition(
        self,
        t: float,
        path: str,
        behaviour: Any,
        key: tuple[Status, int],
        previous: tuple[Status, int],
    ) -> Event | None:
        status = key[0]
        if status == Status.RUNNING:
            if key[1] != previous[1] and path in self._open:  # restarted since the last tick
                self._close(path, t, previous[0].name, None, "restarted")
            if path in self._open:
                return None
            entry = TimelineEntry(path, t, None, Status.RUNNING.name)
            self._open[path] = entry
            self._entries.append(entry)
            return Event(t, "status", path, Status.RUNNING.name)
        if status in (Status.SUCCESS, Status.FAILURE):
            reason, message = failure_reason(behaviour)
            if status == Status.SUCCESS:
                reason = None
            self._close(path, t, status.name, reason, message)
            return Event(t, "status", path, status.name, reason, message)
        if path in self._open:  # INVALID after RUNNING: preempted
            self._close(path, t, HALTED, None, "halted")
            return Event(t, "status", path, HALTED, None, "halted")
        return None
