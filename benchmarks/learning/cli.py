"""python -m benchmarks.train_cli: one training condition (Algorithm 1 against an adversary), then
the test protocol; see benchmarks/learning/train_suite.py.

    python -m benchmarks.train_cli --backend mujoco --object bottle --adversary learned --seed 0
"""

from __future__ import annotations

import argparse
import sys
from datetime import datetime, timezone
from pathlib import Path

from adversaries.factory import ADVERSARY_CHOICES
from backends import parse_backends
from benchmarks.plumbing.cli import OneLineParser, add_run_options, capped_workers, executor_choice, run_main
from benchmarks.plumbing.presets import PRESET_NAMES, TRAIN_PRESETS, size_limit
from objects.catalog import OBJECT_NAMES

PROG = "python -m benchmarks.train_cli"


def _limit(size: str) -> int:
    """The largest value of a training size: presets.size_limit of the paper preset's."""
    return size_limit(getattr(TRAIN_PRESETS["paper"], size))


def build_parser() -> argparse.ArgumentParser:
    parser = OneLineParser(prog=PROG,
                     description="Train the grasp network against an adversary (Algorithm 1), then test it.")
    add_run_options(parser, out_default="runs/train-<UTC time>/", preset_help=", ".join(PRESET_NAMES),
                    resumable=False, workers_help="worker processes for the pretraining, if it has to run")
    parser.add_argument("--object", required=True, help=f"study object: {', '.join(OBJECT_NAMES)}")
    parser.add_argument("--adversary", required=True, help=ADVERSARY_CHOICES)
    parser.add_argument("--batches", type=int, default=None,
                        help=f"B, batches, 1 to {_limit('batches')} (default: preset; standard 5)")
    parser.add_argument("--episodes-per-batch", type=int, default=None,
                        help=f"M, episodes per batch, 1 to {_limit('episodes_per_batch')} "
                             "(default: preset; standard 9)")
    parser.add_argument("--validation-episodes", type=int, default=None,
                        help="validation episodes per checkpoint, for early stopping, 1 to "
                             f"{_limit('validation_episodes')} (default: preset; standard 20)")
    parser.add_argument("--test-episodes", type=int, default=None,
                        help=f"test episodes, 1 to {_limit('test_episodes')} (default: preset; standard 50)")
    parser.add_argument("--pretrain-episodes", type=int, default=None,
                        help=f"pretraining episodes, 1 to {size_limit(TRAIN_PRESETS['paper'].pretrain.episodes)} "
                             "(default: preset; standard 600)")
    parser.add_argument("--alpha", type=float, default=None,
                        help="adversary weight (default: the object's study value)")
    parser.add_argument("--random-pose", action="store_true", help="a random object pose every episode")
    parser.add_argument("--robot", default="baxter", help="baxter (default) or gripper")
    parser.add_argument("--human-logs", default=None, metavar="DIR",
                        help="folder holding the study's logs/ (replay and human-model adversaries; "
                             "default $HAGBENCH_HUMAN_LOGS)")
    parser.add_argument("--pretrain-cache", default=None, metavar="DIR",
                        help="folder of cached pretrained networks (default $HAGBENCH_CACHE/pretrained)")
    return parser


def main(argv: list[str] | None = None) -> int:
    """Run the command line; returns the exit code (2 for a user's mistake)."""
    return run_main(PROG, _main, argv)


def _main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    executor = executor_choice(args)
    backends = parse_backends(args.backend)
    # The train suite needs torch: imported once the command line has parsed, so that a bad option is refused at once.
    from benchmarks.learning.train_suite import TrainRequest, run_train_suite

    root = Path(args.out) if args.out else Path("runs") / (
        "train-" + datetime.now(timezone.utc).strftime("%Y%m%dT%H%M%SZ")
    )
    for backend in backends:
        # One condition trains in one engine; with several, each has its own folder under --out.
        out = root if len(backends) == 1 else root / backend
        request = TrainRequest(
            backend=backend, object_name=args.object, adversary=args.adversary, seed=args.seed, preset=args.preset,
            out=out, batches=args.batches, episodes_per_batch=args.episodes_per_batch,
            validation_episodes=args.validation_episodes, test_episodes=args.test_episodes,
            pretrain_episodes=args.pretrain_episodes, alpha=args.alpha, random_pose=args.random_pose,
            robot=args.robot, logs_dir=args.human_logs,
        )
        run_train_suite(request, pretrain_dir=None if args.pretrain_cache is None else Path(args.pretrain_cache),
                        pretrain_workers=capped_workers(args), pretrain_executor=executor,
                        echo=lambda line: print(line, file=sys.stderr))
        print(f"wrote {out / 'results.json'}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
