"""``harvest locate``: run the RGB-D bridge (:mod:`harvest.runtime.locate`) over a folder of frames.

Detections come from a trained SRR-Net (``--weights`` checkpoint ``.pt`` or ONNX export ``.onnx``,
with ``--source``) or from a dataset's label polygons (``--data --split --labels``: class and
ripeness from the label file, score 1). Depth:
``DEPTH_DIR/<image stem>.png``, 16-bit, aligned. Writes ``OUT/frames.jsonl`` (one record per frame
in file-name order), ``OUT/summary.json`` and ``OUT/overlays/<stem>.png``. See docs/locate.md.
"""

from __future__ import annotations

import json
import re
import sys
import warnings
from pathlib import Path
from typing import Callable, Iterator, Optional

import numpy as np

from harvest.errors import HarvestError
from harvest.runtime.camera import load_camera
from harvest.runtime.locate import FrameDetections, LocateSettings, Locator, class_ids, detections_from_srrnet
from harvest.runtime.points import read_depth


def label_detections(image: Path, names: list[str], size: tuple[int, int]) -> FrameDetections:
    """The label file's instances as detections: masks rasterised as the trainer reads them
    (pixel centres inside the polygon), boxes = the masks' extents, score 1."""
    from harvest.datasets.seg_dataset import polygon_masks
    from harvest.datasets.yolo import label_path_for, read_label_file

    rows, problems = read_label_file(label_path_for(image), names)
    if problems:
        raise HarvestError(f"{problems[0].message}; fix the label file or run 'harvest data check'", problems[0].path)
    h, w = size
    polygons = [p * np.array([w, h], np.float32) for p in rows.polygons]
    masks = polygon_masks(polygons, h, w).astype(bool) if polygons else np.zeros((0, h, w), bool)
    boxes = np.zeros((len(masks), 4))
    for i, mask in enumerate(masks):
        ys, xs = np.nonzero(mask)
        if len(xs):
            boxes[i] = [xs.min(), ys.min(), xs.max() + 1, ys.max() + 1]
    return FrameDetections(boxes, rows.classes.copy(), np.ones(len(masks)), masks, rows.ripeness.astype(np.float64))


def _overlay(image: np.ndarray, record: dict, path: Path) -> None:
    """Ids, points and the target → gripper error vector drawn on the frame (PNG)."""
    import cv2

    canvas = np.ascontiguousarray(image[..., ::-1])  # BGR for OpenCV
    scale = max(0.3, min(canvas.shape[:2]) / 600)
    for fruit in record["fruits"]:
        x1, y1, x2, y2 = (int(round(v)) for v in fruit["box"])
        colour = (40, 40, 230) if fruit["ripe"] else (60, 200, 90)
        cv2.rectangle(canvas, (x1, y1), (x2, y2), colour, 1)
        if fruit["track"] is not None:
            cv2.putText(canvas, f"#{fruit['track']}", (x1, max(y1 - 2, 8)), cv2.FONT_HERSHEY_SIMPLEX, scale, colour, 1)
        if fruit["pixel"] is not None:
            cv2.circle(canvas, tuple(int(round(v)) for v in fruit["pixel"]), 2, colour, -1)
    grip = record["gripper"]
    if grip is not None:
        x1, y1, x2, y2 = (int(round(v)) for v in grip["box"])
        cv2.rectangle(canvas, (x1, y1), (x2, y2), (230, 110, 40), 1)
        if grip["pixel"] is not None:
            cv2.circle(canvas, tuple(int(round(v)) for v in grip["pixel"]), 2, (230, 110, 40), -1)
    if record["error_mm"] is not None:
        target = next(f for f in record["fruits"] if f["track"] == record["target"])
        a = tuple(int(round(v)) for v in grip["pixel"])
        b = tuple(int(round(v)) for v in target["pixel"])
        cv2.arrowedLine(canvas, a, b, (0, 220, 255) if record["compensate"] else (255, 255, 255), 1)
        dx, dy, _ = record["error_mm"]
        cv2.putText(canvas, f"d=({dx:.0f},{dy:.0f})mm {'comp' if record['compensate'] else 'ok'}", (2, canvas.shape[0] - 4),
                    cv2.FONT_HERSHEY_SIMPLEX, scale, (0, 220, 255), 1)
    cv2.imwrite(str(path), canvas)


def _frames_from_labels(data: Path, split: str) -> tuple[list[Path], list[str]]:
    from harvest.datasets.yolo import list_images, load_data_yaml

    spec = load_data_yaml(data)
    return list_images(spec, split), list(spec.names)


SEQUENCE_PATTERN = re.compile(r"^(.*)_f\d+$")  # <sequence>_f<NNN>: frames of one sequence (synth --approach)


def sequence_of(stem: str) -> str:
    """The sequence a frame belongs to: the stem before ``_f<NNN>``; other names form one stream ("")."""
    match = SEQUENCE_PATTERN.match(stem)
    return match.group(1) if match else ""


def locate_frames(images: list[Path], detector: Callable[[Path, np.ndarray], FrameDetections], names: list[str],
                  camera_path: Path, depth_dir: Path, out: Path, settings: LocateSettings,
                  overlays: bool = True, truth: Optional[Path] = None) -> dict:
    """Run the bridge on ``images`` (sorted by file name) and write OUT (module docstring). Returns the summary.

    Frames named ``<sequence>_f<NNN>`` are sequences: the bridge (tracks, target lock) restarts at
    each new sequence. ``truth``: a ``truth/<split>.jsonl`` of synthetic data to score against."""
    from harvest.datasets.images import read_image

    camera = load_camera(camera_path)
    if not depth_dir.is_dir():
        raise HarvestError("depth folder not found; give --depth DIR holding <image stem>.png", depth_dir)
    if out.exists() and (not out.is_dir() or any(out.iterdir())):
        raise HarvestError("the output folder is not empty; choose a new folder (locate never overwrites)", out)
    if not images:
        raise HarvestError("no images to locate in; check --source / --data and --split")
    try:
        strawberry, hand = class_ids(names)
    except ValueError as exc:
        raise HarvestError(f"{exc}; locate needs a model or dataset with classes strawberry and hand") from None
    settings = LocateSettings(**{**settings.__dict__, "strawberry_class": strawberry, "hand_class": hand})
    if truth is not None and not truth.is_file():
        raise HarvestError("truth file not found (written by 'harvest data synth fault --depth')", truth)
    locator, sequence = None, None
    out.mkdir(parents=True, exist_ok=True)
    if overlays:
        (out / "overlays").mkdir()
    counts = {"frames": 0, "no_depth_file": 0, "with_target": 0, "with_gripper": 0, "with_error": 0,
              "compensate": 0, "fruits": 0, "fruits_without_point": 0}
    with open(out / "frames.jsonl", "w", encoding="utf-8") as handle:
        for image_path in sorted(images, key=lambda p: p.name):
            image = read_image(image_path)
            size = image.shape[:2]
            depth_path = depth_dir / f"{image_path.stem}.png"
            depth: Optional[np.ndarray] = None
            if depth_path.is_file():
                depth = read_depth(depth_path, size)
            else:
                counts["no_depth_file"] += 1
                print(f"warning: {depth_path}: no depth file; frame {image_path.name} has no points", file=sys.stderr)
            if locator is None or sequence_of(image_path.stem) != sequence:
                locator, sequence = Locator(camera, settings), sequence_of(image_path.stem)
            record = {"frame": image_path.name, **locator.step(detector(image_path, image), depth)}
            handle.write(json.dumps(record) + "\n")
            counts["frames"] += 1
            counts["with_target"] += record["target"] is not None
            counts["with_gripper"] += record["gripper"] is not None and record["gripper"]["arm_mm"] is not None
            counts["with_error"] += record["error_mm"] is not None
            counts["compensate"] += bool(record["compensate"])
            counts["fruits"] += len(record["fruits"])
            counts["fruits_without_point"] += sum(f["arm_mm"] is None for f in record["fruits"])
            if overlays:
                _overlay(image, record, out / "overlays" / f"{image_path.stem}.png")
    summary = {"counts": counts, "settings": {k: v for k, v in settings.__dict__.items()},
               "camera": str(camera_path), "depth": str(depth_dir)}
    if truth is not None:
        summary["truth"] = compare_with_truth(out / "frames.jsonl", truth, settings)
    (out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    return summary


MODEL_SUFFIXES = (".pt", ".onnx")  # weights_only checkpoints and ONNX load from anywhere (docs/CLI conventions)


def srrnet_detector(weights: Path, device: str = "cpu", conf: Optional[float] = None
                    ) -> tuple[Callable[[np.ndarray], FrameDetections], list[str], float]:
    """SRR-Net as the bridge's detector: ``(rgb -> FrameDetections, class names, ripe threshold)``.

    ``weights``: a harvest checkpoint ``.pt`` (loaded ``weights_only``; runs on ``device``) or an
    ``.onnx`` / ``.xml`` file from ``harvest export srrnet --format onnx|openvino`` (ONNX Runtime or
    OpenVINO on the CPU; the checkpoint,
    model code and training stack are not needed). Formats that run code when loaded (TorchScript,
    ``.pt2``) are refused: the suffix must match the file's content. The detector also serves
    :class:`~harvest.runtime.locate.PerceptionSource`."""
    from harvest.engine.trust import file_kind

    if not weights.is_file():
        raise HarvestError("weights not found; pass weights/best.pt from 'harvest train srrnet' or an .onnx file "
                           "from 'harvest export srrnet --format onnx'", weights)
    suffix, kind = weights.suffix.lower(), file_kind(weights)
    expected = {".pt": "checkpoint", ".onnx": "onnx", ".xml": "openvino"}.get(suffix)
    if expected is None or kind != expected:
        what = f"a {suffix or 'suffix-less'} file" if expected is None else f"a {suffix} file holding {kind}"
        raise HarvestError(f"locate takes an SRR-Net checkpoint (.pt), an ONNX (.onnx) or OpenVINO (.xml) export, "
                           f"not {what}; "
                           "TorchScript and .pt2 files run code when loaded — export with --format onnx", weights)
    if kind == "checkpoint":
        from harvest.srrnet.predict import Predictor

        predictor = Predictor.from_checkpoint(weights, device=device, conf=conf)
    else:
        if device not in ("cpu", "auto"):
            raise HarvestError(f"--device {device} applies to a checkpoint; an exported file runs on the CPU "
                               "(ONNX Runtime, OpenVINO) — drop --device or pass the .pt checkpoint", weights)
        from harvest.export.adapters import load_srrnet_predictor

        predictor = load_srrnet_predictor(weights, conf=conf)
    names = list(predictor.names)
    return (lambda rgb: detections_from_srrnet(predictor(rgb), names)), names, float(predictor.ripe_threshold)


def run_locate(camera: Path, depth: Path, out: Path, weights: Optional[Path] = None, source: Optional[Path] = None,
               data: Optional[Path] = None, split: str = "val", labels: bool = False,
               settings: Optional[LocateSettings] = None, device: str = "cpu", conf: Optional[float] = None,
               truth: Optional[Path] = None) -> dict:
    """The ``harvest locate`` command: pick the detector, then :func:`locate_frames`."""
    settings = settings or LocateSettings()
    if labels:
        if data is None or weights is not None or source is not None:
            raise HarvestError("--labels takes --data DATASET [--split S], not --weights/--source")
        images, names = _frames_from_labels(data, split)
        detector = lambda path, image: label_detections(path, names, image.shape[:2])  # noqa: E731
    else:
        if weights is None or source is None or data is not None:
            raise HarvestError("give either --weights W --source IMAGES, or --data DATASET --split S --labels")
        from harvest.datasets.images import is_image_file

        if not source.exists():
            raise HarvestError("source not found", source)
        images = [source] if source.is_file() else sorted(p for p in source.rglob("*") if p.is_file() and is_image_file(p))
        model, names, ripe_threshold = srrnet_detector(weights, device, conf)
        settings = LocateSettings(**{**settings.__dict__, "ripe_threshold": ripe_threshold})
        detector = lambda path, image: model(image)  # noqa: E731
    return locate_frames(images, detector, names, camera, depth, out, settings, truth=truth)


def summary_text(summary: dict, out: Path) -> str:
    c = summary["counts"]
    text = (f"located {c['frames']} frame(s): target in {c['with_target']}, gripper in {c['with_gripper']}, "
            f"error in {c['with_error']}, compensate in {c['compensate']}; {c['fruits_without_point']} of "
            f"{c['fruits']} fruit without a point, {c['no_depth_file']} frame(s) without a depth file\n"
            f"wrote {out / 'frames.jsonl'}, {out / 'summary.json'}, {out / 'overlays'}/")
    if "truth" in summary:
        t = summary["truth"]
        err = t.get("point_error_mm", {})
        text += (f"\nagainst the truth: {t['instances_paired']} instance(s) paired ({t['instances_unpaired']} not); "
                 f"3-D point error median {err.get('median', float('nan')):.2f} mm, p90 {err.get('p90', float('nan')):.2f}, "
                 f"max {err.get('max', float('nan')):.2f}; decision agreement "
                 + ("n/a" if t["decision_agreement"] is None else f"{t['decision_agreement']:.3f} over {t['decisions']} frame(s)"))
        m = t.get("tracking")
        if m is not None and m["mota"] is not None:
            text += (f"\ntracking over {m['frames']} sequence frame(s): {m['id_switches']} ID switch(es) "
                     f"({m['id_switches_per_100_frames']:.2f} per 100 frames), MOTA {m['mota']:.3f}, "
                     f"IDF1 {m['idf1']:.3f}, FN {m['fn']}, FP {m['fp']} of {m['gt']} object instance(s)")
    return text


def iter_records(path: Path) -> Iterator[dict]:
    for line in Path(path).read_text().splitlines():
        if line.strip():
            yield json.loads(line)


def _box_iou(a, b) -> float:
    w = min(a[2], b[2]) - max(a[0], b[0])
    h = min(a[3], b[3]) - max(a[1], b[1])
    if w <= 0 or h <= 0:
        return 0.0
    inter = w * h
    return inter / ((a[2] - a[0]) * (a[3] - a[1]) + (b[2] - b[0]) * (b[3] - b[1]) - inter)


def _pair(instances: list[dict], record: dict, min_iou: float = 0.5, max_px: float = 3.0) -> dict:
    """Ground-truth instance index -> located item, one to one, same class.

    A located item is a candidate for an instance when their boxes overlap with IoU >= ``min_iou`` (the
    detection-evaluation rule) or its pixel lies within ``max_px`` of the true visible centroid (small
    or thin fruit, whose label polygon's box differs from the mask's by a pixel or two); candidates are
    taken by largest IoU first. Truth written before boxes were added pairs by the pixel rule alone."""
    pools = {0: record["fruits"], 1: [record["gripper"]] if record["gripper"] else []}
    candidates = []
    for k, inst in enumerate(instances):
        for j, item in enumerate(pools.get(inst["cls"], [])):
            iou = _box_iou(inst["box"], item["box"]) if "box" in inst and item.get("box") is not None else 0.0
            near = item.get("pixel") is not None and float(
                np.hypot(item["pixel"][0] - inst["pixel"][0], item["pixel"][1] - inst["pixel"][1])) <= max_px
            if iou >= min_iou or near:
                candidates.append((iou, k, inst["cls"], j))
    pairs, used = {}, set()
    for _, k, cls, j in sorted(candidates, key=lambda c: -c[0]):
        if k not in pairs and (cls, j) not in used:
            pairs[k] = pools[cls][j]
            used.add((cls, j))
    return pairs


DECISION_MARGIN_MM = 3.0  # decisions scored "away from the tolerance": max(|Δx|, |Δy|) of the truth > 3 mm from T


def compare_with_truth(frames_path: Path, truth_path: Path, settings: LocateSettings) -> dict:
    """Score ``frames.jsonl`` against synthetic ground truth (``truth/<split>.jsonl``).

    Each ground-truth instance is paired one to one with a located fruit (or the gripper) of its class
    whose box overlaps its true visible-mask box with IoU >= 0.5 (largest IoU first); the point error is
    the 3-D distance of the arm-frame points (mm). Instances paired but without a located point count as
    ``instances_without_point``. Decisions: on frames with a target and a gripper that are both paired,
    ``compensate()`` of the ground-truth points of those very instances against the located decision;
    ``delta_xy_error_mm`` is the x–y distance between the located and the true ``Δ = p − e``.
    ``decision_agreement_away_from_tolerance`` keeps the decisions whose true ``max(|Δx|, |Δy|)`` is more
    than 3 mm from the tolerance (where a few mm of error cannot flip the right answer).
    """
    from harvest.runtime.compensation import compensate

    truth = {r["image"]: r for r in iter_records(truth_path)}
    errors, depths, unpaired, no_point, delta_errors = [], [], 0, 0, []
    decisions = agree = away = away_agree = 0
    for record in iter_records(frames_path):
        gt = truth.get(Path(record["frame"]).stem)
        if gt is None:
            continue
        pairs = _pair(gt["instances"], record)
        for k, inst in enumerate(gt["instances"]):
            found = pairs.get(k)
            if found is None:
                unpaired += 1
            elif found.get("arm_mm") is None:
                no_point += 1
            else:
                errors.append(float(np.linalg.norm(np.subtract(found["arm_mm"], inst["arm_mm"]))))
                depths.append(inst["depth_mm"])
        if record["error_mm"] is None:
            continue
        target = next(f for f in record["fruits"] if f["track"] == record["target"])
        gt_target = next((gt["instances"][k] for k, f in pairs.items() if f is target), None)
        gt_hand = next((gt["instances"][k] for k, f in pairs.items() if f is record["gripper"]), None)
        if gt_target is None or gt_hand is None:
            continue
        expected = compensate(gt_target["arm_mm"], gt_hand["arm_mm"], settings.tolerance_mm, settings.kx, settings.ky,
                              settings.trigger)
        same = expected.compensated == record["compensate"]
        decisions += 1
        agree += same
        if abs(max(abs(expected.error[0]), abs(expected.error[1])) - settings.tolerance_mm) > DECISION_MARGIN_MM:
            away += 1
            away_agree += same
        delta_errors.append(float(np.hypot(*(np.subtract(record["error_mm"][:2], expected.error[:2])))))
    out = {"instances_paired": len(errors) + no_point, "instances_unpaired": unpaired,
           "instances_without_point": no_point, "decisions": decisions,
           "decision_agreement": None if not decisions else agree / decisions,
           "decisions_away_from_tolerance": away,
           "decision_agreement_away_from_tolerance": None if not away else away_agree / away,
           "tracking": tracking_against_truth(frames_path, truth, settings)}
    if errors:
        e = np.array(errors)
        out.update({"point_error_mm": {"median": float(np.median(e)), "p90": float(np.quantile(e, 0.9)),
                                       "max": float(e.max())},
                    "depth_range_mm": [float(min(depths)), float(max(depths))]})
    if delta_errors:
        d = np.array(delta_errors)
        out["delta_xy_error_mm"] = {"median": float(np.median(d)), "p90": float(np.quantile(d, 0.9)),
                                    "max": float(d.max())}
    return out


def tracking_against_truth(frames_path: Path, truth: dict, settings: LocateSettings) -> Optional[dict]:
    """CLEAR-MOT / IDF1 (:func:`harvest.track_metrics.tracking_scores`) of the located tracks on the
    frames that belong to a ground-truth sequence (``--approach``; other frames are independent scenes).

    Objects: ground-truth ripe fruit (ripeness ≥ the ripe threshold) and the gripper, identity = the
    instance's layer in its sequence, box = its visible mask's box. Tracks: located fruit with a track
    id and the gripper. None when no located frame is in a sequence or the truth has no boxes (written
    before boxes were added: regenerate it)."""
    from harvest.track_metrics import Box, tracking_scores

    sequences: list[list] = []
    current = None
    for record in iter_records(frames_path):
        stem = Path(record["frame"]).stem
        gt = truth.get(stem)
        if gt is None or "sequence" not in gt:
            continue
        if any("box" not in inst for inst in gt["instances"]):
            return None
        if sequence_of(stem) != current:
            current = sequence_of(stem)
            sequences.append([])
        objects = [Box(inst["layer"], inst["cls"], tuple(inst["box"])) for inst in gt["instances"]
                   if inst["cls"] == 1 or (inst["ripeness"] or 0.0) >= settings.ripe_threshold]
        tracks = [Box((0, f["track"]), 0, tuple(f["box"])) for f in record["fruits"] if f["track"] is not None]
        if record["gripper"] is not None:
            tracks.append(Box((1, record["gripper"]["track"]), 1, tuple(record["gripper"]["box"])))
        sequences[-1].append((objects, tracks))
    return tracking_scores(sequences) if sequences else None


def rendered_detections(instances, size: tuple[int, int]) -> FrameDetections:
    """A rendered frame's true instances as detections (the ``--labels`` detector before polygon
    tracing): visible masks, their boxes, class, ripeness (NaN for the hand), score 1."""
    width, height = size
    masks = np.array([inst.full_mask(width, height) for inst in instances], bool).reshape(-1, height, width)
    boxes = np.zeros((len(masks), 4))
    for i, mask in enumerate(masks):
        ys, xs = np.nonzero(mask)
        if len(xs):
            boxes[i] = [xs.min(), ys.min(), xs.max() + 1, ys.max() + 1]
    classes = np.array([inst.cls for inst in instances], np.int64)
    ripeness = np.array([inst.ripeness if inst.cls == 0 else np.nan for inst in instances], np.float64)
    return FrameDetections(boxes, classes, np.ones(len(masks)), masks, ripeness)


class RenderedApproach:
    """Simulator plug (:data:`harvest.runtime.simulator.ApproachFn`): the compensation signal measured
    from rendered RGB-D frames instead of the scenario's exact points.

    Per cycle: an approach sequence (:func:`harvest.datasets.synth.depth.approach_sequence`) is rendered
    with the designed x–y offset ``Δ = pick − effector`` of the scenario, then every ``target()`` /
    ``gripper()`` pair reads the next frame through ``detector`` (default: the true instances,
    :func:`rendered_detections`), the tracker, the depth and the camera model
    (:class:`~harvest.runtime.locate.PerceptionSource`); after the last frame the last one repeats
    (the gripper waits there). The rendered scene lies elsewhere in the arm frame than the scenario's
    fruit, so the measured points are shifted rigidly by one vector per cycle, chosen so the first
    measured target lands on the scenario's picking point: the measured ``Δ`` is what the controller
    gets. No reading before the scenario's latency has passed.

    Args:
        size: (W, H) of the rendered frames. noise: D455-like depth noise (False: exact planes).
        detector: ``(rgb, instances) -> FrameDetections``; a model ignores ``instances``.
        settings: the bridge's rules (:class:`LocateSettings`); default ``order="nearest"``.
    """

    def __init__(self, size: tuple[int, int] = (160, 120), noise: bool = True,
                 detector: Optional[Callable] = None, settings: Optional[LocateSettings] = None):
        self.size, self.noise = tuple(size), bool(noise)
        self.detector = detector or (lambda rgb, instances: rendered_detections(instances, self.size))
        # the arm was sent to one fruit: in the compensation stage the target is the ripe fruit nearest the
        # gripper (min-height order would pick another ripe fruit of the rendered scene)
        self.settings = settings or LocateSettings(order="nearest")
        self.measured: list[list] = []  # per cycle: [designed Δ x-y, first measured Δ x-y | None]
        self.redrawn = 0  # scenes drawn again because approach_sequence could not place the gripper

    def __call__(self, world, rng, seen: Callable[[], bool], now: Callable[[], float]):
        from harvest.datasets.synth.depth import approach_sequence, synthetic_camera
        from harvest.runtime.locate import PerceptionSource
        from harvest.runtime.perception import Reading

        camera = synthetic_camera(self.size)
        offset = (float(world.pick[0] - world.effector[0]), float(world.pick[1] - world.effector[1]))
        frames = []
        for _ in range(5):  # a scene whose gripper patch would leave the image fails to place it: draw another
            render_rng = np.random.default_rng(int(rng.integers(2 ** 63)))
            try:
                with np.errstate(invalid="ignore"), warnings.catch_warnings():
                    warnings.simplefilter("ignore", RuntimeWarning)
                    frames = list(approach_sequence(render_rng, self.size, camera, offset, noise=self.noise))
                break
            except ValueError:
                self.redrawn += 1
        state = {"next": 0, "shift": None}
        self.measured.append([offset, None])
        cycle = self.measured[-1]

        def grab():  # the "rgb" handed to the detector is (image, instances): the perfect detector reads the latter
            if not seen() or not frames:
                return None
            image, instances, _, depth = frames[min(state["next"], len(frames) - 1)]
            state["next"] += 1
            return (image, instances), depth, now()

        source = PerceptionSource(grab, lambda frame: self.detector(*frame), Locator(camera, self.settings))
        pending = {"target": None}

        def target():
            reading = source.target()
            if reading is None:
                return None
            if state["shift"] is None:
                state["shift"] = np.subtract(world.pick, reading.value)
            pending["target"] = reading
            return Reading(tuple(float(v) for v in np.add(reading.value, state["shift"])), reading.stamp)

        def gripper():
            reading = source.gripper()
            if reading is None or state["shift"] is None:
                return None
            if cycle[1] is None and pending["target"] is not None and pending["target"].stamp == reading.stamp:
                delta = np.subtract(pending["target"].value, reading.value)[:2]
                cycle[1] = (float(delta[0]), float(delta[1]))
            return Reading(tuple(float(v) for v in np.add(reading.value, state["shift"])), reading.stamp)

        return target, gripper



def measure_compensation(detector: Callable, cycles: int = 40, seed: int = 0, overrides=(),
                         size: tuple[int, int] = (320, 240), ripe_threshold: float = 0.8, strawberry_class: int = 0,
                         hand_class: int = 1) -> dict:
    """The compensation stage of the field simulation with its Δ measured from rendered RGB-D frames.

    ``cycles`` simulated cycles, half ``misaligned`` (the gripper where one of Table 2's compensated
    trials had it) and half ``normal`` (aligned within the tolerance); in each, the controller's
    ``target()`` / ``gripper()`` read approach frames of ``size`` through ``detector``
    (``(rgb, instances) -> FrameDetections``; a model ignores ``instances``), the tracker and the camera
    model (:class:`RenderedApproach`). Scored per cycle against the designed offset (the rendered
    scene's ground truth): the x–y error of the first measured ``Δ``, and whether the controller's
    decision (compensated or not) is the one the designed offset calls for — over the cycles with a
    measured Δ, and over those of them whose designed ``max(|Δx|, |Δy|)`` is more than 3 mm from the
    tolerance.

    Raises:
        HarvestError: ``cycles`` < 2.
    """
    from harvest.engine.config import load_config
    from harvest.runtime.compensation import compensate
    from harvest.runtime.settings import controller_settings, sim_settings
    from harvest.runtime.simulator import simulate

    if cycles < 2:
        raise HarvestError(f"the measured compensation stage needs at least 2 cycles, got {cycles}")
    cfg = load_config("harvestflex", overrides)
    sim, ctl = sim_settings(cfg), controller_settings(cfg)
    settings = LocateSettings(order="nearest", ripe_threshold=ripe_threshold, strawberry_class=strawberry_class,
                              hand_class=hand_class, tolerance_mm=ctl.tolerance_mm, kx=ctl.kx, ky=ctl.ky,
                              trigger=ctl.trigger)
    plug = RenderedApproach(size=size, detector=detector, settings=settings)
    scenarios = ["misaligned", "normal"] * (cycles // 2) + ["misaligned"] * (cycles % 2)
    records = simulate(sim, ctl, len(scenarios), seed, scenarios=scenarios, approach=plug)
    errors, agree, scored, away, away_agree, unmeasured = [], 0, 0, 0, 0, 0
    for record, (designed, measured) in zip(records, plug.measured):
        expected = compensate((designed[0], designed[1], 0.0), (0.0, 0.0, 0.0), ctl.tolerance_mm, ctl.kx, ctl.ky,
                              ctl.trigger).compensated
        if measured is None:  # no decision from perception to score (the controller saw no target + gripper)
            unmeasured += 1
            continue
        errors.append(float(np.hypot(measured[0] - designed[0], measured[1] - designed[1])))
        same = bool(record.compensated) == expected
        scored += 1
        agree += same
        if abs(max(abs(v) for v in designed) - ctl.tolerance_mm) > DECISION_MARGIN_MM:
            away += 1
            away_agree += same
    e = np.array(errors) if errors else np.array([np.nan])
    return {"cycles": len(records), "misaligned_cycles": scenarios.count("misaligned"),
            "normal_cycles": scenarios.count("normal"), "measured_cycles": scored, "unmeasured_cycles": unmeasured,
            "delta_xy_error_mm": {"median": float(np.median(e)), "p90": float(np.quantile(e, 0.9)),
                                  "max": float(np.max(e))},
            "decisions_agreeing": agree, "decision_agreement": None if not scored else agree / scored,
            "decisions_away_from_tolerance": away, "decisions_away_agreeing": away_agree,
            "decision_agreement_away_from_tolerance": None if not away else away_agree / away,
            "frame_size": list(size), "redrawn_scenes": plug.redrawn, "seed": seed}


def measured_compensation_table(weights: Path, cycles: int = 40, seed: int = 0, overrides=(),
                                size: tuple[int, int] = (320, 240), device: str = "cpu"):
    """:func:`measure_compensation` through a trained SRR-Net (:func:`srrnet_detector`) as a table.

    Raises:
        HarvestError: unusable weights, ``cycles`` < 2.
    """
    from harvest.engine.tables import Table

    model, names, ripe = srrnet_detector(Path(weights), device)
    strawberry, hand = class_ids(names)
    data = measure_compensation(lambda rgb, instances: model(rgb), cycles, seed, overrides, size, ripe, strawberry,
                                hand)
    data["weights"] = str(weights)
    rows = [["cycles (misaligned / normal)", f"{data['misaligned_cycles']} / {data['normal_cycles']}"],
            ["cycles with a measured Δ", f"{data['measured_cycles']} / {data['cycles']}"],
            ["|measured − true Δ| x–y, median (mm)", data["delta_xy_error_mm"]["median"]],
            ["|measured − true Δ| x–y, p90 (mm)", data["delta_xy_error_mm"]["p90"]],
            ["decisions agreeing with the true Δ (measured cycles)",
             f"{data['decisions_agreeing']}/{data['measured_cycles']}"],
            ["… of cycles > 3 mm from the tolerance",
             f"{data['decisions_away_agreeing']}/{data['decisions_away_from_tolerance']}"]]
    return Table(title=f"Compensation measured from rendered RGB-D frames by the FaultData SRR-Net "
                       f"({data['cycles']} cycles, seed {seed})", columns=["what", "value"], rows=rows, data=data,
                 digits=2,
                 notes=[f"frames {size[0]}x{size[1]} rendered per cycle with the scenario's designed offset "
                        "Δ = pick − effector (the ground truth); measured by " + str(weights) + " → tracker → "
                        "depth → camera model (harvest.locate.RenderedApproach, order 'nearest'); the error is that "
                        "of the first measured Δ; the decision is the controller's (compensated or not)",
                        "computed: every value; inputs: the cycle count, the seed, the frame size, the weights"])
