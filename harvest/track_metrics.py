"""Multi-object tracking scores of boxes against ground truth: CLEAR-MOT (MOTA, ID switches) and IDF1.

Definitions (CLEAR-MOT: Bernardin & Stiefelhagen 2008; IDF1: Ristani et al. 2016), as used by
``harvest locate --truth`` (docs/locate.md):

- A ground-truth object and a track **match** in a frame when they have the same class and box
  IoU ≥ ``iou`` (0.5).
- **Per-frame correspondence** (CLEAR-MOT): a ground-truth object keeps the track it was last matched
  to while they still match; the remaining objects and tracks are paired by an optimal assignment
  maximising the summed IoU over matching pairs (``scipy.optimize.linear_sum_assignment``).
- **ID switch**: a ground-truth object is matched to a track other than the one it was last matched
  to (in this sequence). **FN**: an object with no track this frame; **FP**: a track with no object.
- ``MOTA = 1 − (FN + FP + IDSW) / GT`` over all frames (GT: object instances); ``MOTP``: mean IoU of
  the per-frame correspondences; ``id_switches_per_100_frames = 100 · IDSW / frames``.
- **IDF1**: within each sequence, ground-truth trajectories and track trajectories are paired one to
  one to maximise the number of frames in which the pair matches (IDTP); ``IDF1 = 2·IDTP / (GT + TR)``
  (TR: track instances), i.e. ``2·IDTP / (2·IDTP + IDFP + IDFN)``.

Identities are local to a sequence (trackers restart per sequence); ids may be any hashable.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Hashable, Sequence

import numpy as np
from scipy.optimize import linear_sum_assignment


@dataclass(frozen=True)
class Box:
    """One object or track instance in a frame: identity, class label, xyxy box (px)."""

    id: Hashable
    cls: Hashable
    box: tuple[float, float, float, float]


Frame = tuple[Sequence[Box], Sequence[Box]]  # (ground truth, tracks) of one frame


def iou_matrix(a: Sequence[Box], b: Sequence[Box]) -> np.ndarray:
    """(len(a), len(b)) box IoU, 0 where the classes differ."""
    out = np.zeros((len(a), len(b)))
    for i, x in enumerate(a):
        for j, y in enumerate(b):
            if x.cls != y.cls:
                continue
            w = min(x.box[2], y.box[2]) - max(x.box[0], y.box[0])
            h = min(x.box[3], y.box[3]) - max(x.box[1], y.box[1])
            inter = max(w, 0.0) * max(h, 0.0)
            area = lambda r: max(r[2] - r[0], 0.0) * max(r[3] - r[1], 0.0)  # noqa: E731
            union = area(x.box) + area(y.box) - inter
            out[i, j] = inter / union if union > 0 else 0.0
    return out


def _assign(iou: np.ndarray, threshold: float) -> list[tuple[int, int]]:
    """Pairs maximising the summed IoU among pairs with IoU ≥ threshold."""
    if iou.size == 0:
        return []
    weight = np.where(iou >= threshold, iou, 0.0)
    rows, cols = linear_sum_assignment(weight, maximize=True)
    return [(int(r), int(c)) for r, c in zip(rows, cols) if iou[r, c] >= threshold]


def tracking_scores(sequences: Sequence[Sequence[Frame]], iou: float = 0.5) -> dict:
    """CLEAR-MOT and IDF1 over ``sequences`` (each a list of frames; module docstring).

    Returns:
        {"frames", "gt", "tracks" (instances), "matches", "fn", "fp", "id_switches",
         "id_switches_per_100_frames", "mota", "motp_iou", "idtp", "idf1", "iou_threshold"};
        the ratios are None when their denominator is 0.
    """
    frames = gt_total = tr_total = matches = fn = fp = switches = idtp = 0
    iou_sum = 0.0
    for sequence in sequences:
        last: dict = {}  # ground-truth id → track id of its last correspondence
        overlap: dict = {}  # (gt id, track id) → frames in which they match (IDF1)
        for truth, tracks in sequence:
            frames += 1
            gt_total, tr_total = gt_total + len(truth), tr_total + len(tracks)
            m = iou_matrix(truth, tracks)
            for i, j in zip(*np.nonzero(m >= iou)):
                key = (truth[i].id, tracks[j].id)
                overlap[key] = overlap.get(key, 0) + 1
            pairs, used_g, used_t = [], set(), set()
            for i, g in enumerate(truth):  # continuity: keep last frame's correspondence while it matches
                j = next((j for j, t in enumerate(tracks) if g.id in last and t.id == last[g.id]), None)
                if j is not None and j not in used_t and m[i, j] >= iou:
                    pairs.append((i, j))
                    used_g.add(i)
                    used_t.add(j)
            rest_g = [i for i in range(len(truth)) if i not in used_g]
            rest_t = [j for j in range(len(tracks)) if j not in used_t]
            for a, b in _assign(m[np.ix_(rest_g, rest_t)], iou):
                pairs.append((rest_g[a], rest_t[b]))
            for i, j in pairs:
                g, t = truth[i].id, tracks[j].id
                switches += g in last and last[g] != t
                last[g] = t
                iou_sum += float(m[i, j])
            matches += len(pairs)
            fn += len(truth) - len(pairs)
            fp += len(tracks) - len(pairs)
        if overlap:  # IDF1: one-to-one trajectories, most frames matched
            gids = sorted({g for g, _ in overlap}, key=repr)
            tids = sorted({t for _, t in overlap}, key=repr)
            weight = np.array([[overlap.get((g, t), 0) for t in tids] for g in gids], float)
            rows, cols = linear_sum_assignment(weight, maximize=True)
            idtp += int(weight[rows, cols].sum())
    ratio = lambda num, den: None if den == 0 else float(num) / den  # noqa: E731
    mota = None if gt_total == 0 else 1.0 - (fn + fp + switches) / gt_total
    return {"frames": frames, "gt": gt_total, "tracks": tr_total, "matches": matches, "fn": fn, "fp": fp,
            "id_switches": switches, "id_switches_per_100_frames": ratio(100 * switches, frames),
            "mota": mota, "motp_iou": ratio(iou_sum, matches), "idtp": idtp,
            "idf1": ratio(2 * idtp, gt_total + tr_total), "iou_threshold": iou}
