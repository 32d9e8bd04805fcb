"""The batch backends of an evaluation: where episodes run, yielded as they finish.

* ``"local"``: a process pool with the ``spawn`` start method (pybullet and ``fork`` do not mix
  well; each worker process keeps its own pybullet client). Ctrl-C or an exception in the
  consumer terminates the running episodes at once; on Linux a worker also ends when the
  process that started it dies without cleaning up (``kill -9``), rather than finishing its
  episode for nobody (:func:`end_with_parent`).
* ``"ray"``: the same worker function as Ray tasks (one CPU each, no retries) on a cluster
  (``address``) or on a local Ray with ``workers`` CPUs, shut down again at the end.

Both run :func:`bt_manip.episodes.worker.run_episode_task` and yield :data:`Outcome` tuples.
"""

from __future__ import annotations

import ctypes
import multiprocessing
import signal
import sys
from collections.abc import Iterator, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed

from bt_manip.episodes.tasks import EpisodeTask
from bt_manip.episodes.worker import EpisodeOutput, run_episode_task

BACKENDS = ("local", "ray")
"""Names accepted by :func:`bt_manip.episodes.evaluation.evaluate`'s ``backend``."""

Outcome = tuple[EpisodeTask, EpisodeOutput | None, BaseException | None]
"""What a backend yields per episode: the task, its output or the exception it raised."""


_PR_SET_PDEATHSIG = 1
"""Linux ``prctl`` option: the signal a process receives when its parent thread ends."""


def end_with_parent() -> None:
    """Ask Linux to send this process SIGTERM when the thread that started it ends (the pool
    workers' initializer); nothing on other systems or where ``prctl`` is not available."""
    if not sys.platform.startswith("linux"):
        return
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(_PR_SET_PDEATHSIG, int(signal.SIGTERM), 0, 0, 0)
    except (OSError, AttributeError):
        pass


def run_local(tasks: Sequence[EpisodeTask], workers: int, rerun: bool = False) -> Iterator[Outcome]:
    """Episodes on a ``spawn`` process pool of ``workers`` processes, yielded as they finish."""
    context = multiprocessing.get_context("spawn")
    executor = ProcessPoolExecutor(
        max_workers=workers, mp_context=context, initializer=end_with_parent
    )
    clean = False
    try:
        futures = {executor.submit(run_episode_task, task, rerun): task for task in tasks}
        for future in as_completed(futures):
            task = futures[future]
            try:
                yield task, future.result(), None
            except GeneratorExit:
                raise
            except Exception as exc:  # noqa: BLE001 - reported per episode, the rest go on
                yield task, None, exc
        clean = True
    finally:
        if not clean:  # interrupted: stop running episodes now (their staging is discarded)
            for process in list(getattr(executor, "_processes", {}).values()):
                process.terminate()
        executor.shutdown(wait=True, cancel_futures=True)


def run_ray(
    tasks: Sequence[EpisodeTask], workers: int, address: str | None, rerun: bool = False
) -> Iterator[Outcome]:
    """Episodes as Ray tasks (one CPU each), yielded as they finish."""
    try:
        import ray
    except ImportError:
        raise ValueError(
            "backend 'ray' needs the ray package: pip install 'bt-manip[ray]'"
        ) from None
    started = False
    if not ray.is_initialized():
        if address is not None:
            ray.init(address=address, log_to_driver=False)
        else:
            ray.init(num_cpus=workers, include_dashboard=False, log_to_driver=False)
        started = True
    remote = ray.remote(num_cpus=1, max_retries=0)(run_episode_task)
    refs = {remote.remote(task, rerun): task for task in tasks}
    pending = list(refs)
    try:
        while pending:
            done, pending = ray.wait(pending, num_returns=1)
            for ref in done:
                try:
                    output = ray.get(ref)
                except Exception as exc:  # noqa: BLE001 - reported per episode
                    yield refs[ref], None, exc
                else:
                    yield refs[ref], output, None
    finally:
        for ref in pending:
            ray.cancel(ref, force=True)
        if started:
            ray.shutdown()
