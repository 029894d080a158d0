"""Plots of a run, drawn headless (matplotlib Agg): training curves and the confusion matrix."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Sequence

from harvest.engine.run import read_results

CONFUSION_PNG = "confusion_matrix.png"  # the one name of a run's confusion matrix (grasp and slip; ultralytics' name)


def _pyplot():
    import matplotlib

    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt

    return plt


def plot_results(run_dir: str | Path, path: str | Path | None = None) -> Path | None:
    """One panel per numeric column of ``results.csv`` against epoch; returns the PNG path.

    Returns None when there is nothing to plot yet (no rows).
    """
    run_dir = Path(run_dir)
    rows = read_results(run_dir)
    if not rows:
        return None
    skip = {"epoch", "time_s", "bad_steps"}
    columns = [c for c in rows[0] if c not in skip and any(not math.isnan(r.get(c, math.nan)) for r in rows)]
    plt = _pyplot()
    cols = min(4, max(len(columns), 1))
    nrows = math.ceil(len(columns) / cols) or 1
    fig, axes = plt.subplots(nrows, cols, figsize=(3.2 * cols, 2.6 * nrows), squeeze=False)
    epochs = [r["epoch"] for r in rows]
    for ax, column in zip(axes.ravel(), columns):
        ax.plot(epochs, [r.get(column, math.nan) for r in rows], marker=".", linewidth=1.2)
        ax.set_title(column, fontsize=9)
        ax.set_xlabel("epoch", fontsize=8)
        ax.tick_params(labelsize=7)
        ax.grid(alpha=0.3)
    for ax in axes.ravel()[len(columns):]:
        ax.axis("off")
    fig.tight_layout()
    out = Path(path) if path is not None else run_dir / "results.png"
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out


def plot_confusion(confusion: Sequence[Sequence[int]], names: Sequence[str], path: str | Path,
                   title: str = "confusion matrix (rows true, columns predicted)") -> Path:
    """Confusion-matrix heat map with counts and row-normalised shares in each cell."""
    plt = _pyplot()
    n = len(names)
    fig, ax = plt.subplots(figsize=(1.3 * n + 2.2, 1.3 * n + 1.6))
    row_sums = [max(sum(r), 1) for r in confusion]
    shares = [[v / row_sums[i] for v in r] for i, r in enumerate(confusion)]
    ax.imshow(shares, cmap="Blues", vmin=0.0, vmax=1.0)
    for i in range(n):
        for j in range(n):
            ax.text(j, i, f"{confusion[i][j]}\n{shares[i][j]:.2f}", ha="center", va="center", fontsize=9,
                    color="white" if shares[i][j] > 0.6 else "black")
    ax.set_xticks(range(n), names, rotation=30, ha="right", fontsize=8)
    ax.set_yticks(range(n), names, fontsize=8)
    ax.set_xlabel("predicted")
    ax.set_ylabel("true")
    ax.set_title(title, fontsize=9)
    fig.tight_layout()
    path = Path(path)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
