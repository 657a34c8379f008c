"""python -m benchmarks.study.coverage: do the study's 95% intervals cover the truth when episodes
cluster by network?

Simulated studies with a known answer. Each seed draws a network effect shared by all its
conditions (its pretraining draw: the pairing), each network (object, condition, seed) an effect
of its own (its fine-tuning), each test episode holds with the network's probability:

    logit p = object's intercept + seed's effect + condition's effect + network's effect

The truth of a comparison is the population mean over seeds of the difference in hold rates,
averaged over the objects (a Monte Carlo of 400,000 draws). Over many simulated studies, the
share whose 95% interval covers it is the interval's coverage, and with no condition effect the
share called different is the false-positive rate. Both are measured for the paired seed-level
analysis (benchmarks.study.statistics.analyse_networks) and for the episode-level pooled
difference the earlier analysis reported (Newcombe, every episode an independent trial).
"""

from __future__ import annotations

import json
import sys
from dataclasses import asdict, dataclass

import numpy as np
from scipy.special import expit

from benchmarks.plumbing.cli import OneLineParser, positive_int, run_main
from benchmarks.study.statistics import SIGNIFICANCE, analyse_networks, episode_difference


@dataclass(frozen=True)
class SimulatedDesign:
    """One simulated study's shape and its variance components (logit scale).

    The defaults sit near a standard MuJoCo study's measured figures: an ICC of episodes within a
    network around 0.1-0.4, and networks of one seed alike across conditions.
    """

    seeds: int = 10
    episodes: int = 50
    object_logits: tuple[float, ...] = (-0.5, 0.3, 1.0)
    seed_sd: float = 1.0
    network_sd: float = 0.6
    effect_logit: float = 0.5


REFERENCE, CONDITION = "self-trained", "adversary"


def true_difference(design: SimulatedDesign, effect_logit: float, draws: int = 400_000, seed: int = 12345) -> float:
    """The population mean difference in hold rate (condition minus reference), over objects."""
    rng = np.random.default_rng(seed)
    seed_effect = rng.normal(0.0, design.seed_sd, draws)
    total = 0.0
    for intercept in design.object_logits:
        mine, theirs = rng.normal(0.0, design.network_sd, (2, draws))
        total += float(np.mean(expit(intercept + seed_effect + effect_logit + mine)
                               - expit(intercept + seed_effect + theirs)))
    return total / len(design.object_logits)


def simulate_study(design: SimulatedDesign, effect_logit: float, rng: np.random.Generator) -> dict:
    """One simulated study's networks: (object, condition, seed) -> test outcomes."""
    networks = {}
    for s in range(design.seeds):
        seed_effect = rng.normal(0.0, design.seed_sd)
        for k, intercept in enumerate(design.object_logits):
            for condition, effect in ((REFERENCE, 0.0), (CONDITION, effect_logit)):
                p = expit(intercept + seed_effect + effect + rng.normal(0.0, design.network_sd))
                networks[(f"object-{k}", condition, str(s))] = list(rng.random(design.episodes) < p)
    return networks


def coverage(design: SimulatedDesign, studies: int = 500, seed: int = 0) -> dict:
    """Coverage of the 95% intervals and the rate of 'different' verdicts, paired and episode-level,
    with the design's effect and with none."""
    rng = np.random.default_rng(seed)
    out = {"design": asdict(design), "studies": studies}
    for name, effect in (("effect", design.effect_logit), ("null", 0.0)):
        truth = true_difference(design, effect)
        tallies = {"paired": [0, 0], "episode_level": [0, 0]}
        for _ in range(studies):
            networks = simulate_study(design, effect, rng)
            paired = analyse_networks(networks, REFERENCE, details=False)["overall"][CONDITION]
            held = {c: [o for (_, cond, _), outcomes in networks.items() if cond == c for o in outcomes]
                    for c in (REFERENCE, CONDITION)}
            pooled = episode_difference(sum(held[CONDITION]), len(held[CONDITION]), sum(held[REFERENCE]),
                                        len(held[REFERENCE]))
            for method, (ci, p) in (("paired", (paired["ci95"], paired["p"])),
                                    ("episode_level", (pooled["ci95"], pooled["p"]))):
                tallies[method][0] += bool(ci[0] <= truth <= ci[1])
                tallies[method][1] += bool(p < SIGNIFICANCE)
        out[name] = {"truth": truth, **{method: {"coverage": covered / studies, "called_different": called / studies}
                                        for method, (covered, called) in tallies.items()}}
    return out


PROG = "python -m benchmarks.study.coverage"


def main(argv: list[str] | None = None) -> int:
    """Print the coverage of the default design (or the one given) as JSON; exit 2 on a bad option."""
    return run_main(PROG, _main, argv)


def _main(argv: list[str] | None) -> int:
    parser = OneLineParser(prog=PROG, description=__doc__.splitlines()[0])
    parser.add_argument("--studies", type=positive_int, default=2000, help="simulated studies per case (default 2000)")
    parser.add_argument("--seeds", type=positive_int, default=SimulatedDesign.seeds, help="seeds per simulated study")
    parser.add_argument("--episodes", type=positive_int, default=SimulatedDesign.episodes,
                        help="test episodes per network")
    args = parser.parse_args(argv)
    design = SimulatedDesign(seeds=args.seeds, episodes=args.episodes)
    print(json.dumps(coverage(design, args.studies), indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
