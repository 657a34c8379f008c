"""python -m benchmarks.executor_perf: the local process pool against dask.distributed, in one run.

Three figures, each the median of --repeats:

- start-up: the seconds from creating an embedded LocalCluster (--workers processes, one thread
  each) and its client to the result of a first, empty task;
- overhead per task: the milliseconds per empty task when --tasks of them go through a warm
  executor, for the local pool and for dask;
- speedup: protocol episodes (the suite's own tasks, MuJoCo, the stick and the bottle) run one
  after the other in this process, then on the local pool and on the embedded cluster with
  --workers processes each (started beforehand, so the start-up is not counted; it is reported
  on its own above).
"""

from __future__ import annotations

import statistics
import sys
import time
from concurrent.futures import wait
from pathlib import Path

from benchmarks.plumbing.cli import OneLineParser, positive_int, run_main
from benchmarks.protocol_suite.suite import ObjectSource, Task, build_candidates, portable, prepare, run_task
from objects.support.executors import ExecutorChoice, open_executor
from objects.support.files import write_json

PROG = "python -m benchmarks.executor_perf"
DASK = ExecutorChoice("dask")
LOCAL_POOL = ExecutorChoice("local")


def nothing(index: int) -> int:
    """An empty task."""
    return index


def _warm(task: Task) -> int:
    prepare(task)  # builds the engine, as the first episode of a real run would
    return 0


def _episode_tasks(count: int) -> list[Task]:
    tasks = []
    for name in ("stick", "bottle"):
        source = portable(ObjectSource(name))
        tasks += [Task("mujoco", "baxter", source, c) for c in build_candidates(source, "baxter", count // 2, 0)]
    return tasks


def _timed_batch(pool, fn, items) -> float:
    tick = time.perf_counter()
    wait([pool.submit(fn, item) for item in items])
    return time.perf_counter() - tick


def measure(workers: int, tasks: int, episodes: int, repeats: int) -> dict:
    startup = []
    for _ in range(repeats):
        tick = time.perf_counter()
        with open_executor(DASK, workers) as pool:
            pool.submit(nothing, 0).result()
            startup.append(time.perf_counter() - tick)
    episode_tasks = _episode_tasks(episodes)
    serial, overhead, speed = [], {"local": [], "dask": []}, {"local": [], "dask": []}
    for _ in range(repeats):
        for task in episode_tasks[:2]:
            _warm(task)
        tick = time.perf_counter()
        for task in episode_tasks:
            run_task(task)
        serial.append(time.perf_counter() - tick)
        for name, choice in (("local", LOCAL_POOL), ("dask", DASK)):
            with open_executor(choice, workers) as pool:
                _timed_batch(pool, nothing, range(workers * 4))  # every worker up
                overhead[name].append(_timed_batch(pool, nothing, range(tasks)) / tasks * 1000.0)
                wait([pool.submit(_warm, t) for t in episode_tasks[:workers * 2]])
                speed[name].append(_timed_batch(pool, run_task, episode_tasks))
    serial_s = statistics.median(serial)
    return {
        "workers": workers, "repeats": repeats,
        "dask_startup_s": round(statistics.median(startup), 3), "dask_startup_runs_s": [round(v, 3) for v in startup],
        "empty_tasks": tasks,
        "overhead_ms_per_task": {k: round(statistics.median(v), 3) for k, v in overhead.items()},
        "episodes": len(episode_tasks), "serial_s": round(serial_s, 3),
        "pool_s": {k: round(statistics.median(v), 3) for k, v in speed.items()},
        "speedup": {k: round(serial_s / statistics.median(v), 3) for k, v in speed.items()},
        "runs_s": {"serial": [round(v, 3) for v in serial], **{k: [round(x, 3) for x in v] for k, v in speed.items()}},
    }


def _main(argv: list[str]) -> int:
    parser = OneLineParser(prog=PROG, description=__doc__.splitlines()[0].split(": ", 1)[1])
    parser.add_argument("--workers", type=positive_int, default=2, help="processes of each executor (default 2)")
    parser.add_argument("--tasks", type=positive_int, default=400, help="empty tasks for the overhead (default 400)")
    parser.add_argument("--episodes", type=positive_int, default=24,
                        help="protocol episodes for the speedup (default 24)")
    parser.add_argument("--repeats", type=positive_int, default=3, help="repeats of each figure (default 3)")
    parser.add_argument("--json", required=True, metavar="FILE", help="where to write the figures")
    args = parser.parse_args(argv)
    figures = measure(args.workers, args.tasks, args.episodes, args.repeats)
    write_json(Path(args.json), figures)
    print(f"dask start-up {figures['dask_startup_s']:.2f} s; overhead per task: local "
          f"{figures['overhead_ms_per_task']['local']:.2f} ms, dask {figures['overhead_ms_per_task']['dask']:.2f} ms; "
          f"speedup on {args.workers} workers: local {figures['speedup']['local']:.2f}, "
          f"dask {figures['speedup']['dask']:.2f}", file=sys.stderr)
    return 0


def main(argv: list[str] | None = None) -> int:
    return run_main(PROG, _main, sys.argv[1:] if argv is None else argv)


if __name__ == "__main__":
    sys.exit(main())
