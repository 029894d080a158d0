"""Scoring the grasp classifier: per-class P/R/F1, accuracy and confusion, beside the paper's values."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch
from torch.utils.data import DataLoader

from harvest.datasets.grasp import GRASP_NAMES, GraspDataset, load_split
from harvest.engine.metrics import classification_metrics
from harvest.engine.tables import Table


@torch.no_grad()
def predict_labels(model: torch.nn.Module, loader: DataLoader, device: torch.device) -> tuple[np.ndarray, np.ndarray]:
    """(true labels, predicted labels), int64 arrays of shape (N,), for every item of ``loader``."""
    model.eval()
    truth, predicted = [], []
    for images, labels in loader:
        logits = model(images.to(device, non_blocking=True))
        predicted.append(logits.argmax(1).cpu())
        truth.append(torch.as_tensor(labels))
    return torch.cat(truth).numpy(), torch.cat(predicted).numpy()


def score_loader(model: torch.nn.Module, loader: DataLoader, device: torch.device) -> dict:
    """:func:`harvest.engine.metrics.classification_metrics` of ``model`` on ``loader``."""
    truth, predicted = predict_labels(model, loader, device)
    return classification_metrics(truth, predicted, len(GRASP_NAMES))


def grasp_table(measured: dict, source: str) -> Table:
    """The paper's layout: one row per class (P, R, F1 measured | paper), accuracy, confusion in notes."""
    from harvest.reference import paper_tables

    paper = paper_tables()["grasp_classifier"]["per_class"]
    rows = []
    for c, name in enumerate(GRASP_NAMES):
        m, p = measured["per_class"][str(c)], paper.get(c) or paper.get(str(c))
        rows.append([f"{c} {name}", m["P"], m["R"], m["F1"], p["P"], p["R"], p["F1"], m["support"]])
    rows.append(["accuracy", measured["accuracy"], None, None, None, None, None, measured["n"]])
    confusion = measured["confusion"]
    notes = [f"scored on {source}",
             "confusion (rows true, columns predicted: ripe, empty, unripe): "
             + "; ".join(f"{GRASP_NAMES[i]} {row}" for i, row in enumerate(confusion))]
    data = {"measured": {**{str(c): {k: measured["per_class"][str(c)][k] for k in ("P", "R", "F1")}
                            for c in range(len(GRASP_NAMES))},
                         "accuracy": measured["accuracy"], "confusion": confusion,
                         "support": {str(c): measured["per_class"][str(c)]["support"]
                                     for c in range(len(GRASP_NAMES))}},
            "paper": {str(c): dict(paper.get(c) or paper.get(str(c))) for c in range(len(GRASP_NAMES))}}
    return Table(title="Grasp classifier (MobileNetV3-Small) on GraspData",
                 columns=["class", "P", "R", "F1", "P paper", "R paper", "F1 paper", "images"],
                 rows=rows, notes=notes, data=data)


def evaluate_grasp(weights: str | Path, data: str | Path, split: str = "val", batch: int = 64,
                   device: str = "cpu", confusion_png: str | Path | None = None) -> Table:
    """Score checkpoint ``weights`` on ``data/<split>`` (or on ``data`` itself if it holds class folders).

    Returns:
        The result :class:`~harvest.engine.tables.Table`; ``data`` payload keys "measured"/"paper".
    """
    from harvest.engine.checkpoint import build_from_checkpoint, checkpoint_entry, load_checkpoint
    from harvest.engine.device import select_device
    from harvest.engine.plots import plot_confusion

    ckpt = load_checkpoint(weights, expect={"task": "grasp", "num_classes": len(GRASP_NAMES)})
    dev = select_device(device)
    model = build_from_checkpoint(ckpt, weights).to(dev)
    data = Path(data)
    if not (data / split).is_dir() and _holds_classes(data):  # a split folder passed directly
        root, name = data.parent, data.name
    else:
        root, name = data, split
    found = load_split(root, name)
    imgsz = int(checkpoint_entry(ckpt, weights, "config.train.imgsz"))
    loader = DataLoader(GraspDataset(found, imgsz, augment_cfg=None, cache=False), batch_size=batch)
    measured = score_loader(model, loader, dev)
    if confusion_png is not None:
        plot_confusion(measured["confusion"], GRASP_NAMES, confusion_png)
    return grasp_table(measured, f"{root / name} ({len(found.files)} images, imgsz {imgsz})")


def _holds_classes(folder: Path) -> bool:
    from harvest.datasets.grasp import CLASS_FOLDERS

    return folder.is_dir() and any((folder / name).is_dir() for name in CLASS_FOLDERS)
