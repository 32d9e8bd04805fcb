"""Importing the simulator without its import banners, so that a CLI error stays one line."""

from __future__ import annotations

import sys

_BANNERS = (
    "pybullet build time:",
    "Gym has been unmaintained since 2022",
    "Please upgrade to Gymnasium,",
    "Users of this version of Gym should",
    "See the migration guide at https://gymnasium.farama.org/",
)
"""Starts of the lines pybullet (C, on file descriptor 2) and gym (via trifinger_simulation)
print on import; the CLI swallows exactly these so that an error stays one line."""


def import_simulator_quietly() -> None:
    """Import pybullet and trifinger_simulation without their import banners on stderr.

    Everything else they print is passed on to stderr. A failing import raises as usual (with
    its output passed on first). Idempotent: does nothing once they are imported.
    """
    if "trifinger_simulation" in sys.modules and "pybullet" in sys.modules:
        return
    import contextlib
    import io
    import os
    import tempfile

    python_err = io.StringIO()
    try:
        fd = sys.stderr.fileno()
    except (AttributeError, OSError, ValueError):
        fd = None  # stderr is not a real file (e.g. captured): only Python-level output
    with tempfile.TemporaryFile(mode="w+b") as native_err:
        saved = None
        if fd is not None:
            sys.stderr.flush()
            saved = os.dup(fd)
            os.dup2(native_err.fileno(), fd)
        try:
            with contextlib.redirect_stderr(python_err):
                import pybullet  # noqa: F401
                import trifinger_simulation  # noqa: F401
        finally:
            if saved is not None:
                os.dup2(saved, fd)
                os.close(saved)
            native_err.seek(0)
            text = native_err.read().decode("utf-8", "replace") + python_err.getvalue()
            kept = [line for line in text.splitlines() if line and not line.startswith(_BANNERS)]
            if kept:
                print("\n".join(kept), file=sys.stderr)
