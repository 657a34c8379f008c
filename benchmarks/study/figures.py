"""The study's figures (matplotlib, Agg), drawn from its results.json layout into the run folder."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402 - the backend must be chosen first
import numpy as np  # noqa: E402

from backends.protocol.pushes import DIRECTION_NAMES  # noqa: E402

PUSH_SESSIONS_OBJECT = "bottle"
"""The object whose sessions the pushes-over-time figure shows (the study's hardest case)."""


def _label(condition: str, results: dict) -> str:
    return condition.replace("user-", "User ") if condition.startswith("user-") else condition


def _mean_success(results: dict, backend: str) -> tuple[list[str], np.ndarray, np.ndarray]:
    """Per condition: mean over objects of before / after rates and their standard error over objects."""
    conditions = list(results["conditions"])
    means, errors = [], []
    for condition in conditions:
        cells = [results["conditions"][condition][o].get(backend) for o in results["objects"]]
        rates = np.array([[c["before"]["rate"], c["after"]["rate"]] for c in cells if c and c["before"]["n"]], float)
        if not len(rates):
            rates = np.full((1, 2), np.nan)
        means.append(rates.mean(axis=0))
        errors.append(rates.std(axis=0, ddof=1) / np.sqrt(len(rates)) if len(rates) > 1 else np.zeros(2))
    return conditions, np.array(means), np.array(errors)


def figure_mean_success(results: dict, path: Path) -> None:
    """Mean test success per condition before and after the push (error bars: SE over objects)."""
    backends = results["backends"]
    fig, axes = plt.subplots(1, len(backends), figsize=(6.5 * len(backends), 4.2), squeeze=False, sharey=True)
    for ax, backend in zip(axes[0], backends, strict=True):
        conditions, means, errors = _mean_success(results, backend)
        x = np.arange(len(conditions))
        ax.bar(x - 0.2, means[:, 0], 0.4, yerr=errors[:, 0], capsize=3, label="before the push", color="#8ab6d6")
        ax.bar(x + 0.2, means[:, 1], 0.4, yerr=errors[:, 1], capsize=3, label="after the push", color="#2a6f97")
        ax.set_xticks(x, [_label(c, results) for c in conditions], rotation=35, ha="right")
        ax.set_ylim(0, 1.05)
        ax.set_title(f"{backend}: mean over the five objects (error bars: SE over objects)", fontsize=10)
        ax.set_ylabel("test success rate")
        ax.legend(loc="lower right", fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def figure_after_vs_before(results: dict, path: Path) -> None:
    """Per object, success with the push against without it, one point per condition."""
    objects, backends = results["objects"], results["backends"]
    markers = {b: m for b, m in zip(backends, ("o", "^", "s"), strict=False)}
    colours = plt.get_cmap("tab10")
    fig, axes = plt.subplots(1, len(objects), figsize=(3.3 * len(objects), 4.2), squeeze=False)
    for ax, name in zip(axes[0], objects, strict=True):
        ax.plot([0, 1], [0, 1], color="0.7", lw=0.8, ls="--")
        for k, condition in enumerate(results["conditions"]):
            for backend in backends:
                cell = results["conditions"][condition][name].get(backend)
                if cell and cell["before"]["n"]:
                    # A small offset per condition keeps coinciding points visible.
                    offset = 0.012 * (k - 4)
                    ax.scatter(cell["before"]["rate"] + offset, cell["after"]["rate"], color=colours(k % 10),
                               marker=markers[backend], s=30, label=_label(condition, results) if backend ==
                               backends[0] else None, alpha=0.85)
        ax.set_xlim(-0.03, 1.03)
        ax.set_ylim(-0.03, 1.03)
        ax.set_aspect("equal")
        ax.set_title(name)
        ax.set_xlabel("success without the push")
    axes[0][0].set_ylabel("success with the push")
    handles, labels = axes[0][0].get_legend_handles_labels()
    note = "" if len(backends) == 1 else "  (" + ", ".join(f"{m} {b}" for b, m in markers.items()) + ")"
    fig.legend(handles, labels, loc="lower center", ncol=9, fontsize=8, title="condition" + note)
    fig.tight_layout(rect=(0, 0.18, 1, 0.95))
    fig.savefig(path, dpi=110)
    plt.close(fig)


def figure_pushes(results: dict, path: Path) -> None:
    """Pushes over the training session: the object's human replays and the learned adversary."""
    name = PUSH_SESSIONS_OBJECT if PUSH_SESSIONS_OBJECT in results["objects"] else results["objects"][0]
    backend = results["backends"][0]
    rows = [c for c in results["conditions"] if c.startswith("user-")] + ["learned"]
    fig, axes = plt.subplots(len(rows), 1, figsize=(8, 1.1 * len(rows) + 0.8), sharex=True, squeeze=False)
    for ax, condition in zip(axes[:, 0], rows, strict=True):
        cell = results["conditions"][condition][name].get(backend)
        if not cell:
            continue
        run = cell["runs"][min(cell["runs"], key=int)]
        pushes = run["pushes"]
        episodes = [p["episode"] for p in pushes]
        directions = [DIRECTION_NAMES.index(p["push"]) for p in pushes]
        colours = ["#2a9d3a" if p["held"] else "#d62828" for p in pushes]
        ax.scatter(episodes, directions, c=colours, s=22, marker="s")
        ax.set_yticks(range(len(DIRECTION_NAMES)), DIRECTION_NAMES, fontsize=6)
        ax.set_ylim(-0.7, len(DIRECTION_NAMES) - 0.3)
        title = _label(condition, results) + (f" (replay {cell['session']})" if "session" in cell else "")
        ax.set_ylabel(title, rotation=0, ha="right", va="center", fontsize=8)
    total = results["settings"]["batches"] * results["settings"]["episodes_per_batch"]
    axes[-1, 0].set_xlim(-0.5, total - 0.5)
    axes[-1, 0].set_xlabel("training episode")
    fig.suptitle(f"{backend}, {name}: pushes during training (green: the robot held, red: snatched)", fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def figure_training_curves(results: dict, path: Path) -> None:
    """Mean training reward per batch, per condition, for each object (first engine's first seed)."""
    objects = results["objects"]
    backends = results["backends"]
    fig, axes = plt.subplots(len(backends), len(objects), figsize=(3.2 * len(objects), 3.0 * len(backends)),
                             squeeze=False, sharey=True)
    colours = plt.get_cmap("tab10")
    for row, backend in enumerate(backends):
        for ax, name in zip(axes[row], objects, strict=True):
            for k, condition in enumerate(results["conditions"]):
                cell = results["conditions"][condition][name].get(backend)
                if not cell:
                    continue
                curves = [run["training_curve"] for run in cell["runs"].values()]
                batches = [point["batch"] for point in curves[0]]
                reward = np.mean([[point["mean_target"] for point in curve] for curve in curves], axis=0)
                ax.plot(batches, reward, marker="o", ms=3, color=colours(k % 10), label=_label(condition, results))
                ax.set_xticks(batches)
            ax.set_title(f"{backend}: {name}", fontsize=9)
            ax.set_xlabel("batch")
            ax.set_ylim(-0.05, 1.05)
        axes[row][0].set_ylabel("mean training reward r")
    handles, labels = axes[0][0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="lower center", ncol=9, fontsize=8)
    fig.tight_layout(rect=(0, 0.08, 1, 1))
    fig.savefig(path, dpi=110)
    plt.close(fig)


def write_study_figures(results: dict, out: Path) -> dict[str, str]:
    """Draw every figure into `out`; returns {title: file name} for results.md."""
    figures = {
        "Mean test success per condition, before and after the push": ("success_by_condition.png",
                                                                        figure_mean_success),
        "Per object: success with the push against without it": ("after_vs_before.png", figure_after_vs_before),
        "Pushes over time: human replays and the learned adversary": ("pushes_over_time.png", figure_pushes),
        "Training curves per condition": ("training_curves.png", figure_training_curves),
    }
    written = {}
    for title, (name, draw) in figures.items():
        draw(results, Path(out) / name)
        written[title] = name
    return written


def figure_multi_object(results: dict, path: Path) -> None:
    """The multi-object test: success before and after the push per condition, Wilson 95% bars."""
    backends, conditions = results["backends"], list(results["conditions"])
    labels = results.get("labels", {})
    fig, axes = plt.subplots(1, len(backends), figsize=(6.5 * len(backends), 4.4), squeeze=False, sharey=True)
    for ax, backend in zip(axes[0], backends, strict=True):
        x = np.arange(len(conditions))
        for offset, phase, colour in ((-0.2, "before", "#8ab6d6"), (0.2, "after", "#2a6f97")):
            cells = [results["conditions"][c][backend][phase] for c in conditions]
            rates = np.array([cell["rate"] for cell in cells])
            spans = np.array([[cell["rate"] - cell["ci95"][0], cell["ci95"][1] - cell["rate"]] for cell in cells]).T
            ax.bar(x + offset, rates, 0.4, yerr=spans, capsize=3, color=colour,
                   label=f"{phase} the push" if phase == "before" else "after the push")
        ax.set_xticks(x, [labels.get(c, _label(c, results)).split(" (")[0] for c in conditions], rotation=35,
                      ha="right")
        ax.set_ylim(0, 1.05)
        ax.set_title(f"{backend}: multi-object test ({results['settings']['test_episodes']} episodes; "
                     "bars: Wilson 95%)", fontsize=10)
        ax.set_ylabel("test success rate")
        ax.legend(loc="lower right", fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
