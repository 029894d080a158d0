"""What an exported file says about itself (``meta.json``): enough to use it without this package.

Common keys::

    format "harvest-export", format_version 1, task, model (registry name), model_kwargs,
    names (class names, index = class id), harvest_version, torch_version, source (checkpoint file
    name), epoch (epochs the checkpoint had trained),
    input   {name, shape, dtype, layout, channels, value_scale, mean, std, resize, ...}
    outputs [{name, shape, meaning}, ...]   in the file's output order

Task keys:

- srrnet ``postprocess``: conf, iou, max_det, ripe_threshold, no_ripeness_classes (ids whose
  ripeness is meaningless, e.g. ``hand``), mask_threshold 0.5, strides, reg_max, and the family's
  flag ``harvest.srrnet.families.META_KEY`` (true: the outputs are the top max_det detections of an
  NMS-free YOLO26-family model; keep those with score > conf, no NMS; false: per-anchor outputs that
  need NMS).
- grasp ``rule``: the abort rule (same error class on 2 consecutive frames).
- slip ``features`` (column order), ``mean``/``std`` (standardise each frame: (x − mean) / std),
  ``window``, ``horizon``, ``label_rule`` and ``rule`` (the consecutive-prediction rules).

Inputs: the model's input is what its eager ``forward`` takes; ``value_scale``, ``mean`` and
``std`` say how to get there from uint8 RGB pixels: ``x = (pixel · value_scale − mean) / std``.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

from harvest.engine.config import with_defaults
from harvest.srrnet.families import META_KEY
from harvest.srrnet.val import no_ripeness_classes

FORMAT = "harvest-export"
FORMAT_VERSION = 1
META_FILE = "meta.json"  # TorchScript extra-file name and ONNX metadata_props key

MAX_IMGSZ = 4096  # the largest square input side an exported file may declare


def _number(value, low: float, high: float, integer: bool = False) -> bool:
    """True when ``value`` is a JSON number (not a string or bool) within [low, high]."""
    if type(value) not in ((int,) if integer else (int, float)):
        return False
    try:
        return math.isfinite(value) and low <= value <= high
    except OverflowError:  # an integer too large for a float
        return False


def meta_problems(meta: dict, task: str) -> list[str]:
    """What is wrong with the fields of ``meta.json`` that the runtime uses, one entry per bad field.

    Checked before anything is allocated from them: ``input.shape`` (an image task's side S a
    positive multiple of the largest stride, at most ``MAX_IMGSZ``), ``names``, slip ``window``,
    ``mean``/``std`` (one finite number per feature, std > 0), SRR-Net ``postprocess`` thresholds.
    """
    problems = []
    names = meta.get("names")
    if not (isinstance(names, list) and names and all(isinstance(n, str) for n in names) and len(names) <= 1000):
        problems.append("'names' must be a list of 1-1000 class-name strings")
    shape = (meta.get("input") or {}).get("shape") if isinstance(meta.get("input"), dict) else None
    if not (isinstance(shape, list) and 3 <= len(shape) <= 4 and all(_number(s, 1, 2**20, True) for s in shape)):
        problems.append(f"'input.shape' must be a list of 3-4 positive integers, got {shape!r:.60}")
        shape = None
    if task == "slip":
        features = meta.get("features")
        count = len(features) if isinstance(features, list) and features else 7
        window = meta["window"] if "window" in meta else with_defaults("slip", None)["data"]["window"]
        if not _number(window, 1, 1000, True):
            problems.append(f"'window' must be an integer in [1, 1000], got {meta.get('window')!r:.40}")
        for key, low in (("mean", -1e12), ("std", 1e-12)):
            value = meta.get(key)
            if not (isinstance(value, list) and len(value) == count and all(_number(v, low, 1e12) for v in value)):
                problems.append(f"'{key}' must be a list of {count} finite numbers{' > 0' if key == 'std' else ''}, "
                                f"got {value!r:.60}")
        return problems
    post = meta.get("postprocess") if isinstance(meta.get("postprocess"), dict) else {}
    strides = post.get("strides", [32]) if task == "srrnet" else [1]
    if not (isinstance(strides, list) and strides and all(_number(s, 1, 256, True) for s in strides)):
        problems.append(f"'postprocess.strides' must be a list of positive integers, got {strides!r:.40}")
        strides = [32]
    if shape is not None:
        side, stride = shape[-1], max(strides)
        if shape[-2] != side or side > MAX_IMGSZ or side % stride:
            problems.append(f"input side {shape[-2]}x{side} must be square, a positive multiple of {stride} and "
                            f"at most {MAX_IMGSZ}")
    if task == "srrnet":
        for key, low, high, integer in (("conf", 0, 1, False), ("iou", 0, 1, False), ("max_det", 1, 10000, True)):
            if key in post and not _number(post[key], low, high, integer):
                problems.append(f"'postprocess.{key}' must be {'an integer' if integer else 'a number'} in "
                                f"[{low}, {high}], got {post[key]!r:.40}")
    return problems


# uint8 pixel → model input, per task (grasp: ImageNet statistics, as the classifier was trained)
IMAGENET_MEAN = [0.485, 0.456, 0.406]
IMAGENET_STD = [0.229, 0.224, 0.225]

OUTPUT_MEANINGS = {
    "boxes": "xyxy boxes in input (letterboxed) pixels, one per anchor",
    "scores": "class probabilities (sigmoid) per anchor",
    "mask_coeffs": "mask coefficients per anchor; mask logits = coeffs @ protos",
    "protos": "mask prototypes (logit space) at stride 4 of the input",
    "ripeness": "ripeness score per anchor in [0, ripeness_max]; ripe when >= postprocess.ripe_threshold",
    "logits": "class logits; softmax gives probabilities",
}
# the end-to-end (YOLO26-family) layout: k = min(max_det, anchors) detections, selected in the graph
OUTPUT_MEANINGS_E2E = dict(
    OUTPUT_MEANINGS,
    boxes="xyxy boxes in input (letterboxed) pixels of the top-k detections, by descending score (no NMS needed)",
    scores="class probability of each detection; keep those > postprocess.conf",
    classes="class id of each detection (int64)",
    anchors="index of the anchor each detection comes from (int64; level-major, row-major over strides 8, 16, 32)",
    mask_coeffs="mask coefficients of each detection; mask logits = coeffs @ protos",
    ripeness="ripeness of each detection in [0, ripeness_max]; ripe when >= postprocess.ripe_threshold",
)


def _section(ckpt: dict, task: str, name: str) -> dict:
    """Config section ``name`` of the checkpoint's run, missing keys filled from the packaged defaults."""
    return with_defaults(task, ckpt.get("config"))[name]


def _plain(value):
    """Tensors and numpy values → JSON-ready lists and numbers."""
    if hasattr(value, "tolist"):
        return value.tolist()
    if isinstance(value, dict):
        return {str(k): _plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    return value


def build_metadata(task: str, ckpt: dict, source: str | Path, input_shape: list[int],
                   output_shapes: dict[str, list[int]], end_to_end: bool = False,
                   reg_max: int | None = None) -> dict:
    """The ``meta.json`` payload for an export of ``ckpt``.

    Args:
        task: ``srrnet`` | ``grasp`` | ``slip``.
        ckpt: the loaded harvest checkpoint.
        source: the checkpoint path (only its file name is recorded).
        input_shape: the example input's shape, e.g. [1, 3, 640, 640] (dim 0 is the batch).
        output_shapes: output name → shape on that input, in output order.
        end_to_end: the SRR-Net outputs are final detections (``OUTPUT_MEANINGS_E2E``).
        reg_max: the exported head's box bins (None: 1 for end-to-end, else the run's ``model.reg_max``;
            a YOLO26 one-to-many export passes 1).
    """
    import torch

    from harvest import __version__

    names = list(ckpt.get("names") or [])
    meta = {
        "format": FORMAT, "format_version": FORMAT_VERSION, "task": task, "model": ckpt["model"],
        "model_kwargs": _plain(ckpt.get("model_kwargs") or {}), "names": names,
        "harvest_version": str(__version__), "torch_version": str(torch.__version__),
        "source": Path(source).name, "epoch": int(ckpt.get("epoch", 0) or 0),
        "outputs": [{"name": n, "shape": list(s), "meaning": (OUTPUT_MEANINGS_E2E if end_to_end else OUTPUT_MEANINGS)[n]}
                    for n, s in output_shapes.items()],
    }
    if task == "srrnet":
        post = _section(ckpt, "srrnet", "postprocess")
        kwargs = {**_section(ckpt, "srrnet", "model"), **(ckpt.get("model_kwargs") or {})}
        meta["input"] = {"name": "images", "shape": list(input_shape), "dtype": "float32", "layout": "NCHW",
                         "channels": "RGB", "value_scale": 1.0 / 255.0, "mean": [0.0, 0.0, 0.0],
                         "std": [1.0, 1.0, 1.0], "resize": "letterbox", "pad_value": 114,
                         "note": "scale the longer side to fit S keeping the aspect ratio, centre it on a "
                                 "grey (114) S x S canvas; the batch dimension is free"}
        meta["postprocess"] = {
            "conf": float(post["conf"]), "iou": float(post["iou"]),
            "max_det": int(post["max_det"]), "ripe_threshold": float(post["ripe_threshold"]),
            "no_ripeness_classes": list(no_ripeness_classes(names)),
            "mask_threshold": 0.5, "strides": [8, 16, 32],
            "reg_max": int(reg_max) if reg_max is not None else 1 if end_to_end else int(kwargs["reg_max"]),
            META_KEY: bool(end_to_end),
            "ripeness_max": float(kwargs["ripeness_max"]),
        }
    elif task == "grasp":
        meta["input"] = {"name": "images", "shape": list(input_shape), "dtype": "float32", "layout": "NCHW",
                         "channels": "RGB", "value_scale": 1.0 / 255.0, "mean": IMAGENET_MEAN,
                         "std": IMAGENET_STD, "resize": "stretch",
                         "note": "resize the frame to S x S (area interpolation when shrinking), then "
                                 "x = (pixel / 255 - mean) / std per channel; the batch dimension is free"}
        meta["rule"] = {"consecutive": 2, "abort_classes": [1, 2],
                        "text": "abort when the same error class (1 empty or 2 unripe) is output on 2 "
                                "consecutive frames; class 0 continues"}
    elif task == "slip":
        extra = ckpt.get("extra") or {}
        data = _section(ckpt, "slip", "data")
        from harvest.datasets.slip import FEATURES

        meta["input"] = {"name": "features", "shape": list(input_shape), "dtype": "float32",
                         "layout": "batch, frame (oldest first), feature",
                         "note": "the last `window` frames' 7 features, each standardised as "
                                 "(x - mean) / std; the batch dimension is free"}
        meta["features"] = list(FEATURES)
        meta["mean"] = [float(v) for v in _plain(extra["mean"])]
        meta["std"] = [float(v) for v in _plain(extra["std"])]
        meta["window"] = int(extra.get("window", data["window"]))
        meta["horizon"] = int(extra.get("horizon", data["horizon"]))
        meta["label_rule"] = str(extra.get("label_rule", data["label_rule"]))
        meta["rule"] = {"consecutive": 2,
                        "text": "2 consecutive 'slipped' -> abort; 2 consecutive 'slipping' -> secondary "
                                "snap-off (once per cycle); 2 consecutive 'normal' -> carry on"}
    else:
        raise ValueError(f"unknown task '{task}'")
    return meta


def dumps(meta: dict) -> str:
    """``meta`` as the JSON text stored in the file (sorted keys: byte-identical re-exports)."""
    return json.dumps(meta, indent=1, sort_keys=True)
