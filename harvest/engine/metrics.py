"""Classification metrics shared by the grasp and slip classifiers (equal to sklearn's report).

Conventions: classes are ``0..num_classes-1``; the confusion matrix has rows = true class and
columns = predicted class; a precision/recall/F1 whose denominator is 0 is 0.0 (sklearn's
``zero_division`` default outcome).
"""

from __future__ import annotations

from typing import Sequence

import numpy as np


def confusion_matrix(y_true: Sequence[int], y_pred: Sequence[int], num_classes: int) -> np.ndarray:
    """Counts, int64 array of shape (num_classes, num_classes): [true, predicted]."""
    t = np.asarray(y_true, dtype=np.int64).ravel()
    p = np.asarray(y_pred, dtype=np.int64).ravel()
    if t.shape != p.shape:
        raise ValueError(f"y_true has {t.size} labels, y_pred {p.size}")
    if t.size and (t.min() < 0 or p.min() < 0 or t.max() >= num_classes or p.max() >= num_classes):
        raise ValueError(f"labels must lie in 0..{num_classes - 1}")
    return np.bincount(t * num_classes + p, minlength=num_classes * num_classes).reshape(num_classes, num_classes)


def _safe_div(num: np.ndarray, den: np.ndarray) -> np.ndarray:
    out = np.zeros_like(num, dtype=np.float64)
    np.divide(num, den, out=out, where=den > 0)
    return out


def metrics_from_confusion(confusion: np.ndarray) -> dict:
    """Per-class P/R/F1/support, accuracy and macro/weighted averages from a confusion matrix.

    Returns:
        ``{"per_class": {"0": {"P", "R", "F1", "support"}, ...}, "accuracy", "macro": {"P","R","F1"},
        "weighted": {...}, "confusion": [[...]], "n"}``; class keys are strings as in the paper tables.
    """
    cm = np.asarray(confusion, dtype=np.int64)
    tp = np.diag(cm).astype(np.float64)
    predicted = cm.sum(axis=0).astype(np.float64)
    support = cm.sum(axis=1).astype(np.float64)
    precision = _safe_div(tp, predicted)
    recall = _safe_div(tp, support)
    f1 = _safe_div(2 * precision * recall, precision + recall)
    total = float(cm.sum())
    per_class = {str(c): {"P": float(precision[c]), "R": float(recall[c]), "F1": float(f1[c]),
                          "support": int(support[c])} for c in range(cm.shape[0])}
    weights = support / total if total > 0 else np.zeros_like(support)
    return {
        "per_class": per_class,
        "accuracy": float(tp.sum() / total) if total > 0 else 0.0,
        "macro": {"P": float(precision.mean()), "R": float(recall.mean()), "F1": float(f1.mean())},
        "weighted": {"P": float((precision * weights).sum()), "R": float((recall * weights).sum()),
                     "F1": float((f1 * weights).sum())},
        "confusion": cm.tolist(),
        "n": int(total),
    }


def classification_metrics(y_true: Sequence[int], y_pred: Sequence[int], num_classes: int) -> dict:
    """:func:`metrics_from_confusion` of the labels; see there for the returned keys."""
    return metrics_from_confusion(confusion_matrix(y_true, y_pred, num_classes))
