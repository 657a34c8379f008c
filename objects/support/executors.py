"""Where a run's parallel work goes: this machine's process pool, or a dask.distributed cluster.

`--executor local` (the default) is `worker_pool`: spawned processes on this machine.
`--executor dask` runs the same tasks on a dask cluster through `Client.get_executor()`, whose
futures are `concurrent.futures` futures, so one code path serves both. With no
`--scheduler ADDRESS` the run starts an embedded `LocalCluster` (one worker process per
`--workers`, one thread each) and closes it when it ends; with an address it joins that
cluster (`dask scheduler` on one machine, `dask worker ADDRESS` on each of the others).

On dask, a worker that dies has its tasks run again on the others by the scheduler; a task
that raises runs again up to TASK_RETRIES times and then its error reaches the caller, which
records it as failed. A scheduler that goes away ends the run with SchedulerLost.
"""

from __future__ import annotations

import logging
import os
import socket
from collections.abc import Callable, Iterator
from concurrent.futures import Executor
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

from objects.support.errors import HagbenchError
from objects.support.processes import worker_pool

EXECUTOR_NAMES = ("local", "dask")

TASK_RETRIES = 2
"""How many more times dask runs a task that raised (a task whose workers die is retried by the
scheduler's own bound, distributed.scheduler.allowed-failures, 3 by default)."""

CONNECT_TIMEOUT_S = 30.0
"""How long joining a cluster at --scheduler may take before the run gives up."""


class ExecutorError(HagbenchError, ValueError):
    """An executor choice that cannot be used: an unknown name, or a scheduler that cannot be reached."""


class SchedulerLost(HagbenchError):
    """The dask scheduler went away during the run (what finished is kept; --resume finishes it)."""


@dataclass(frozen=True)
class ExecutorChoice:
    """Which executor a run uses.

    Attributes:
        name: "local" or "dask".
        scheduler: The dask scheduler's address (tcp://host:port); None starts an embedded
            LocalCluster. Only with "dask".
    """

    name: str = "local"
    scheduler: str | None = None

    def __post_init__(self) -> None:
        if self.name not in EXECUTOR_NAMES:
            raise ExecutorError(f"unknown executor {self.name!r}; choose from {', '.join(EXECUTOR_NAMES)}")
        if self.scheduler is not None and self.name != "dask":
            raise ExecutorError("--scheduler needs --executor dask")

    @property
    def is_dask(self) -> bool:
        return self.name == "dask"

    def describe(self) -> str:
        if not self.is_dask:
            return "local process pool"
        return f"dask cluster at {self.scheduler}" if self.scheduler else "embedded dask LocalCluster"


LOCAL = ExecutorChoice()


def worker_name() -> str:
    """Who runs the current task: the dask worker's name and host, else this host and process."""
    try:
        from distributed import get_worker

        worker = get_worker()
    except (ImportError, ValueError):
        return f"{socket.gethostname()}:{os.getpid()}"
    return f"{worker.name}@{socket.gethostname()}"


@contextmanager
def open_executor(
    choice: ExecutorChoice,
    workers: int,
    initializer: Callable[..., None] | None = None,
    initargs: tuple = (),
) -> Iterator[Executor]:
    """An executor for `workers` parallel tasks, closed (with its embedded cluster) on exit.

    Args:
        choice: Local pool or dask.
        workers: Processes of the local pool or of the embedded LocalCluster (a cluster at an
            address has the workers it has).
        initializer: Run in each local worker as it starts; dask workers run no initializer,
            so a task must set up what it needs itself (and cache it per process).
        initargs: The initializer's arguments.

    Raises:
        ExecutorError: If the scheduler at choice.scheduler cannot be reached.
    """
    if not choice.is_dask:
        with worker_pool(workers, initializer, initargs) as pool:
            yield pool
        return
    from distributed import Client, LocalCluster

    cluster = None
    if choice.scheduler is None:
        cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, dashboard_address=None,
                               silence_logs=logging.ERROR)
        client = Client(cluster)
    else:
        try:
            client = Client(choice.scheduler, timeout=CONNECT_TIMEOUT_S)
        except (OSError, TimeoutError) as exc:
            raise ExecutorError(f"cannot reach the dask scheduler at {choice.scheduler}: {exc}") from None
    executor = client.get_executor(pure=False, retries=TASK_RETRIES)
    try:
        yield executor
    finally:
        executor.shutdown(wait=False)
        client.close()
        if cluster is not None:
            cluster.close()


def shutdown(executor: Executor, wait: bool = False) -> None:
    """Shut an executor down, cancelling what has not started (dask's executor takes no cancel_futures:
    closing its client cancels them)."""
    try:
        executor.shutdown(wait=wait, cancel_futures=True)
    except TypeError:
        executor.shutdown(wait=wait)


def scheduler_lost(exc: BaseException) -> bool:
    """Whether a task's exception says that the dask scheduler is gone, rather than that the task failed."""
    name = type(exc).__name__
    return name in ("CancelledError", "CommClosedError", "StreamClosedError")


def raise_if_scheduler_lost(exc: BaseException, choice: ExecutorChoice, kept: str, folder: Path) -> None:
    """Raise SchedulerLost, in one line saying what is kept and how to finish, if `exc` says the
    dask scheduler is gone; return otherwise (the task itself failed)."""
    if scheduler_lost(exc):
        raise SchedulerLost(f"lost the dask scheduler {choice.scheduler or '(embedded)'}; {kept}; "
                            f"continue with --resume {folder}") from None


def worker_killed(exc: BaseException) -> bool:
    """Whether a task's exception says that its workers kept dying (dask's KilledWorker)."""
    return type(exc).__name__ == "KilledWorker"
