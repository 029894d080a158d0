"""A ByteTrack-style multi-object tracker (Zhang et al. 2022, "ByteTrack: Multi-Object Tracking by
Associating Every Detection Box"), written from the paper; numpy only.

Per track a constant-velocity Kalman filter on the box ``(cx, cy, a, h)`` (centre in px, aspect
w/h, height in px) and their velocities. Each frame:

1. predict every track (tracked and lost) one frame ahead;
2. **first association**: high-score detections (``score >= high_score``) ↔ all tracks by IoU of
   the predicted box (a pair needs ``IoU >= match_iou``);
3. **second association**: low-score detections (``low_score <= score < high_score``) ↔ the tracks
   that were tracked in the previous frame and are still unmatched (``IoU >= low_match_iou``) —
   the step that recovers an occluded object whose score dropped, instead of losing its ID;
4. unmatched tracks count a miss and are deleted after ``max_missed`` consecutive misses (a lost
   track keeps its ID meanwhile and is re-found by a high-score detection in step 1, never by a
   low-score one in step 2, as in the paper);
5. unmatched high-score detections with ``score >= new_score`` start new tracks.

Association is greedy on IoU (largest first) rather than the paper's Hungarian assignment: with
the handful of fruit in an arm-camera frame the two agree except on exact ties, and it keeps the
runtime free of a scipy dependency.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Optional

import numpy as np

# Kalman noise, relative to the box height (the paper's SORT/DeepSORT-style parametrisation): a box's
# position is uncertain by about 1/20 of its height, its velocity by 1/160 per frame
STD_POSITION = 1.0 / 20
STD_VELOCITY = 1.0 / 160


def iou_matrix(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """IoU of (N, 4) and (M, 4) xyxy boxes → (N, M)."""
    a, b = np.asarray(a, np.float64).reshape(-1, 4), np.asarray(b, np.float64).reshape(-1, 4)
    if len(a) == 0 or len(b) == 0:
        return np.zeros((len(a), len(b)))
    x1 = np.maximum(a[:, None, 0], b[None, :, 0])
    y1 = np.maximum(a[:, None, 1], b[None, :, 1])
    x2 = np.minimum(a[:, None, 2], b[None, :, 2])
    y2 = np.minimum(a[:, None, 3], b[None, :, 3])
    inter = np.clip(x2 - x1, 0, None) * np.clip(y2 - y1, 0, None)
    area_a = (a[:, 2] - a[:, 0]) * (a[:, 3] - a[:, 1])
    area_b = (b[:, 2] - b[:, 0]) * (b[:, 3] - b[:, 1])
    return inter / np.maximum(area_a[:, None] + area_b[None, :] - inter, 1e-9)


def greedy_match(iou: np.ndarray, min_iou: float) -> list[tuple[int, int]]:
    """Pairs (row, col) taken by decreasing IoU, each row and column once, IoU >= ``min_iou``."""
    pairs = []
    if iou.size == 0:
        return pairs
    order = np.argsort(-iou, axis=None, kind="stable")
    rows, cols = set(), set()
    for flat in order:
        r, c = divmod(int(flat), iou.shape[1])
        if iou[r, c] < min_iou:
            break
        if r not in rows and c not in cols:
            pairs.append((r, c))
            rows.add(r)
            cols.add(c)
    return pairs


def _to_xyah(box: np.ndarray) -> np.ndarray:
    x1, y1, x2, y2 = box
    h = max(y2 - y1, 1e-6)
    return np.array([(x1 + x2) / 2, (y1 + y2) / 2, (x2 - x1) / h, h])


def _to_xyxy(state: np.ndarray) -> np.ndarray:
    cx, cy, a, h = state[:4]
    w = a * h
    return np.array([cx - w / 2, cy - h / 2, cx + w / 2, cy + h / 2])


class KalmanBox:
    """Constant-velocity Kalman filter on ``(cx, cy, a, h, vcx, vcy, va, vh)``; one step = one frame."""

    F = np.eye(8)
    F[:4, 4:] = np.eye(4)
    H = np.eye(4, 8)

    def __init__(self, box: np.ndarray):
        z = _to_xyah(box)
        self.x = np.concatenate([z, np.zeros(4)])
        h = z[3]
        std = [2 * STD_POSITION * h, 2 * STD_POSITION * h, 1e-2, 2 * STD_POSITION * h,
               10 * STD_VELOCITY * h, 10 * STD_VELOCITY * h, 1e-5, 10 * STD_VELOCITY * h]
        self.P = np.diag(np.square(std))

    def predict(self) -> None:
        h = self.x[3]
        q = np.square([STD_POSITION * h, STD_POSITION * h, 1e-2, STD_POSITION * h,
                       STD_VELOCITY * h, STD_VELOCITY * h, 1e-5, STD_VELOCITY * h])
        self.x = self.F @ self.x
        self.P = self.F @ self.P @ self.F.T + np.diag(q)

    def update(self, box: np.ndarray) -> None:
        z = _to_xyah(box)
        h = self.x[3]
        r = np.diag(np.square([STD_POSITION * h, STD_POSITION * h, 1e-1, STD_POSITION * h]))
        s = self.H @ self.P @ self.H.T + r
        gain = self.P @ self.H.T @ np.linalg.inv(s)
        self.x = self.x + gain @ (z - self.H @ self.x)
        self.P = (np.eye(8) - gain @ self.H) @ self.P

    @property
    def box(self) -> np.ndarray:
        return _to_xyxy(self.x)


@dataclass
class Track:
    """One tracked object: its ID, filter, consecutive misses and the detection it matched this frame."""

    track_id: int
    kalman: KalmanBox
    missed: int = 0
    hits: int = 1
    detection: Optional[int] = None  # index into this frame's detections, None when missed


@dataclass
class ByteTracker:
    """Two-stage IoU tracker (module docstring). Thresholds on the detector's score in [0, 1].

    Args:
        high_score: detections at or above are associated first and may start tracks.
        low_score: detections below are ignored; between the two they only extend existing tracks.
        new_score: a new track needs at least this score (default ``high_score``).
        match_iou: least IoU of a first-stage pair; low_match_iou: of a second-stage pair.
        max_missed: frames a track survives without a detection (then its ID is dropped).
    """

    high_score: float = 0.5
    low_score: float = 0.1
    new_score: Optional[float] = None
    match_iou: float = 0.2
    low_match_iou: float = 0.5
    max_missed: int = 30
    tracks: list = field(default_factory=list)
    next_id: int = 1

    def update(self, boxes: np.ndarray, scores: np.ndarray) -> list[Optional[int]]:
        """Advance one frame. ``boxes``: (N, 4) xyxy px; ``scores``: (N,). Returns each detection's
        track ID (None: unassociated — a low-score detection that matched nothing, or below ``low_score``)."""
        boxes = np.asarray(boxes, np.float64).reshape(-1, 4)
        scores = np.asarray(scores, np.float64).reshape(-1)
        for track in self.tracks:
            track.kalman.predict()
            track.detection = None
        assigned: list[Optional[int]] = [None] * len(boxes)
        high = [i for i in range(len(boxes)) if scores[i] >= self.high_score]
        low = [i for i in range(len(boxes)) if self.low_score <= scores[i] < self.high_score]
        # stage 1: high-score detections against every track (tracked or lost)
        pool = list(self.tracks)
        predicted = np.array([t.kalman.box for t in pool]).reshape(-1, 4)
        matched_tracks = set()
        for ti, di in greedy_match(iou_matrix(predicted, boxes[high]), self.match_iou):
            self._hit(pool[ti], high[di], boxes, assigned)
            matched_tracks.add(ti)
        unmatched_high = [d for d in high if assigned[d] is None]
        # stage 2: low-score detections against tracks that were tracked last frame and are still free
        free = [ti for ti, t in enumerate(pool) if ti not in matched_tracks and t.missed == 0]
        if free and low:
            iou = iou_matrix(predicted[free], boxes[low])
            for fi, di in greedy_match(iou, self.low_match_iou):
                self._hit(pool[free[fi]], low[di], boxes, assigned)
                matched_tracks.add(free[fi])
        for ti, track in enumerate(pool):
            if ti not in matched_tracks:
                track.missed += 1
        self.tracks = [t for t in self.tracks if t.missed <= self.max_missed]
        threshold = self.high_score if self.new_score is None else self.new_score
        for d in unmatched_high:
            if scores[d] >= threshold:
                track = Track(self.next_id, KalmanBox(boxes[d]), detection=d)
                self.next_id += 1
                self.tracks.append(track)
                assigned[d] = track.track_id
        return assigned

    @staticmethod
    def _hit(track: Track, index: int, boxes: np.ndarray, assigned: list) -> None:
        track.kalman.update(boxes[index])
        track.missed = 0
        track.hits += 1
        track.detection = index
        assigned[index] = track.track_id
