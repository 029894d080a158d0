"""``harvest eval slip``: per-class P/R/F1 beside the paper's, the confusion matrix, the
two-consecutive rule per episode, and the paper's probability figure for each sequence.

Which windows are scored (``split``):
- ``val``: the validation windows of the run that trained the checkpoint, rebuilt from the stored
  config and seed (needs the same CSV, checked by its fingerprint);
- ``all``: every window of every sequence in the CSV (a held-out file);
- ``auto`` (default): ``val`` when the CSV is the training CSV, else ``all``.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from harvest.datasets.slip import (CLASS_NAMES, NUM_CLASSES, SlipSequence, make_windows, read_slip_csv,
                                   resolve_slip_csv)
from harvest.engine.config import run_config
from harvest.errors import HarvestError

SPLITS = ("auto", "val", "all")
ACTIONS = {1: "regrasp", 2: "abort"}


def first_alarm(predicted: np.ndarray) -> tuple[int, int] | None:
    """The runtime's two-consecutive rule on a run of per-frame predictions (SPEC §5).

    Returns ``(index, class)`` of the first prediction that completes two consecutive equal
    non-normal classes (1 → retract and regrasp, 2 → abort), or None when the rule never fires.
    """
    for i in range(1, len(predicted)):
        if predicted[i] == predicted[i - 1] and predicted[i] != 0:
            return i, int(predicted[i])
    return None


@dataclass
class EpisodeTrace:
    """One sequence's predictions, one entry per window (indexed by the window's last frame)."""

    sequence: SlipSequence
    frames: np.ndarray        # (N,) frame number at which each prediction is made
    probabilities: np.ndarray  # (N, 3)
    alarm: tuple[int, int] | None  # (frame number, class) where the rule fires

    @property
    def onset(self) -> int | None:
        """First frame whose true state is not normal (None for all-normal sequences)."""
        bad = np.flatnonzero(self.sequence.labels > 0)
        return int(self.sequence.frames[bad[0]]) if bad.size else None


def trace_sequence(model, seq: SlipSequence, mean, std, window: int, horizon: int, rule: str) -> EpisodeTrace:
    """Run the model over every window of one sequence and apply the two-consecutive rule."""
    from harvest.classifiers.slip import probabilities

    w = make_windows([seq], window, horizon, rule)
    probs = probabilities(model, w.features, mean, std)
    frames = seq.frames[w.end]
    alarm = first_alarm(probs.argmax(-1)) if len(w) else None
    return EpisodeTrace(seq, frames, probs, (int(frames[alarm[0]]), alarm[1]) if alarm else None)


def plot_trace(trace: EpisodeTrace, path: Path, horizon: int) -> Path:
    """The paper's figure: three class probabilities over frames, the true state, the rule's frame."""
    from harvest.engine.plots import _pyplot

    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(7.0, 3.2))
    colours = ("tab:green", "tab:orange", "tab:red")
    seq = trace.sequence
    # shade the true per-frame state behind the curves
    for frame, label in zip(seq.frames, seq.labels):
        if label > 0:
            ax.axvspan(frame - 0.5, frame + 0.5, color=colours[label], alpha=0.12, linewidth=0)
    for c in range(NUM_CLASSES):
        ax.plot(trace.frames, trace.probabilities[:, c], marker=".", color=colours[c], label=f"P({CLASS_NAMES[c]})")
    ax.step(seq.frames, seq.labels / 2.0, where="mid", color="black", linewidth=1.0, linestyle=":",
            label="true state (0, ½, 1 = normal, slipping, slipped)")
    if trace.alarm is not None:
        frame, cls = trace.alarm
        ax.axvline(frame, color=colours[cls], linestyle="--", linewidth=1.4)
        ax.text(frame, 1.03, f"{ACTIONS[cls]} @ {frame}", color=colours[cls], ha="center", fontsize=8)
    ax.set_ylim(-0.05, 1.12)
    ax.set_xlabel(f"frame (a prediction at frame t covers frames t+1..t+{horizon})")
    ax.set_ylabel("probability")
    ax.set_title(f"sequence {seq.name}", fontsize=9)
    ax.legend(fontsize=7, loc="center left", bbox_to_anchor=(1.0, 0.5))
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def _safe_name(name: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.-]+", "_", name)[:80] or "sequence"


def default_plot_dir(weights: Path, out: Path | None) -> Path:
    """Beside ``--out`` when given, else in the run folder of the weights (``<run>/eval/``)."""
    if out is not None:
        return out.parent / f"{out.stem}_sequences"
    if weights.parent.name == "weights":
        return weights.parent.parent / "eval"
    return Path("runs") / "slip" / "eval"


def evaluate_slip(weights: str | Path, data: str | Path, *, split: str = "auto", out: str | Path | None = None,
                  plots: str | Path | None = None, max_plots: int = 12) -> tuple[list, dict]:
    """Score a slip checkpoint on a SlipData CSV.

    Args:
        weights: a ``train slip`` checkpoint (``best.pt`` / ``last.pt``).
        data: SlipData CSV.
        split: ``auto`` | ``val`` | ``all`` (module docstring).
        out: the table file the CLI will write (only used to place the plots beside it).
        plots: folder for the per-sequence PNGs (default :func:`default_plot_dir`); ``max_plots``
            sequences are drawn, 0 draws none.

    Returns:
        (tables, info): the per-class, confusion and episode tables, and ``{"metrics", "split",
        "plots", "plot_dir"}``.
    """
    from harvest.classifiers.slip import probabilities
    from harvest.classifiers.train_slip import data_fingerprint, prepare_data
    from harvest.engine.checkpoint import build_from_checkpoint, load_checkpoint
    from harvest.engine.metrics import classification_metrics

    if split not in SPLITS:
        raise HarvestError(f"unknown --split '{split}'; use one of {', '.join(SPLITS)}")
    weights, data = Path(weights), Path(data)
    ckpt = load_checkpoint(weights, expect={"task": "slip"})
    extra = ckpt.get("extra") or {}
    if "mean" not in extra or "std" not in extra:
        raise HarvestError("checkpoint lacks the feature standardisation (extra.mean/std); use a checkpoint "
                           "written by 'harvest train slip'", weights)
    model = build_from_checkpoint(ckpt, weights)
    mean = np.asarray(extra["mean"], np.float32)
    std = np.asarray(extra["std"], np.float32)
    window, horizon, rule = int(extra["window"]), int(extra["horizon"]), str(extra["label_rule"])
    data = resolve_slip_csv(data)
    same_data = data_fingerprint(data) == ckpt.get("data_fingerprint")
    if split == "val" and not same_data:
        raise HarvestError("--split val needs the CSV this model was trained on (its contents differ); pass "
                           "that CSV or use --split all", data)
    used = "val" if (split == "val" or (split == "auto" and same_data)) else "all"
    sequences = read_slip_csv(data)
    if used == "val":
        parts = prepare_data(data, run_config(ckpt))
        windows = parts.val
        plot_names = set(parts.val_sequences)
        what = ("validation windows of the training run (paper protocol: they include copies of training "
                "windows)" if extra.get("paper_protocol") else "windows of the validation sequences")
    else:
        windows = make_windows(sequences, window, horizon, rule)
        plot_names = {s.name for s in sequences}
        what = "every window of every sequence in the CSV"
    if len(windows) == 0:
        raise HarvestError(f"no windows of {window}+{horizon} frames in this CSV; sequences are too short", data)
    probs = probabilities(model, windows.features, mean, std)
    metrics = classification_metrics(windows.labels, probs.argmax(-1), NUM_CLASSES)

    traces = [trace_sequence(model, s, mean, std, window, horizon, rule) for s in sequences
              if s.name in plot_names and len(s) >= window + horizon]
    plot_dir = Path(plots) if plots is not None else default_plot_dir(weights, Path(out) if out else None)
    written = []
    if max_plots > 0 and traces:
        plot_dir.mkdir(parents=True, exist_ok=True)
        for trace in traces[:max_plots]:
            written.append(plot_trace(trace, plot_dir / f"seq_{_safe_name(trace.sequence.name)}.png", horizon))
    tables = [per_class_table(metrics, what, len(windows)), confusion_table(metrics), episode_table(traces)]
    return tables, {"metrics": metrics, "split": used, "plots": written, "plot_dir": plot_dir}


def per_class_table(metrics: dict, what: str, n_windows: int):
    """Per-class P/R/F1 measured beside the paper's (paper_tables.yaml ``slip_classifier``)."""
    from harvest.engine.tables import Table
    from harvest.reference import paper_tables

    paper = paper_tables()["slip_classifier"]["per_class"]
    rows = []
    for c in range(NUM_CLASSES):
        m, p = metrics["per_class"][str(c)], paper[c]
        rows.append([f"{c} {CLASS_NAMES[c]}", m["P"], m["R"], m["F1"], p["P"], p["R"], p["F1"], m["support"]])
    macro = metrics["macro"]
    paper_macro = [float(np.mean([paper[c][k] for c in range(NUM_CLASSES)])) for k in ("P", "R", "F1")]
    rows.append(["macro", macro["P"], macro["R"], macro["F1"], *paper_macro, metrics["n"]])
    measured = {str(c): {k: metrics["per_class"][str(c)][k] for k in ("P", "R", "F1")} for c in range(NUM_CLASSES)}
    measured.update({"accuracy": metrics["accuracy"], "macro_F1": macro["F1"], "confusion": metrics["confusion"],
                     "support": {str(c): metrics["per_class"][str(c)]["support"] for c in range(NUM_CLASSES)}})
    data = {"measured": measured,
            "paper": {str(c): dict(paper[c]) for c in range(NUM_CLASSES)}}
    notes = [f"scored on {n_windows} {what}", f"accuracy {metrics['accuracy']:.3f}"]
    return Table("slip classifier: per-class P/R/F1 (measured | paper)",
                 ["class", "P", "R", "F1", "paper P", "paper R", "paper F1", "windows"], rows, notes, data)


def confusion_table(metrics: dict):
    from harvest.engine.tables import Table

    cm = metrics["confusion"]
    rows = [[f"{c} {CLASS_NAMES[c]}", *cm[c]] for c in range(NUM_CLASSES)]
    return Table("slip classifier: confusion matrix (rows true, columns predicted)",
                 ["true \\ predicted", *CLASS_NAMES], rows, data={"confusion": cm})


def episode_table(traces: list[EpisodeTrace]):
    """Per kind of episode (worst true state): how often the rule fires, which action, how early.

    Lead = true onset frame − alarm frame: positive means the rule fired before the fruit started
    to slip (the point of predicting the next 3 frames).
    """
    from harvest.engine.tables import Table

    rows, data = [], {}
    for worst in range(NUM_CLASSES):
        group = [t for t in traces if int(t.sequence.labels.max()) == worst]
        if not group:
            continue
        actions = [t.alarm[1] if t.alarm else 0 for t in group]
        leads = [t.onset - t.alarm[0] for t in group if t.alarm and t.onset is not None]
        entry = {"sequences": len(group), "no_action": actions.count(0), "regrasp": actions.count(1),
                 "abort": actions.count(2), "mean_lead_frames": float(np.mean(leads)) if leads else None}
        data[CLASS_NAMES[worst]] = entry
        rows.append([f"reaches {CLASS_NAMES[worst]}", entry["sequences"], entry["no_action"], entry["regrasp"],
                     entry["abort"], entry["mean_lead_frames"]])
    return Table("slip classifier: two-consecutive rule per episode",
                 ["episode", "sequences", "no action", "regrasp", "abort", "mean lead (frames)"], rows,
                 ["first firing of two consecutive equal non-normal predictions; lead = onset frame - firing frame"],
                 data)
