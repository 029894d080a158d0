"""From an RGB-D frame to the relative error: detections → tracks → 3-D points → target → Δ → decision
(SPEC §3, §3.1). numpy + OpenCV only; the model plugs in as a callable.

Per frame (:meth:`Locator.step`):

1. the detector's output (:class:`FrameDetections`: boxes, classes, scores, masks, ripeness);
2. strawberries with ``ripeness >= ripe_threshold`` are tracked (:class:`~harvest.runtime.tracker.ByteTracker`);
   unripe fruit are reported but never tracked or targeted (the paper tracks only ripe fruit);
3. the gripper (class ``hand``): the highest-score hand detection, tracked as one track of its own
   tracker (its ID only moves when the gripper is lost for longer than ``max_missed`` frames);
4. every instance's point (:func:`~harvest.runtime.points.instance_point`): camera and arm frame, mm;
5. the target: among ripe tracks matched in this frame and having a point, the one with the
   **minimal height** (arm z; the paper's harvest order) — or with ``order="nearest"`` the one
   nearest to the gripper in arm x–y. Once chosen, the target stays the same track (a cycle picks
   one fruit; re-sorting every frame would jump between two fruit at similar heights) until it has
   gone unseen for more than ``lock_missed`` frames;
6. with both a target point ``p`` and a gripper point ``e`` in this frame: ``Δ = p − e`` and the
   decision of :func:`~harvest.runtime.compensation.compensate` (tolerance, kx, ky, trigger).

:class:`PerceptionSource` turns a stream of frames into the controller's ``target()`` /
``gripper()`` readings with capture stamps: "recognised and tracked" = a target track and the
gripper track matched in the same frame, both with a valid depth.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Callable, Optional, Sequence

import numpy as np

from harvest.runtime.camera import Camera
from harvest.runtime.compensation import TRIGGERS, compensate
from harvest.runtime.perception import Reading
from harvest.runtime.points import POINT_FROM, instance_point
from harvest.runtime.tracker import ByteTracker

ORDERS = ("min_height", "nearest")


@dataclass
class FrameDetections:
    """One frame's detections in its pixels.

    Attributes:
        boxes: (N, 4) xyxy px. classes: (N,) int. scores: (N,) in [0, 1].
        masks: (N, H, W) bool, or None for a box-only detector.
        ripeness: (N,) float, NaN where unknown (the hand).
    """

    boxes: np.ndarray
    classes: np.ndarray
    scores: np.ndarray
    masks: Optional[np.ndarray]
    ripeness: np.ndarray

    def __len__(self) -> int:
        return int(len(self.scores))

    @classmethod
    def empty(cls) -> "FrameDetections":
        return cls(np.zeros((0, 4)), np.zeros(0, np.int64), np.zeros(0), None, np.zeros(0))


@dataclass(frozen=True)
class LocateSettings:
    """Rules of the bridge. Lengths in mm; scores and ripeness dimensionless.

    Attributes:
        ripe_threshold: ripeness at or above is ripe (SRR-Net's ``postprocess.ripe_threshold``).
        order: ``min_height`` (paper) or ``nearest`` (to the gripper, x–y).
        tolerance_mm, kx, ky, trigger: the compensation rule (SPEC §3).
        point_from: ``centroid`` (mask centroid, SPEC Decision) or ``box`` (box centre).
        strawberry_class, hand_class: class ids of the detector.
        high_score, low_score, max_missed: tracker thresholds (see :class:`ByteTracker`).
        lock_missed: frames the locked target may go unseen (no signal meanwhile) before the next
            fruit is chosen; its track itself lives ``max_missed`` frames.
    """

    ripe_threshold: float = 0.8
    order: str = "min_height"
    tolerance_mm: float = 10.0
    kx: float = 1.0
    ky: float = 0.5
    trigger: str = "any"
    point_from: str = "centroid"
    strawberry_class: int = 0
    hand_class: int = 1
    high_score: float = 0.5
    low_score: float = 0.1
    max_missed: int = 30
    lock_missed: int = 2

    def __post_init__(self):
        if self.order not in ORDERS:
            raise ValueError(f"order must be one of {ORDERS}, got {self.order!r}")
        if self.trigger not in TRIGGERS:
            raise ValueError(f"trigger must be one of {TRIGGERS}, got {self.trigger!r}")
        if self.point_from not in POINT_FROM:
            raise ValueError(f"point_from must be one of {POINT_FROM}, got {self.point_from!r}")


def _rounded(values, digits: int = 2) -> list:
    return [round(float(v), digits) for v in values]


@dataclass
class Locator:
    """The bridge's state across frames: two trackers and the locked target (module docstring)."""

    camera: Camera
    settings: LocateSettings = field(default_factory=LocateSettings)

    def __post_init__(self):
        s = self.settings
        self.fruit_tracker = ByteTracker(high_score=s.high_score, low_score=s.low_score, max_missed=s.max_missed)
        self.hand_tracker = ByteTracker(high_score=s.high_score, low_score=s.low_score, max_missed=s.max_missed)
        self.target_track: Optional[int] = None

    def _point(self, det: FrameDetections, i: int, depth: Optional[np.ndarray]):
        if depth is None:
            return None
        mask = det.masks[i] if det.masks is not None else None
        return instance_point(self.camera, depth, mask, det.boxes[i], self.settings.point_from)

    def step(self, det: FrameDetections, depth: Optional[np.ndarray]) -> dict:
        """Process one frame. ``depth``: (H, W) uint16 checked aligned depth, or None (no depth file:
        no points). Returns the frame record of ``frames.jsonl`` (without ``frame``; see docs/locate.md)."""
        s = self.settings
        classes = np.asarray(det.classes).reshape(-1)
        ripeness = np.asarray(det.ripeness, np.float64).reshape(-1)
        fruit = [i for i in range(len(det)) if classes[i] == s.strawberry_class]
        ripe = [i for i in fruit if math.isfinite(ripeness[i]) and ripeness[i] >= s.ripe_threshold]
        ids = self.fruit_tracker.update(det.boxes[ripe].reshape(-1, 4), det.scores[ripe])
        track_of = dict(zip(ripe, ids))
        hands = [i for i in range(len(det)) if classes[i] == s.hand_class]
        hand = max(hands, key=lambda i: float(det.scores[i])) if hands else None
        hand_ids = self.hand_tracker.update(det.boxes[[hand]] if hand is not None else np.zeros((0, 4)),
                                            det.scores[[hand]] if hand is not None else np.zeros(0))
        fruits, points = [], {}
        for i in fruit:
            point = self._point(det, i, depth)
            track = track_of.get(i)
            if point is not None and track is not None:
                points[track] = point
            fruits.append({"track": track, "ripeness": None if not math.isfinite(ripeness[i]) else round(float(ripeness[i]), 4),
                           "ripe": i in track_of, "score": round(float(det.scores[i]), 4),
                           "box": _rounded(det.boxes[i]),
                           "pixel": None if point is None else _rounded(point.pixel),
                           "camera_mm": None if point is None else _rounded(point.camera_mm),
                           "arm_mm": None if point is None else _rounded(point.arm_mm)})
        gripper, effector = None, None
        if hand is not None and hand_ids[0] is not None:
            point = self._point(det, hand, depth)
            effector = None if point is None else point.arm_mm
            gripper = {"track": hand_ids[0], "score": round(float(det.scores[hand]), 4), "box": _rounded(det.boxes[hand]),
                       "pixel": None if point is None else _rounded(point.pixel),
                       "camera_mm": None if point is None else _rounded(point.camera_mm),
                       "arm_mm": None if point is None else _rounded(point.arm_mm)}
        target = self._choose_target(points, effector)
        record = {"fruits": fruits, "gripper": gripper, "target": target,
                  "error_mm": None, "compensate": None, "compensated_mm": None}
        if target is not None and effector is not None:
            result = compensate(points[target].arm_mm, effector, s.tolerance_mm, s.kx, s.ky, s.trigger)
            record["error_mm"] = _rounded(result.error)
            record["compensate"] = result.compensated
            record["compensated_mm"] = None if result.point is None else [float(v) for v in result.point]
        return record

    def _choose_target(self, points: dict, effector) -> Optional[int]:
        missed = {t.track_id: t.missed for t in self.fruit_tracker.tracks}
        if self.target_track is not None and missed.get(self.target_track, 10 ** 9) > self.settings.lock_missed:
            self.target_track = None  # the locked fruit is gone: choose again
        if self.target_track is None and points:
            if self.settings.order == "nearest" and effector is not None:
                key = lambda t: float(np.hypot(*(points[t].arm_mm[:2] - effector[:2])))  # noqa: E731
            else:  # min_height; "nearest" without a gripper falls back to the paper's order
                key = lambda t: (float(points[t].arm_mm[2]), t)  # noqa: E731
            self.target_track = min(points, key=key)
        return self.target_track if self.target_track in points else None


class PerceptionSource:
    """The controller's ``target()`` and ``gripper()`` from a stream of RGB-D frames.

    Args:
        grab: ``() -> (rgb (H, W, 3) uint8, depth (H, W) uint16 | None, stamp s) | None`` — the next
            aligned frame and its capture time on the controller's clock; None when no frame is ready.
        detector: ``rgb -> FrameDetections`` (see :func:`detections_from_srrnet` for SRR-Net).
        locator: the bridge (keeps the tracks between frames).

    One frame serves one ``target()`` and one ``gripper()`` call (the controller polls them in this
    order); a second call of either grabs the next frame. Both return :class:`Reading` with the
    frame's stamp, or None when the frame lacks the target / the gripper or its depth.
    """

    def __init__(self, grab: Callable[[], Any], detector: Callable[[np.ndarray], FrameDetections], locator: Locator):
        self.grab, self.detector, self.locator = grab, detector, locator
        self.last: Optional[dict] = None
        self.stamp: Optional[float] = None
        self._served: set = {"target", "gripper"}

    def _frame(self, kind: str) -> Optional[dict]:
        if kind in self._served:
            frame = self.grab()
            if frame is None:
                return None
            rgb, depth, stamp = frame
            self.last = self.locator.step(self.detector(rgb), depth)
            self.stamp = stamp
            self._served = set()
        self._served.add(kind)
        return self.last

    def target(self) -> Optional[Reading]:
        record = self._frame("target")
        if record is None or record["target"] is None:
            return None
        point = next(f["arm_mm"] for f in record["fruits"] if f["track"] == record["target"])
        return Reading(tuple(point), self.stamp)

    def gripper(self) -> Optional[Reading]:
        record = self._frame("gripper")
        if record is None or record["gripper"] is None or record["gripper"]["arm_mm"] is None:
            return None
        return Reading(tuple(record["gripper"]["arm_mm"]), self.stamp)


def detections_from_srrnet(det, names: Sequence[str]) -> FrameDetections:
    """Adapter: harvest's SRR-Net :class:`~harvest.srrnet.postprocess.Detections` (from ``Predictor``
    or the exported-model runners, already numpy) → :class:`FrameDetections`. Classes keep their ids;
    pass ``strawberry_class`` / ``hand_class`` from ``names`` to :class:`LocateSettings`."""
    del names  # ids are kept; the caller maps names to ids (class_ids)
    return FrameDetections(np.asarray(det.boxes, np.float64).reshape(-1, 4), np.asarray(det.classes).reshape(-1),
                           np.asarray(det.scores, np.float64).reshape(-1), det.masks,
                           np.asarray(det.ripeness, np.float64).reshape(-1))


def class_ids(names: Sequence[str]) -> tuple[int, int]:
    """(strawberry id, hand id) from the class names (``hand`` or ``gripper``); ValueError if absent."""
    names = [str(n).lower() for n in names]
    if "strawberry" not in names:
        raise ValueError(f"the classes {names} have no 'strawberry'")
    hand = next((names.index(n) for n in ("hand", "gripper") if n in names), None)
    if hand is None:
        raise ValueError(f"the classes {names} have no 'hand' (or 'gripper')")
    return names.index("strawberry"), hand
