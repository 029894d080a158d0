"""The pictures a detection user checks first, drawn headless (matplotlib Agg) by training and ``eval srrnet``.

Written into one folder (a run folder, or ``eval srrnet --plots DIR``), ultralytics' file names:

- ``BoxPR_curve.png``, ``BoxF1_curve.png``, ``BoxP_curve.png``, ``BoxR_curve.png`` and the same with
  ``Mask``: per class (and the mean over classes) at IoU 0.5 — the interpolated precision–recall curve
  (legend: AP50) and F1 / precision / recall against the confidence threshold
  (:meth:`~harvest.srrnet.metrics.DetectionEvaluator.curves`).
- ``confusion_matrix.png``: the detection confusion matrix with a background row and column
  (:func:`~harvest.srrnet.metrics.detection_confusion`: score ≥ 0.25, box IoU ≥ 0.45, rows true).
- ``labels.jpg`` (training, train split): instances per class, box centres, box widths × heights
  (normalised) and the ripeness histogram of the labels.
- ``val_batch0_labels.jpg`` / ``val_batch0_pred.jpg``: the first 16 scored images with their labels
  (polygons) and with the predictions of score ≥ 0.25 (masks, boxes, class, score, ripeness).
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Sequence

import numpy as np

from harvest.engine.durable import durable_write_bytes
from harvest.engine.plots import CONFUSION_PNG, _pyplot, plot_confusion

MOSAIC_IMAGES = 16
MOSAIC_TILE = 256  # px, longest side of one tile
PRED_CONF = 0.25  # predictions drawn in the mosaic
COLOURS = [(230, 60, 60), (60, 120, 230), (60, 190, 90), (230, 160, 40), (160, 80, 200), (40, 190, 200)]


def plot_curves(curves: dict, out_dir: str | Path) -> list[Path]:
    """Box/Mask PR, F1, P and R curve PNGs from ``DetectionEvaluator.curves()``; returns the paths."""
    plt = _pyplot()
    out_dir = Path(out_dir)
    written = []
    conf, recall_points = curves["conf"], curves["recall_points"]
    for kind, prefix in (("box", "Box"), ("mask", "Mask")):
        per_class = curves.get(kind)
        if not per_class:
            continue
        # PR: precision against recall, AP50 in the legend
        fig, ax = plt.subplots(figsize=(6, 5))
        for name, c in per_class.items():
            ax.plot(recall_points, c["pr"], linewidth=1.2, label=f"{name} {c['ap50']:.3f}")
        mean_pr = np.mean([c["pr"] for c in per_class.values()], axis=0)
        ax.plot(recall_points, mean_pr, linewidth=2.5, color="navy",
                label=f"all classes {float(mean_pr.mean()):.3f} AP50")
        _axes(ax, "recall", "precision", f"{kind} precision–recall (IoU 0.5)")
        written.append(_save(fig, plt, out_dir / f"{prefix}PR_curve.png"))
        for key, label, file in (("f1", "F1", "F1"), ("precision", "precision", "P"), ("recall", "recall", "R")):
            fig, ax = plt.subplots(figsize=(6, 5))
            for name, c in per_class.items():
                ax.plot(conf, c[key], linewidth=1.2, label=name)
            mean = np.mean([c[key] for c in per_class.values()], axis=0)
            best = int(np.argmax(mean))
            ax.plot(conf, mean, linewidth=2.5, color="navy",
                    label=f"all classes {mean[best]:.2f} at {conf[best]:.3f}")
            _axes(ax, "confidence", label, f"{kind} {label}–confidence (IoU 0.5)")
            written.append(_save(fig, plt, out_dir / f"{prefix}{file}_curve.png"))
    return written


def _axes(ax, xlabel: str, ylabel: str, title: str) -> None:
    ax.set_xlim(0, 1)
    ax.set_ylim(0, 1.02)
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.set_title(title, fontsize=10)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, loc="lower left" if ylabel == "precision" and xlabel == "recall" else "best")


def _save(fig, plt, path: Path) -> Path:
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


def plot_detection_confusion(matrix: np.ndarray, names: Sequence[str], out_dir: str | Path) -> Path:
    """``confusion_matrix.png`` with the background class last (rows true, columns predicted)."""
    return plot_confusion(matrix.tolist(), list(names) + ["background"], Path(out_dir) / CONFUSION_PNG,
                          title="detection confusion (score ≥ 0.25, box IoU ≥ 0.45; rows true, columns predicted)")


def plot_labels(entries, names: Sequence[str], path: str | Path) -> Path:
    """``labels.jpg``: instances per class, box centres, box sizes (normalised) and the ripeness histogram."""
    from harvest.datasets.transforms import tight_boxes

    plt = _pyplot()
    classes, boxes, ripeness = [], [], []
    for entry in entries:
        if not len(entry.rows.classes):
            continue
        polygons = [p.astype(np.float64) for p in entry.rows.polygons]
        boxes.append(tight_boxes(polygons))
        classes.append(entry.rows.classes)
        ripeness.append(entry.rows.ripeness)
    cls = np.concatenate(classes) if classes else np.zeros(0, np.int64)
    box = np.concatenate(boxes) if boxes else np.zeros((0, 4))
    ripe = np.concatenate(ripeness) if ripeness else np.zeros(0)
    fig, axes = plt.subplots(2, 2, figsize=(9, 8))
    counts = np.bincount(cls, minlength=len(names))
    axes[0, 0].bar(range(len(names)), counts, color=[np.array(COLOURS[i % len(COLOURS)]) / 255 for i in range(len(names))])
    axes[0, 0].set_xticks(range(len(names)), names)
    axes[0, 0].set_ylabel("instances")
    axes[0, 0].set_title(f"{len(cls)} instances in {len(entries)} images", fontsize=10)
    for k, name in enumerate(names):
        sel = cls == k
        colour = np.array(COLOURS[k % len(COLOURS)]) / 255
        centres = (box[sel, :2] + box[sel, 2:]) / 2
        axes[0, 1].scatter(centres[:, 0], centres[:, 1], s=4, alpha=0.5, color=colour, label=name)
        axes[1, 0].scatter(box[sel, 2] - box[sel, 0], box[sel, 3] - box[sel, 1], s=4, alpha=0.5, color=colour,
                           label=name)
    axes[0, 1].set(xlim=(0, 1), ylim=(1, 0), xlabel="x", ylabel="y", title="box centres (normalised)")
    axes[1, 0].set(xlim=(0, 1), ylim=(0, 1), xlabel="width", ylabel="height", title="box sizes (normalised)")
    for ax in (axes[0, 1], axes[1, 0]):
        ax.legend(fontsize=8, markerscale=3)
    known = ripe[np.isfinite(ripe)]
    axes[1, 1].hist(known, bins=20, range=(0, 1), color="indianred")
    axes[1, 1].set(xlabel="ripeness", ylabel="instances", title=f"ripeness of {len(known)} labelled instances")
    for ax in axes.ravel():
        ax.title.set_fontsize(10)
    return _save(fig, plt, Path(path))


def _tile(image: np.ndarray) -> tuple[np.ndarray, float]:
    import cv2

    scale = MOSAIC_TILE / max(image.shape[:2])
    size = (max(1, round(image.shape[1] * scale)), max(1, round(image.shape[0] * scale)))
    tile = cv2.resize(image, size, interpolation=cv2.INTER_AREA)
    canvas = np.full((MOSAIC_TILE, MOSAIC_TILE, 3), 114, np.uint8)
    canvas[: tile.shape[0], : tile.shape[1]] = tile
    return canvas, scale


def _label(canvas: np.ndarray, text: str, x: float, y: float, colour) -> None:
    import cv2

    x, y = int(max(0, x)), int(max(10, y))
    cv2.putText(canvas, text, (x, y - 2), cv2.FONT_HERSHEY_SIMPLEX, 0.35, (0, 0, 0), 2, cv2.LINE_AA)
    cv2.putText(canvas, text, (x, y - 2), cv2.FONT_HERSHEY_SIMPLEX, 0.35, colour, 1, cv2.LINE_AA)


def _draw_labels(image: np.ndarray, gt: dict, names: Sequence[str]) -> np.ndarray:
    import cv2

    canvas, scale = _tile(image)
    for polygon, cls, ripeness in zip(gt["polygons"], gt["classes"], gt["ripeness"]):
        colour = COLOURS[int(cls) % len(COLOURS)]
        points = np.round(np.asarray(polygon) * scale).astype(np.int32)
        cv2.polylines(canvas, [points], True, colour, 1, cv2.LINE_AA)
        x, y = points[:, 0].min(), points[:, 1].min()
        text = names[int(cls)] + ("" if not np.isfinite(ripeness) else f" r{float(ripeness):.2f}")
        _label(canvas, text, x, y, colour)
    return canvas


def _draw_predictions(image: np.ndarray, pred: dict, names: Sequence[str]) -> np.ndarray:
    import cv2

    shaded = image.copy()
    keep = [i for i, s in enumerate(pred["scores"]) if s >= PRED_CONF]
    masks = pred.get("masks")
    for i in keep:
        if masks is not None:
            colour = np.array(COLOURS[int(pred["classes"][i]) % len(COLOURS)], np.float32)
            m = np.asarray(masks[i], bool)
            shaded[m] = (0.55 * shaded[m] + 0.45 * colour).astype(np.uint8)
    canvas, scale = _tile(shaded)
    for i in keep:
        cls = int(pred["classes"][i])
        colour = COLOURS[cls % len(COLOURS)]
        x1, y1, x2, y2 = (np.asarray(pred["boxes"][i], np.float64) * scale).round().astype(int)
        cv2.rectangle(canvas, (x1, y1), (x2, y2), colour, 1)
        ripeness = pred.get("ripeness")
        r = float(ripeness[i]) if ripeness is not None else math.nan
        _label(canvas, f"{names[cls]} {float(pred['scores'][i]):.2f}" + ("" if not np.isfinite(r) else f" r{r:.2f}"),
               x1, y1, colour)
    return canvas


def _mosaic(tiles: list[np.ndarray]) -> np.ndarray:
    cols = math.ceil(math.sqrt(len(tiles)))
    rows = math.ceil(len(tiles) / cols)
    out = np.full((rows * MOSAIC_TILE, cols * MOSAIC_TILE, 3), 255, np.uint8)
    for k, tile in enumerate(tiles):
        r, c = divmod(k, cols)
        out[r * MOSAIC_TILE:(r + 1) * MOSAIC_TILE, c * MOSAIC_TILE:(c + 1) * MOSAIC_TILE] = tile
    return out


def plot_val_mosaics(samples: list[tuple[Path, dict, dict]], names: Sequence[str], out_dir: str | Path) -> list[Path]:
    """``val_batch0_labels.jpg`` and ``val_batch0_pred.jpg`` from ``(image path, gt, prediction)`` triples
    (the evaluator's ``gt`` / ``pred`` dicts, original pixels)."""
    import cv2

    from harvest.datasets.images import read_image

    if not samples:
        return []
    images = [read_image(path) for path, _, _ in samples]
    paths = []
    for suffix, draw in (("labels", lambda k: _draw_labels(images[k], samples[k][1], names)),
                         ("pred", lambda k: _draw_predictions(images[k], samples[k][2], names))):
        mosaic = _mosaic([draw(k) for k in range(len(samples))])
        path = Path(out_dir) / f"val_batch0_{suffix}.jpg"
        ok, buffer = cv2.imencode(".jpg", cv2.cvtColor(mosaic, cv2.COLOR_RGB2BGR), [cv2.IMWRITE_JPEG_QUALITY, 90])
        if not ok:
            raise RuntimeError(f"could not encode {path}")
        durable_write_bytes(path, buffer.tobytes())
        paths.append(path)
    return paths


def write_eval_plots(evaluator, samples: list, names: Sequence[str], out_dir: str | Path) -> list[Path]:
    """Every evaluation plot of this module into ``out_dir`` (created if missing)."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    written = plot_curves(evaluator.curves(), out_dir)
    written.append(plot_detection_confusion(evaluator.confusion, names, out_dir))
    written += plot_val_mosaics(samples, names, out_dir)
    return written
