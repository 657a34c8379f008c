"""python -m benchmarks.perf.numerics: does a trained network depend on the CPU, and what does the
fixed numerical path cost?

`--probe` runs, in this process, a short pretraining (one box and one cylinder, 4 episodes, two
updates) and a short fine-tune against the learned adversary (one batch of 2 episodes) from it,
and prints the sha256 of both networks and of the first camera picture as JSON. Run it under the
settings that emulate another CPU (`EMULATED_CPUS`: oneDNN's and MKL's instruction caps, ATen's
dispatch, llvmpipe's vector width and CPU caps) and the sha256s must not change;
tests/test_numerics.py does, pinned and unpinned (objects.support.numerics.UNPINNED_VARIABLE).

`--time` measures the network's own steps (RMSProp updates on fixed batches of 32 patches, and
128-patch decisions) in fresh processes, pinned and unpinned in turn, `--rounds` times each.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from benchmarks.plumbing.cli import OneLineParser, positive_int, run_main
from objects.support.numerics import UNPINNED_VARIABLE

PROG = "python -m benchmarks.perf.numerics"

EMULATED_CPUS: dict[str, dict[str, str]] = {
    "onednn-sse41": {"ONEDNN_MAX_CPU_ISA": "SSE41"},
    "mkl-sse42": {"MKL_ENABLE_INSTRUCTIONS": "SSE4_2"},
    "aten-default": {"ATEN_CPU_CAPABILITY": "default"},
    "llvmpipe-128-sse41": {"LP_NATIVE_VECTOR_WIDTH": "128", "GALLIUM_OVERRIDE_CPU_CAPS": "sse4.1"},
}
"""Settings that make this machine's libraries take the code path of an older CPU, by name."""


def probe(backend: str, folder: Path) -> dict:
    """The sha256s of a short pretraining's network, of a fine-tune from it, and of one picture."""
    from backends import make_backend  # noqa: PLC0415 - the imports run after the caller's environment
    from backends.world.scene import make_scene  # noqa: PLC0415
    from benchmarks.learning.pretrain import ensure_pretrained  # noqa: PLC0415
    from benchmarks.learning.train_suite import TrainRequest, run_train_suite  # noqa: PLC0415
    from benchmarks.plumbing.presets import PretrainSettings  # noqa: PLC0415
    from grasp_net.numerics import numerics_record  # noqa: PLC0415
    from objects.model import load_study_object  # noqa: PLC0415
    from objects.pretraining import PretrainObjectSet  # noqa: PLC0415

    engine = make_backend(backend, make_scene("baxter", load_study_object("t-shape")))
    try:
        engine.reset()
        picture = hashlib.sha256(engine.render().tobytes()).hexdigest()
    finally:
        engine.close()
    pretrained = ensure_pretrained(backend, "baxter", PretrainSettings(PretrainObjectSet(1, 1, 0), 4, 2, 2,
                                                                       evaluation_episodes=1), folder / "pretrained")
    entry = run_train_suite(TrainRequest(backend, "t-shape", "learned", seed=0, preset="smoke", out=folder / "train",
                                         batches=1, episodes_per_batch=2, validation_episodes=1, test_episodes=1,
                                         store_outcomes=False), pretrained=pretrained)
    return {"picture_sha256": picture, "pretrained_sha256": pretrained.summary["weights_sha256"],
            "fine_tuned_sha256": entry["weights_sha256"]["final"], "numerics": numerics_record()}


def network_steps() -> dict:
    """Milliseconds per RMSProp step (batch 32) and per 128-patch decision, in this process."""
    import torch  # noqa: PLC0415 - after the caller's environment

    from grasp_net.model import build_grasp_net, score_patches  # noqa: PLC0415
    from grasp_net.patches import N_PATCHES, NET_INPUT_PX  # noqa: PLC0415
    from grasp_net.train import TrainingRecord, make_optimizer, update  # noqa: PLC0415

    torch.set_num_threads(1)
    generator = torch.Generator().manual_seed(0)
    patches = torch.rand((N_PATCHES, 3, NET_INPUT_PX, NET_INPUT_PX), generator=generator)
    records = [TrainingRecord(patches[i], i % 18, float(i % 2)) for i in range(64)]
    model = build_grasp_net(0)
    optimizer = make_optimizer(model)
    update(model, optimizer, records, 18, seed=0, epochs=1)  # warm-up
    tick = time.perf_counter()
    update(model, optimizer, records, 18, seed=1, epochs=10)  # 20 steps of 32
    step_ms = (time.perf_counter() - tick) * 1e3 / 20
    score_patches(model, patches)
    tick = time.perf_counter()
    for _ in range(20):
        score_patches(model, patches)
    return {"update_step_ms": step_ms, "decision_ms": (time.perf_counter() - tick) * 1e3 / 20}


def in_fresh_process(argument: str, pinned: bool, extra: dict[str, str] | None = None) -> dict:
    """This command with `argument` (--probe or --steps) in a new process, pinned or not, with the
    `extra` environment (an EMULATED_CPUS entry); its JSON answer."""
    env = {**os.environ, **(extra or {})}
    env.pop(UNPINNED_VARIABLE, None)
    if not pinned:
        env[UNPINNED_VARIABLE] = "1"
    done = subprocess.run([sys.executable, "-m", "benchmarks.perf.numerics", argument], env=env,
                          cwd=Path(__file__).resolve().parents[2], capture_output=True, text=True, timeout=600)
    if done.returncode != 0:
        raise RuntimeError(f"{argument} exited {done.returncode}: {done.stderr[-2000:]}")
    return json.loads(done.stdout.strip().splitlines()[-1])


def timing(rounds: int) -> dict:
    """network_steps pinned and unpinned, alternating, `rounds` times each; medians and ratios."""
    runs: dict[str, list[dict]] = {"pinned": [], "unpinned": []}
    for _ in range(rounds):
        for name in runs:
            runs[name].append(in_fresh_process("--steps", name == "pinned"))
    medians = {name: {key: statistics.median(r[key] for r in rows) for key in rows[0]} for name, rows in runs.items()}
    return {"rounds": rounds, "runs": runs, "median": medians,
            "pinned_over_unpinned": {key: medians["pinned"][key] / medians["unpinned"][key]
                                     for key in medians["pinned"]}}


def main(argv: list[str] | None = None) -> int:
    """Run the command line; returns the exit code (2 for a user's mistake)."""
    return run_main(PROG, _main, argv)


def _main(argv: list[str] | None) -> int:
    parser = OneLineParser(prog=PROG, description=__doc__.splitlines()[0])
    what = parser.add_mutually_exclusive_group(required=True)
    what.add_argument("--probe", action="store_true", help="the sha256s of a short pretraining and fine-tune")
    what.add_argument("--time", action="store_true", help="the network's steps, pinned against unpinned")
    what.add_argument("--steps", action="store_true", help=argparse.SUPPRESS)
    parser.add_argument("--backend", default="mujoco", help="the engine of --probe (default mujoco)")
    parser.add_argument("--rounds", type=positive_int, default=5, help="fresh processes per setting of --time")
    args = parser.parse_args(argv)
    if args.steps:
        print(json.dumps(network_steps()))
    elif args.time:
        print(json.dumps(timing(args.rounds), indent=2))
    else:
        from backends import check_backend  # noqa: PLC0415

        check_backend(args.backend)
        with tempfile.TemporaryDirectory(prefix="hagbench-numerics-") as folder:
            print(json.dumps(probe(args.backend, Path(folder))))
    return 0


if __name__ == "__main__":
    sys.exit(main())
