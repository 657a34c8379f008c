"""Every command the README and the docs show runs as written, at its smallest sizes.

Each distinct documented `python -m benchmarks...` line (tests/docs_commands.py) is run, with
options appended that make it as small as the command allows (argparse keeps an option's last
value, so `--preset standard --preset smoke` runs smoke), in a folder of its own where the
command's relative paths (`runs/...`, `perf.json`) land. The inputs a page assumes the reader
has are made first: a mesh `my_part.stl`, the repository's `benchmarks/examples/`, the study
folders a merge names, the session folders `benchmarks.human_logs` reads. The run must exit 0 and
write every file it names.

These runs take minutes even at their smallest (the learning-rate choice alone trains 66 short
sessions), so they are marked `documented` and left out of the suite's default run
(pyproject.toml's `-m "not documented and not browser"`); `.ci/run` runs them as a step of their
own, with the web study's browser test:

    python -m pytest -q -m "documented or browser" -n 2 --dist load
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

from tests.conftest import REPO_ROOT
from tests.docs_commands import DOCUMENTED, main_of

pytestmark = pytest.mark.documented

STUDY_OBJECT = "bottle"
"""The one object of the small protocol and study runs: a study object, which every suite takes."""

HUMAN_SMALLEST = ["--preset", "smoke", "--batches", "1", "--episodes-per-batch", "1", "--practice", "0",
                  "--response-s", "0.2", "--speed", "0", "--no-questions"]
"""A session of one episode, from the smoke pretraining, that ends by itself (no key is pressed)."""

SMALLEST: dict[str, list[str]] = {
    "benchmarks.analytic_checks": ["--checks", "twist_out", "--fractions", "0.8"],
    "benchmarks.baseline": [],  # the fixed regression sweep: it has no size to choose
    "benchmarks.calibrate": ["--objects", STUDY_OBJECT, "--reference-lifts", "2"],
    "benchmarks.executor_perf": ["--tasks", "10", "--episodes", "2", "--repeats", "1"],
    "benchmarks.gym_baselines": ["--preset", "smoke", "--episodes", "1", "--speed-episodes", "1", "--repeats", "1"],
    "benchmarks.human": HUMAN_SMALLEST,
    "benchmarks.human_logs": [],
    "benchmarks.learning_rate": ["--preset", "smoke", "--test-episodes", "1"],
    "benchmarks.perf": ["--episodes", "1", "--scaling-candidates", "2", "--scaling-repeats", "1"],
    "benchmarks.perf.equivalence": ["--candidates", "1"],
    "benchmarks.perf.episode_digest": ["--candidates", "1"],
    "benchmarks.perf.numerics": [],
    "benchmarks.study.coverage": ["--studies", "20"],
    "benchmarks.study.pilot": ["--preset", "smoke", "--seeds", "2"],
    "benchmarks.web_study": [*HUMAN_SMALLEST[:-1], "--port", "0"],
    "benchmarks.web_study.load": ["--participants", "1", "--episodes", "1"],
}
"""The options that make each command (other than benchmarks.run) its smallest."""


def smallest(module: str, args: list[str]) -> list[str]:
    """The options appended to a documented command to run it at its smallest sizes."""
    if "--help" in args or "--merge" in args:
        return []
    if module != "benchmarks.run":
        if module not in SMALLEST:
            pytest.fail(f"{module} is documented but has no smallest sizes here: add it to SMALLEST")
        return SMALLEST[module]
    suite = args[args.index("--suite") + 1] if "--suite" in args else "protocol"
    if suite == "protocol":
        if "--grasps" in args:
            return []  # the file's grasps are the run
        return ["--candidates", "1", *([] if "--object-mesh" in args else ["--objects", STUDY_OBJECT])]
    return {"train": ["--preset", "smoke"], "study": ["--preset", "smoke", "--objects", STUDY_OBJECT],
            "multi-object": ["--preset", "smoke"]}[suite]


def _distinct() -> list[tuple[str, str, list[str]]]:
    seen, distinct = set(), []
    for where, module, args in DOCUMENTED:
        if (module, tuple(args)) not in seen:
            seen.add((module, tuple(args)))
            distinct.append((where, module, args))
    return distinct


COMMANDS = _distinct()


@pytest.fixture(scope="module")
def workspace(tmp_path_factory) -> Path:
    """The folder the commands run in, with the repository's example grasps where the docs name them."""
    folder = tmp_path_factory.mktemp("documented")
    (folder / "benchmarks").mkdir()
    (folder / "benchmarks" / "examples").symlink_to(REPO_ROOT / "benchmarks" / "examples")
    return folder


def _run(module: str, args: list[str], cwd: Path, display: str | None = None) -> subprocess.CompletedProcess:
    """`python -m module args` in its own process (the sessions: a real terminal's stdin, a window)."""
    env = {**os.environ, "PYTHONPATH": str(REPO_ROOT)} | ({"DISPLAY": display} if display else {})
    return subprocess.run([sys.executable, "-m", module, *args], cwd=cwd, env=env, stdin=subprocess.DEVNULL,
                          capture_output=True, text=True, timeout=300)


def _prepare(args: list[str], cwd: Path) -> None:
    """Make the inputs a documented command names and the page assumes the reader has."""
    for value in args:
        target = cwd / value
        if target.exists():
            continue
        if value == "my_part.stl":
            import trimesh

            trimesh.creation.box(extents=(0.05, 0.04, 0.06)).export(target)
        elif value in ("runs/human", "runs/web-study"):
            # A folder of sessions in the public format, as a keyboard session writes it (the web
            # study's sessions are written by the same code).
            done = _run("benchmarks.human", ["--backend", "pybullet", "--object", "stick", "--ui", "terminal",
                                             "--no-rrd", "--out", value, *HUMAN_SMALLEST], cwd)
            assert done.returncode == 0, done.stderr[-2000:]
    if "--merge" in args:  # the engines' own study folders, each from a small study
        for folder in _merged(args):
            if not (cwd / folder).exists():
                backend = Path(folder).name.split("-")[0]
                assert main_of("benchmarks.run")(["--suite", "study", "--backend", backend, "--out", folder,
                                                  *smallest("benchmarks.run", ["--suite", "study"])]) == 0


def _merged(args: list[str]) -> list[str]:
    """The folders a `--merge` names (up to the next option)."""
    rest = args[args.index("--merge") + 1:]
    return rest[:next((i for i, arg in enumerate(rest) if arg.startswith("--")), len(rest))]


def _serve_once(command: list[str], cwd: Path, where: str) -> None:
    """Start the web study's server, fetch its page, stop it with SIGINT: it must exit 0."""
    import signal
    import urllib.request

    server = subprocess.Popen([sys.executable, "-m", "benchmarks.web_study", *command], cwd=cwd, text=True,
                              env={**os.environ, "PYTHONPATH": str(REPO_ROOT)}, stdout=subprocess.PIPE,
                              stderr=subprocess.PIPE)
    try:
        line = ""
        while not line.startswith("participants:"):
            line = server.stdout.readline()
            assert line or server.poll() is None, f"{where}: {server.stderr.read()[-2000:]}"
        url = line.split()[1]
        with urllib.request.urlopen(url, timeout=10) as page:
            assert page.status == 200
        server.send_signal(signal.SIGINT)
        assert server.wait(timeout=30) == 0, f"{where}: {server.stderr.read()[-2000:]}"
    finally:
        if server.poll() is None:
            server.kill()


def _named_outputs(args: list[str]) -> list[str]:
    """The files and folders a command is told to write."""
    return [args[i + 1] for i, arg in enumerate(args[:-1]) if arg in ("--out", "--json")]


@pytest.mark.parametrize(("where", "module", "args"), COMMANDS, ids=[f"{w} {m} {' '.join(a)}" for w, m, a in COMMANDS])
def test_a_documented_command_runs_at_its_smallest_sizes(request, workspace, monkeypatch, where, module, args):
    monkeypatch.chdir(workspace)
    _prepare(args, workspace)
    command = [*args, *smallest(module, args)]
    if module == "benchmarks.human":
        # A person's session: in its own process, with a screen for the engine's window.
        display = None if "terminal" in args else request.getfixturevalue("xvfb")
        done = _run(module, command, workspace, display)
        assert done.returncode == 0, f"{where}: {module} {' '.join(command)}: {done.stderr[-2000:]}"
    elif module == "benchmarks.web_study":
        # A server: it runs until Ctrl-C. Started, its page fetched, stopped.
        _serve_once(command, workspace, where)
    else:
        if module == "benchmarks.baseline":
            # --refresh rewrites the committed baseline: here it writes a copy in the workspace.
            from benchmarks.protocol_suite import baseline

            monkeypatch.setattr(baseline, "BASELINE_PATH", workspace / "regression.json")
        try:
            code = main_of(module)(command)
        except SystemExit as stop:  # --help
            code = stop.code
        assert code == 0, f"{where}: python -m {module} {' '.join(command)} exited {code}"
    for output in _named_outputs(args):
        assert (workspace / output).exists(), f"{where}: {module} did not write {output}"
