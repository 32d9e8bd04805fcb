"""A one-line progress report of an evaluation (built in; no tqdm dependency).

Wall-clock time is used here for the elapsed time and the ETA only, never in an episode.
"""

from __future__ import annotations

import sys
import time
from typing import IO, Any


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
