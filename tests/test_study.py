"""The study suite: its table's shape in both engines, resuming, and its statistics by hand."""

from __future__ import annotations

import json
import math
import shutil
import time
import warnings
from pathlib import Path

import numpy as np
import pytest
from scipy import stats

from benchmarks.plumbing.cli import long_run_warning
from benchmarks.plumbing.presets import study_preset
from benchmarks.study import cli as study_cli
from benchmarks.study.coverage import SimulatedDesign, coverage
from benchmarks.study.pilot import choose_design, pilot_figures
from benchmarks.study.reproduce import main as reproduce_main
from benchmarks.study.runner import CONDITIONS, HUMAN_DERIVED, StudyRequest, _run_seconds, run_study, study_tasks
from benchmarks.study.statistics import (
    analyse_counts,
    analyse_networks,
    analyse_study,
    detectable_difference,
    intraclass_correlation,
    statistics_markdown,
)

BACKENDS = ("mujoco", "pybullet")
# Two objects' rows, every condition: the table's shape and every code path of the study (each
# object's own alpha, sessions, calibration and human model). Every object runs in the protocol
# tests; the bottle's PyBullet rows alone cost more than these two objects in both engines.
OBJECTS = ("t-shape", "stick")


@pytest.fixture(scope="module")
def smoke_study(tmp_path_factory, human_logs_dir) -> tuple[Path, dict, float]:
    """One smoke study in both engines, two worker processes (the whole table of two objects, tiny counts)."""
    out = tmp_path_factory.mktemp("study")
    started = time.perf_counter()
    results = run_study(StudyRequest(BACKENDS, "smoke", out, seed=0, human_logs=human_logs_dir, progress=False,
                                     workers=2, objects=OBJECTS))
    return out, results, time.perf_counter() - started


def test_smoke_study_writes_the_full_table_in_both_engines(smoke_study):
    out, _, _ = smoke_study
    results = json.loads((out / "results.json").read_text())
    assert list(results["conditions"]) == list(CONDITIONS) and results["objects"] == list(OBJECTS)
    for condition in CONDITIONS:
        assert list(results["conditions"][condition]) == list(OBJECTS)
        for name in OBJECTS:
            for backend in BACKENDS:
                cell = results["conditions"][condition][name][backend]
                for figures in (cell, cell["final"]):
                    for phase in ("before", "after", "after_expected"):
                        assert set(figures[phase]) == {"rate", "ci95", "n"}
                        assert figures[phase]["n"] == 2
                        assert 0.0 <= figures[phase]["rate"] <= 1.0
                    assert figures["after"]["rate"] <= figures["before"]["rate"]
                    assert figures["after_expected"]["rate"] <= figures["before"]["rate"]
                training = cell["training"]
                assert {"pushes", "snatches", "snatch_rate", "distinct_grasps", "zero_snatch_seeds"} <= set(training)
                assert training["snatches"] <= training["pushes"]
                if condition == "pretrained":
                    assert training["pushes"] == 0 and training["distinct_grasps"] == {"0": 0}
                run = cell["runs"]["0"]
                if condition == "self-trained":
                    assert training["pushes"] == 0, "self-training never pushes"
                assert run["push_magnitudes"] == results["calibration"]["calibration"][name][backend]["magnitudes"]
    # The calibration of every object and engine is copied in, with the rule's fields.
    for name in OBJECTS:
        for backend in BACKENDS:
            entry = results["calibration"]["calibration"][name][backend]
            assert {"sideways_n", "vertical_n", "robust_fraction", "n_reference", "study_sideways_n",
                    "calibrated"} <= set(entry)
            assert entry["n_reference"] == 2
    assert results["push_magnitudes"] == "calibrated"
    # The human-derived rows' training snatch rates sit next to the public sessions'.
    rates = results["snatch_rates"]["t-shape"]
    assert rates["logs"]["pushes"] == 102 and rates["logs"]["snatches"] == 46
    assert set(rates["mujoco"]) == {"replay", "human-model"}
    assert set(rates["logs"]["by_direction"]) == {"left", "outward", "right", "inside", "up", "down"}
    # Power per object; per cell the networks, episodes per network, ICC and design effect; the
    # episode-level figures once beside them.
    power = results["statistics"]["per_backend"]["mujoco"]["power"]
    assert set(power["per_object"]) == set(OBJECTS) and power["power"] == 0.8
    cell = results["statistics"]["per_backend"]["mujoco"]["cells"]["stick"]["learned"]
    assert cell["networks"] == 1 and cell["episodes_per_network"] == 2
    assert set(results["statistics"]["episode_level"]["per_backend"]) == set(BACKENDS)
    # Every network's sha256, the pretrained ones per seed, and the numerical path with the CPU.
    for backend in BACKENDS:
        assert len(results["pretrained"][backend]["0"]["weights_sha256"]) == 64
        run = results["conditions"]["learned"]["stick"][backend]["runs"]["0"]
        assert len(run["weights_sha256"]["chosen"]) == len(run["weights_sha256"]["final"]) == 64
    assert results["numerics"]["pinned"] and results["numerics"]["cpu"]["flags"]
    assert results["numerics"]["versions"]["torch"].startswith("2.")
    # Which angles each row chose, and their holds, per engine and object.
    choices = results["grasp_choices"]
    assert set(choices) == set(BACKENDS) and set(choices["mujoco"]) == set(OBJECTS)
    chosen = choices["pybullet"]["stick"]
    assert sum(row["episodes"] for row in chosen["rows"].values()) == 2 * len(CONDITIONS)
    assert sum(a["episodes"] for a in chosen["by_angle"].values()) == 2 * len(CONDITIONS)
    # The human-derived rows against the simulated adversary, per engine.
    against = results["statistics"]["against_simulated"]
    assert set(against) == set(BACKENDS)
    assert set(against["mujoco"]["overall"]) == {"human-model", *(f"user-{k}" for k in range(1, 6))}
    # Each User row replays that object's k-th public session, and says so.
    assert results["conditions"]["user-1"]["t-shape"]["mujoco"]["session"] == 106
    assert results["conditions"]["user-5"]["t-shape"]["pybullet"]["session"] == 125
    assert results["conditions"]["user-1"]["stick"]["pybullet"]["session"] == 115
    markdown = (out / "results.md").read_text()
    assert "## mujoco" in markdown and "## pybullet" in markdown
    assert "## Difference, mujoco minus pybullet" in markdown
    assert "| User 1 (replay 106/115) |" in markdown
    for section in ("## Push calibration", "The final checkpoint", "## Snatch rates", "| pretrained |",
                    "Power: the smallest difference from self-trained",
                    "### mujoco: the human-derived adversaries against the simulated (learned) one",
                    "## Which grasps each row chose", "**A pipeline check, not a study:**",
                    "## Episode-level figures (the earlier analysis, for comparison)", "Clustering: per cell"):
        assert section in markdown
    for name in results["figures"].values():
        assert (out / name).stat().st_size > 10_000
        assert f"]({name})" in markdown


def test_a_rerun_is_compared_network_by_network_and_verdict_by_verdict(smoke_study, tmp_path, capsys):
    out, results, _ = smoke_study
    assert reproduce_main([str(out), str(out)]) == 0
    same = capsys.readouterr().out
    # Every pretrained network (one per engine and seed) and both checkpoints of every run.
    runs = sum(len(cell["runs"]) for objects in results["conditions"].values() for engines in objects.values()
               for cell in engines.values())
    assert f"networks: {runs * 2 + len(BACKENDS)} of {runs * 2 + len(BACKENDS)} the same" in same
    # Another machine's run with one network and one verdict different.
    other = json.loads((out / "results.json").read_text())
    run = other["conditions"]["learned"]["stick"]["mujoco"]["runs"]["0"]
    run["weights_sha256"]["final"] = "0" * 64
    pooled = other["statistics"]["per_backend"]["mujoco"]["overall"]
    condition = next(iter(pooled))
    pooled[condition]["conclusion"] = "a different verdict"
    (tmp_path / "results.json").write_text(json.dumps(other))
    assert reproduce_main([str(out), str(tmp_path), "--json", str(tmp_path / "same.json")]) == 1
    printed = capsys.readouterr().out
    assert "differs: learned/stick/mujoco/seed 0/final" in printed
    assert f"differs: per_backend/mujoco/{condition}: " in printed and "-> a different verdict" in printed
    report = json.loads((tmp_path / "same.json").read_text())
    assert report["networks"]["differ"] == ["learned/stick/mujoco/seed 0/final"]
    assert reproduce_main([str(tmp_path / "nothing-here"), str(out)]) == 2
    assert "is not a finished study run" in capsys.readouterr().err


def test_resume_skips_recorded_runs(smoke_study, human_logs_dir):
    out, first, _ = smoke_study
    logs = sorted((out / "conditions").glob("*/episodes.jsonl"))
    assert len(logs) == len(CONDITIONS) * len(OBJECTS) * len(BACKENDS)  # the pretrained rows too
    written = {path: path.stat().st_mtime_ns for path in logs}
    started = time.perf_counter()
    again = run_study(StudyRequest(BACKENDS, "smoke", out, seed=0, human_logs=human_logs_dir, resume=True,
                                   progress=False, objects=OBJECTS))
    assert {path: path.stat().st_mtime_ns for path in logs} == written, "a recorded run ran again"
    assert time.perf_counter() - started < 30  # no run repeated: 40 runs would take a minute
    assert again["conditions"]["learned"]["stick"]["pybullet"]["after"] == \
        first["conditions"]["learned"]["stick"]["pybullet"]["after"]


def test_folders_of_one_engine_each_merge_into_the_two_engine_report(smoke_study, tmp_path, human_logs_dir):
    """The smoke study's two engines, split into one folder each as if run apart, merge back into
    a folder whose report equals the two-engine run's, and running nothing."""
    out, first, _ = smoke_study
    entries = json.loads((out / "conditions" / "results.json").read_text())["conditions"]
    options = json.loads((out / "options.json").read_text()) if (out / "options.json").exists() else {
        "suite": "study", "preset": "smoke", "seed": 0, "push_magnitudes": "calibrated", "objects": list(OBJECTS)}
    parts = []
    for backend in BACKENDS:
        part = tmp_path / backend
        mine = {k: e for k, e in entries.items() if e["backend"] == backend}
        for entry in mine.values():
            shutil.copytree(out / "conditions" / entry["run_dir"], part / "conditions" / entry["run_dir"])
        (part / "conditions" / "results.json").write_text(json.dumps({"suite": "train", "conditions": mine}))
        pinned = json.loads((out / "pretrained.json").read_text())
        (part / "pretrained.json").write_text(json.dumps({backend: pinned[backend]}))
        (part / "options.json").write_text(json.dumps({**options, "backends": [backend]}))
        parts.append(part)
    merged = tmp_path / "both"
    code = study_cli.main(["--suite", "study", "--merge", *map(str, reversed(parts)), "--out", str(merged),
                           "--human-logs", str(human_logs_dir), "--workers", "1"])
    assert code == 0
    logs = sorted((merged / "conditions").glob("*/episodes.jsonl"))
    assert len(logs) == len(CONDITIONS) * len(OBJECTS) * len(BACKENDS)
    again = json.loads((merged / "results.json").read_text())
    assert again["backends"] == list(BACKENDS) and again["complete"]
    assert again["wall_s"]["report_only"] is True
    for condition in CONDITIONS:
        for backend in BACKENDS:
            assert again["conditions"][condition]["stick"][backend]["after"] == \
                json.loads(json.dumps(first["conditions"][condition]["stick"][backend]["after"]))
    assert "## Difference, mujoco minus pybullet" in (merged / "results.md").read_text()
    assert json.loads((merged / "options.json").read_text())["backends"] == list(BACKENDS)


def test_statistics_match_a_hand_computed_table():
    # Two objects, three conditions; "adv" has odds ratio 4 against "self" on both objects and
    # "adv2" equals "self", so the additive logistic model fits exactly and every likelihood
    # below has a closed form.
    counts = {("A", "self"): (5, 10), ("A", "adv"): (8, 10), ("A", "adv2"): (5, 10),
              ("B", "self"): (2, 10), ("B", "adv"): (5, 10), ("B", "adv2"): (2, 10)}
    analysis = analyse_counts(counts, reference="self")

    def loglik(groups: dict[tuple[str, str], float]) -> float:
        return sum(stats.binom.logpmf(k, n, groups[key]) for key, (k, n) in counts.items())

    saturated = loglik({key: k / n for key, (k, n) in counts.items()})
    by_object = {"A": 18 / 30, "B": 9 / 30}
    by_condition = {"self": 7 / 20, "adv": 13 / 20, "adv2": 7 / 20}
    object_only = loglik({key: by_object[key[0]] for key in counts})
    condition_only = loglik({key: by_condition[key[1]] for key in counts})
    anova = analysis["anova"]
    assert anova["condition"]["chi2"] == pytest.approx(2 * (saturated - object_only), rel=1e-6)
    assert anova["condition"]["df"] == 2
    assert anova["condition"]["p"] == pytest.approx(stats.chi2.sf(2 * (saturated - object_only), 2), rel=1e-5)
    assert anova["object"]["chi2"] == pytest.approx(2 * (saturated - condition_only), rel=1e-6)
    assert anova["condition:object"]["chi2"] == pytest.approx(0.0, abs=1e-6)
    assert analysis["overall"]["adv"]["odds_ratio"] == pytest.approx(4.0, rel=1e-5)
    assert analysis["overall"]["adv2"]["odds_ratio"] == pytest.approx(1.0, rel=1e-5)
    assert analysis["overall"]["adv"]["diff"] == pytest.approx(0.3)

    # Per object: Fisher's exact test, then Holm over the four object-condition pairs by hand.
    raw = {(o, c): stats.fisher_exact([[counts[(o, c)][0], 10 - counts[(o, c)][0]],
                                       [counts[(o, "self")][0], 10 - counts[(o, "self")][0]]])[1]
           for o in ("A", "B") for c in ("adv", "adv2")}
    ordered = sorted(raw, key=raw.get)
    holm, running = {}, 0.0
    for rank, key in enumerate(ordered):
        running = max(running, min(1.0, (len(ordered) - rank) * raw[key]))
        holm[key] = running
    for (name, condition), p in raw.items():
        entry = analysis["per_object"][name][condition]
        assert entry["p"] == pytest.approx(p)
        assert entry["p_holm"] == pytest.approx(holm[(name, condition)])
    assert analysis["per_object"]["A"]["adv"]["diff"] == pytest.approx(0.3)
    assert analysis["per_object"]["B"]["adv"]["odds_ratio"] == pytest.approx((5 * 8) / (5 * 2))
    assert not math.isnan(analysis["overall"]["adv"]["p"])


def test_the_statistics_find_a_known_effect_and_none_in_a_null_table():
    objects = ("A", "B", "C")
    # "adv" holds 80% against self-training's 40% on every object, 100 episodes a cell; "null" the same 40%.
    counts = {(o, c): (k, 100) for o in objects for c, k in (("self", 40), ("adv", 80), ("null", 40))}
    analysis = analyse_counts(counts, reference="self")
    assert analysis["overall"]["adv"]["conclusion"] == "better"
    assert analysis["overall"]["null"]["conclusion"] == "no difference detected"
    for name in objects:
        assert analysis["per_object"][name]["adv"]["p_holm"] < 0.05
        assert analysis["per_object"][name]["null"]["p_holm"] == 1.0
    assert analysis["anova"]["condition"]["p"] < 1e-6


def test_the_episode_level_tables_of_a_study_whose_every_cell_was_left_out_are_empty():
    # A one-object smoke study whose reference cell had no training signal leaves no cell to count:
    # its episode-level tables are empty, not a KeyError (as in `--objects bottle --preset smoke`).
    analysis = analyse_counts({}, reference="self")
    assert analysis["overall"] == {} and analysis["per_object"] == {} and analysis["anova"] is None


def _networks_study(rates: dict[str, dict[str, float]], seeds: int = 6, episodes: int = 20,
                    jitter: tuple[float, ...] = (-0.05, 0.0, 0.05)) -> dict:
    """results.json's shape for given per-engine, per-condition rates: every object and seed gets a
    network holding that rate, the self-trained one shifted by a per-seed jitter (so the paired
    differences have a spread); each network lifted and (but self-training) snatched in training."""
    conditions: dict = {}
    for backend, by_condition in rates.items():
        for condition, rate in by_condition.items():
            for name in ("A", "B"):
                runs = {}
                for seed in range(seeds):
                    shifted = rate + (jitter[seed % len(jitter)] if condition == "self-trained" else 0.0)
                    held = round(shifted * episodes)
                    runs[str(seed)] = {"after": [True] * held + [False] * (episodes - held),
                                       "training": {"snatches": 0 if condition == "self-trained" else 1},
                                       "training_curve": [{"grasp_success": 0.5}]}
                pooled = [o for run in runs.values() for o in run["after"]]
                conditions.setdefault(condition, {}).setdefault(name, {})[backend] = {
                    "runs": runs, "after": {"rate": sum(pooled) / len(pooled), "n": len(pooled)}}
    return {"backends": list(rates), "conditions": conditions}


def test_the_human_derived_rows_are_compared_with_the_learned_adversary_directly():
    # human-model holds 85% and user-1 50% on every object and seed, the learned adversary 50%,
    # self-training about 20%: against self-training all three are better; against the learned
    # adversary only human-model. In pybullet human-model equals learned, so the engines disagree.
    rates = {"self-trained": 0.2, "learned": 0.5, "human-model": 0.85, "user-1": 0.5}
    results = _networks_study({"mujoco": rates, "pybullet": {**rates, "human-model": 0.5}})
    analysis = analyse_study(results, HUMAN_DERIVED)
    assert {"object": "all", "condition": "human-model", "reference": "learned", "mujoco": "better",
            "pybullet": "no difference detected"} in analysis["disagreements"]
    against = analysis["against_simulated"]["mujoco"]
    assert set(against["overall"]) == {"human-model", "user-1"}
    assert against["overall"]["human-model"]["conclusion"] == "better"
    assert against["overall"]["user-1"]["conclusion"] == "no difference detected"
    assert against["per_object"]["A"]["human-model"]["reference_rate"] == pytest.approx(0.5)
    assert analysis["per_backend"]["mujoco"]["overall"]["user-1"]["conclusion"] == "better"
    text = "\n".join(statistics_markdown(analysis))
    assert "| condition vs learned | seeds |" in text
    assert "In mujoco, human-model beat the learned adversary" in text
    assert "- human-model against learned on all: mujoco: better; pybullet: no difference detected" in text
    assert "against_simulated" not in analyse_study(results)  # no human-derived rows named: no such family


def test_the_detectable_difference_is_the_one_with_80_percent_power():
    # At the solved effect, a two-sided z-test of two proportions at alpha 0.05 has power 0.8:
    # checked by simulating the test at that difference.
    d = detectable_difference(0.4, 250, 250)
    assert 0.10 < d["up"] < 0.14 and 0.10 < d["down"] < 0.14
    rng = np.random.default_rng(0)
    p0, p1, n = 0.4, 0.4 + d["up"], 250
    a, b = rng.binomial(n, p0, 20_000), rng.binomial(n, p1, 20_000)
    h = 2 * np.arcsin(np.sqrt(b / n)) - 2 * np.arcsin(np.sqrt(a / n))
    power = np.mean(np.abs(h) / np.sqrt(2 / n) > stats.norm.ppf(0.975))
    assert power == pytest.approx(0.8, abs=0.02)
    # More episodes detect smaller differences; a rate near 1 cannot rise by much.
    assert detectable_difference(0.4, 1000, 1000)["up"] < d["up"]
    assert detectable_difference(0.97, 50, 50)["up"] is None


@pytest.mark.parametrize(("argv", "line"), [
    (["--suite", "study", "--objects", "duck"], "unknown object 'duck'"),
    (["--suite", "study", "--objects", ","], "--objects names no object"),
    (["--suite", "multi-object", "--objects", "stick"], "--objects applies to --suite study only"),
])
def test_a_bad_objects_option_is_refused_in_one_line_before_anything_is_written(argv, line, tmp_path, capsys,
                                                                                 human_logs_dir):
    out = tmp_path / "study"
    code = study_cli.main([*argv, "--backend", "mujoco", "--preset", "smoke", "--out", str(out),
                           "--human-logs", str(human_logs_dir)])
    err = capsys.readouterr().err
    assert code == 2 and line in err and len(err.strip().splitlines()) == 1, err
    assert not out.exists()


def test_a_study_estimated_past_an_hour_says_how_long_before_its_runs():
    # 150 paper runs in each of the three engines on two workers: over three hours of runs.
    work = sum(_run_seconds("paper", backend) * 150 for backend in ("mujoco", "pybullet", "physx"))
    hours = work / 2 / 3600
    assert long_run_warning(work, 2, "450 runs", "run").startswith(
        f"hagbench: a long run: about {hours:.1f} hours for 450 runs on 2 workers")
    # 60 of MuJoCo's (the pilot: 20 minutes of runs on two workers): no line.
    assert long_run_warning(_run_seconds("paper", "mujoco") * 60, 2, "60 runs", "run") is None
    assert _run_seconds("smoke", "mujoco") == 1.0


def test_the_paired_analysis_is_a_t_test_over_the_seeds_differences():
    # One object, three seeds; per seed the adversary's network holds 0.6, 0.7, 0.9 against
    # self-training's 0.5, 0.5, 0.6: differences 0.1, 0.2, 0.3.
    rates = {("A", "self", "0"): 0.5, ("A", "self", "1"): 0.5, ("A", "self", "2"): 0.6,
             ("A", "adv", "0"): 0.6, ("A", "adv", "1"): 0.7, ("A", "adv", "2"): 0.9}
    networks = {key: [True] * round(r * 10) + [False] * (10 - round(r * 10)) for key, r in rates.items()}
    analysis = analyse_networks(networks, reference="self")
    entry = analysis["per_object"]["A"]["adv"]
    differences = [0.1, 0.2, 0.3]
    half = stats.t.ppf(0.975, 2) * stats.tstd(differences) / math.sqrt(3)
    assert entry["networks"] == 3 and entry["diff"] == pytest.approx(0.2)
    assert entry["ci95"] == pytest.approx([0.2 - half, 0.2 + half])
    assert entry["p"] == pytest.approx(stats.ttest_1samp(differences, 0.0).pvalue)
    assert analysis["overall"]["adv"]["diff"] == pytest.approx(0.2)
    # The cell's ICC is the one-way ANOVA estimator over its three networks of 10 episodes.
    groups = [networks[("A", "adv", s)] for s in "012"]
    f = stats.f_oneway(*[np.asarray(g, dtype=float) for g in groups]).statistic
    cell = analysis["cells"]["A"]["adv"]
    assert cell["icc"] == pytest.approx((f - 1) / (f + 9)) and cell["design_effect"] == pytest.approx(
        1 + 9 * max(cell["icc"], 0.0))
    # A network that always holds beside one that never does: all the variance is between networks.
    assert intraclass_correlation([[True] * 5, [False] * 5])["icc"] == 1.0
    # One seed only: nothing to test.
    single = analyse_networks({k: v for k, v in networks.items() if k[2] == "0"}, reference="self")
    assert single["overall"]["adv"]["conclusion"] == "not testable"


def test_an_object_no_network_lifts_is_analysed_without_warnings():
    # Every network of object B never holds: its seeds' variance share is undefined (None), and
    # statsmodels' warnings about the undefined F tests do not reach the user's terminal.
    networks = {(obj, condition, seed): ([True, False, True] if obj == "A" and seed != "1" else [False] * 3)
                for obj in "AB" for condition in ("self", "adv") for seed in "012"}
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        analysis = analyse_networks(networks, reference="self")
    assert analysis["seed_variance"]["B"]["share_between_seeds"] is None
    assert analysis["seed_variance"]["A"]["share_between_seeds"] == pytest.approx(1.0)


def test_a_cell_without_training_signal_is_shown_so_and_left_out_of_the_tests():
    rates = {"self-trained": 0.2, "learned": 0.5, "random": 0.5}
    results = _networks_study({"mujoco": rates})
    for run in results["conditions"]["random"]["A"]["mujoco"]["runs"].values():
        run["training"]["snatches"] = 0
    analysis = analyse_study(results)["per_backend"]["mujoco"]
    assert analysis["per_object"]["A"]["random"]["conclusion"] == "no training signal"
    assert analysis["overall"]["random"]["objects"] == ["B"]
    assert analysis["overall"]["learned"]["objects"] == ["A", "B"]
    assert analysis["excluded"] == {"A/random": "its adversary never snatched in training"}


def test_the_paired_intervals_cover_the_truth_and_the_episode_level_ones_do_not():
    # Simulated studies with a known clustered effect and a known null (benchmarks.study.coverage).
    figures = coverage(SimulatedDesign(), studies=300, seed=0)
    assert 0.92 <= figures["effect"]["paired"]["coverage"] <= 0.98
    assert 0.92 <= figures["null"]["paired"]["coverage"] <= 0.98
    assert figures["null"]["paired"]["called_different"] <= 0.08
    assert figures["effect"]["episode_level"]["coverage"] < 0.85
    assert figures["null"]["episode_level"]["called_different"] > 0.15


def test_every_row_runs_on_every_seed_each_from_its_own_pretrained_network():
    preset = study_preset("paper")
    sessions = {"t-shape": [106, 107, 108, 109, 110]}
    tasks = study_tasks(("mujoco",), preset, 3, sessions)
    seeds = {c: sorted(t.seed for t in tasks if t.condition == c) for c in CONDITIONS}
    assert all(found == list(range(3, 3 + preset.seeds)) for found in seeds.values())
    assert {t.start for t in tasks} == {("mujoco", s) for s in range(3, 3 + preset.seeds)}


def test_the_pilot_measures_the_a_a_spread_and_the_rule_picks_the_cheapest_powered_design():
    # Two objects, four seeds, 10 paired test episodes; replicate 1 holds one episode more than
    # replicate 0 on seeds 0 and 2 and one fewer on seeds 1 and 3, on object A only.
    outcomes = {}
    for seed in range(4):
        for name in ("A", "B"):
            base = [True] * 5 + [False] * 5
            outcomes[(name, seed, 0)] = base
            shift = (1 if seed % 2 == 0 else -1) if name == "A" else 0
            outcomes[(name, seed, 1)] = [True] * (5 + shift) + [False] * (5 - shift)
    figures = pilot_figures(outcomes, ("A", "B"))
    assert figures["seeds"] == 4 and figures["test_episodes"] == 10
    assert figures["aa_pooled_differences"] == pytest.approx([0.05, -0.05, 0.05, -0.05])
    assert figures["aa_sd"] == pytest.approx(stats.tstd([0.05, -0.05, 0.05, -0.05]))
    # v: the paired episodes differ in one of ten on A (variance 0.1 with ddof 1), never on B.
    assert figures["v_per_object"] == pytest.approx({"A": 0.1, "B": 0.0})
    assert figures["v_per_episode"] == pytest.approx(0.1 / 4)
    assert figures["tau2"] == pytest.approx(max(0.0, figures["aa_sd"] ** 2 - 0.1 / 4 / 10))
    design = choose_design(figures, study_preset("paper"), pretrain_episodes=2000)
    chosen = design["chosen"]
    assert chosen["power"] >= 0.8 and design["alpha"] == pytest.approx(0.05 / 9)
    feasible = [c for c in design["cheapest_per_m"].values() if c is not None]
    assert chosen["episodes"] == min(c["episodes"] for c in feasible)
