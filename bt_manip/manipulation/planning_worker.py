"""The planning process of :class:`bt_manip.manipulation.planning.ProcessPlanning`.

``python -m bt_manip.manipulation.planning_worker FD``: receive the setup over the socket ``FD``
(the caller's ``sys.path``, the modules to preload, the pickled planner factory, the
niceness and whether to use the idle scheduling policy), import the modules, build the planner,
report ready, then answer ``(kind, job_id, payload)`` messages one after another:
``("job", id, pickle of (job, args))`` is answered ``("done", id, (result, seconds))`` or
``("error", id, (message with traceback, seconds))``; ``("stop", ...)`` or the socket closing
ends the process. A module of its own so that ``-m`` does not run a module the package has
already imported.
"""

from __future__ import annotations

import contextlib
import importlib
import os
import pickle
import sys
import time
import traceback
from multiprocessing.connection import Connection


def lower_to_idle_policy() -> None:
    """Put every thread of this process (the libraries' thread pools too) under ``SCHED_IDLE``
    where the platform has the policy (niceness alone otherwise). Lowering needs no privilege."""
    if not hasattr(os, "SCHED_IDLE"):
        return
    try:
        threads = [int(tid) for tid in os.listdir("/proc/self/task")]
    except OSError:
        threads = [0]
    for tid in threads:
        with contextlib.suppress(OSError):
            os.sched_setscheduler(tid, os.SCHED_IDLE, os.sched_param(0))


def main(fd: int) -> None:
    """Build the planner, then answer jobs until told to stop or the caller goes away."""
    connection = Connection(fd)
    try:
        setup = connection.recv()
        sys.path[:] = setup["sys_path"]
        with contextlib.suppress(OSError):
            os.nice(setup["niceness"])
        try:
            for module in setup["preload"]:
                importlib.import_module(module)
            planner = pickle.loads(setup["make_planner"])()
        except Exception as exc:  # noqa: BLE001 - reported to the caller, which raises it
            connection.send(("error", f"{type(exc).__name__}: {exc}"))
            return
        if setup.get("idle_policy"):  # after the start-up, which would starve on busy cores
            lower_to_idle_policy()
        connection.send(("ready", None))
        while True:
            kind, job_id, payload = connection.recv()
            if kind == "stop":
                return
            start = time.perf_counter()
            try:
                job, args = pickle.loads(payload)
                result = job(planner, *args)
                connection.send(("done", job_id, (result, time.perf_counter() - start)))
            except Exception as exc:  # noqa: BLE001 - the job's error goes to its ticket
                message = f"{type(exc).__name__}: {exc}\n{traceback.format_exc()}"
                connection.send(("error", job_id, (message, time.perf_counter() - start)))
    except (EOFError, BrokenPipeError, ConnectionResetError):
        pass  # the caller went away
    finally:
        connection.close()


if __name__ == "__main__":
    main(int(sys.argv[1]))
