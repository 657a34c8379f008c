"""results.json and results.md from hand-made episode records, written and read back as episodes.jsonl."""

from __future__ import annotations

import json

import pytest
from statsmodels.stats.proportion import proportion_confint

from backends.protocol.pushes import DIRECTION_NAMES
from benchmarks.plumbing.records import EpisodeLog, read_episodes
from benchmarks.plumbing.stats import mean_interval, mean_rate, min_discordant_to_reject
from benchmarks.protocol_suite.recording import outcome_markdown
from benchmarks.protocol_suite.report import MIN_PAIRED_CANDIDATES, build_results, push_label, results_markdown

ENGINES = ("mujoco", "pybullet")
RUN = {"suite": "protocol", "backends": list(ENGINES), "robot": "baxter", "seed": 0, "preset": "smoke",
       "settings": {"mujoco": {}, "pybullet": {}}, "versions": {"hagbench": "0"}}


def episode(backend: str, candidate: int, reason: str = "", obj: str = "stick", not_held: dict | None = None) -> dict:
    """One line of episodes.jsonl: a grasp that lifted (reason "") or failed, and its pushes.

    not_held maps a direction to the reason its push was not held; the other pushes held.
    """
    lifted = not reason
    not_held = not_held or {}
    pushes = {d: {"held": d not in not_held, "reason": not_held.get(d, ""), "force_n": 0.5 if d == "down" else 3.0}
              for d in DIRECTION_NAMES} if lifted else {}
    return {"backend": backend, "robot": "baxter", "object": obj, "candidate": candidate,
            "grasp": {"x": 0.01 * candidate, "y": 0.0, "theta": 1.0, "z": 0.0225}, "angle_bin": candidate % 18,
            "finger_on_object": reason == "finger_landed", "lifted": lifted, "reason": reason,
            "pushes": pushes, "sim_steps": 0 if reason == "worker_died" else 4000, "wall_s": 0.1}


def results_of(tmp_path, records: list[dict], objects: tuple[str, ...] = ("stick",)) -> tuple[dict, str]:
    with EpisodeLog(tmp_path) as log:
        for record in records:
            log.append(record)
    candidates = max(r["candidate"] for r in records) + 1
    results = build_results({**RUN, "objects": list(objects), "candidates": candidates}, read_episodes(tmp_path))
    results = json.loads(json.dumps(results))  # as results.json holds it
    return results, results_markdown(results)


def both(candidate: int, mujoco_reason: str, pybullet_reason: str, obj: str = "stick") -> list[dict]:
    return [episode("mujoco", candidate, mujoco_reason, obj), episode("pybullet", candidate, pybullet_reason, obj)]


def row(markdown: str, start: str) -> str:
    (line,) = [line for line in markdown.splitlines() if line.startswith(start)]
    return line


def test_every_push_column_shows_its_rate_interval_and_n(tmp_path):
    # The round nut's case: 2 lifts of 6, held in every direction.
    records = [r for c in range(6) for r in both(c, "" if c < 2 else "not_lifted", "" if c < 2 else "not_lifted",
                                                   obj="round-nut")]
    results, markdown = results_of(tmp_path, records, objects=("round-nut",))
    lo, hi = proportion_confint(2, 2, alpha=0.05, method="wilson")
    cell = f"1.00 [{lo:.2f}, {hi:.2f}] (n=2)"
    assert cell == "1.00 [0.34, 1.00] (n=2)"
    assert row(markdown, "| round-nut | mujoco | 1.00") == "| round-nut | mujoco | " + " | ".join([cell] * 7) + " |"
    held = results["objects"]["round-nut"]["mujoco"]["held_after_push"]
    assert all(held[d] == {"rate": 1.0, "ci95": [lo, hi], "n": 2} for d in DIRECTION_NAMES)


def test_a_push_column_with_no_lifts_says_n_is_0(tmp_path):
    results, markdown = results_of(tmp_path, [r for c in range(2) for r in both(c, "finger_landed", "not_lifted")])
    assert row(markdown, "| stick | mujoco | - (n=0)") == "| stick | mujoco | " + " | ".join(["- (n=0)"] * 7) + " |"


def test_robust_is_held_in_all_six_pushes_and_says_so(tmp_path):
    records = [episode("mujoco", 0), episode("mujoco", 1, not_held={"up": "not_lifted"}),
               episode("pybullet", 0), episode("pybullet", 1)]
    results, markdown = results_of(tmp_path, records)
    summary = results["objects"]["stick"]["mujoco"]
    assert summary["robust"]["rate"] == 0.5 and summary["robust"]["n"] == 2
    assert summary["held_after_push"]["up"]["rate"] == 0.5 and summary["held_after_push"]["left"]["rate"] == 1.0
    assert "**Robust**: the share of the lifted grasps still held after every one of the six pushes." in markdown


def test_failures_are_counted_by_reason_for_each_object_and_engine(tmp_path):
    mujoco = ["finger_landed", "finger_landed", "not_lifted", "out_of_workspace", "sim_unstable", "worker_died", ""]
    records = [episode("mujoco", c, reason) for c, reason in enumerate(mujoco)]
    records[-1]["pushes"]["left"].update(held=False, reason="not_lifted")
    records[-1]["pushes"]["up"].update(held=False, reason="sim_unstable")
    records += [episode("pybullet", c, "not_lifted") for c in range(len(mujoco))]
    results, markdown = results_of(tmp_path, records)
    summary = results["objects"]["stick"]["mujoco"]
    assert summary["failure_reasons"] == {"finger_landed": 2, "not_lifted": 1, "out_of_workspace": 1,
                                          "sim_unstable": 1, "worker_died": 1}
    assert summary["push_failure_reasons"] == {"not_lifted": 1, "sim_unstable": 1}
    assert results["objects"]["stick"]["pybullet"]["failure_reasons"] == {"not_lifted": 7}
    assert results["objects"]["stick"]["pybullet"]["push_failure_reasons"] == {}
    assert "| object | backend | failed grasps | finger_landed | not_lifted | out_of_workspace | sim_unstable | " \
           "worker_died |" in markdown
    assert "| stick | mujoco | 6 of 7 | 2 | 1 | 1 | 1 | 1 |" in markdown
    assert "| stick | pybullet | 7 of 7 | 0 | 7 | 0 | 0 | 0 |" in markdown
    assert "- `worker_died`: the worker process running the episode died on every attempt" in markdown
    assert "| object | backend | pushes not held | dropped | simulation unstable |" in markdown
    assert "| stick | mujoco | 2 of 6 | 1 | 1 |" in markdown
    assert "| stick | pybullet | 0 of 0 | 0 | 0 |" in markdown


def test_a_mean_has_a_t_interval_and_a_rate_has_it_clipped_to_zero_and_one():
    # 1, 2, 3: mean 2, sd 1, t(0.975, 2) = 4.3027 over sqrt(3).
    three = mean_interval([1.0, 2.0, 3.0])
    assert (three["mean"], three["n"]) == (2.0, 3)
    assert three["ci95"] == pytest.approx([2 - 2.4841, 2 + 2.4841], abs=1e-4)
    assert mean_interval([-0.5, -0.5]) == {"mean": -0.5, "ci95": [-0.5, -0.5], "n": 2}
    assert mean_interval([]) == {"mean": None, "ci95": [None, None], "n": 0}
    shares = mean_rate([0.0, 0.5, 1.0])
    assert shares["rate"] == 0.5 and shares["ci95"] == [0.0, 1.0] and shares["n"] == 3


def test_the_minimum_for_a_verdict_is_where_exact_mcnemar_can_first_reject():
    assert MIN_PAIRED_CANDIDATES == min_discordant_to_reject(0.05) == 6
    assert min_discordant_to_reject(0.01) == 8
    with pytest.raises(ValueError, match="alpha must be strictly between 0 and 1, got 0"):
        min_discordant_to_reject(0)


def test_four_episodes_are_too_few_to_tell(tmp_path):
    # The smoke run's stick: one discordant candidate in four, McNemar p = 1.
    records = [r for c, (a, b) in enumerate([("", ""), ("", "finger_landed"), ("finger_landed",) * 2, ("", "")])
               for r in both(c, a, b)]
    results, markdown = results_of(tmp_path, records)
    entry = results["agreement"]["stick"]
    assert entry["grasp"]["mcnemar_p"] == 1.0
    assert entry["verdict"]["verdict"] == "too_few_episodes"
    assert entry["verdict"]["reasons"] == ["4 paired candidates, fewer than the 6 a verdict needs"]
    assert ("- **stick**: the engines cannot be compared: too few episodes to tell (4 paired candidates, fewer "
            "than the 6 a verdict needs): same grasp outcome on 75% of 4 candidates") in markdown
    assert "disagree:" not in markdown and "| too few to tell |" in markdown
    assert results["agreement_rule"] == {
        "alpha": 0.05, "agreement_floor": 0.85, "min_paired_candidates": 6,
        "tests": "exact McNemar (rates), exact one-sided binomial against the floor (agreement)"}
    assert "below 6 paired candidates: 6 is the fewest discordant pairs" in markdown


def test_one_discordant_candidate_is_not_a_disagreement(tmp_path):
    # 5 of 6 agree (0.83, under the 0.85 floor): the old rule called this a disagreement at p = 1. The one
    # failed grasp is one grasp disagreement; counted again as six discordant (candidate, push) pairs, as the
    # push agreement once did, it would give a push McNemar p of 0.031. The pushes are over the five lifted in both.
    records = [r for c in range(6) for r in both(c, "" if c else "finger_landed", "")]
    results, markdown = results_of(tmp_path, records)
    entry = results["agreement"]["stick"]
    assert entry["grasp"]["mcnemar_p"] == entry["robust"]["mcnemar_p"] == 1.0
    assert (entry["push"]["n"], entry["push"]["mcnemar_p"], entry["push"]["agreement"]) == (30, 1.0, 1.0)
    assert entry["mechanisms"]["finger_landing"] == 1 and sum(entry["mechanisms"].values()) == 1
    assert entry["verdict"]["verdict"] == "too_few_episodes"
    assert entry["verdict"]["grasp_below_floor_p"] == pytest.approx(1 - 0.85**6)
    assert entry["verdict"]["reasons"] == [
        "grasp agreement 0.83 is below 0.85, but not significantly (binomial p = 0.623)",
        "all-six-pushes agreement 0.83 is below 0.85, but not significantly (binomial p = 0.623)"]
    assert "- **stick**: the engines cannot be compared: too few episodes to tell (grasp agreement 0.83" in markdown


def test_a_clear_disagreement_is_called_one(tmp_path):
    records = [r for c in range(12) for r in both(c, "", "not_lifted")]
    results, markdown = results_of(tmp_path, records)
    verdict = results["agreement"]["stick"]["verdict"]
    assert verdict["verdict"] == "disagree"
    assert verdict["reasons"][:2] == ["grasp success rates differ (McNemar p = 0.000488)",
                                      "grasp agreement 0.00 is below 0.85 (binomial p = 1.3e-10)"]
    assert "- **stick**: the engines disagree (grasp success rates differ (McNemar p = 0.000488); " in markdown
    assert "| disagree |" in markdown


def test_engines_that_lift_alike_but_hold_differently_disagree(tmp_path):
    records = [r for c in range(12)
               for r in (episode("mujoco", c), episode("pybullet", c, not_held={"left": "not_lifted"}))]
    results, _ = results_of(tmp_path, records)
    entry = results["agreement"]["stick"]
    assert entry["grasp"]["agreement"] == 1.0 and entry["robust"]["agreement"] == 0.0
    assert entry["verdict"]["verdict"] == "disagree"
    assert entry["verdict"]["reasons"][0] == "rates of holding through all six pushes differ (McNemar p = 0.000488)"


def test_engines_that_match_agree(tmp_path):
    records = [r for c in range(8) for r in both(c, "" if c % 2 else "finger_landed", "" if c % 2 else "finger_landed")]
    results, markdown = results_of(tmp_path, records)
    assert results["agreement"]["stick"]["verdict"]["verdict"] == "agree"
    assert "- **stick**: the engines agree (no test rejects at alpha 0.05; the same outcome on at least 85% of " \
           "candidates for grasps and for all six pushes): same grasp outcome on 100% of 8 candidates" in markdown


def test_a_dropped_push_reads_dropped_while_the_record_keeps_its_reason(tmp_path):
    record = episode("mujoco", 0, not_held={"left": "not_lifted", "up": "one_finger", "down": "sim_unstable"})
    assert [push_label(record["pushes"][d]) for d in ("left", "up", "down", "right")] == [
        "dropped", "dropped (left on one finger)", "simulation unstable", "held"]
    assert push_label({"held": False, "reason": "something_new"}) == "dropped (something_new)"
    text = outcome_markdown(record, 0)
    assert "| left | 3.0 N | dropped |" in text and "| down | 0.5 N | simulation unstable |" in text
    assert "not_lifted" not in text
    with EpisodeLog(tmp_path) as log:
        log.append(record)
    assert read_episodes(tmp_path)[0]["pushes"]["left"] == {"held": False, "reason": "not_lifted", "force_n": 3.0}
