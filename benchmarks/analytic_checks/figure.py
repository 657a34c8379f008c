"""results.png of the analytic checks: what each engine did at each fraction of each threshold."""

from __future__ import annotations

from pathlib import Path

from benchmarks.analytic_checks.trials import (
    ABOVE,
    BELOW,
    FRICTIONS,
    SLIP_HELD_M,
    SLIP_LOST_M,
    SQUEEZE_HELD_M,
    SQUEEZE_LOST_M,
    TWIST_HELD_DEG,
    TWIST_LOST_DEG,
    Trial,
)

# What each check's measure is, in the unit shown, and its held and lost bounds there.
AXES = {
    "slip": ("slide (mm)", 1000.0, SLIP_HELD_M * 1000.0, SLIP_LOST_M * 1000.0),
    "squeeze_out": ("axis moved across the pads (mm)", 1000.0, SQUEEZE_HELD_M * 1000.0, SQUEEZE_LOST_M * 1000.0),
    "lifted_squeeze": ("largest turn about the closing axis (degrees)", 1.0, TWIST_HELD_DEG, TWIST_LOST_DEG),
    "twist_out": ("largest turn in the hand (degrees)", 1.0, TWIST_HELD_DEG, TWIST_LOST_DEG),
}
COLOURS = {"mujoco": "tab:blue", "pybullet": "tab:orange", "physx": "tab:green"}


def write_figure(path: Path, trials: list[Trial]) -> Path:
    """One panel per check and friction: each engine's measure against the load as a fraction of
    the threshold, with the held and lost bounds and the 0.8 and 1.2 margins. A squeeze-out that
    was lost by another measure than the one drawn (the pads closed to their stop; the lifted
    cylinder fell, slid or was pushed out) is drawn at the lost bound."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    checks = [c for c in AXES if any(t.check == c for t in trials)]
    figure, axes = plt.subplots(len(checks), len(FRICTIONS), figsize=(10, 3.2 * len(checks)), squeeze=False)
    for row, check in enumerate(checks):
        label, scale, held, lost = AXES[check]
        for column, mu in enumerate(FRICTIONS):
            ax = axes[row][column]
            for engine in dict.fromkeys(t.engine for t in trials):
                ours = sorted((t for t in trials if t.check == check and t.engine == engine and t.friction == mu),
                              key=lambda t: t.fraction)
                values = [max(t.measure * scale, lost * 1.05) if t.outcome == "lost" and check != "twist_out"
                          else max(t.measure * scale, held * 0.05) for t in ours]
                ax.plot([t.fraction for t in ours], values, "o-", color=COLOURS.get(engine), label=engine)
            ax.set_yscale("log")
            ax.axhspan(held * 0.01, held, color="tab:green", alpha=0.08)
            ax.axhline(lost, color="tab:red", lw=0.8, ls="--")
            for margin in (BELOW, ABOVE):
                ax.axvline(margin, color="grey", lw=0.8, ls=":")
            ax.axvline(1.0, color="black", lw=0.8)
            ax.set_ylim(held * 0.03, None)
            ax.set_title(f"{check.replace('_', '-')}, mu {mu:g}")
            ax.set_xlabel("load / analytic threshold")
            ax.set_ylabel(label)
            if row == 0 and column == 0:
                ax.legend(loc="upper left", fontsize=8)
    figure.tight_layout()
    figure.savefig(path, dpi=110)
    plt.close(figure)
    return Path(path)
