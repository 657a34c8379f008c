"""The multi-object experiment: every condition trained and tested in an engine, figure, resume."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import pytest

from benchmarks.plumbing.presets import STUDY_PRESETS
from benchmarks.plumbing.records import read_episodes
from benchmarks.study import multi_object
from benchmarks.study.multi_object import EPISODE_SECONDS, MULTI_CONDITIONS, _PerObject, long_run_line, run_multi_object
from benchmarks.study.runner import StudyRequest
from tests.conftest import run_here, run_inline

SMOKE = STUDY_PRESETS["smoke"]


@pytest.fixture(scope="module")
def smoke_run(tmp_path_factory, human_logs_dir) -> Path:
    out = tmp_path_factory.mktemp("multi") / "run"
    done = run_inline("benchmarks.run", "--suite", "multi-object", "--backend", "mujoco", "--preset", "smoke",
                      "--out", str(out), "--human-logs", str(human_logs_dir), "--workers", "1")
    assert done.returncode == 0, done.stderr
    return out


def test_smoke_run_trains_and_tests_every_condition(smoke_run):
    results = json.loads((smoke_run / "results.json").read_text())
    assert list(results["conditions"]) == list(MULTI_CONDITIONS)
    assert {"self-trained", "learned", "random", "human-model", "user-1", "user-5"} <= set(MULTI_CONDITIONS)
    for condition in MULTI_CONDITIONS:
        entry = results["conditions"][condition]["mujoco"]
        assert entry["before"]["n"] == entry["after"]["n"] == SMOKE.multi_test_episodes
        assert entry["after"]["rate"] <= entry["before"]["rate"]
        phases = [record["phase"] for record in read_episodes(smoke_run / entry["run_dir"])]
        assert phases.count("train") == SMOKE.multi_train_episodes
    # Every condition faced the same test episodes (paired): the same objects in the same order.
    objects = {c: tuple(results["conditions"][c]["mujoco"]["test_outcomes"]["object"]) for c in MULTI_CONDITIONS}
    assert len(set(objects.values())) == 1
    # The User rows say which session they replay on each object.
    assert results["labels"]["user-1"] == "User 1 (sessions 101, 106, 120, 110, 115)"
    markdown = (smoke_run / "results.md").read_text()
    assert "| User 1 (sessions 101, 106, 120, 110, 115) |" in markdown
    assert "](multi_object.png)" in markdown and (smoke_run / "multi_object.png").stat().st_size > 10_000
    assert set(results["statistics"]["mujoco"]["overall"]) == set(MULTI_CONDITIONS) - {"self-trained"}


def test_resume_keeps_finished_conditions(smoke_run, human_logs_dir):
    results = json.loads((smoke_run / "results.json").read_text())
    del results["conditions"]["random"]["mujoco"]
    (smoke_run / "results.json").write_text(json.dumps(results))
    # The run's own options (options.json) are kept: without --backend and --preset a resume would
    # otherwise run the default engines (27 runs) at the default preset.
    assert json.loads((smoke_run / "options.json").read_text())["backends"] == ["mujoco"]
    done = run_inline("benchmarks.run", "--suite", "multi-object", "--resume", str(smoke_run),
                      "--human-logs", str(human_logs_dir), "--workers", "1")
    assert done.returncode == 0, done.stderr
    assert "9 runs, 8 already recorded" in done.stderr
    again = json.loads((smoke_run / "results.json").read_text())
    for condition in MULTI_CONDITIONS:
        if condition != "random":
            assert again["conditions"][condition]["mujoco"] == results["conditions"][condition]["mujoco"]
    assert again["conditions"]["random"]["mujoco"]["before"]["n"] == SMOKE.multi_test_episodes


def test_a_resume_with_other_options_or_a_new_run_in_the_folder_is_refused_in_one_line(smoke_run, human_logs_dir,
                                                                                      capsys):
    before = {path: path.stat().st_mtime_ns for path in smoke_run.rglob("*")}
    for args, expected in ((("--resume", str(smoke_run), "--preset", "standard", "--backend", "pybullet"),
                            "these differ from them: --backend pybullet (the run has mujoco); --preset standard "
                            "(the run has smoke)"),
                           (("--out", str(smoke_run), "--backend", "mujoco"), "already holds a multi-object run"),
                           (("--resume", str(smoke_run.parent / "nothing-here"),),
                            "is not a study or multi-object run folder")):
        code, stderr = run_here(capsys, "benchmarks.run", "--suite", "multi-object", *args,
                                "--human-logs", str(human_logs_dir))
        assert code == 2, stderr
        assert expected in stderr and len(stderr.strip().splitlines()) == 1, stderr
    assert {path: path.stat().st_mtime_ns for path in smoke_run.rglob("*")} == before


def test_each_object_keeps_its_own_lift_count():
    class Echo:
        name = "echo"

        def choose(self, observation, rng):
            return observation.lift_index

    @dataclasses.dataclass(frozen=True)
    class Obs:
        lift_index: int
        object_name: str

    adversary = _PerObject("user-1", {"bottle": Echo(), "stick": Echo()})
    seen = [adversary.choose(Obs(99, name), None) for name in ("bottle", "stick", "bottle", "bottle", "stick")]
    assert seen == [0, 0, 1, 2, 1]


class _Stopped(Exception):
    """Raised where the experiment's first run would start its pretraining: the test stops there."""


def test_an_experiment_estimated_past_an_hour_says_how_long_before_it_starts(tmp_path, monkeypatch, human_logs_dir):
    # The paper preset in all three engines on one worker: 27 runs of 400 episodes, about 1.8 hours.
    per_run = STUDY_PRESETS["paper"].multi_train_episodes + STUDY_PRESETS["paper"].multi_test_episodes
    engines = ("mujoco", "pybullet", "physx")
    hours = sum(EPISODE_SECONDS[b] for b in engines) * len(MULTI_CONDITIONS) * per_run / 3600
    assert hours > 1

    def stop(*args, **kwargs):
        raise _Stopped

    monkeypatch.setattr(multi_object, "ensure_pretrained", stop)
    said: list[str] = []
    request = StudyRequest(engines, "paper", tmp_path / "run", human_logs=human_logs_dir, progress=False, workers=1,
                           echo=said.append)
    with pytest.raises(_Stopped):
        run_multi_object(request)
    assert said[0].startswith(f"hagbench: a long run: about {hours:.1f} hours for 27 runs of {per_run} episodes "
                              "on 1 worker")
    # On two workers it is under an hour: no line.
    assert long_run_line([b for b in engines for _ in MULTI_CONDITIONS], per_run, 2) is None
