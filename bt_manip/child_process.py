"""A fresh interpreter running one of bt_manip's modules, connected to the caller by a socket.

Used for the real-time backend (:mod:`bt_manip.sim.realtime_process`) and the planning process
(:mod:`bt_manip.manipulation.planning`). Not a fork: forking a process that has threads (and a
pybullet client) is not safe; not multiprocessing's ``spawn`` either, which would re-run the
caller's ``__main__``. The child gets its end of the socket as its first argument.
"""

from __future__ import annotations

import pickle
import socket
import subprocess
import sys
from collections.abc import Callable, Sequence
from multiprocessing.connection import Connection
from typing import Any


def start_child(
    module: str, *args: str, pass_fds: Sequence[int] = ()
) -> tuple[subprocess.Popen[bytes], Connection]:
    """Start ``python -m module FD *args`` and return the process and the caller's end of the
    socket (``FD`` is the child's end; ``pass_fds`` are further descriptors it inherits)."""
    ours, theirs = socket.socketpair()
    connection = Connection(ours.detach())
    try:
        process = subprocess.Popen(
            [sys.executable, "-m", module, str(theirs.fileno()), *args],
            pass_fds=(theirs.fileno(), *pass_fds),
        )
    except BaseException:
        connection.close()
        raise
    finally:
        theirs.close()
    return process, connection


def pickle_factory(factory: Callable[[], Any], name: str) -> bytes:
    """``factory`` pickled for the child to rebuild what it makes.

    Raises:
        TypeError: naming the parameter ``name``, when ``factory`` cannot be pickled (a lambda,
            a local function): it must be a callable of an importable module or a
            ``functools.partial`` of one.
    """
    try:
        return pickle.dumps(factory)
    except (pickle.PicklingError, AttributeError, TypeError) as exc:
        raise TypeError(
            f"{name} must be picklable: a callable of an importable module or a "
            f"functools.partial of one (the child process rebuilds it), got {factory!r} ({exc})"
        ) from None
