"""Trained models as per-frame perception callables for the runtime (SPEC §4, §5).

The runtime is torch-free and takes plain callables; this module builds them from files:

    grasp = load_grasp("grasp/best.pt")          # or an ONNX export (TorchScript/.pt2: trust_code=True)
    probs = grasp(image)                          # (H, W, 3) uint8 RGB -> (3,) probabilities
    snap = load_snap_features("snap/best.pt")     # SnapData-fine-tuned SRR-Net
    features = snap(image)                        # -> (7,) SlipData features of this frame
    slip = load_slip("slip/best.pt")              # SlipPredictor: push features, get (3,) or None
    path = SlipPath(snap, slip)                   # frame -> features -> LSTM window -> (3,) | None

A per-frame call allocates no input: the model is loaded once, inputs live in preallocated
buffers that are filled in place (resize into a fixed uint8 array, normalise in place), and the
forward pass runs under ``torch.inference_mode``. The returned probability/feature arrays are
reused by the next call: the controller converts them to a class at once; copy to keep them.
Buffers are rebuilt only when the camera's resolution changes. The forward pass itself of course
makes its intermediate tensors (PyTorch's allocator recycles them).

An eager harvest checkpoint (``weights/best.pt``, loaded with ``weights_only``) and every file
``harvest export`` writes (TorchScript, ExportedProgram ``.pt2``, AOTInductor ``.aoti.pt2``, ONNX,
INT8 ONNX) are accepted; the file's kind is read from its content, not from its name
(:func:`harvest.engine.trust.file_kind`). The formats that run code when loaded (TorchScript,
``.pt2``, ``.aoti.pt2``) load only with ``trust_code=True`` (the CLI's ``--trust-code``): every
``load_*`` here passes it to :func:`harvest.engine.trust.check_trust` before torch opens the file. Eager SRR-Net runs through the same decoding wrapper as
the export (:class:`harvest.export.wrappers.SRRNetExport`), so all kinds share one post-processing
path; an exported file's module takes and returns torch tensors whatever runs it (ONNX Runtime
included, :class:`harvest.export.formats.OnnxRunner`).

Precision: ``load_grasp`` and ``load_snap_features`` take ``dtype`` / ``half``
(:func:`harvest.engine.precision.resolve_precision`: bf16 on the CPU, fp16 on CUDA) for an eager
checkpoint; the forward pass runs under autocast and the outputs are post-processed in float32.
An exported file runs in the precision it was exported in (asking it for another is an error).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Optional, Sequence

import cv2
import numpy as np
import torch

from harvest.datasets.grasp import IMAGENET_MEAN, IMAGENET_STD
from harvest.datasets.synth.episodes import features_from_masks
from harvest.datasets.transforms import letterbox_params
from harvest.engine.precision import FP32, Precision, resolve_precision, to_float
from harvest.errors import HarvestError
from harvest.srrnet.postprocess import Letterbox, assemble_masks, nms

PAD_VALUE = 114  # letterbox border grey, as SRR-Net was trained


# ---------------------------------------------------------------------------------------- loading

def is_torchscript(path: str | Path) -> bool:
    """True when ``path`` is a TorchScript archive (it holds compiled ``code/``), not a ``torch.save`` file."""
    from harvest.engine.trust import file_kind

    return file_kind(path) == "torchscript"


@dataclass
class LoadedModel:
    """A model ready for per-frame inference and what its inputs need.

    Attributes:
        module: eval-mode callable; grasp/slip return logits (or a 1-tuple of them), srrnet the export
            layout (boxes xyxy input px, scores, mask_coeffs, protos[, ripeness]).
        kind: ``eager`` | ``torchscript`` | ``exported`` | ``aoti`` | ``onnx``. task: ``grasp`` | ``slip`` | ``srrnet``.
        names: class names (index = class id). imgsz: square input side (None for slip).
        info: task extras: slip ``mean``/``std``/``window``; srrnet ``conf``/``iou``/``max_det``/
            ``ripe_threshold``/``family`` (its ``end_to_end``: the module returns top-k detections,
            :class:`harvest.export.wrappers.SRRNetE2EExport`) and ``outputs`` (the module's output names, in order).
        path: the file it came from.
    """

    module: Any
    kind: str
    task: str
    names: list
    imgsz: Optional[int]
    info: dict = field(default_factory=dict)
    path: str = ""


def _load_eager(path: Path, task: str) -> LoadedModel:
    from harvest.engine.checkpoint import build_from_checkpoint, checkpoint_entry, load_checkpoint
    from harvest.engine.config import run_config

    ckpt = load_checkpoint(path, expect={"task": task})
    model = build_from_checkpoint(ckpt, path)
    config = run_config(ckpt)
    extra = ckpt.get("extra") or {}
    names = list(ckpt.get("names") or [])
    if task == "grasp":
        imgsz = int(checkpoint_entry(ckpt, path, "config.train.imgsz"))
        return LoadedModel(model, "eager", task, names, imgsz, {}, str(path))
    if task == "slip":
        info = {"mean": checkpoint_entry(ckpt, path, "extra.mean"), "std": checkpoint_entry(ckpt, path, "extra.std"),
                "window": int(extra.get("window", config["data"]["window"]))}
        return LoadedModel(model, "eager", task, names, None, info, str(path))
    from harvest.export.wrappers import srrnet_export_module
    from harvest.srrnet.families import family_of

    imgsz = int(extra.get("imgsz") or config["train"]["imgsz"])
    post = config["postprocess"]
    info = {"conf": float(post["conf"]), "iou": float(post["iou"]),
            "max_det": int(post["max_det"]), "ripe_threshold": float(post["ripe_threshold"]),
            "family": family_of(model)}
    module = srrnet_export_module(model, imgsz, info["max_det"]).eval()
    info["outputs"] = list(module.output_names)
    return LoadedModel(module, "eager", task, names, imgsz, info, str(path))


def _load_exported(path: Path, task: str, kind: str, trust_code: bool) -> LoadedModel:
    from harvest.export.formats import load_exported_file

    label = {"torchscript": "TorchScript", "exported": "ExportedProgram", "aoti": "AOTInductor",
             "onnx": "ONNX", "openvino": "OpenVINO"}[kind]
    try:
        loaded = load_exported_file(path, trust_code=trust_code)
    except HarvestError as exc:  # the reason, with this task's export command as the fix
        raise HarvestError(f"{exc.message.split('; ')[0]}; re-export it with 'harvest export {task} --format {kind}'",
                           path) from None
    module, meta = loaded.module, loaded.meta
    if meta.get("task") != task:
        raise HarvestError(f"exported model is for task '{meta.get('task')}', expected '{task}'; pass a "
                           f"file from 'harvest export {task}'", path)
    try:
        return _exported_model(module, meta, path, task, kind)
    except (KeyError, IndexError, TypeError, ValueError) as exc:  # a hand-edited or foreign meta.json
        raise HarvestError(f"this {label} file's meta.json lacks or garbles {exc}; re-export it with "
                           f"'harvest export {task} --format {kind}'", path) from None


def _exported_model(module, meta: dict, path: Path, task: str, kind: str) -> LoadedModel:
    from harvest.engine.config import default_config
    from harvest.export.metadata import meta_problems
    from harvest.srrnet.families import META_KEY

    problems = meta_problems(meta, task)  # before any buffer is sized from these fields
    if problems:
        raise HarvestError(f"meta.json refused: {'; '.join(problems)}; re-export it with "
                           f"'harvest export {task} --format {kind}'", path)
    names = list(meta.get("names") or [])
    if task == "slip":
        info = {"mean": meta["mean"], "std": meta["std"],
                "window": int(meta["window"] if "window" in meta else default_config("slip")["data"]["window"])}
        return LoadedModel(module, kind, task, names, None, info, str(path))
    imgsz = int(meta["input"]["shape"][-1])
    info = {}
    if task == "srrnet":
        # a key a hand-edited meta.json lacks: the srrnet.yaml default, as for a checkpoint's config
        post = {**default_config("srrnet")["postprocess"], **(meta.get("postprocess") or {})}
        info = {"conf": float(post["conf"]), "iou": float(post["iou"]),
                "max_det": int(post["max_det"]), "ripe_threshold": float(post["ripe_threshold"]),
                "family": _exported_family(meta, bool(post.get(META_KEY, False))),
                "outputs": [o["name"] for o in meta["outputs"]]}
    return LoadedModel(module, kind, task, names, imgsz, info, str(path))


def _exported_family(meta: dict, end_to_end: bool):
    """The SRR-Net family of an exported file as its post-processing needs it (``meta.json``'s flag),
    without importing the model code."""
    from harvest.srrnet.families import FileFamily

    return FileFamily(str(meta.get("model") or ""), end_to_end)


def load_model(path: str | Path, task: str, trust_code: bool = False) -> LoadedModel:
    """Load a harvest checkpoint or any exported file of ``task`` for inference on the CPU.

    ``trust_code``: allow TorchScript / ``.pt2`` / ``.aoti.pt2`` files, which run code when loaded.

    Raises:
        HarvestError: missing file, a code-running format without ``trust_code``, unsafe or foreign
            checkpoint, or a model of another task.
    """
    path = Path(path)
    if not path.is_file():
        raise HarvestError(f"{task} model not found; pass weights/best.pt from 'harvest train {task}' or a "
                           f"file from 'harvest export {task}'", path)
    from harvest.engine.trust import check_trust
    from harvest.export.formats import FORMATS

    kind = check_trust(path, trust_code)  # before torch opens it; its refusal is the message as is
    return _load_exported(path, task, kind, trust_code) if kind in FORMATS else _load_eager(path, task)


def _precision(loaded: "LoadedModel", dtype: Optional[str], half: bool) -> Precision:
    """The forward pass's precision for ``loaded``: only an eager checkpoint can change it."""
    precision = resolve_precision(dtype, half, "cpu")
    if precision.name != "fp32" and loaded.kind != "eager":
        raise HarvestError(f"--dtype/--half apply to a checkpoint (best.pt); this {loaded.kind} file runs in the "
                           "precision it was exported in — pass the checkpoint instead", loaded.path)
    return precision


def _first(out):
    """A model's logits whether it returns a tensor (eager) or a 1-tuple (exported)."""
    return out[0] if isinstance(out, (tuple, list)) else out


# ------------------------------------------------------------------------------------------ grasp

class GraspClassifier:
    """Micro-camera frame → grasp class probabilities, with preallocated buffers.

    Args:
        model: maps (1, 3, S, S) float32 ImageNet-normalised RGB → (1, 3) logits (or a 1-tuple).
        imgsz: the square side S it was trained at.

    ``__call__(image)``: (H, W, 3) uint8 RGB → (3,) float32 probabilities (0 ripe held, 1 empty,
    2 unripe held), the same preprocessing as training (``harvest.datasets.grasp.preprocess``).
    ``precision``: the forward pass's :class:`~harvest.engine.precision.Precision` (default fp32).
    """

    def __init__(self, model, imgsz: int, mean: Sequence[float] = IMAGENET_MEAN,
                 std: Sequence[float] = IMAGENET_STD, precision: Precision = FP32):
        self.model = model.eval() if hasattr(model, "eval") else model
        self.precision = precision
        self.imgsz = int(imgsz)
        self.resized = np.empty((self.imgsz, self.imgsz, 3), np.uint8)
        self._chw = torch.from_numpy(self.resized).permute(2, 0, 1)  # a view: no copy per frame
        self.input = torch.empty(1, 3, self.imgsz, self.imgsz)
        std_t = torch.tensor(std, dtype=torch.float32).view(3, 1, 1)
        self._scale = 1.0 / (255.0 * std_t)          # x / 255 / std in one multiply
        self._shift = torch.tensor(mean, dtype=torch.float32).view(3, 1, 1) / std_t
        self.probs = np.zeros(3, np.float32)

    def preprocess(self, image: np.ndarray) -> torch.Tensor:
        """Fill ``self.input`` from one frame (area interpolation when shrinking) and return it."""
        h, w = image.shape[:2]
        interp = cv2.INTER_AREA if (h > self.imgsz or w > self.imgsz) else cv2.INTER_LINEAR
        out = cv2.resize(image, (self.imgsz, self.imgsz), dst=self.resized, interpolation=interp)
        if out is not self.resized:  # OpenCV declined the buffer (e.g. a non-contiguous frame)
            np.copyto(self.resized, out)
        with torch.inference_mode():
            self.input[0].copy_(self._chw)
            self.input.mul_(self._scale).sub_(self._shift)
        return self.input

    def __call__(self, image: np.ndarray) -> np.ndarray:
        self.preprocess(image)
        with torch.inference_mode(), self.precision.autocast():
            logits = _first(self.model(self.input))
        with torch.inference_mode():
            self.probs[:] = torch.softmax(logits[0].float(), dim=-1).numpy()
        return self.probs


def load_grasp(path: str | Path, dtype: Optional[str] = None, half: bool = False,
               trust_code: bool = False) -> GraspClassifier:
    """A :class:`GraspClassifier` from a grasp checkpoint or any exported file (TorchScript, .pt2, .aoti.pt2, ONNX);
    ``dtype`` / ``half``: the precision of a checkpoint's forward pass; ``trust_code``: see :func:`load_model`."""
    loaded = load_model(path, "grasp", trust_code)
    return GraspClassifier(loaded.module, loaded.imgsz, precision=_precision(loaded, dtype, half))


# ------------------------------------------------------------------------------------------- slip

class _Logits:
    """Calls a module and hands back its logits tensor (exported classifiers return a 1-tuple)."""

    def __init__(self, module):
        self.module = module.eval() if hasattr(module, "eval") else module

    def eval(self):
        return self

    def __call__(self, x):
        return _first(self.module(x))


def load_slip(path: str | Path, trust_code: bool = False):
    """A :class:`harvest.classifiers.slip.SlipPredictor` from a slip checkpoint or any exported file
    (``trust_code``: see :func:`load_model`)."""
    from harvest.classifiers.slip import SlipPredictor

    loaded = load_model(path, "slip", trust_code)
    return SlipPredictor(_Logits(loaded.module), loaded.info["mean"], loaded.info["std"], loaded.info["window"])


# ---------------------------------------------------------------------------------------- srr-net

class SnapFeatures:
    """Micro-camera frame → SlipData's 7 features from a SnapData SRR-Net's masks (SPEC §5).

    Args:
        model: the export layout: (1, 3, S, S) float in [0, 1], letterboxed → (boxes (1, A, 4) xyxy
            input px, scores (1, A, C), mask_coeffs (1, A, K), protos (1, K, S/4, S/4), ...), or with
            ``end_to_end`` the end-to-end layout (boxes (1, k, 4), scores (1, k), classes (1, k),
            mask_coeffs (1, k, K), protos, ...: top-k detections, no NMS).
        imgsz: S. names: class names; must include ``strawberry`` and ``background``.
        conf, iou, max_det: detection threshold, NMS IoU, detections kept.
        end_to_end: the model is an end-to-end (YOLO26-family) export: keep score > conf, no NMS.
        precision: the forward pass's :class:`~harvest.engine.precision.Precision` (default fp32).

    ``__call__(image)``: (H, W, 3) uint8 RGB → (7,) float64 features: strawberry, gripper and
    background pixel shares (sum 1; strawberry = union of its masks, background = union of the
    background masks outside the strawberry, gripper = the rest) and the strawberry's box w, h,
    centre x, y normalised to the image (zeros when no strawberry is detected). Masks are
    assembled at the resolution the network sees (the frame letterboxed into S), which the
    shares do not depend on beyond pixel rounding.
    """

    def __init__(self, model, imgsz: int, names: Sequence[str], conf: float = 0.25, iou: float = 0.7,
                 max_det: int = 100, end_to_end: bool = False, precision: Precision = FP32):
        lowered = [str(n).lower() for n in names]
        if "strawberry" not in lowered or "background" not in lowered:
            raise HarvestError(f"this SRR-Net's classes are {list(names)}; slip features need a model "
                               "fine-tuned on SnapData (classes strawberry, background): "
                               "'harvest train srrnet --data SNAP_DIR'")
        self.model = model.eval() if hasattr(model, "eval") else model
        self.imgsz = int(imgsz)
        self.strawberry, self.background = lowered.index("strawberry"), lowered.index("background")
        self.conf, self.iou, self.max_det = float(conf), float(iou), int(max_det)
        self.end_to_end = bool(end_to_end)
        self.end2end = self.end_to_end  # the attribute's former name, read by callers
        self.precision = precision
        self.canvas = np.full((self.imgsz, self.imgsz, 3), PAD_VALUE, np.uint8)
        self._chw = torch.from_numpy(self.canvas).permute(2, 0, 1)
        self.input = torch.empty(1, 3, self.imgsz, self.imgsz)
        self.features = np.zeros(7, np.float64)
        self._shape: Optional[tuple] = None
        self.detections = 0  # detections kept on the last frame

    def _layout(self, h: int, w: int) -> None:
        """Letterbox geometry and the resize buffer for frames of (h, w); rebuilt only on a new size."""
        params = letterbox_params((h, w), self.imgsz)
        new_w, new_h = round(w * params.scale[0]), round(h * params.scale[1])
        left, top = params.pad
        self.canvas[:] = PAD_VALUE
        self._resized = np.empty((new_h, new_w, 3), np.uint8)
        self._window = (slice(top, top + new_h), slice(left, left + new_w))
        self._interp = cv2.INTER_AREA if params.scale[0] < 1 else cv2.INTER_LINEAR
        self._pad = torch.tensor([left, top, left, top], dtype=torch.float32)
        self._limits = torch.tensor([new_w, new_h, new_w, new_h], dtype=torch.float32)
        # masks on the letterboxed content itself: "original" pixel = input pixel − pad
        self._content = Letterbox((1.0, 1.0), (float(left), float(top)), (new_h, new_w))
        self._shape = (h, w)

    def preprocess(self, image: np.ndarray) -> torch.Tensor:
        """Letterbox one frame into ``self.input`` (values in [0, 1]) and return it."""
        h, w = image.shape[:2]
        if self._shape != (h, w):
            self._layout(h, w)
        out = cv2.resize(image, self._resized.shape[1::-1], dst=self._resized, interpolation=self._interp)
        if out is not self._resized:
            np.copyto(self._resized, out)
        self.canvas[self._window] = self._resized
        with torch.inference_mode():
            self.input[0].copy_(self._chw)
            self.input.mul_(1.0 / 255.0)
        return self.input

    def masks(self, outputs) -> tuple[np.ndarray, np.ndarray]:
        """(fruit, background) (h', w') bool masks on the letterboxed content from the model outputs."""
        if self.end_to_end:  # top-k detections by descending score already: threshold only
            boxes, scores, classes, coeffs, protos = (out[0] for out in outputs[:5])
            anchor = (scores > self.conf).nonzero()[:, 0][:self.max_det]
            cls = classes[anchor]
        else:
            boxes, scores, coeffs, protos = outputs[0][0], outputs[1][0], outputs[2][0], outputs[3][0]
            anchor, cls, _ = nms(boxes.float(), scores.float(), self.conf, self.iou, self.max_det)
        self.detections = int(anchor.numel())
        h, w = self._content.orig_size
        if self.detections == 0:
            empty = np.zeros((h, w), bool)
            return empty, empty
        box = boxes[anchor].float() - self._pad
        box = torch.minimum(box.clamp(min=0), self._limits)
        masks = assemble_masks(coeffs[anchor], protos, box, (self.imgsz, self.imgsz), self._content).numpy()
        classes = cls.numpy()
        fruit = masks[classes == self.strawberry].any(0) if (classes == self.strawberry).any() else np.zeros((h, w), bool)
        back = masks[classes == self.background].any(0) if (classes == self.background).any() else np.zeros((h, w), bool)
        return fruit, back & ~fruit

    def __call__(self, image: np.ndarray) -> np.ndarray:
        self.preprocess(image)
        with torch.inference_mode():
            with self.precision.autocast():
                outputs = self.model(self.input)
            fruit, back = self.masks(to_float(outputs))
        self.features[:] = features_from_masks(fruit, back)
        return self.features


def load_snap_features(path: str | Path, conf: Optional[float] = None, imgsz: Optional[int] = None,
                       dtype: Optional[str] = None, half: bool = False, trust_code: bool = False) -> SnapFeatures:
    """A :class:`SnapFeatures` from a SnapData SRR-Net checkpoint or any exported file.

    ``conf`` defaults to the model's ``postprocess.conf`` (0.25); ``imgsz`` to its training size
    (an eager checkpoint only: an exported file is fixed to the size it was traced at);
    ``dtype`` / ``half``: the precision of a checkpoint's forward pass (bf16 on the CPU);
    ``trust_code``: see :func:`load_model`.
    """
    loaded = load_model(path, "srrnet", trust_code)
    precision = _precision(loaded, dtype, half)
    size = loaded.imgsz
    module = loaded.module
    if imgsz is not None and int(imgsz) != size:
        if loaded.kind != "eager":
            raise HarvestError(f"this exported SRR-Net is fixed to imgsz {size}; drop --imgsz or re-export "
                               f"with 'harvest export srrnet --imgsz {imgsz}'", path)
        if int(imgsz) < 32 or int(imgsz) % 32:
            raise HarvestError(f"--imgsz {imgsz} must be a positive multiple of 32 for SRR-Net")
        from harvest.export.wrappers import srrnet_export_module

        module, size = srrnet_export_module(module.model, int(imgsz), loaded.info["max_det"]).eval(), int(imgsz)
    if conf is not None and not 0.0 <= float(conf) <= 1.0:
        raise HarvestError(f"--conf {conf} must be a score in [0, 1], e.g. 0.25")
    return SnapFeatures(module, size, loaded.names, conf=loaded.info["conf"] if conf is None else conf,
                        iou=loaded.info["iou"], end_to_end=loaded.info["family"].end_to_end, precision=precision)


class SRRNetOutputs:
    """An SRR-Net module in the export layout (tuple out: a loaded checkpoint's export wrapper or an
    exported file) as the model :class:`~harvest.srrnet.predict.Predictor` runs: a dict of its named
    outputs, which :func:`~harvest.srrnet.postprocess.postprocess` reads as it reads the eager model's.

    The end-to-end layout (top-k rows, ``scores`` (B, k) with ``classes`` (B, k)) is widened to
    per-row class scores (B, k, C) (zeros but the row's class) and ``ripeness`` to (B, k, 1), so the
    same top-k selection and ``score > conf`` threshold apply; per-anchor outputs go to the same NMS.
    """

    def __init__(self, module, output_names: Sequence[str], family, num_classes: int):
        self.module, self.output_names = module, list(output_names)
        # the model's family (family_of reads it): top-k rows of an end-to-end one, or per-anchor NMS
        self.family, self.num_classes = family, int(num_classes)
        self.end_to_end = bool(family.end_to_end)

    def eval(self) -> "SRRNetOutputs":
        return self

    def __call__(self, images: torch.Tensor) -> dict:
        out = self.module(images)
        out = dict(zip(self.output_names, out if isinstance(out, (tuple, list)) else (out,)))
        if self.end_to_end:
            scores = torch.zeros(*out["scores"].shape, self.num_classes, dtype=out["scores"].dtype)
            out["scores"] = scores.scatter_(-1, out.pop("classes").long()[..., None], out["scores"][..., None])
            out.pop("anchors", None)
            if "ripeness" in out:
                out["ripeness"] = out["ripeness"][..., None]
        return out


def load_srrnet_predictor(path: str | Path, conf: Optional[float] = None):
    """A :class:`~harvest.srrnet.predict.Predictor` (frame → ``Detections`` in the frame's pixels) over
    an SRR-Net checkpoint or any exported file, on the CPU: the letterbox, NMS / top-k selection,
    inverse letterbox and masks are the predictor's own (:class:`SRRNetOutputs`). ``conf`` defaults to
    the model's ``postprocess.conf``; the ripe threshold is its ``postprocess.ripe_threshold``.
    Which formats the caller may load (code-running ones need the user's consent) is the caller's rule."""
    from harvest.srrnet.predict import Predictor

    loaded = load_model(path, "srrnet")
    if conf is not None and not 0.0 <= float(conf) < 1.0:
        raise HarvestError(f"--conf {conf} must be a score in [0, 1), e.g. 0.25")
    info = loaded.info
    model = SRRNetOutputs(loaded.module, info["outputs"], info["family"], len(loaded.names))
    return Predictor(model, loaded.names, loaded.imgsz, conf=info["conf"] if conf is None else float(conf),
                     iou=info["iou"], max_det=info["max_det"], ripe_threshold=info["ripe_threshold"])


class SlipPath:
    """The snap-off perception path: frame → SRR-Net features → LSTM window → (3,) probabilities.

    ``__call__(image)`` returns None until the window is full (the monitor treats it as no
    signal); ``reset()`` at the start of every snap-off forgets the previous frames.
    """

    def __init__(self, features: Callable[[np.ndarray], np.ndarray], predictor):
        self.features = features
        self.predictor = predictor

    def reset(self) -> None:
        self.predictor.reset()

    def __call__(self, image: np.ndarray):
        return self.predictor.push(self.features(image))
