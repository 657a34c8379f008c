"""Which grasps each study row chose, and each angle's hold: benchmarks.study.grasp_choices."""

from __future__ import annotations

import pytest

from benchmarks.study.grasp_choices import angle_degrees, grasp_choices, grasp_choices_markdown


def _run(bins: list[int], lifted: list[bool], held: list[float]) -> dict:
    return {"angle_bin": bins, "before": lifted, "after_expected": held}


def _results() -> dict:
    """Two rows on one object in one engine: self-trained picks 5 degrees, which drops half its pushes;
    learned picks 85 degrees, which holds; both face the same four test episodes per seed."""
    return {
        "backends": ["pybullet"],
        "objects": ["bottle"],
        "conditions": {
            "self-trained": {"bottle": {"pybullet": {"runs": {
                "0": _run([0, 0, 0, 8], [True] * 4, [0.5, 0.5, 0.5, 1.0]),
                "1": _run([0, 0, 0, 0], [True, True, True, False], [0.5, 0.5, 0.5, 0.0]),
            }}}},
            "learned": {"bottle": {"pybullet": {"runs": {
                "0": _run([8, 8, 8, 8], [True] * 4, [1.0, 1.0, 1.0, 1.0]),
                "1": _run([8, 8, 12, 8], [True] * 4, [1.0, 1.0, 1.0, 1.0]),
            }}}},
            "random": {"bottle": {}},  # a row with no run in this engine is left out
        },
    }


def test_angle_degrees_are_the_bins_centres():
    assert [angle_degrees(b) for b in (0, 8, 17)] == [5, 85, 175]


def test_each_rows_angle_shares_and_each_angles_hold_pooled_over_rows():
    entry = grasp_choices(_results())["pybullet"]["bottle"]
    assert set(entry["rows"]) == {"self-trained", "learned"}
    assert entry["rows"]["self-trained"]["episodes"] == 8
    assert entry["rows"]["self-trained"]["angles"] == {5: 7 / 8, 85: 1 / 8}
    assert list(entry["rows"]["learned"]["angles"]) == [85, 125]  # by falling share
    assert entry["rows"]["learned"]["angles"][85] == pytest.approx(7 / 8)
    five, eighty_five = entry["by_angle"][5], entry["by_angle"][85]
    assert (five["episodes"], five["lifted"]) == (7, 6)
    assert five["after_expected"] == pytest.approx(3.0 / 7)  # six lifted at 0.5, one grasp that did not lift
    assert (eighty_five["episodes"], eighty_five["lifted"]) == (8, 8)
    assert eighty_five["after_expected"] == pytest.approx(1.0)
    assert list(entry["by_angle"]) == [5, 85, 125]


def test_the_section_lists_the_rows_angles_and_the_often_chosen_angles_holds():
    lines = grasp_choices_markdown(grasp_choices(_results()), {"self-trained": "self-trained (no adversary)"})
    text = "\n".join(lines)
    assert "## Which grasps each row chose" in text
    assert "| self-trained (no adversary) | 5° 88%, 85° 12% |" in text
    assert "| learned | 85° 88%, 125° 12% |" in text
    # No angle was chosen 10 times in this small table.
    assert "- bottle: no angle chosen often enough" in text


def test_a_run_summarised_without_angles_adds_nothing():
    results = _results()
    for run in results["conditions"]["learned"]["bottle"]["pybullet"]["runs"].values():
        del run["angle_bin"]
    entry = grasp_choices(results)["pybullet"]["bottle"]
    assert set(entry["rows"]) == {"self-trained"}
    assert sum(a["episodes"] for a in entry["by_angle"].values()) == 8
