"""One way to run a batch of tasks (benchmarks.plumbing.tasks): here, on a local pool or on dask,
with one fault policy. Real worker processes; the tasks are cheap so the policy is what is tested."""

from __future__ import annotations

import os
import time

import pytest

from benchmarks.plumbing.tasks import MAX_TASK_ATTEMPTS, Call, TaskRunner, WorkerDied, run_call, run_tasks
from objects.support.executors import ExecutorChoice


def _square(x: int) -> int:
    return x * x


def _raise_on_three(x: int) -> int:
    if x == 3:
        raise ValueError("three is refused")
    return x


def _die_on_two(x: int) -> int:
    if x == 2:
        os._exit(1)  # the worker process dies, as a segfaulting engine would
    return x


def _pid(_: int) -> int:
    return os.getpid()


def _sleep(seconds: float) -> float:
    time.sleep(seconds)
    return seconds


def test_ctrl_c_ends_a_pools_workers_instead_of_waiting_for_their_tasks():
    """Ctrl-C (here raised where the first result arrives, as the signal would be) returns at once:
    the pool's workers end with the tasks under way, which a resume runs again."""
    def interrupt(task, result):
        raise KeyboardInterrupt

    started = time.monotonic()
    with pytest.raises(KeyboardInterrupt):
        run_tasks(_sleep, [0.0, 120.0, 120.0], workers=2, on_result=interrupt)
    assert time.monotonic() - started < 30, "the pool waited for its workers' tasks"


@pytest.mark.parametrize("workers", [1, 2])
def test_results_come_back_in_task_order_and_each_is_delivered_once(workers):
    delivered = []
    results = run_tasks(_square, range(6), workers=workers, inline=True,
                        on_result=lambda task, result: delivered.append((task, result)))
    assert results == [0, 1, 4, 9, 16, 25]
    assert sorted(delivered) == [(k, k * k) for k in range(6)]


def test_inline_runs_here_and_a_pool_runs_elsewhere():
    assert set(run_tasks(_pid, range(2), workers=1, inline=True)) == {os.getpid()}
    assert os.getpid() not in run_tasks(_pid, range(2), workers=1, inline=False)


@pytest.mark.parametrize("inline", [True, False])
def test_a_failed_task_goes_to_on_failure_and_the_batch_goes_on(inline):
    failures = []
    results = run_tasks(_raise_on_three, range(5), workers=1, inline=inline,
                        on_failure=lambda task, exc: failures.append((task, str(exc))) or "failed")
    assert results == [0, 1, 2, "failed", 4]
    assert failures == [(3, "three is refused")]


def test_without_on_failure_a_failed_task_ends_the_batch():
    with pytest.raises(ValueError, match="three is refused"):
        run_tasks(_raise_on_three, range(5), workers=2)


def test_a_dying_worker_is_replaced_and_its_task_fails_after_the_bounded_attempts():
    failures = []
    with TaskRunner(workers=2) as runner:
        results = runner.run(_die_on_two, [2], on_failure=lambda task, exc: failures.append((task, exc)) or -1)
        assert runner.run(_die_on_two, [0, 1, 3]) == [0, 1, 3]  # a new pool serves the next batch
    assert results == [-1]
    assert [task for task, _ in failures] == [2] and isinstance(failures[0][1], WorkerDied)
    assert runner.broken_pools == MAX_TASK_ATTEMPTS


def test_a_runner_serves_several_batches_and_calls_carry_their_own_arguments():
    with TaskRunner(workers=2) as runner:
        first = runner.run(run_call, [Call(k, _square, (k,)) for k in range(3)])
        second = runner.run(run_call, [Call(k, pow, (k, 3)) for k in range(3)])
    assert (first, second) == ([0, 1, 4], [0, 1, 8])


def test_dask_runs_the_same_tasks_with_the_same_results():
    assert run_tasks(_square, range(4), executor=ExecutorChoice("dask"), workers=2) == [0, 1, 4, 9]
