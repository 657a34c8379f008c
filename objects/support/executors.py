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
import sys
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

PROBE_TIMEOUT_S = 5.0
"""How long the check of --scheduler before a run (`ExecutorChoice.check_scheduler`) waits for it."""

SCHEDULER_SCHEMES = ("tcp", "tls")
"""The address schemes of a dask scheduler this project joins (`dask scheduler` prints tcp://...)."""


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
        if self.scheduler is not None:
            scheduler_host_port(self.scheduler)

    def check_scheduler(self, timeout_s: float = PROBE_TIMEOUT_S) -> None:
        """Before a run starts: that --scheduler answers as a dask scheduler does, within `timeout_s`.

        A dask scheduler speaks first on a new connection (its comm handshake), so a server that
        accepts the connection and says nothing, an HTTP server for one, is not one. Nothing to
        check for the local pool or an embedded cluster.

        Raises:
            ExecutorError: If nothing listens there, or what listens is not a dask scheduler.
        """
        if self.scheduler is None:
            return
        host, port = scheduler_host_port(self.scheduler)
        try:
            with socket.create_connection((host, port), timeout=timeout_s) as connection:
                connection.settimeout(timeout_s)
                spoke = connection.recv(1)
        except TimeoutError:
            raise ExecutorError(f"{self.scheduler} is not a dask scheduler: it accepted the connection but said "
                                f"nothing in {timeout_s:g} s (a dask scheduler answers at once)") from None
        except OSError as exc:
            raise ExecutorError(f"cannot reach the dask scheduler at {self.scheduler}: "
                                f"{exc.strerror or exc}") from None
        if not spoke:
            raise ExecutorError(f"{self.scheduler} is not a dask scheduler: it closed the connection at once")

    @property
    def is_dask(self) -> bool:
        return self.name == "dask"

    def describe(self) -> str:
        if not self.is_dask:
            return "local process pool"
        return f"dask cluster at {self.scheduler}" if self.scheduler else "embedded dask LocalCluster"


LOCAL = ExecutorChoice()


def scheduler_host_port(address: str) -> tuple[str, int]:
    """The host and port of a dask scheduler's address: tcp://HOST:PORT (or tls://, or HOST:PORT).

    Raises:
        ExecutorError: If the text is not such an address.
    """
    scheme, sep, rest = address.rpartition("://")
    host, colon, port = rest.rpartition(":")
    host = host.strip("[]")  # an IPv6 address: tcp://[::1]:8786
    if (sep and scheme not in SCHEDULER_SCHEMES) or not colon or not host or not port.isdigit() \
            or not 0 < int(port) < 65536:
        raise ExecutorError(f"--scheduler {address!r} is not a dask scheduler's address; give tcp://HOST:PORT, "
                            "as `dask scheduler` prints it")
    return host, int(port)


def worker_name() -> str:
    """Who runs the current task: the dask worker's name and host, else this host and process."""
    # A dask worker has imported distributed; any other process is not one, and need not pay the
    # import (0.4 s, in every process that records an episode).
    if "distributed" not in sys.modules:
        return f"{socket.gethostname()}:{os.getpid()}"
    try:
        from distributed import get_worker

        worker = get_worker()
    except (ImportError, ValueError):
        return f"{socket.gethostname()}:{os.getpid()}"
    return f"{worker.name}@{socket.gethostname()}"


DASK_LOG = "dask.log"
"""In a run folder: dask's own log lines while the run used a cluster (its tracebacks, when the
scheduler goes away, go there rather than to the terminal)."""


@contextmanager
def _dask_logs_to(path: Path | None) -> Iterator[None]:
    """While in the block, the log lines of dask (and of tornado, under it) go to `path`, appended,
    instead of to stderr; None leaves them where they are. The file is made only if a line comes."""
    if path is None:
        yield
        return
    handler = logging.FileHandler(path, encoding="utf-8", delay=True)
    handler.setFormatter(logging.Formatter("%(asctime)s - %(name)s - %(levelname)s - %(message)s"))
    # dask gives each of its loggers (distributed, distributed.client, tornado, ...) a handler of its own.
    loggers = [logging.getLogger(name) for name in ("distributed", "tornado", *logging.root.manager.loggerDict)
               if name.split(".")[0] in ("distributed", "tornado")]
    saved = {logger: (logger.handlers[:], logger.propagate) for logger in loggers}
    for logger in loggers:
        if logger.handlers or logger.name in ("distributed", "tornado"):
            logger.handlers = [handler]
            logger.propagate = False
    try:
        yield
    finally:
        for logger, (handlers, propagate) in saved.items():
            logger.handlers, logger.propagate = handlers, propagate
        handler.close()


@contextmanager
def open_executor(
    choice: ExecutorChoice,
    workers: int,
    initializer: Callable[..., None] | None = None,
    initargs: tuple = (),
    log_folder: Path | None = None,
) -> Iterator[Executor]:
    """An executor for `workers` parallel tasks, closed (with its embedded cluster) on exit.

    Args:
        choice: Local pool or dask.
        workers: Processes of the local pool or of the embedded LocalCluster (a cluster at an
            address has the workers it has).
        initializer: Run in each local worker as it starts; dask workers run no initializer,
            so a task must set up what it needs itself (and cache it per process).
        initargs: The initializer's arguments.
        log_folder: With dask, where dask's own log lines go (DASK_LOG in it) while the executor
            is open; None leaves them on stderr.

    Raises:
        ExecutorError: If the scheduler at choice.scheduler cannot be reached.
    """
    if not choice.is_dask:
        with worker_pool(workers, initializer, initargs) as pool:
            yield pool
        return
    from distributed import Client, LocalCluster

    with _dask_logs_to(None if log_folder is None else Path(log_folder) / DASK_LOG):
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


def stop_workers(executor: Executor) -> None:
    """End a local pool's worker processes now, tasks under way included (on Ctrl-C: a resume runs
    those again), so that closing the pool does not wait for them. A dask executor's tasks are
    cancelled by closing its client instead."""
    # ProcessPoolExecutor has no public way to end its workers before Python 3.14's terminate_workers.
    processes = getattr(executor, "_processes", None) or {}
    for process in list(processes.values()):
        if process.is_alive():
            process.terminate()


def scheduler_lost(exc: BaseException) -> bool:
    """Whether a task's exception says that the dask scheduler is gone, rather than that the task failed."""
    name = type(exc).__name__
    return name in ("CancelledError", "CommClosedError", "StreamClosedError")


def raise_if_scheduler_lost(exc: BaseException, choice: ExecutorChoice, kept: str, folder: Path,
                            log: Path | None = None) -> None:
    """Raise SchedulerLost, in one line saying what is kept and how to finish, if `exc` says the
    dask scheduler is gone; return otherwise (the task itself failed)."""
    if scheduler_lost(exc):
        raise SchedulerLost(f"lost the dask scheduler {choice.scheduler or '(embedded)'}; {kept}; "
                            f"continue with --resume {folder}" + (f" (dask's own log: {log})" if log else "")
                            ) from None


def worker_killed(exc: BaseException) -> bool:
    """Whether a task's exception says that its workers kept dying (dask's KilledWorker)."""
    return type(exc).__name__ == "KilledWorker"
