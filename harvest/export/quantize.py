"""Static INT8 post-training quantization of an exported ONNX model, and its measured accuracy drop.

    harvest export srrnet --weights best.pt --format onnx --int8 --data data/fault [--calib 100]
    harvest export grasp  --weights best.pt --format onnx --int8 --data data/grasp

Data flow: the fp32 ONNX export (dynamo exporter by default, parity-checked against eager like any
export) → ``calib`` images of ``--data``'s **train** split, preprocessed exactly as the model's own
pipeline does (SRR-Net: the dataset's letterbox on grey 114, values in [0, 1]; grasp: resize to
S x S and ImageNet normalisation) → ONNX Runtime's ``quant_pre_process`` (shape inference and graph
optimisation, as its docs recommend before static quantization) → ``quantize_static`` with a
:class:`ArrayReader` (MinMax calibration, QDQ format, uint8 activations, int8 weights,
per-channel weight scales) → the fp32 and the INT8 model are both scored on the **val** split
(SRR-Net: box and mask mAP50-95 with the project's evaluator, :func:`harvest.srrnet.val.validate`;
grasp: accuracy, :func:`harvest.classifiers.eval_grasp.score_loader`) → the INT8 file carries
``meta.json`` with a ``quantization`` record: method, calibration images, both evaluations and the
drop (fp32 − int8). An INT8 model is judged by that evaluation, not by a tensor tolerance.

Per-channel weight scales: each output channel of a convolution gets its own scale. After Conv-BN
fusion the channels' weight ranges differ by orders of magnitude, and one scale per tensor
leaves the small channels with a handful of levels.

What stays in float: SRR-Net's decoding tail (DFL expectation, anchor arithmetic, sigmoid) —
boxes in pixels up to S would keep only 256 levels in uint8 (2.5 px at 640). Every node after the
last learned convolution on each path is excluded (:func:`decode_tail_nodes`).
"""

from __future__ import annotations

import copy
import tempfile
from pathlib import Path
from typing import Callable, Sequence

import numpy as np
import torch

from harvest.errors import HarvestError

INT8_TASKS = ("srrnet", "grasp")
INT8_FORMATS = ("onnx", "openvino")  # ONNX Runtime's quantize_static | NNCF's quantize on the OpenVINO model
CALIB_SEED = 0  # which training images calibrate (a seeded permutation of the split)


def check_int8_options(task: str, fmt: str, data) -> None:
    """``--int8`` needs ``--format onnx`` or ``openvino``, a task it supports and ``--data``."""
    if fmt not in INT8_FORMATS:
        raise HarvestError(f"--int8 applies to --format onnx or openvino only (got --format {fmt})")
    if task not in INT8_TASKS:
        raise HarvestError(f"--int8 supports {', '.join(INT8_TASKS)}; the slip LSTM runs in ~0.1 ms in "
                           "ONNX Runtime already and ONNX Runtime's static quantization leaves LSTM in float")
    if data is None:
        raise HarvestError(f"--int8 needs --data: the {'dataset YAML or folder' if task == 'srrnet' else 'GRASP_DIR'} "
                           "the model was trained on (calibration from train, evaluation on val)")
    try:
        import onnxruntime.quantization  # noqa: F401
    except ImportError:
        from harvest.export.files import EXTRA_HINT

        raise HarvestError(f"--int8 needs onnxruntime's quantization tools: {EXTRA_HINT}") from None
    if fmt == "openvino":
        from harvest.export.openvino import require_nncf, require_openvino

        require_openvino()
        require_nncf()


# ------------------------------------------------------------------------------------- data

def calibration_inputs(task: str, data, imgsz: int, count: int, split: str = "train") -> list[np.ndarray]:
    """``count`` preprocessed (1, 3, S, S) float32 inputs from ``split`` of ``data`` (seeded choice).

    SRR-Net: letterboxed like validation (:class:`~harvest.datasets.seg_dataset.YoloSegDataset`,
    ``augment=False``), values in [0, 1]. Grasp: :class:`~harvest.datasets.grasp.GraspDataset`
    without augmentation (resize, ImageNet normalisation).
    """
    if count < 1:
        raise HarvestError(f"--calib {count} must be >= 1 (calibration images)")
    dataset = _dataset(task, data, imgsz, split)
    order = np.random.default_rng(CALIB_SEED).permutation(len(dataset))[:count]
    out = []
    for i in order:
        if task == "srrnet":
            image = dataset[int(i)].image  # (S, S, 3) uint8 letterboxed
            x = torch.from_numpy(np.ascontiguousarray(image)).permute(2, 0, 1).float().div_(255.0)
        else:
            x = dataset[int(i)][0]
        out.append(x[None].numpy().astype(np.float32))
    return out


def _dataset(task: str, data, imgsz: int, split: str):
    if task == "srrnet":
        from harvest.datasets.seg_dataset import YoloSegDataset

        return YoloSegDataset(data, split, imgsz, augment=False, verbose=False)
    from harvest.datasets.grasp import GraspDataset, load_split

    return GraspDataset(load_split(data, split), imgsz, augment_cfg=None, cache=False)


class ArrayReader:
    """ONNX Runtime ``CalibrationDataReader`` over a list of input arrays (one feed per array)."""

    def __init__(self, input_name: str, arrays: Sequence[np.ndarray]):
        self.input_name, self.arrays, self.index = input_name, list(arrays), 0

    def get_next(self):
        if self.index >= len(self.arrays):
            return None
        self.index += 1
        return {self.input_name: self.arrays[self.index - 1]}

    def rewind(self) -> None:
        self.index = 0


# ------------------------------------------------------------------------------- quantization

LEARNED_OPS = ("Conv", "ConvTranspose", "MatMul", "Gemm")


def decode_tail_nodes(model) -> list[str]:
    """Names of the nodes after the last learned layer on every path to the outputs: those with no
    learned op (:data:`LEARNED_OPS`) downstream, and the ops whose weight is not learned but the
    fixed bin values ``0, 1, ..., reg_max-1`` (SRR-Net's DFL expectation: a 1x1 conv in the legacy
    graph, a MatMul in the dynamo one) together with the softmax feeding them.

    Args:
        model: an ``onnx.ModelProto``.
    """
    from onnx import numpy_helper

    bins = {init.name for init in model.graph.initializer if _is_bin_values(numpy_helper.to_array(init))}
    nodes = list(model.graph.node)
    fixed = {i for i, n in enumerate(nodes) if n.op_type in LEARNED_OPS and any(name in bins for name in n.input)}
    producer = {out: i for i, n in enumerate(nodes) for out in n.output}
    for i in list(fixed):  # the softmax over the bins (through layout ops) belongs to the expectation
        j = producer.get(nodes[i].input[0])
        while j is not None and nodes[j].op_type in ("Transpose", "Reshape", "Softmax"):
            fixed.add(j)
            j = None if nodes[j].op_type == "Softmax" else producer.get(nodes[j].input[0])
    consumers: dict[str, list[int]] = {}
    for i, node in enumerate(nodes):
        for name in node.input:
            consumers.setdefault(name, []).append(i)
    has_learned_below = [False] * len(nodes)
    # graph nodes are topologically sorted: walk backwards
    for i in range(len(nodes) - 1, -1, -1):
        below = [j for out in nodes[i].output for j in consumers.get(out, [])]
        has_learned_below[i] = any(has_learned_below[j] or (nodes[j].op_type in LEARNED_OPS and j not in fixed)
                                   for j in below)
    return [n.name for i, n in enumerate(nodes)
            if i in fixed or (not has_learned_below[i] and n.op_type not in LEARNED_OPS)]


def _is_bin_values(array: np.ndarray) -> bool:
    """True for a weight holding exactly 0, 1, ..., n-1 (n ≥ 2) in order: the DFL bins."""
    flat = array.reshape(-1)
    return flat.size >= 2 and np.issubdtype(flat.dtype, np.floating) and bool(np.array_equal(flat, np.arange(flat.size)))


def quantize_file(fp32_path: Path, int8_path: Path, inputs: list[np.ndarray], input_name: str,
                  exclude: Sequence[str] = (), per_channel: bool = True) -> None:
    """ONNX Runtime static quantization of ``fp32_path`` into ``int8_path`` (QDQ, MinMax calibration)."""
    import onnx
    from onnxruntime.quantization import CalibrationMethod, QuantFormat, QuantType, quantize_static
    from onnxruntime.quantization.shape_inference import quant_pre_process

    pre = int8_path.with_name(int8_path.stem + ".pre.onnx")
    try:
        # ONNX shape inference only: ORT's symbolic shape inference stops at the dynamo graph's
        # symbolic batch ("Incomplete symbolic shape inference")
        quant_pre_process(str(fp32_path), str(pre), skip_symbolic_shape=True)
        source = pre
    except Exception:  # noqa: BLE001 - pre-processing is an optimisation; quantize the plain graph
        source = fp32_path
    exclude = list(exclude) + scalar_constant_nodes(onnx.load(str(source)))
    quantize_static(str(source), str(int8_path), ArrayReader(input_name, inputs), quant_format=QuantFormat.QDQ,
                    per_channel=per_channel, activation_type=QuantType.QUInt8, weight_type=QuantType.QInt8,
                    calibrate_method=CalibrationMethod.MinMax, nodes_to_exclude=exclude)


def scalar_constant_nodes(model) -> list[str]:
    """Names of the nodes that take a 0-d constant (an initializer or a ``Constant`` node's output):
    quantized, such a constant becomes the ``DequantizeLinear`` of a 0-d tensor, which OpenCV 4.10
    cannot import ("'axis' is 1"; SRR-Net's proto tail and DFL scale, measured with
    ``tests/export/opencv_check.py``). They stay float: a scalar Add/Mul costs nothing in fp32.

    Args:
        model: an ``onnx.ModelProto``.
    """
    scalars = {init.name for init in model.graph.initializer if len(init.dims) == 0}
    scalars |= {out for node in model.graph.node if node.op_type == "Constant"
                for a in node.attribute if a.name == "value" and len(a.t.dims) == 0 for out in node.output}
    return [node.name for node in model.graph.node
            if node.name and node.op_type != "Constant" and any(name in scalars for name in node.input)]


# --------------------------------------------------------------------------------- evaluation

class _DecodedDict:
    """An SRR-Net export (per-anchor layout) as the dict :func:`harvest.srrnet.val.validate` expects:
    ``boxes``/``scores`` already decoded, plus ``mask_coeffs``, ``protos``, ``ripeness``."""


    def __init__(self, runner: Callable, output_names: Sequence[str]):
        self.runner, self.output_names = runner, list(output_names)

    def eval(self) -> "_DecodedDict":
        return self

    def __call__(self, images: torch.Tensor) -> dict:
        return dict(zip(self.output_names, self.runner(images)))


class _FirstOutput:
    """A classifier export (a 1-tuple of logits) as a module returning the logits tensor."""

    def __init__(self, runner: Callable):
        self.runner = runner

    def eval(self) -> "_FirstOutput":
        return self

    def __call__(self, x: torch.Tensor) -> torch.Tensor:
        return self.runner(x)[0]


def evaluate_file(task: str, path: Path, data, imgsz: int, meta: dict, config: dict, split: str = "val") -> dict:
    """Score an exported ONNX file on ``split``: SRR-Net ``{"box_mAP50_95", "mask_mAP50_95", "box_mAP50",
    "mask_mAP50", "ripeness_MAE"}`` (all classes), grasp ``{"accuracy"}``."""
    from harvest.export.formats import load_exported_file

    return evaluate_runner(task, load_exported_file(path), data, imgsz, meta, config, split)


def evaluate_runner(task: str, runner, data, imgsz: int, meta: dict, config: dict, split: str = "val") -> dict:
    """:func:`evaluate_file` for a loaded model: ``runner`` maps a float32 batch to the export layout's
    tuple of tensors (an :class:`~harvest.export.formats.ExportedFile`, or the eager export module)."""
    dataset = _dataset(task, data, imgsz, split)
    if task == "grasp":
        from torch.utils.data import DataLoader

        from harvest.classifiers.eval_grasp import score_loader

        measured = score_loader(_FirstOutput(runner), DataLoader(dataset, batch_size=32), torch.device("cpu"))
        return {"accuracy": float(measured["accuracy"]), "images": len(dataset)}
    from harvest.srrnet.val import validate

    from harvest.srrnet.families import META_KEY

    if (meta.get("postprocess") or {}).get(META_KEY):
        raise HarvestError("--int8 does not support end-to-end (YOLO26-family) exports yet; export fp32")
    vcfg, post = config["val"], config["postprocess"]
    names = [o["name"] for o in meta["outputs"]]
    results = validate(_DecodedDict(runner, names), dataset, torch.device("cpu"), conf=float(vcfg["conf"]),
                       iou=float(vcfg["iou"]), max_det=int(vcfg["max_det"]),
                       multi_label=bool(vcfg["multi_label"]), batch=8,
                       ripe_threshold=float(post["ripe_threshold"]))
    every = results["all"]
    out = {f"{kind}_{key}": float(every[kind][key]) for kind in ("box", "mask") if kind in every
           for key in ("mAP50_95", "mAP50")}
    if every.get("ripeness_MAE") is not None:
        out["ripeness_MAE"] = float(every["ripeness_MAE"])
    out["images"] = int(every["images"]) if "images" in every else len(dataset)
    return out


def _drop(fp32: dict, int8: dict) -> dict:
    """fp32 − int8 per metric (positive = INT8 is worse; for ripeness MAE, int8 − fp32)."""
    drop = {}
    for key, value in fp32.items():
        if key == "images" or key not in int8:
            continue
        drop[key] = (int8[key] - value) if key.endswith("MAE") else (value - int8[key])
    return drop


def quantize_export(task: str, module: torch.nn.Module, meta: dict, path: Path, data, calib: int,
                    imgsz: int, window: int, onnx_exporter: str = "dynamo",
                    log: Callable[[str], None] | None = None, config: dict | None = None,
                    per_channel: bool = True, fmt: str = "onnx") -> tuple[dict, dict]:
    """Export ``module`` to fp32 ONNX, quantize it to INT8 with ``calib`` training images of ``data``,
    evaluate both on the val split and write the INT8 file (``meta.json`` with a ``quantization``
    record) to ``path``: ONNX (``fmt="onnx"``, ONNX Runtime's quantizer) or an OpenVINO IR
    (``fmt="openvino"``, NNCF's; the same calibration images and the same float decoding tail).

    Returns:
        (parity of the fp32 graph against eager, the quantization record).
    """
    import onnx

    from harvest.engine.durable import durable_path
    from harvest.export.formats import _example, check_parity, write_file
    from harvest.export.files import with_onnx_metadata

    log = log or (lambda message: None)
    config = config or {}
    with tempfile.TemporaryDirectory(prefix="harvest-int8-") as tmp:
        fp32 = Path(tmp) / "model.fp32.onnx"
        write_file("onnx", module, task, imgsz, window, copy.deepcopy(meta), fp32, onnx_exporter)
        errors = check_parity(module, fp32, "onnx", _example(task, imgsz, window, batch=2, seed=1))
        inputs = calibration_inputs(task, data, imgsz, calib)
        log(f"int8: calibrating on {len(inputs)} training images of {data}")
        int8 = Path(tmp) / "model.int8.onnx"
        exclude = decode_tail_nodes(onnx.load(str(fp32))) if task == "srrnet" else []
        if fmt == "openvino":
            return errors, _quantize_openvino(task, fp32, inputs, exclude, meta, path, data, imgsz, config,
                                              onnx_exporter, Path(tmp), log)
        quantize_file(fp32, int8, inputs, meta["input"]["name"], exclude, per_channel)
        log("int8: evaluating the fp32 and the int8 model on the val split")
        before = evaluate_file(task, fp32, data, imgsz, meta, config)
        after = evaluate_file(task, int8, data, imgsz, meta, config)
        record = {"method": "onnxruntime quantize_static", "format": "QDQ", "activations": "uint8 (asymmetric)",
                  "weights": "int8 per-channel" if per_channel else "int8 per-tensor",
                  "calibration": {"method": "MinMax", "split": "train", "images": len(inputs),
                                  "seed": CALIB_SEED, "data": Path(data).name},
                  "float_nodes": len(exclude), "onnx_exporter": onnx_exporter,
                  "evaluation": {"split": "val", "fp32": before, "int8": after, "drop": _drop(before, after)}}
        meta["quantization"] = record
        proto = with_onnx_metadata(onnx.load(str(int8)), meta)
        proto.producer_name = "harvest"
        with durable_path(path) as target:
            onnx.save(proto, str(target))
    return errors, record


def _quantize_openvino(task: str, fp32: Path, inputs: list[np.ndarray], exclude: list[str], meta: dict, path: Path,
                       data, imgsz: int, config: dict, onnx_exporter: str, tmp: Path,
                       log: Callable[[str], None]) -> dict:
    """The OpenVINO branch of :func:`quantize_export`: NNCF quantizes the fp32 graph, the IR is scored
    beside the fp32 ONNX file, then written to ``path`` (staged: its ``.bin``, then the ``.xml``)."""
    from harvest.engine.durable import durable_path
    from harvest.export.openvino import quantize_ir, save_ir, weights_beside

    model = quantize_ir(fp32, inputs, exclude)
    probe = tmp / "model.int8.xml"
    save_ir(model, copy.deepcopy(meta), probe)
    log("int8: evaluating the fp32 and the int8 model on the val split")
    before = evaluate_file(task, fp32, data, imgsz, meta, config)
    after = evaluate_file(task, probe, data, imgsz, meta, config)
    record = {"method": "nncf quantize", "format": "OpenVINO IR (FakeQuantize)",
              "activations": "uint8 (asymmetric)", "weights": "int8 per-channel (symmetric)",
              "calibration": {"method": "MinMax (NNCF default), fast bias correction", "split": "train",
                              "images": len(inputs), "seed": CALIB_SEED, "data": Path(data).name},
              "float_nodes": len(exclude), "onnx_exporter": onnx_exporter,
              "evaluation": {"split": "val", "fp32": before, "int8": after, "drop": _drop(before, after)}}
    meta["quantization"] = record
    with durable_path(path, keep_suffix=True) as staging, weights_beside("openvino", staging, path):
        save_ir(model, meta, staging)
    return record


def evaluation_lines(record: dict) -> list[str]:
    """What ``harvest export --int8`` prints about the evaluation."""
    ev = record["evaluation"]
    fp32, int8, drop = ev["fp32"], ev["int8"], ev["drop"]
    keys = [k for k in ("box_mAP50_95", "mask_mAP50_95", "ripeness_MAE", "accuracy") if k in fp32]
    line = (f"int8: {record['format']}, {record['weights']}, calibrated on "
            f"{record['calibration']['images']} train images")
    if record.get("float_nodes"):
        line += f"; {record['float_nodes']} decoding nodes kept in float"
    lines = [line]
    for key in keys:
        lines.append(f"int8 on val ({fp32.get('images')} images): {key} fp32 {fp32[key]:.4f} -> int8 {int8[key]:.4f} "
                     f"(drop {drop[key]:+.4f})")
    return lines
