"""The command hand-over from the tree to the control loop: a single-slot mailbox.

The tree side *posts* a whole :class:`Posted` value (command, owner, serial number) by replacing
one reference; the control loop *takes* the newest one at the start of a control step and uses
it for the whole step. Replacing a reference is atomic in Python, so the loop sees the old value
or the new one, never half of a command (its owner from one post and its trajectory from
another), whichever thread posts. The loop records the time index at which it switched
(:attr:`ActiveCommand.switched_at`).

Stepped mode uses the same path: the runner ticks the tree, then the control step takes the
mailbox's value, so a command posted at a tick acts from that step on (as before).
"""

from __future__ import annotations

import itertools
import threading
from dataclasses import dataclass
from typing import Any

from bt_manip.control.command import FingertipCommand


@dataclass(frozen=True)
class Posted:
    """One posted command: a whole value.

    Attributes:
        command: the command to track (``setpoint(t)``), or ``None`` (the loop holds the tips).
        owner: who posted it (a tree node), ``None`` for the runner or the loop.
        serial: increases with every post (1, 2, ...).
    """

    command: FingertipCommand | None
    owner: Any
    serial: int


class CommandMailbox:
    """Single slot: the newest posted command wins; nothing is queued."""

    def __init__(self) -> None:
        self._serials = itertools.count(1)
        self._lock = threading.Lock()  # orders the serial numbers of concurrent posts
        self._posted: Posted | None = None

    def post(self, command: FingertipCommand | None, owner: Any = None) -> Posted:
        """Make ``command`` (owned by ``owner``) the one the loop takes at its next step."""
        with self._lock:
            posted = Posted(command, owner, next(self._serials))
            self._posted = posted  # one reference assignment: the whole value at once
        return posted

    @property
    def latest(self) -> Posted | None:
        """The newest posted value (the tree side's view), ``None`` before any post."""
        return self._posted


class ActiveCommand:
    """The control loop's side: which posted command is active since which time index."""

    def __init__(self, mailbox: CommandMailbox) -> None:
        self.mailbox = mailbox
        self.posted: Posted | None = None
        self.switched_at: int | None = None
        self.switches = 0

    def take(self, index: int) -> Posted | None:
        """Switch to the mailbox's newest value if it is new; return the active one.

        Args:
            index: the time index of the action being computed (recorded on a switch).
        """
        latest = self.mailbox.latest  # read once: this step uses exactly this value
        if latest is not self.posted:
            self.posted = latest
            self.switched_at = int(index)
            self.switches += 1
        return self.posted
