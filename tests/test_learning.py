"""The learning loop (Algorithm 1), its adversaries, and its CLI, in the real engines."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
import torch

from adversaries.base import PostLiftObservation
from adversaries.factory import AdversaryError, make_adversary
from adversaries.learned import AdversarySchedule, LearnedAdversary
from adversaries.replay import HumanModelAdversary, ReplayAdversary
from adversaries.simple import NoAdversary, RandomAdversary
from backends import BACKEND_NAMES, make_backend
from backends.planning.planner import Grasp
from backends.protocol.grasp_and_push import Protocol
from backends.protocol.pushes import DIRECTION_BY_NAME, DIRECTION_NAMES, PUSH_DIRECTIONS
from backends.world.camera import TopDownCamera
from backends.world.scene import make_scene
from benchmarks.learning.cli import main as train_main
from benchmarks.learning.pretrain import ensure_pretrained
from benchmarks.learning.train_suite import SELECTION_CRITERION, TrainRequest, run_train_suite
from benchmarks.plumbing.outcome_store import OUTCOMES_FOLDER, OutcomeStore, StoredOutcome
from benchmarks.plumbing.presets import TRAIN_PRESETS
from benchmarks.plumbing.records import read_episodes
from grasp_net.checkpoint import load_checkpoint
from grasp_net.model import DECISION_BUDGET_MS, GRASP_CONFIG, decision_timing
from objects.catalog import PushMagnitudes
from objects.model import load_study_object
from tests.conftest import run_here, run_inline

SMOKE = TRAIN_PRESETS["smoke"]
TRAIN_PROG = "python -m benchmarks.train_cli"
UNKNOWN_ADVERSARY = (
    f"{TRAIN_PROG}: error: unknown adversary 'sneaky'; choose from none, random, learned, replay:<session> or "
    "human-model:<object>"
)


@pytest.fixture(autouse=True)
def one_thread():
    previous = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(previous)


@pytest.fixture(scope="module")
def pretrain_dir(tmp_path_factory) -> Path:
    """A pretrained-network cache of this module's own, so pretraining really runs here."""
    return tmp_path_factory.mktemp("pretrained")


@pytest.fixture(scope="module")
def mujoco_cli_run(tmp_path_factory, pretrain_dir) -> Path:
    out = tmp_path_factory.mktemp("train") / "mujoco"
    # One worker: the pretraining runs in the command's own process (the two-worker pretraining is
    # test_pretraining_gives_the_same_network_on_one_and_on_two_workers's).
    done = run_inline("benchmarks.train_cli", "--backend", "mujoco", "--object", "bottle", "--adversary", "learned",
                      "--preset", "smoke", "--out", str(out), "--pretrain-cache", str(pretrain_dir), "--workers", "1")
    assert done.returncode == 0, done.stderr
    return out


def _check_condition(out: Path, key: str, backend: str, condition: str) -> dict:
    """The shape every condition's outputs must have; returns its results entry."""
    entry = json.loads((out / "results.json").read_text())["conditions"][key]
    for test in (entry["test"], entry["final_test"]):
        for when in ("before", "after", "after_expected"):
            summary = test[when]
            assert set(summary) == {"rate", "ci95", "n"} and summary["n"] == SMOKE.test_episodes
            assert summary["ci95"][0] <= summary["rate"] <= summary["ci95"][1]
        assert test["after"]["rate"] <= test["before"]["rate"]
        assert test["after_expected"]["rate"] <= test["before"]["rate"]
    assert entry["final_batch"] == SMOKE.batches
    assert {"pushes", "snatches", "distinct_grasps"} <= set(entry["training"])
    assert 1 <= entry["training"]["distinct_grasps"] <= SMOKE.batches * SMOKE.episodes_per_batch
    assert [row["batch"] for row in entry["training_curve"]] == list(range(1, SMOKE.batches + 1))
    assert entry["validation"]["criterion"] == SELECTION_CRITERION
    assert 1 <= entry["chosen_batch"] <= SMOKE.batches
    run_dir = out / entry["run_dir"]
    for batch in range(SMOKE.batches + 1):
        loaded = load_checkpoint(run_dir / "checkpoints" / f"batch-{batch}.safetensors")
        assert loaded.info.engine == backend and loaded.info.condition == condition
        assert loaded.info.episodes_seen == batch * SMOKE.episodes_per_batch
    assert (out / entry["chosen_checkpoint"]).is_file()
    phases = [record["phase"] for record in read_episodes(run_dir)]
    assert phases.count("train") == SMOKE.batches * SMOKE.episodes_per_batch
    assert phases.count("validation") == SMOKE.batches * SMOKE.validation_episodes
    tested = 1 if entry["chosen_batch"] == entry["final_batch"] else 2
    assert phases.count("test") == tested * SMOKE.test_episodes
    # Every lifted validation and test grasp is pushed in all six directions; "held" is its random push's.
    for record in read_episodes(run_dir):
        if record["phase"] in ("validation", "test") and record["lifted"]:
            assert set(record["pushes"]) == set(DIRECTION_NAMES)
            assert record["held"] == record["pushes"][record["push"]]["held"]
            assert record["held_expected"] == pytest.approx(sum(p["held"] for p in record["pushes"].values()) / 6,
                                                            abs=1e-6)
    return entry


def test_a_smoke_loop_runs_end_to_end_in_mujoco_from_the_cli(mujoco_cli_run, pretrain_dir):
    entry = _check_condition(mujoco_cli_run, "mujoco/bottle/learned/seed0", "mujoco", "learned")
    assert entry["alpha"] == 0.2 and not entry["pretrained"]["from_cache"]
    assert len(entry["pretrained"]["objects"]) == 3
    run_dir = mujoco_cli_run / entry["run_dir"]
    adversary = load_checkpoint(run_dir / "checkpoints" / f"adversary-batch-{SMOKE.batches}.safetensors")
    assert adversary.config.n_outputs == len(PUSH_DIRECTIONS)
    summaries = list(pretrain_dir.glob("mujoco-baxter-*/pretrain.json"))
    assert len(summaries) == 1
    assert json.loads(summaries[0].read_text())["episodes"] == SMOKE.pretrain.episodes


def test_a_smoke_loop_runs_end_to_end_in_pybullet(tmp_path, pretrain_dir):
    entry = run_train_suite(TrainRequest("pybullet", "stick", "random", preset="smoke", out=tmp_path),
                            pretrain_dir=pretrain_dir)
    assert entry == _check_condition(tmp_path, "pybullet/stick/random/seed0", "pybullet", "random")
    train = [r for r in read_episodes(tmp_path / entry["run_dir"]) if r["phase"] == "train"]
    for record in train:
        # The random adversary pushes after every lift, and the target follows the outcome.
        assert (record["push"] is not None) == record["lifted"]
        expected = 0.0 if not record["lifted"] else (1.0 if record["held"] else 0.8)
        assert math.isclose(record["target"], expected)


def _episodes(out: Path, entry: dict) -> list[dict]:
    records = read_episodes(out / entry["run_dir"])
    return [{k: v for k, v in r.items() if k not in ("wall_s", "worker")} for r in records]


def test_seeds_repeat_and_differ(tmp_path, pretrain_dir, mujoco_cli_run):
    runs = {}
    for name, adversary, seed in (("a", "random", 0), ("b", "random", 0), ("c", "random", 1), ("d", "none", 0)):
        out = tmp_path / name
        entry = run_train_suite(TrainRequest("mujoco", "bottle", adversary, seed=seed, preset="smoke", out=out),
                                pretrain_dir=pretrain_dir)
        assert entry["pretrained"]["from_cache"], "every condition starts from the one cached pretraining"
        runs[name] = (_episodes(out, entry), entry)
    assert runs["a"][0] == runs["b"][0]
    assert runs["a"][1]["test"] == runs["b"][1]["test"]
    assert [r["world"] for r in runs["a"][0]] != [r["world"] for r in runs["c"][0]]
    # Conditions run with the same seed face the same world states and the same test episodes.
    # (Which checkpoints each tests may differ, so the episodes are matched by phase and number.)
    worlds = {name: {(r["phase"], r["episode"]): r["world"] for r in runs[name][0]} for name in ("a", "d")}
    shared = worlds["a"].keys() & worlds["d"].keys()
    assert {phase for phase, _ in shared} == {"train", "validation", "test"}
    assert all(worlds["a"][key] == worlds["d"][key] for key in shared)
    assert all(r["push"] is None for r in runs["d"][0] if r["phase"] == "train")


def _outcomes(records: list[dict]) -> list[dict]:
    return [{k: v for k, v in r.items() if k not in ("wall_s", "stored", "worker")} for r in records]


def test_stored_outcomes_give_the_episodes_a_fresh_simulation_gives(tmp_path, pretrain_dir, mujoco_cli_run):
    """The outcome store changes how often an episode is simulated, never what it gives."""

    def run(adversary: str, out: Path, store: bool = True) -> tuple[dict, list[dict]]:
        entry = run_train_suite(TrainRequest("mujoco", "stick", adversary, preset="smoke", out=out,
                                             store_outcomes=store), pretrain_dir=pretrain_dir)
        return entry, read_episodes(out / entry["run_dir"])

    fresh, fresh_records = run("random", tmp_path / "fresh", store=False)
    assert not (tmp_path / "fresh" / OUTCOMES_FOLDER).exists()
    shared = tmp_path / "shared"
    first, first_records = run("random", shared)
    again, again_records = run("random", shared)
    baseline = _outcomes(fresh_records)
    assert _outcomes(first_records) == baseline and _outcomes(again_records) == baseline
    assert (first["test"], again["test"]) == (fresh["test"], fresh["test"])
    assert first["weights_sha256"] == again["weights_sha256"] == fresh["weights_sha256"]
    assert all(r.get("stored") for r in again_records), "the rerun simulated nothing it had"
    assert not any(r.get("stored") for r in first_records if r["phase"] == "train")
    # A damaged entry is simulated again, gives the same outcome, and is written again.
    entries = sorted((shared / OUTCOMES_FOLDER).glob("*/*.json"))
    assert entries
    for entry in entries:
        entry.write_text("{")
    third, third_records = run("random", shared)
    assert _outcomes(third_records) == baseline
    assert not any(r.get("stored") for r in third_records if r["phase"] == "test" and r["checkpoint"] == 1)
    assert all(path.read_text() != "{" for path in entries), "every damaged entry met again is written again"
    # Another adversary of the same seed meets the same grasps and pushes some of them another way:
    # it takes the grasps from the store and simulates (the grasp again, then the push) the pushes
    # the store lacks. Neither changes a round.
    learned, learned_records = run("learned", shared)
    fresh_learned, fresh_learned_records = run("learned", tmp_path / "fresh", store=False)
    assert _outcomes(learned_records) == _outcomes(fresh_learned_records)
    assert learned["weights_sha256"] == fresh_learned["weights_sha256"]
    train = [r for r in learned_records if r["phase"] == "train"]
    assert any(r.get("stored") for r in train) and not all(r.get("stored") for r in train)
    kept = [StoredOutcome.from_json(json.loads(path.read_text())) for path in entries]
    assert any(1 < len(entry.pushes) < 6 for entry in kept), "a grasp's entry gained a second push direction"


def test_an_outcome_key_holds_every_input_exactly():
    protocol = Protocol(make_backend("mujoco", make_scene("gripper", load_study_object("stick"))))
    other_robot = Protocol(make_backend("mujoco", make_scene("baxter", load_study_object("stick"))))
    store = OutcomeStore(Path("unused"))
    position, quaternion = np.array([0.0, 0.0, 0.01]), np.array([1.0, 0.0, 0.0, 0.0])
    grasp, pushes = Grasp(0.0, 0.0, 1.5, 0.02), PushMagnitudes(2.0, 1.0, 0.5)
    key = store.key(protocol, position, quaternion, grasp, pushes)
    assert key == store.key(protocol, position.copy(), quaternion.copy(), Grasp(0.0, 0.0, 1.5, 0.02), pushes)
    assert key != store.key(protocol, position, quaternion, Grasp(0.0, 0.0, np.nextafter(1.5, 2.0), 0.02), pushes)
    assert key != store.key(protocol, position, quaternion, grasp, PushMagnitudes(2.0, 1.0, 0.6))
    assert key != store.key(protocol, position + [0.0, 1e-9, 0.0], quaternion, grasp, pushes)
    assert key != store.key(other_robot, position, quaternion, grasp, pushes)
    for engine_protocol in (protocol, other_robot):
        engine_protocol.backend.close()


def _observation(theta: float = 0.3, lift_index: int = 0) -> PostLiftObservation:
    image = np.full((224, 224, 3), 155, dtype=np.uint8)
    rows, cols = np.mgrid[:224, :224]
    image[(rows - 112) ** 2 + (cols - 112) ** 2 < 14**2] = (40, 90, 170)
    return PostLiftObservation(image, np.array([0.0, 0.0, 0.15]), np.array([1.0, 0.0, 0.0, 0.0]), (0.0, 0.0),
                               theta, lift_index)


def test_learned_adversary_estimate_rises_after_repeated_snatches():
    adversary = LearnedAdversary(TopDownCamera(), 0.02, seed=0)
    left = PUSH_DIRECTIONS.index(DIRECTION_BY_NAME["left"])
    right = PUSH_DIRECTIONS.index(DIRECTION_BY_NAME["right"])
    observation = _observation()
    before = adversary.snatch_probabilities(observation)
    for _ in range(6):
        adversary.learn(observation, DIRECTION_BY_NAME["left"], dropped=True)
        adversary.learn(observation, DIRECTION_BY_NAME["right"], dropped=False)
    after = adversary.snatch_probabilities(observation)
    assert 0.4 < before[left] < 0.6 and 0.4 < before[right] < 0.6
    assert after[left] > before[left] + 0.3
    assert after[right] < before[right] - 0.3
    # Once exploration has decayed it exploits what it learnt.
    greedy = LearnedAdversary(TopDownCamera(), 0.02, seed=0, schedule=AdversarySchedule(0.0, 0.0, 1))
    greedy.model.load_state_dict(adversary.model.state_dict())
    assert greedy.choose(observation, np.random.default_rng(0)) == DIRECTION_BY_NAME["left"]


def test_learned_adversary_sees_the_grasp_angle():
    adversary = LearnedAdversary(TopDownCamera(), 0.02, seed=0)
    across, along = adversary.observation_patch(_observation(0.0)), adversary.observation_patch(_observation(1.5))
    assert not torch.equal(across, along)
    assert float(across.min()) == 0.0, "the finger marks are black"


def test_simple_adversaries():
    rng = np.random.default_rng(0)
    assert NoAdversary().choose(_observation(), rng) is None
    pushes = [RandomAdversary().choose(_observation(), rng) for _ in range(600)]
    counts = [pushes.count(direction) for direction in PUSH_DIRECTIONS]
    assert min(counts) > 70, counts


def test_make_adversary_builds_each_kind_and_refuses_unknown_names(tmp_path):
    camera = TopDownCamera()
    assert isinstance(make_adversary("none", camera, 0.02, 0), NoAdversary)
    assert isinstance(make_adversary("random", camera, 0.02, 0), RandomAdversary)
    assert isinstance(make_adversary("learned", camera, 0.02, 0), LearnedAdversary)
    with pytest.raises(AdversaryError) as caught:
        make_adversary("sneaky", camera, 0.02, 0)
    assert f"{TRAIN_PROG}: error: {caught.value}" == UNKNOWN_ADVERSARY
    with pytest.raises(AdversaryError, match="the session must be a number"):  # before any logs are read
        make_adversary("replay:first", camera, 0.02, 0, logs_dir=tmp_path)


def test_make_adversary_reads_the_human_logs(human_logs_dir):
    camera = TopDownCamera()
    replay = make_adversary("replay:101", camera, 0.02, 0, logs_dir=human_logs_dir)
    assert isinstance(replay, ReplayAdversary) and replay.name == "replay:101"
    model = make_adversary("human-model:bottle", camera, 0.02, 0, logs_dir=human_logs_dir)
    assert isinstance(model, HumanModelAdversary) and model.name == "human-model:bottle"


def test_cli_refuses_an_unknown_adversary_in_one_line(tmp_path, capsys):
    code, stderr = run_here(capsys, "benchmarks.train_cli", "--backend", "mujoco", "--object", "bottle",
                            "--adversary", "sneaky", "--preset", "smoke", "--out", str(tmp_path / "out"))
    assert code == 2
    assert stderr.strip() == UNKNOWN_ADVERSARY
    assert not (tmp_path / "out" / "results.json").exists()


@pytest.mark.parametrize(
    ("option", "message"),
    [
        (["--alpha", "1.5"], "error: --alpha must lie in [0, 1], got 1.5"),
        (["--batches", "0"], "error: --batches must be between 1 and 500 (100 times the paper preset's 5), got 0"),
        (["--test-episodes", "1000000"], "error: --test-episodes must be between 1 and 5000 (100 times the paper "
                                         "preset's 50), got 1000000"),
        (["--preset", "huge"], "error: unknown preset 'huge'; choose from smoke, standard, paper"),
        (["--object", "teapot"], "error: unknown object 'teapot'; choose from bottle, t-shape, half-nut, round-nut, "
                                 "stick"),
        (["--backend", "bullet"], f"error: unknown backend 'bullet'; choose from {', '.join(BACKEND_NAMES)} or all"),
    ],
)
def test_cli_refuses_bad_options_with_exit_code_2(option, message, tmp_path, capsys):
    arguments = {"--backend": "mujoco", "--object": "bottle", "--adversary": "none", "--preset": "smoke"}
    arguments[option[0]] = option[1]
    argv = [item for pair in arguments.items() for item in pair] + ["--out", str(tmp_path)]
    assert train_main(argv) == 2
    assert capsys.readouterr().err.strip() == f"{TRAIN_PROG}: {message}"


def test_decision_timing_reports_the_budget():
    timing = decision_timing(repeats=3)
    assert timing["n_patches"] == 128 and timing["threads"] == 1 and timing["budget_ms"] == DECISION_BUDGET_MS
    assert 0.0 < timing["median_ms"] <= timing["max_ms"]
    assert timing["within_budget"] == (timing["median_ms"] <= timing["budget_ms"])


def test_pretraining_gives_the_same_network_on_one_and_on_two_workers(tmp_path, pretrain_dir, mujoco_cli_run):
    """Each pretraining episode draws from its own stream, so the workers only change the speed.

    The one-worker network is the command line's (mujoco_cli_run pretrained in its own process,
    --workers 1); the two-worker one is trained here. Both callers' torch runs two threads, as it
    does by default on a 2-core machine: the updates must not depend on that (they once did: on
    two threads torch sums in another order)."""
    torch.set_num_threads(2)  # the autouse fixture puts the caller's count back afterwards
    runs = {1: ensure_pretrained("mujoco", "baxter", SMOKE.pretrain, pretrain_dir),
            2: ensure_pretrained("mujoco", "baxter", SMOKE.pretrain, tmp_path, workers=2)}
    assert runs[1].from_cache and not runs[2].from_cache
    assert runs[1].summary["workers"] == 1
    one, two = (load_checkpoint(runs[n].path, GRASP_CONFIG).model.state_dict() for n in (1, 2))
    assert one.keys() == two.keys()
    assert all(torch.equal(one[name], two[name]) for name in one)
    episodes = {n: [(r["episode"], r["object"], r["grasp"], r["lifted"]) for r in read_episodes(runs[n].path.parent)]
                for n in (1, 2)}
    assert episodes[1] == episodes[2] and len(episodes[1]) == SMOKE.pretrain.episodes
    assert runs[1].summary["curve"] == runs[2].summary["curve"]
    assert runs[2].summary["workers"] == 2
