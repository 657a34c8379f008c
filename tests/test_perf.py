"""benchmarks.perf.engines writes the figures it promises (small settings; the real run is a benchmark)."""

from __future__ import annotations

import json

from tests.conftest import run_here, run_inline


def test_perf_writes_every_figure(tmp_path):
    out = tmp_path / "perf.json"
    done = run_inline("benchmarks.perf", "--backend", "mujoco", "--json", str(out), "--episodes", "1",
                      "--workers", "2", "--scaling-candidates", "2", "--scaling-repeats", "1")
    assert done.returncode == 0, done.stderr
    figures = json.loads(out.read_text())
    for robot in ("baxter", "gripper"):
        entry = figures["mujoco"][robot]
        for key in ("episodes_per_s", "steps_per_s", "raw_steps_per_s", "protocol_to_raw_ratio", "render_ms"):
            assert entry[key] > 0, (robot, key)
        # The protocol's wall time includes the engine's stepping, so it is never below it.
        assert entry["protocol_to_stepping_ratio"] >= 1.0
        assert entry["steps"] > 0 and entry["episodes_lifted"] == entry["episodes"]
        assert entry["protocol_and_diagnostics_to_stepping_ratio"] > entry["protocol_to_stepping_ratio"]
        assert set(entry["episode_ms"]) == {"stepping", "protocol", "diagnostics", "planning", "rendering"}
        assert all(v > 0 for v in entry["episode_ms"].values()), entry["episode_ms"]
        # A plan the cache serves costs far less than one computed; a stored episode far less than a run one.
        assert entry["planning_cached_ms"] < entry["planning_ms"] / 10
        assert 0 < entry["store_hit_ms"] < entry["episode_ms"]["stepping"]
    assert figures["scaling"]["workers"] == 2 and figures["scaling"]["speedup"] > 0
    assert 0 < figures["grasp_net"]["decision_ms_one_thread"] < 1000


def test_perf_refuses_bad_options(tmp_path):
    done = run_inline("benchmarks.perf", "--backend", "ode", "--json", str(tmp_path / "x.json"))
    assert done.returncode == 2 and "unknown backend 'ode'" in done.stderr


def test_the_equivalence_check_refuses_bad_options_in_one_line(tmp_path, capsys):
    for args, line in ((("--backend", "ode"), "unknown backend 'ode'"),
                       (("--candidates", "0"), "--candidates: must be at least 1, got 0")):
        code, stderr = run_here(capsys, "benchmarks.perf.equivalence", *args, "--out", str(tmp_path / "eq.json"))
        assert code == 2 and line in stderr and len(stderr.strip().splitlines()) == 1
    code, stderr = run_here(capsys, "benchmarks.perf.equivalence", "--out", str(tmp_path / "missing" / "eq.json"))
    assert code == 2 and "does not exist" in stderr
    assert not (tmp_path / "eq.json").exists()


def test_the_episode_digest_is_the_same_twice_and_sees_another_episode(tmp_path, capsys):
    files = {name: tmp_path / f"{name}.json" for name in ("first", "again", "other")}
    for name, seed in (("first", "11"), ("again", "11"), ("other", "12")):
        done = run_inline("benchmarks.perf.episode_digest", "--backend", "mujoco", "--candidates", "1",
                          "--seed", seed, "--out", str(files[name]))
        assert done.returncode == 0, done.stderr
    episodes = json.loads(files["first"].read_text())["episodes"]
    assert len(episodes) == 10 and len(set(episodes.values())) == 10  # 5 objects, 2 robots, each its own
    capsys.readouterr()
    same = run_inline("benchmarks.perf.episode_digest", "--compare", str(files["first"]), str(files["again"]))
    assert same.returncode == 0 and "10 episodes, 0 differ" in same.stdout
    # Other candidates under the same keys: every episode differs, and the comparison says so.
    other = run_inline("benchmarks.perf.episode_digest", "--compare", str(files["first"]), str(files["other"]))
    assert other.returncode == 1 and "10 episodes, 10 differ" in other.stdout
    (tmp_path / "bad.json").write_text("{}")
    code, stderr = run_here(capsys, "benchmarks.perf.episode_digest", "--compare", str(files["first"]),
                            str(tmp_path / "bad.json"))
    assert code == 2 and "not an episode digest file" in stderr and len(stderr.strip().splitlines()) == 1
