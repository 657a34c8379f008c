"""How a study session's updates were chosen: the learning rate and the epochs per update,
measured on held-out pretraining objects only, never on the study's objects or conditions.

The held-out objects are drawn like the pretraining objects (boxes, cylinders, random
extrusions) from another seed, so they are neither the study's five nor the ones the network was
pretrained on. For each candidate (learning rate, epochs per update), every held-out object gets
one self-training session of the study's size from the shared pretrained network (Algorithm 1:
B batches of M episodes, no adversary), then greedy test episodes. The rule, fixed before it was
run: the candidate with the highest mean test grasp success over the held-out objects; a tie goes
to the smaller rate, then to fewer epochs. The untrained start's test success is measured on the
same episodes, for reference.

    python -m benchmarks.learning_rate --backend mujoco [--workers 2] [--out learning_rate.json]
        [--test-episodes 20]

The rule's figures come from the default 20 test episodes per object; fewer only check that the
command runs (the documented-command tests run it with one).
"""

from __future__ import annotations

import sys
import time
from itertools import product
from pathlib import Path

import torch

from adversaries.factory import make_adversary
from backends import make_backend, parse_backends
from backends.protocol.grasp_and_push import Protocol, grasp_height
from backends.world.scene import make_scene
from benchmarks.learning.algorithm import Algorithm1, Streams, batch_update_seed
from benchmarks.learning.episodes import Game, evaluate
from benchmarks.learning.pretrain import ensure_pretrained
from benchmarks.plumbing.cli import OneLineParser, UsageError, check_output_file, positive_int, run_main
from benchmarks.plumbing.presets import size_limit, train_settings
from benchmarks.plumbing.stats import rate
from grasp_net.checkpoint import load_checkpoint
from grasp_net.model import GRASP_CONFIG
from grasp_net.train import make_optimizer
from objects.pretraining import PretrainObjectSet, build_pretrain_objects
from objects.support.files import cache_dir, write_json
from objects.support.processes import worker_pool

CANDIDATE_RATES: tuple[float, ...] = (1e-5, 3e-5, 1e-4, 3e-4, 1e-3)
CANDIDATE_EPOCHS: tuple[int, ...] = (2, 5)
HELD_OUT = PretrainObjectSet(boxes=2, cylinders=2, random_meshes=2, seed=1)
"""The held-out objects: the pretraining kinds, from seed 1 (pretraining draws from seed 0)."""
TEST_EPISODES = 20
SEED = 0
RULE = ("the (learning rate, epochs per update) with the highest mean greedy test grasp success over the "
        "held-out objects after one study-sized self-training session each; ties to the smaller rate, then to "
        "fewer epochs")


def _session(task: tuple) -> tuple[str, float | None, int | None, list[bool]]:
    """One held-out object's session with one candidate (rate None: the untrained start)."""
    backend, obj, preset, learning_rate, epochs, weights, test_episodes = task
    torch.set_num_threads(1)
    settings = train_settings(preset)
    scene = make_scene("baxter", obj)
    game = Game.single(Protocol(make_backend(backend, scene)), alpha=0.0)
    try:
        model = load_checkpoint(weights, GRASP_CONFIG).model
        if learning_rate is not None:
            opponent = make_adversary("none", scene.camera, grasp_height(scene.robot), SEED)
            Algorithm1(game, model, make_optimizer(model, learning_rate), opponent,
                       Streams.named(SEED, obj.name, "tuning"), (settings.episodes_per_batch,) * settings.batches,
                       epochs, batch_update_seed(SEED)).run()
        test = evaluate(game, model, SEED, "tuning-test", test_episodes, random_pose=False)
    finally:
        game.close()
    return obj.name, learning_rate, epochs, test.before


def choose(backend: str, preset: str = "standard", workers: int = 1, echo=None,
           test_episodes: int = TEST_EPISODES) -> dict:
    """Run every candidate on every held-out object and apply RULE."""
    started = time.perf_counter()
    say = echo or (lambda line: None)
    pretrained = ensure_pretrained(backend, "baxter", train_settings(preset).pretrain, echo=echo, workers=workers)
    built = build_pretrain_objects(HELD_OUT, cache_dir() / "held-out-objects")
    candidates = [(None, None), *product(CANDIDATE_RATES, CANDIDATE_EPOCHS)]
    tasks = [(backend, obj, preset, lr, epochs, pretrained.path, test_episodes)
             for lr, epochs in candidates for obj in built.objects]
    with worker_pool(workers) as pool:
        outcomes = list(pool.map(_session, tasks))
    per_candidate = {}
    for lr, epochs in candidates:
        per_object = {name: rate(before) for name, r, e, before in outcomes if (r, e) == (lr, epochs)}
        mean = sum(v["rate"] for v in per_object.values()) / len(per_object)
        label = "untrained start" if lr is None else f"lr {lr:g}, {epochs} epochs"
        per_candidate[label] = {"learning_rate": lr, "epochs": epochs, "mean_grasp_success": mean,
                                "per_object": per_object}
        say(f"{label}: mean test grasp success {mean:.3f}")
    trained = [c for c in per_candidate.values() if c["learning_rate"] is not None]
    best = max(trained, key=lambda c: (round(c["mean_grasp_success"], 9), -c["learning_rate"], -c["epochs"]))
    return {"backend": backend, "preset": preset, "rule": RULE, "held_out": built.describe(),
            "test_episodes": test_episodes, "candidates": per_candidate,
            "chosen": {"learning_rate": best["learning_rate"], "epochs": best["epochs"]},
            "wall_s": round(time.perf_counter() - started, 2)}


PROG = "python -m benchmarks.learning_rate"


def _main(argv) -> None:
    parser = OneLineParser(prog=PROG, description=__doc__.split("\n\n")[0])
    parser.add_argument("--backend", default="mujoco", help="the engine to measure in (default mujoco)")
    parser.add_argument("--preset", default="standard", help="training preset: session size and pretraining")
    parser.add_argument("--workers", type=positive_int, default=1, help="processes (default 1)")
    parser.add_argument("--out", type=Path, default=Path("learning_rate.json"), help="where to write the figures")
    parser.add_argument("--test-episodes", type=int, default=TEST_EPISODES,
                        help=f"greedy test episodes per held-out object and candidate, 1 to "
                             f"{size_limit(TEST_EPISODES)} (default {TEST_EPISODES}, what the rule was run with)")
    args = parser.parse_args(argv)
    if not 1 <= args.test_episodes <= size_limit(TEST_EPISODES):
        raise UsageError(f"--test-episodes must be between 1 and {size_limit(TEST_EPISODES)}, got {args.test_episodes}")
    backends = parse_backends(args.backend)
    if len(backends) != 1:
        raise UsageError("--backend names one engine: the choice is measured in one")
    (backend,) = backends
    check_output_file(args.out)  # before the measurement, not after it
    result = choose(backend, args.preset, args.workers, echo=lambda line: print(line, file=sys.stderr),
                    test_episodes=args.test_episodes)
    write_json(args.out, result)
    print(f"chose learning rate {result['chosen']['learning_rate']:g} with {result['chosen']['epochs']} epochs; "
          f"wrote {args.out}")


def main(argv: list[str] | None = None) -> int:
    return run_main(PROG, _main, sys.argv[1:] if argv is None else argv)


if __name__ == "__main__":
    sys.exit(main())
