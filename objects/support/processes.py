"""Worker processes that do not outlive the process that started them.

Every pool of the project comes from `worker_pool`: spawned workers (not forked: forking a
process that runs threads can deadlock the child) that each watch their parent and exit as soon
as it is gone. Without that, a parent killed outright (kill -9, an out-of-memory kill) leaves
its workers running their episodes, and Python's resource tracker waiting for them.
"""

from __future__ import annotations

import multiprocessing
import multiprocessing.connection
import os
import threading
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor

PARENT_DIED_EXIT_CODE = 70
"""A worker's exit status when it stopped because its parent had died."""


def watch_parent() -> None:
    """In a spawned worker: exit at once (no cleanup, as after a kill) when the parent dies.

    A daemon thread waits on the parent's sentinel, which the system closes when the parent ends.
    Does nothing in a process that has no multiprocessing parent.
    """
    parent = multiprocessing.parent_process()
    if parent is None:
        return

    def wait() -> None:
        multiprocessing.connection.wait([parent.sentinel])
        os._exit(PARENT_DIED_EXIT_CODE)

    threading.Thread(target=wait, name="watch-parent", daemon=True).start()


def _start_worker(initializer: Callable[..., None] | None, initargs: tuple) -> None:
    watch_parent()
    if initializer is not None:
        initializer(*initargs)


def worker_pool(
    workers: int, initializer: Callable[..., None] | None = None, initargs: tuple = ()
) -> ProcessPoolExecutor:
    """A pool of `workers` spawned processes that exit when this process dies.

    Args:
        workers: How many processes.
        initializer: Run in each worker as it starts (after its parent watch is set up).
        initargs: The initializer's arguments.
    """
    return ProcessPoolExecutor(max_workers=workers, mp_context=multiprocessing.get_context("spawn"),
                               initializer=_start_worker, initargs=(initializer, initargs))
