"""Planning beside the control loop: grasp searches as jobs of a planning service.

A grasp search (IK and collision queries for a dozen grasps and their carry poses) takes
10 ms to a few seconds. In stepped mode the world waits for it; on the robot's clock it must not
hold the interpreter the control loop runs in. A primitive therefore hands its search to the
run's planning service as a *job* and polls the :class:`PlanTicket` on its next ticks,
returning RUNNING meanwhile (the fingers keep tracking the last command):

.. code-block:: python

    def on_running(self):
        if self._ticket is None:
            self._ticket = submit_plan(self.context, my_search, pose, q)  # my_search(planner, ...)
        if not self._ticket.done():
            return Status.RUNNING
        candidate = self._ticket.result()

A job is a function of an importable module (not ``__main__``, not a lambda) called as
``job(planner, *args)`` with a :class:`~bt_manip.manipulation.grasp_geometry.GraspPlanner`;
its arguments and result must be picklable (arrays, poses, dataclasses) and it must not rely on
changing them in place (a worker process gets copies).

The services:

* :class:`InlinePlanning` (the default, stepped mode): runs the job at once with the context's
  shared planner (:func:`~bt_manip.manipulation.shared.grasp_planner`); the ticket is done when
  :func:`submit_plan` returns, so a primitive behaves exactly as if it had planned in place
  (deterministic, bit for bit).
* :class:`ProcessPlanning` (real-time mode): a worker interpreter
  (``python -m bt_manip.manipulation.planning_worker``) with a planner of its own, at a lower
  scheduling priority (``niceness``), runs the jobs one after another. The tree's thread only
  sends the job and picks up the result; the search holds neither its GIL nor, when the cores
  are busy, the CPU the control loop needs.

The run installs its service as ``context.extras["planning"]`` (:data:`PLANNING_KEY`);
:func:`planning_service` returns it (an :class:`InlinePlanning` when none was installed).
"""

from __future__ import annotations

import contextlib
import itertools
import pickle
import subprocess
import sys
import time
from collections.abc import Callable, Sequence
from typing import Any, Generic, Protocol, TypeVar

from bt_manip.child_process import pickle_factory, start_child
from bt_manip.manipulation.shared import grasp_planner

PLANNING_KEY = "planning"
"""``context.extras`` key of the run's planning service."""

T = TypeVar("T")


class PlanningError(RuntimeError):
    """A planning job raised, could not be sent, or its worker process went away."""


class PlanTicket(Generic[T]):
    """The pending result of one planning job (poll it from the tick that submitted it)."""

    def __init__(self, service: PlanningService, job_id: int, description: str) -> None:
        self._service = service
        self.job_id = job_id
        self.description = description
        self._finished = False
        self._value: Any = None
        self._error: str | None = None
        self.compute_s: float | None = None
        """Wall time the job itself took where it ran [s] (``None`` until done)."""

    def done(self) -> bool:
        """Whether the result (or the job's error) is there; never blocks."""
        if not self._finished:
            self._service.collect()
        return self._finished

    def result(self) -> T:
        """The job's return value.

        Raises:
            RuntimeError: the job is not done (poll :meth:`done` first).
            PlanningError: the job raised (its message and the worker's traceback), or the
                worker went away.
        """
        if not self.done():
            raise RuntimeError(f"planning job {self.description} is not done: poll done() first")
        if self._error is not None:
            raise PlanningError(self._error)
        return self._value

    def cancel(self) -> None:
        """Drop the job's result (the node stopped waiting for it). A job already running
        finishes in the worker and its result is discarded."""
        self._service.forget(self.job_id)
        self._finished, self._value, self._error = True, None, "cancelled"

    def _finish(
        self, value: Any = None, error: str | None = None, compute_s: float | None = None
    ) -> None:
        self._finished, self._value, self._error = True, value, error
        self.compute_s = compute_s


class PlanningService(Protocol):
    """Runs planning jobs ``job(planner, *args)`` and hands out tickets for their results."""

    def submit(self, job: Callable[..., T], *args: Any) -> PlanTicket[T]: ...

    def collect(self) -> None:
        """Pick up finished results without blocking."""

    def forget(self, job_id: int) -> None:
        """Discard the result of ``job_id`` when it comes."""

    def report(self) -> dict[str, Any]:
        """Where the jobs ran and how long they took (see :func:`job_report`)."""

    def close(self) -> None: ...


def job_report(where: str, seconds: list[float]) -> dict[str, Any]:
    """``planning`` (where), ``planning_jobs`` (finished jobs), ``planning_job_p50_ms`` and
    ``planning_job_max_ms`` (each job's own wall time where it ran, ``None`` without jobs)."""
    ms = sorted(1000.0 * s for s in seconds)
    return {
        "planning": where,
        "planning_jobs": len(ms),
        "planning_job_p50_ms": ms[len(ms) // 2] if ms else None,
        "planning_job_max_ms": ms[-1] if ms else None,
    }


def _describe(job: Callable[..., Any]) -> str:
    return f"{getattr(job, '__module__', '?')}.{getattr(job, '__qualname__', repr(job))}"


class InlinePlanning:
    """Runs each job at once in the caller, with the context's shared grasp planner."""

    def __init__(self, context: Any) -> None:
        self._context = context
        self._ids = itertools.count()
        self.job_seconds: list[float] = []
        """Each finished job's wall time [s], in order."""

    def submit(self, job: Callable[..., T], *args: Any) -> PlanTicket[T]:
        ticket: PlanTicket[T] = PlanTicket(self, next(self._ids), _describe(job))
        start = time.perf_counter()
        # Raised as is: in place, a job's exception is the node's own, as before the service.
        value = job(grasp_planner(self._context), *args)
        ticket._finish(value, compute_s=time.perf_counter() - start)
        self.job_seconds.append(ticket.compute_s)
        return ticket

    def collect(self) -> None:
        """Nothing to collect: every ticket is done when submitted."""

    def forget(self, job_id: int) -> None:  # noqa: ARG002 - nothing is pending
        """Nothing is pending."""

    def report(self) -> dict[str, Any]:
        return job_report("inline", self.job_seconds)

    def close(self) -> None:
        """Nothing to stop."""


def default_planner() -> Any:
    """The stock grasp planner with a kinematics model of its own (the worker's factory)."""
    from bt_manip.control.kinematics import TriFingerKinematics
    from bt_manip.manipulation.grasp_geometry import GraspPlanner

    kinematics = TriFingerKinematics()
    # Load the compiled IK (bt_manip.control.chain_kernels) here, not in the first job.
    kinematics.inverse_kinematics(kinematics.tip_positions(kinematics.DEFAULT_Q))
    return GraspPlanner(kinematics)


class ProcessPlanning:
    """Planning jobs in a worker interpreter of their own, one at a time, in submission order.

    Args:
        make_planner: picklable factory of the worker's planner (a function of an importable
            module, or a ``functools.partial`` of one); default :func:`default_planner`.
        preload: modules the worker imports before it reports ready, e.g. those of the tree's
            primitives, whose jobs would otherwise pay the import (a second or more) in the
            first job.
        niceness: added to the worker's scheduling niceness (0-19): when the cores are busy,
            the operating system runs the control loop and the simulator first.
        idle_policy: once started, run the worker's jobs under Linux's ``SCHED_IDLE`` policy
            (where the platform has it; otherwise niceness alone): a task of the normal policy
            that wakes up, such as the control loop at each observation, preempts the worker at
            once, where a niced worker may finish its time slice first (``docs/realtime.md``).
            The worker then only gets CPU time nothing else wants: on cores kept busy by other
            work its jobs wait. Real-time episodes turn it on; off by default.
        start_timeout_s: how long to wait for the worker to import and build its planner [s].

    Raises:
        TypeError: ``make_planner`` is not picklable.
        PlanningError: the worker did not start (its error, or the timeout).
    """

    def __init__(
        self,
        make_planner: Callable[[], Any] = default_planner,
        *,
        preload: Sequence[str] = (),
        niceness: int = 10,
        idle_policy: bool = False,
        start_timeout_s: float = 120.0,
    ) -> None:
        if not 0 <= niceness <= 19:
            raise ValueError(f"niceness must be in 0..19, got {niceness}")
        factory = pickle_factory(make_planner, "make_planner")
        self._ids = itertools.count()
        self._pending: dict[int, PlanTicket[Any]] = {}
        self._closed = False
        self.job_seconds: list[float] = []
        """Each finished job's wall time in the worker [s], in order (cancelled ones too)."""
        self._process, self._connection = start_child("bt_manip.manipulation.planning_worker")
        try:
            self._connection.send(
                {
                    "sys_path": list(sys.path),
                    "make_planner": factory,
                    "preload": list(preload),
                    "niceness": niceness,
                    "idle_policy": bool(idle_policy),
                }
            )
            if not self._connection.poll(start_timeout_s):
                raise PlanningError(
                    f"the planning process did not start within {start_timeout_s:g} s"
                )
            try:
                message = self._connection.recv()
            except EOFError:  # the worker died before answering
                with contextlib.suppress(subprocess.TimeoutExpired):
                    self._process.wait(timeout=5.0)
                raise PlanningError(
                    f"the planning process did not start: {self._gone(EOFError('no answer'))}"
                ) from None
            if message[0] != "ready":
                raise PlanningError(f"the planning process did not start: {message[1]}")
        except BaseException:
            self.close()
            raise

    @property
    def pid(self) -> int:
        """The worker's process id."""
        return self._process.pid

    def submit(self, job: Callable[..., T], *args: Any) -> PlanTicket[T]:
        """Send ``job(planner, *args)`` to the worker; returns at once.

        Raises:
            TypeError: ``job`` is not a function of an importable module, or an argument is
                not picklable.
            PlanningError: the service is closed or the worker went away.
        """
        description = _describe(job)
        if getattr(job, "__module__", None) == "__main__":
            raise TypeError(
                f"planning job {description} must be a function of an importable module: the "
                "planning process imports it by name, and its __main__ is not yours"
            )
        try:
            payload = pickle.dumps((job, args))
        except (pickle.PicklingError, AttributeError, TypeError) as exc:
            raise TypeError(
                f"planning job {description}: the job (a function of an importable module, not "
                f"a lambda or a local function) and its arguments must be picklable: {exc}"
            ) from None
        if self._closed:
            raise PlanningError(f"planning job {description}: the planning service is closed")
        ticket: PlanTicket[T] = PlanTicket(self, next(self._ids), description)
        try:
            self._connection.send(("job", ticket.job_id, payload))
        except OSError as exc:
            raise PlanningError(f"planning job {description}: {self._gone(exc)}") from None
        self._pending[ticket.job_id] = ticket
        return ticket

    def collect(self) -> None:
        """Pick up every result the worker has sent; a dead worker fails the pending jobs."""
        if self._closed:
            self._fail_pending("the planning service is closed")
            return
        try:
            while self._connection.poll(0):
                kind, job_id, (value, seconds) = self._connection.recv()
                self.job_seconds.append(seconds)
                ticket = self._pending.pop(job_id, None)
                if ticket is None:
                    continue  # cancelled
                if kind == "done":
                    ticket._finish(value, compute_s=seconds)
                else:
                    message = f"planning job {ticket.description} failed: {value}"
                    ticket._finish(error=message, compute_s=seconds)
        except (EOFError, OSError) as exc:
            self._fail_pending(self._gone(exc))

    def forget(self, job_id: int) -> None:
        self._pending.pop(job_id, None)

    def report(self) -> dict[str, Any]:
        self.collect()
        return job_report("process", self.job_seconds)

    def close(self) -> None:
        """Stop the worker (it finishes its current job first, for at most 5 s). Idempotent."""
        if self._closed:
            return
        self._closed = True
        with contextlib.suppress(OSError):
            self._connection.send(("stop", -1, b""))
        try:
            self._process.wait(timeout=5.0)
        except subprocess.TimeoutExpired:
            self._process.kill()
            self._process.wait()
        self._connection.close()
        self._fail_pending("the planning service was closed")

    def _gone(self, exc: BaseException) -> str:
        code = self._process.poll()
        state = f"exited with code {code}" if code is not None else f"unreachable ({exc})"
        return f"the planning process (pid {self._process.pid}) {state}"

    def _fail_pending(self, reason: str) -> None:
        for ticket in self._pending.values():
            ticket._finish(error=f"planning job {ticket.description}: {reason}")
        self._pending.clear()

    def __enter__(self) -> ProcessPlanning:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def cancel_plan(ticket: PlanTicket[Any] | None) -> None:
    """Cancel ``ticket`` if there is one; returns ``None`` for the node's ticket field
    (``self._ticket = cancel_plan(self._ticket)`` when the node stops waiting)."""
    if ticket is not None:
        ticket.cancel()


def planning_service(context: Any) -> PlanningService:
    """The run's planning service (``context.extras["planning"]``); an :class:`InlinePlanning`
    is installed on first use when the run has none."""
    service = context.extras.get(PLANNING_KEY)
    if service is None:
        service = InlinePlanning(context)
        context.extras[PLANNING_KEY] = service
    return service


def submit_plan(context: Any, job: Callable[..., T], *args: Any) -> PlanTicket[T]:
    """Run ``job(planner, *args)`` on the run's planning service; poll the ticket."""
    return planning_service(context).submit(job, *args)
