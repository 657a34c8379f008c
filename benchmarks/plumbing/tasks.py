"""Run a batch of tasks here, on this machine's process pool, or on a dask cluster, with one fault policy.

Every suite's parallel work goes through `TaskRunner` (or `run_tasks` for a single batch): the
protocol suite's episodes, the study's and the multi-object suite's runs, the calibration's
searches and the pretraining's episode chunks. Results come back to the driver as each task
finishes (`on_result`, called here, in this process, so only the driver writes files), and `run`
returns them in the tasks' order.

The fault policy, the same for every suite:
- A task that raises (on dask, once the scheduler's retries are spent) goes to `on_failure(task,
  exc)`, whose return value stands in for the task's result; without a handler the exception
  ends the batch. What finished before was already delivered.
- A local worker process that dies breaks the pool: the pool is rebuilt and the unfinished tasks
  run again, up to MAX_TASK_ATTEMPTS times each; a task still unfinished then fails with
  `WorkerDied`. On dask the scheduler reruns a dead worker's tasks itself and, past its own bound,
  fails them with its KilledWorker (see `objects.support.executors.worker_killed`).
- A dask scheduler that goes away raises `SchedulerLost` in one line that says what is kept and
  how to finish (`--resume FOLDER`).
- Ctrl-C cancels what has not started, ends a local pool's workers with the tasks under way (a
  resume runs those again) and is raised again.
"""

from __future__ import annotations

import contextlib
from collections.abc import Callable, Iterable
from concurrent.futures import Executor, as_completed
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from objects.support.executors import (
    DASK_LOG,
    LOCAL,
    ExecutorChoice,
    open_executor,
    raise_if_scheduler_lost,
    shutdown,
    stop_workers,
)

MAX_TASK_ATTEMPTS = 3
"""How many times a task runs on a local pool whose workers keep dying before it is given up."""


@dataclass(frozen=True)
class Call:
    """A task given as a function and its arguments, for `run_call`: it pickles (to a worker
    process or a dask worker) with just what it needs when `fn` is a module-level function.

    Attributes:
        key: The caller's name for the task (not sent anywhere it is not needed).
        fn: What runs.
        args: Its arguments.
    """

    key: Any
    fn: Callable[..., Any]
    args: tuple = ()


def run_call(call: Call) -> Any:
    """Run a `Call` (the function a runner is given for tasks that are Calls)."""
    return call.fn(*call.args)


class WorkerDied(RuntimeError):
    """The worker process running a task died every time the task ran."""


class TaskRunner:
    """Where a suite's tasks run: in this process, a local process pool, or a dask cluster.

    Args:
        executor: Local pool or dask.
        workers: Parallel tasks (local pool processes, or an embedded LocalCluster's workers).
        initializer: Run in each local worker as it starts (and here, at once, when the tasks run
            here); dask workers run none, so a task sent there must set itself up.
        initargs: The initializer's arguments.
        inline: Run the tasks in this process when `workers` is 1 on the local executor (no
            worker process at all).
        resume_folder: The folder `--resume` finishes, named if the dask scheduler goes away; on
            dask, dask's own log lines go to DASK_LOG in it (objects.support.executors).
        kept: Says, at that moment, what is kept (e.g. "the finished runs are in DIR").
    """

    def __init__(self, executor: ExecutorChoice = LOCAL, workers: int = 1, *,
                 initializer: Callable[..., None] | None = None, initargs: tuple = (), inline: bool = False,
                 resume_folder: Path | None = None, kept: Callable[[], str] = lambda: "what finished is kept"):
        self.executor, self.workers = executor, workers
        self.initializer, self.initargs = initializer, initargs
        self.inline = inline and workers == 1 and not executor.is_dask
        self.resume_folder, self.kept = resume_folder, kept
        self.broken_pools = 0
        """Times a local pool broke because a worker died (it was rebuilt each time)."""
        self.resubmitted = 0
        """Tasks submitted again after a pool broke."""
        self._pool: Executor | None = None
        self._pool_stack = contextlib.ExitStack()
        if self.inline and initializer is not None:
            initializer(*initargs)  # this process is the runner's one worker, set up as a pool's would be

    def __enter__(self) -> TaskRunner:
        return self

    def __exit__(self, *exc_info) -> None:
        self._close_pool()

    def run(self, fn: Callable[[Any], Any], tasks: Iterable[Any], *,
            on_result: Callable[[Any, Any], None] | None = None,
            on_failure: Callable[[Any, BaseException], Any] | None = None) -> list:
        """`fn` over `tasks`; each result goes to `on_result(task, result)` as it finishes.

        Returns:
            The results in the tasks' order (a failed task's entry is what `on_failure` returned).

        Raises:
            SchedulerLost: If the dask scheduler goes away.
            Exception: A task's own, if it failed and there is no `on_failure`.
        """
        tasks = list(tasks)
        results: list = [None] * len(tasks)
        if self.inline:
            for index, task in enumerate(tasks):
                try:
                    result = fn(task)
                except Exception as exc:  # noqa: BLE001 - the fault policy decides
                    results[index] = _failed(task, exc, on_failure)
                    continue
                results[index] = result
                if on_result is not None:
                    on_result(task, result)
            return results
        attempts = [0] * len(tasks)
        pending = list(range(len(tasks)))
        while pending:
            for index in pending:
                attempts[index] += 1
            pool = self._open_pool()
            broken = False
            try:
                futures = {pool.submit(fn, tasks[index]): index for index in pending}
                for future in as_completed(futures):
                    index = futures[future]
                    try:
                        result = future.result()
                    except BrokenProcessPool:
                        broken = True
                        continue
                    except Exception as exc:  # noqa: BLE001 - the fault policy decides
                        raise_if_scheduler_lost(exc, self.executor, self.kept(), self.resume_folder or Path("."),
                                                None if self.resume_folder is None else self.resume_folder / DASK_LOG)
                        pending.remove(index)
                        results[index] = _failed(tasks[index], exc, on_failure)
                        continue
                    pending.remove(index)
                    results[index] = result
                    if on_result is not None:
                        on_result(tasks[index], result)
            except BaseException as stop:
                if isinstance(stop, KeyboardInterrupt):
                    stop_workers(pool)  # Ctrl-C: not after the tasks under way (a resume runs them again)
                shutdown(pool)
                self._close_pool()
                raise
            if broken:
                shutdown(pool)
                self._close_pool()
                self.broken_pools += 1
                self.resubmitted += len(pending)
                for index in [i for i in pending if attempts[i] >= MAX_TASK_ATTEMPTS]:
                    pending.remove(index)
                    died = WorkerDied(f"its worker process died {attempts[index]} times")
                    results[index] = _failed(tasks[index], died, on_failure)
        return results

    def _open_pool(self) -> Executor:
        if self._pool is None:
            self._pool = self._pool_stack.enter_context(
                open_executor(self.executor, self.workers, self.initializer, self.initargs,
                              log_folder=self.resume_folder))
        return self._pool

    def _close_pool(self) -> None:
        self._pool = None
        self._pool_stack.close()
        self._pool_stack = contextlib.ExitStack()


def _failed(task: Any, exc: BaseException, on_failure: Callable[[Any, BaseException], Any] | None) -> Any:
    if on_failure is None:
        raise exc
    return on_failure(task, exc)


def run_tasks(fn: Callable[[Any], Any], tasks: Iterable[Any], *, executor: ExecutorChoice = LOCAL,
              workers: int = 1, on_result: Callable[[Any, Any], None] | None = None,
              on_failure: Callable[[Any, BaseException], Any] | None = None, **runner_options) -> list:
    """One batch on a runner of its own (TaskRunner's options), closed when the batch ends."""
    with TaskRunner(executor, workers, **runner_options) as runner:
        return runner.run(fn, tasks, on_result=on_result, on_failure=on_failure)
