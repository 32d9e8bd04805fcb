"""Small planning jobs and planner factories for tests of planning services (importable, as the
planning process needs them: :mod:`bt_manip.manipulation.planning`). None needs the robot."""

from __future__ import annotations

import time
from typing import Any

SMALL_PLANNER = "the worker's planner"
"""What :func:`small_planner` builds."""


def small_planner() -> str:
    """A stand-in planner: a string, built at once."""
    return SMALL_PLANNER


def broken_planner() -> str:
    """A planner factory that raises ``RuntimeError("no model here")``."""
    raise RuntimeError("no model here")


def exiting_planner() -> str:
    """A planner factory whose process exits at once with code 3, without a word."""
    import os

    os._exit(3)


def echo(planner: Any, *args: Any) -> tuple[Any, tuple[Any, ...]]:
    """Return the planner the job got and its arguments."""
    return (planner, args)


def fail(planner: Any, message: str) -> None:  # noqa: ARG001 - a job's signature
    """Raise ``ValueError(message)``."""
    raise ValueError(message)


def sleep_then(planner: Any, seconds: float, value: Any) -> Any:  # noqa: ARG001
    """Sleep ``seconds`` [s] of wall time, then return ``value``."""
    time.sleep(seconds)
    return value
