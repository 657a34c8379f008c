"""results.png of the analytic checks: what each engine did at each fraction of each threshold, how
far it walked the cylinder against the analytic walks, and where its finger landed on the box."""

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
    "pivot": ("largest turn about the closing axis (degrees)", 1.0, TWIST_HELD_DEG, TWIST_LOST_DEG),
}
COLOURS = {"mujoco": "tab:blue", "pybullet": "tab:orange", "physx": "tab:green"}


def _walk_panel(ax, trials: list[Trial], mu: float) -> None:
    """The walk against the offset along the closing axis: each engine's, and the analytic walks."""
    ours = [t for t in trials if t.check == "walk" and t.friction == mu]
    for engine in dict.fromkeys(t.engine for t in ours):
        mine = sorted((t for t in ours if t.engine == engine), key=lambda t: t.load)
        ax.plot([t.load * 1000.0 for t in mine], [t.measure * 1000.0 for t in mine], "o-", color=COLOURS.get(engine),
                label=engine)
    by_load = sorted({t.load: t for t in ours}.values(), key=lambda t: t.load)
    along = [t.load * 1000.0 for t in by_load]
    for key, style, label in (("front_rim_mm", "k-", "least (front rim)"), ("opposite_rim_mm", "k--", "opposite rim"),
                              ("centre_mm", "k:", "spinning freely")):
        ax.plot(along, [t.detail[key] for t in by_load], style, lw=0.9, label=label)
    ax.plot(along, [BELOW * t.detail["front_rim_mm"] for t in by_load], color="tab:red", lw=0.8, ls="-.",
            label=f"{BELOW:g} x least")
    ax.set_title(f"walk, mu {mu:g}")
    ax.set_xlabel("offset along the closing axis (mm)")
    ax.set_ylabel("walk across the pads (mm)")
    ax.legend(loc="upper left", fontsize=7)


def _landing_panel(ax, trials: list[Trial], mu: float) -> None:
    """Landed (1) or cleared (0) against the box's face inside the finger's axis, as a fraction of the tip's radius."""
    ours = [t for t in trials if t.check == "landing" and t.friction == mu]
    engines = list(dict.fromkeys(t.engine for t in ours))
    for rank, engine in enumerate(engines):
        mine = sorted((t for t in ours if t.engine == engine), key=lambda t: t.fraction)
        # Each engine's line a little apart, so that three that agree stay visible.
        ax.plot([t.fraction for t in mine], [t.measure + 0.03 * (rank - 1) for t in mine], "o-",
                color=COLOURS.get(engine), label=engine, drawstyle="steps-mid")
    ax.axvline(1.0, color="black", lw=0.8)
    for margin in (BELOW, ABOVE):
        ax.axvline(margin, color="grey", lw=0.8, ls=":")
    ax.set_yticks([0.0, 1.0], ["cleared", "landed"])
    ax.set_ylim(-0.3, 1.3)
    ax.set_title(f"landing, mu {mu:g}")
    ax.set_xlabel("face inside the finger's axis / fingertip radius")
    ax.legend(loc="upper right", fontsize=7)


def write_figure(path: Path, trials: list[Trial]) -> Path:
    """One panel per check and friction: each engine's measure against the load as a fraction of
    the threshold, with the held and lost bounds and the 0.8 and 1.2 margins. A squeeze-out that
    was lost by another measure than the one drawn (the pads closed to their stop; the lifted
    cylinder fell, slid or was pushed out) is drawn at the lost bound."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    panels = {"walk": _walk_panel, "landing": _landing_panel}
    checks = [c for c in (*AXES, *panels) if any(t.check == c for t in trials)]
    figure, axes = plt.subplots(len(checks), len(FRICTIONS), figsize=(10, 3.2 * len(checks)), squeeze=False)
    for row, check in enumerate(checks):
        if check in panels:
            for column, mu in enumerate(FRICTIONS):
                panels[check](axes[row][column], trials, mu)
            continue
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
