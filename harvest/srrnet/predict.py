"""``harvest predict srrnet``: a trained SRR-Net on an image, a folder of images or a video.

Per image ``<stem>`` the output folder gets ``<stem>.jpg|png`` (boxes, translucent masks, class,
confidence, ripeness and ripe/unripe drawn on the original image) and ``<stem>.json``::

    {"image": "path/of/source.jpg", "width": W, "height": H, "ripe_threshold": 0.8,
     "detections": [{"class": 0, "name": "strawberry", "score": 0.93,
                     "box": [x1, y1, x2, y2],              # original-image pixels
                     "polygons": [[[x, y], ...], ...],     # mask outline(s), pixels (seg/srr)
                     "ripeness": 0.87 | null, "ripe": true}, ...]}

A video ``<stem>.mp4`` becomes ``<stem>.mp4`` (annotated, same frame rate) and
``<stem>_frames/frame_000000.json`` … (one per frame, as above). ``--save-coco`` also writes
``predictions.json``: a COCO results list in the toolkit's one id convention (:mod:`harvest.srrnet.coco`:
category_id = class id + 1; image_id = image stem, or ``<stem>_<frame>`` for video
frames) that ``harvest eval detections`` scores.

Every image and JSON file is written atomically (:mod:`harvest.engine.durable`): a write that fails
(a full disk) ends the run with one error naming the file, and what the output folder then holds
is the complete outputs of the images before it — never a partial file. (An annotated video is
written by OpenCV's VideoWriter and can be cut short on a full disk.)

The image is letterboxed exactly as in validation and the detections are mapped back through the
inverse letterbox (``postprocess``), so boxes and masks are in the original image's pixels.
"""

from __future__ import annotations

import json
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Sequence

import cv2
import numpy as np
import torch

from harvest.errors import HarvestError

VIDEO_SUFFIXES = (".mp4", ".avi", ".mov", ".mkv", ".m4v", ".webm", ".mpg", ".mpeg")
WRITABLE_SUFFIXES = (".jpg", ".jpeg", ".png", ".bmp")
# RGB colours per class id (cycled): strawberry red, hand/gripper blue, then distinct others
PALETTE = ((230, 40, 50), (40, 110, 230), (250, 200, 30), (60, 200, 90), (200, 60, 220), (30, 210, 210))


class Predictor:
    """Image in, :class:`~harvest.srrnet.postprocess.Detections` out (original-image pixels).

    Args:
        model: an SRRNet (or any module with its output dict) in eval mode.
        names: class names by id. imgsz: square input side (multiple of 32).
        conf, iou, max_det: post-processing. ripe_threshold: ripeness ≥ this is ripe.
        device: where the model runs. precision: the forward pass's
            :class:`~harvest.engine.precision.Precision` (autocast; post-processing in float32).
    """

    def __init__(self, model: torch.nn.Module, names: Sequence[str], imgsz: int, conf: float = 0.25,
                 iou: float = 0.7, max_det: int = 300, ripe_threshold: float = 0.8,
                 device: torch.device = torch.device("cpu"), precision=None, nms: bool = False):
        from harvest.engine.precision import FP32
        from harvest.srrnet.families import FileFamily
        from harvest.srrnet.val import no_ripeness_classes

        self.model, self.names, self.imgsz = model.eval(), list(names), int(imgsz)
        self.nms = bool(nms)  # the model is a YOLO26 one reduced to its one-to-many head: NMS, not top-k
        # what the post-processing needs of a one-to-many head: YOLO11's (per-anchor outputs, NMS)
        self.one_to_many = FileFamily(type(model).__name__, end_to_end=False) if self.nms else None
        self.conf, self.iou, self.max_det, self.ripe_threshold = conf, iou, max_det, ripe_threshold
        self.device = device
        self.precision = precision or FP32
        self.no_ripeness = no_ripeness_classes(self.names)

    @classmethod
    def from_checkpoint(cls, weights: str | Path, imgsz: int | None = None, conf: float | None = None,
                        device: str = "cpu", dtype: str | None = None, half: bool = False,
                        nms: bool = False) -> "Predictor":
        """Load ``weights`` (EMA weights, BatchNorm fused); defaults from the run's config.
        ``dtype`` / ``half``: see :func:`harvest.engine.precision.resolve_precision`. ``nms``: a
        YOLO26-family checkpoint predicts with its one-to-many head and NMS (ultralytics 8.4's
        default) instead of its one-to-one head's top-k; no effect on YOLO11."""
        from harvest.engine.checkpoint import build_from_checkpoint, load_checkpoint
        from harvest.engine.config import run_config
        from harvest.engine.device import select_device
        from harvest.engine.precision import resolve_precision
        from harvest.srrnet.val import check_imgsz

        ckpt = load_checkpoint(weights, expect={"task": "srrnet"})
        cfg = run_config(ckpt)
        post = cfg["postprocess"]
        size = check_imgsz(int(imgsz if imgsz is not None else cfg["train"]["imgsz"]))
        threshold = float(conf if conf is not None else post["conf"])
        if not 0.0 <= threshold < 1.0:
            raise HarvestError(f"--conf must be in [0, 1), got {threshold}")
        dev = select_device(device)
        precision = resolve_precision(dtype, half, dev)
        from harvest.srrnet.families import inference_form

        model, many = inference_form(build_from_checkpoint(ckpt, weights), nms)
        model = model.to(dev)
        return cls(model, ckpt["names"], size, threshold, float(post["iou"]),
                   int(post["max_det"]), float(post["ripe_threshold"]), dev, precision, nms=many)

    def prepare(self, image: np.ndarray):
        """(H, W, 3) uint8 RGB → ((1, 3, S, S) float input, Letterbox) — the validation letterbox."""
        from harvest.datasets.sample import Sample
        from harvest.datasets.transforms import letterbox
        from harvest.srrnet.postprocess import Letterbox

        boxed, params = letterbox(Sample(image=np.ascontiguousarray(image)), self.imgsz)
        tensor = torch.from_numpy(boxed.image).permute(2, 0, 1)[None].float().div_(255.0)
        return tensor, Letterbox(tuple(params.scale), (float(params.pad[0]), float(params.pad[1])),
                                 tuple(params.orig_size))

    @torch.no_grad()
    def __call__(self, image: np.ndarray):
        from harvest.engine.precision import to_float
        from harvest.srrnet.families import family_of
        from harvest.srrnet.postprocess import postprocess

        tensor, box = self.prepare(image)
        with self.precision.autocast():
            outputs = to_float(self.model(tensor.to(self.device)))
        return postprocess(outputs, tuple(tensor.shape[-2:]), [box], conf=self.conf, iou=self.iou,
                           max_det=self.max_det, ripe_threshold=self.ripe_threshold,
                           no_ripeness_classes=self.no_ripeness,
                           family=self.one_to_many or family_of(self.model))[0]


def mask_polygons(mask: np.ndarray, min_points: int = 3) -> list[list[list[float]]]:
    """Outer contours of a (H, W) bool mask as pixel polygons ``[[x, y], ...]`` (pixel corners)."""
    contours, _ = cv2.findContours(mask.astype(np.uint8), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
    out = []
    for contour in contours:
        pts = contour.reshape(-1, 2)
        if len(pts) >= min_points:
            out.append([[float(x), float(y)] for x, y in pts])
    return out


def detections_record(det, names: Sequence[str], image: str, ripe_threshold: float) -> dict:
    """The per-image JSON record (module docstring) of one :class:`Detections`."""
    h, w = det.image_size
    items = []
    for i in range(len(det)):
        rip = float(det.ripeness[i])
        item = {"class": int(det.classes[i]), "name": names[int(det.classes[i])],
                "score": round(float(det.scores[i]), 5),
                "box": [round(float(v), 2) for v in det.boxes[i]],
                "ripeness": None if np.isnan(rip) else round(rip, 4), "ripe": bool(det.ripe[i])}
        if det.masks is not None:
            item["polygons"] = mask_polygons(det.masks[i])
        items.append(item)
    return {"image": image, "width": int(w), "height": int(h), "ripe_threshold": ripe_threshold,
            "detections": items}


def draw(image: np.ndarray, det, names: Sequence[str]) -> np.ndarray:
    """Annotated copy of (H, W, 3) RGB ``image``: mask overlay (40 %), box, 'name score r0.87 ripe'."""
    canvas = image.copy()
    if det.masks is not None and len(det):
        overlay = canvas.copy()
        for i in range(len(det)):
            overlay[det.masks[i]] = PALETTE[int(det.classes[i]) % len(PALETTE)]
        canvas = cv2.addWeighted(overlay, 0.4, canvas, 0.6, 0)
    h, w = canvas.shape[:2]
    thickness = max(1, round(min(h, w) / 320))
    font = max(0.3, min(h, w) / 1000)
    for i in range(len(det)):
        colour = PALETTE[int(det.classes[i]) % len(PALETTE)]
        x1, y1, x2, y2 = (int(round(float(v))) for v in det.boxes[i])
        cv2.rectangle(canvas, (x1, y1), (x2, y2), colour, thickness)
        label = f"{names[int(det.classes[i])]} {float(det.scores[i]):.2f}"
        if not np.isnan(det.ripeness[i]):
            label += f" r{float(det.ripeness[i]):.2f} {'ripe' if det.ripe[i] else 'unripe'}"
        (tw, th), base = cv2.getTextSize(label, cv2.FONT_HERSHEY_SIMPLEX, font, 1)
        top = max(y1 - th - base - 2, 0)
        cv2.rectangle(canvas, (x1, top), (x1 + tw + 2, top + th + base + 2), colour, -1)
        cv2.putText(canvas, label, (x1 + 1, top + th + 1), cv2.FONT_HERSHEY_SIMPLEX, font, (255, 255, 255), 1,
                    cv2.LINE_AA)
    return canvas


@dataclass
class PredictSummary:
    """What a predict run wrote."""

    out_dir: Path
    images: int = 0
    frames: int = 0
    detections: int = 0
    skipped: list[str] = field(default_factory=list)
    seconds: float = 0.0
    coco: Path | None = None

    def to_text(self) -> str:
        done = self.images + self.frames
        lines = [f"predicted {self.images} image(s)" + (f" and {self.frames} video frame(s)" if self.frames else "")
                 + f": {self.detections} detection(s), {self.seconds:.1f}s"
                 + (f" ({1000 * self.seconds / done:.0f} ms per image, end to end)" if done else "")]
        lines += [f"skipped {s}" for s in self.skipped]
        lines.append(f"results in {self.out_dir}")
        if self.coco is not None:
            lines.append(f"COCO results in {self.coco} (score with 'harvest eval detections')")
        return "\n".join(lines)


def _sources(source: Path) -> tuple[list[Path], list[Path]]:
    """(images, videos) under ``source`` (a file or a folder, searched recursively, sorted)."""
    from harvest.datasets.images import is_image_file

    if source.is_file():
        if is_image_file(source):
            return [source], []
        if source.suffix.lower() in VIDEO_SUFFIXES:
            return [], [source]
        raise HarvestError(f"not an image or a video file (suffix '{source.suffix}'); pass an image, a folder "
                           f"of images, or a video ({', '.join(VIDEO_SUFFIXES)})", source)
    if not source.is_dir():
        raise HarvestError("--source not found; pass an image, a folder of images or a video", source)
    files = sorted(p for p in source.rglob("*") if p.is_file())
    images = [p for p in files if is_image_file(p)]
    videos = [p for p in files if p.suffix.lower() in VIDEO_SUFFIXES]
    if not images and not videos:
        raise HarvestError("folder holds no image or video files; check --source", source)
    return images, videos


def _refuse_link_out(source: Path, path: Path) -> None:
    """A file found in the --source folder that is a symbolic link out of it is not read."""
    from harvest.datasets.images import outside_folder

    if source.is_dir():
        escape = outside_folder(source, path, path.relative_to(source).as_posix())
        if escape:
            raise HarvestError(escape, path)


def _unique_stems(paths: Sequence[Path]) -> None:
    seen: dict[str, Path] = {}
    for p in paths:
        if p.stem in seen:
            raise HarvestError(f"two sources have the stem '{p.stem}' ({seen[p.stem]} and {p}); outputs and COCO "
                               "image ids are named by stem — rename one or predict the folders separately", p)
        seen[p.stem] = p


def predict_srrnet(weights: str | Path, source: str | Path, out: str | Path | None = None,
                   conf: float | None = None, imgsz: int | None = None, save_coco: bool = False,
                   device: str = "cpu", dtype: str | None = None, half: bool = False,
                   exist_ok: bool = False, nms: bool = False) -> PredictSummary:
    """Predict every image / video frame of ``source``; see the module docstring for the outputs.
    ``dtype`` / ``half``: the forward pass's precision (bf16 on the CPU, fp16 on CUDA). ``nms``: a
    YOLO26 checkpoint's one-to-many head with NMS (see :meth:`Predictor.from_checkpoint`).

    ``out`` must be new or empty unless ``exist_ok`` (ultralytics' ``exist_ok``): earlier results
    are never mixed with these by accident. Without ``out`` a fresh ``runs/predict/exp*`` is used.
    Unreadable images inside a folder, and files that are symbolic links out of it, are skipped with
    a warning (a video that is such a link is an error); a single unreadable image is an error.
    """
    from harvest.datasets.images import read_image
    from harvest.engine.run import new_run_dir
    from harvest.srrnet.coco import detections_to_coco, write_coco_results

    source = Path(source)
    if out is not None and not exist_ok and Path(out).exists() and (not Path(out).is_dir() or any(Path(out).iterdir())):
        raise HarvestError("--out exists and is not empty; pass --exist-ok to write into it (files of the same "
                           "name are replaced) or choose another folder", out)
    predictor = Predictor.from_checkpoint(weights, imgsz=imgsz, conf=conf, device=device, dtype=dtype, half=half,
                                          nms=nms)
    images, videos = _sources(source)
    _unique_stems(images + videos)
    out_dir = new_run_dir("predict", out=out)
    summary = PredictSummary(out_dir)
    coco: list[dict] = []
    start = time.perf_counter()
    from harvest.engine.progress import epoch_bar

    for path in epoch_bar(images, len(images), "predict") if len(images) > 1 else images:
        try:
            _refuse_link_out(source, path)
            image = read_image(path)
        except HarvestError as exc:
            if len(images) == 1 and not videos:
                raise
            print(f"warning: {exc}; skipped", file=sys.stderr)
            summary.skipped.append(str(path))
            continue
        det = predictor(image)
        suffix = path.suffix.lower() if path.suffix.lower() in WRITABLE_SUFFIXES else ".jpg"
        _write_image(out_dir / f"{path.stem}{suffix}", draw(image, det, predictor.names))
        _write_json(out_dir / f"{path.stem}.json", detections_record(det, predictor.names, str(path),
                                                                     predictor.ripe_threshold))
        if save_coco:
            coco += detections_to_coco(path.stem, det.boxes, det.scores, det.classes, det.masks, det.ripeness)
        summary.images += 1
        summary.detections += len(det)
    for path in videos:
        _refuse_link_out(source, path)
        _predict_video(predictor, path, out_dir, summary, coco if save_coco else None)
    summary.seconds = time.perf_counter() - start
    if save_coco:
        summary.coco = write_coco_results(out_dir / "predictions.json", coco)
    return summary


def _predict_video(predictor: Predictor, path: Path, out_dir: Path, summary: PredictSummary,
                   coco: list | None) -> None:
    """Annotated ``<stem>.mp4`` plus ``<stem>_frames/frame_NNNNNN.json`` for one video."""
    from harvest.srrnet.coco import detections_to_coco

    capture = cv2.VideoCapture(str(path))
    if not capture.isOpened():
        raise HarvestError("cannot open this video (codec not supported by OpenCV, or not a video); convert it "
                           "to MP4 (H.264) or extract the frames as images", path)
    fps = capture.get(cv2.CAP_PROP_FPS) or 30.0
    frames_dir = out_dir / f"{path.stem}_frames"
    frames_dir.mkdir(parents=True, exist_ok=True)
    writer = None
    index = 0
    try:
        while True:
            ok, frame = capture.read()
            if not ok:
                break
            image = cv2.cvtColor(frame, cv2.COLOR_BGR2RGB)
            det = predictor(image)
            if writer is None:
                h, w = frame.shape[:2]
                writer = cv2.VideoWriter(str(out_dir / f"{path.stem}.mp4"), cv2.VideoWriter_fourcc(*"mp4v"),
                                         float(fps), (w, h))
            writer.write(cv2.cvtColor(draw(image, det, predictor.names), cv2.COLOR_RGB2BGR))
            record = detections_record(det, predictor.names, f"{path}#{index}", predictor.ripe_threshold)
            record["frame"] = index
            _write_json(frames_dir / f"frame_{index:06d}.json", record)
            if coco is not None:
                coco += detections_to_coco(f"{path.stem}_{index:06d}", det.boxes, det.scores, det.classes,
                                           det.masks, det.ripeness)
            summary.frames += 1
            summary.detections += len(det)
            index += 1
    finally:
        capture.release()
        if writer is not None:
            writer.release()
    if index == 0:
        raise HarvestError("the video has no readable frame; check the file", path)


def _write_image(path: Path, image: np.ndarray) -> None:
    """Encode an RGB image by ``path``'s suffix and write it durably (a full disk: WriteError, no partial file)."""
    from harvest.engine.durable import durable_write_bytes

    ok, buf = cv2.imencode(path.suffix, cv2.cvtColor(image, cv2.COLOR_RGB2BGR))
    if not ok:
        raise HarvestError(f"OpenCV cannot encode a {path.suffix} image; predict into another format", path)
    durable_write_bytes(path, buf.tobytes())


def _write_json(path: Path, record: dict) -> None:
    from harvest.engine.durable import durable_write_text as atomic_write_text

    atomic_write_text(path, json.dumps(record, indent=1) + "\n")
