"""``harvest export``: checkpoint → TorchScript, ExportedProgram, AOTInductor or ONNX file with
``meta.json``, checked against eager (the formats and their loaders: :mod:`harvest.export.formats`).

    result = export_model("srrnet", "runs/srrnet/exp/weights/best.pt", "torchscript", imgsz=640)
    result.path, result.max_rel_error   # {"boxes": 2e-7, ...}, each <= result.tolerance

TorchScript files are traced (the fused eval model has no data-dependent control flow; the slip
LSTM is scripted so its initial state follows the input's device) and carry
``meta.json`` as a TorchScript extra file: ``torch.jit.load(path, _extra_files={"meta.json": ""})``.
ExportedProgram (``.pt2``), AOTInductor (``.aoti.pt2``) and ONNX files come from one ``torch.export``
trace with a free batch dimension; ONNX goes through the dynamo exporter (opset 18, onnxscript), or
with ``onnx_exporter="legacy"`` through the TorchScript-based one (opset 17). ONNX files carry the
JSON in ``metadata_props["meta.json"]``; ``int8=True`` quantizes the ONNX model
(:mod:`harvest.export.quantize`) and records its measured accuracy drop there.

Parity: the file is written under a temporary name beside ``out``
(:func:`harvest.engine.durable.durable_path`), loaded back from there (``torch.jit.load`` / ONNX
Runtime / ...) and run on a fixed batch of 2 inputs other than the tracing input; each output's relative error
max|exported − eager| / max|eager| must be within 1e-4 (every fp32 format). An INT8 model is
judged by its evaluation on the validation split instead. Every ONNX file (fp32 and INT8) is then
run in OpenCV DNN as well and compared with ONNX Runtime (:func:`check_opencv`,
:mod:`harvest.export.opencv_parity`): recorded as ``meta["opencv_dnn"]``, an error when OpenCV reads
the file but disagrees. Only then is the file renamed to ``out``: an export killed or failing while
writing or checking leaves no file at ``out`` (an earlier one stays as it was) and, unless killed
outright (SIGKILL), no temporary file. A file whose parity exceeds the tolerance is still written,
with the warning ``harvest export`` prints.
"""

from __future__ import annotations

import contextlib
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Iterator

import torch

from harvest.engine.durable import durable_path, write_error
from harvest.engine.config import run_config
from harvest.errors import HarvestError
from harvest.export.files import _as_list, _require_onnx, load_onnx, set_onnx_metadata
from harvest.export.formats import FORMATS, ONNX_EXPORTERS, SUFFIX, _example, check_parity, write_file
from harvest.export.metadata import META_FILE, build_metadata
from harvest.export.openvino import weights_beside
from harvest.export.wrappers import LogitsExport, srrnet_export_module

TASKS = ("srrnet", "grasp", "slip")
TOLERANCE = {fmt: 1e-4 for fmt in FORMATS}  # relative, fp32 file vs eager


@dataclass
class ExportResult:
    """What :func:`export_model` wrote and how close it is to the eager model.

    Attributes:
        path: the written file. fmt: ``torchscript`` | ``exported`` | ``aoti`` | ``onnx``.
        task: ``srrnet`` | ``grasp`` | ``slip``. metadata: the ``meta.json`` payload.
        max_rel_error: output name → relative error on the check input (of the fp32 graph an INT8
        model was quantized from). tolerance: the bound ``max_rel_error`` must respect.
        seconds: export + check wall time. quantization: the INT8 record (``meta["quantization"]``) or None.
        opencv: ONNX only, the OpenCV DNN check (``meta["opencv_dnn"]``, :mod:`harvest.export.opencv_parity`).
    """

    path: Path
    fmt: str
    task: str
    metadata: dict
    max_rel_error: dict[str, float] = field(default_factory=dict)
    tolerance: float = 0.0
    seconds: float = 0.0
    quantization: dict | None = None
    opencv: dict | None = None

    @property
    def parity_ok(self) -> bool:
        return all(v <= self.tolerance for v in self.max_rel_error.values())


def _end_to_end(module) -> bool:
    """Whether an export module gives final detections: its SRR-Net family says (classifiers: no),
    except a YOLO26 model exported with its one-to-many head (per-anchor outputs, NMS outside)."""
    from harvest.export.wrappers import SRRNetExport
    from harvest.srrnet.families import family_of

    if isinstance(module, SRRNetExport):
        return False
    fam = family_of(module)
    return bool(fam is not None and fam.end_to_end)


def _default_imgsz(task: str, ckpt: dict) -> int | None:
    if task == "slip":
        return None
    return int(run_config(ckpt)["train"]["imgsz"])


def _check_imgsz(task: str, imgsz: int | None) -> None:
    if task == "slip" and imgsz is not None:
        raise HarvestError("--imgsz does not apply to slip: its input is a window of frames x 7 features; "
                           "drop --imgsz")
    if task == "srrnet" and (imgsz < 32 or imgsz % 32):
        raise HarvestError(f"--imgsz {imgsz} must be a positive multiple of 32 for SRR-Net (strides up to 32); "
                           f"e.g. --imgsz {max(32, round(imgsz / 32) * 32)}")
    if task == "grasp" and imgsz < 32:
        raise HarvestError(f"--imgsz {imgsz} is too small for MobileNetV3 (5 stride-2 stages); use >= 32")


def prepare(task: str, weights: str | Path, imgsz: int | None = None, nms: bool = False):
    """Load a checkpoint and build the module to export.

    Returns:
        (module, ckpt, imgsz, window): the eval-mode export module (SRR-Net fused and wrapped with
        its decoding), the checkpoint dict, the input size used (None for slip) and the slip window (0 for the others).
        ``nms``: a YOLO26-family SRR-Net is exported with its one-to-many head (see
        :func:`~harvest.export.wrappers.srrnet_export_module`).
    """
    from harvest.engine.checkpoint import build_from_checkpoint, load_checkpoint

    if task not in TASKS:
        raise HarvestError(f"unknown model '{task}'; valid: {', '.join(TASKS)}")
    ckpt = load_checkpoint(weights, expect={"task": task})
    if imgsz is None:
        imgsz = _default_imgsz(task, ckpt)
    _check_imgsz(task, imgsz)
    model = build_from_checkpoint(ckpt, weights)
    cfg = run_config(ckpt)
    # the slip window the run trained with (older runs kept it only in the config); unused by the others
    window = int((ckpt.get("extra") or {}).get("window", cfg["data"]["window"])) if task == "slip" else 0
    if task == "srrnet":
        module = srrnet_export_module(model, imgsz, int(cfg["postprocess"]["max_det"]), one_to_many=nms)
    else:
        module = LogitsExport(model)
        # a traced nn.LSTM creates its zero initial state on the tracing device (a CPU constant in
        # the file); scripted, it follows the input's device
        module.script = task == "slip"
    return module.eval(), ckpt, imgsz, window


def _check_options(task: str, fmt: str, onnx_exporter: str | None, int8: bool, data) -> None:
    if fmt not in FORMATS:
        raise HarvestError(f"unknown --format '{fmt}'; valid: {', '.join(FORMATS)}")
    if onnx_exporter is not None and (fmt != "onnx" or onnx_exporter not in ONNX_EXPORTERS):
        raise HarvestError(f"--onnx-exporter '{onnx_exporter}' needs --format onnx and one of "
                           f"{', '.join(ONNX_EXPORTERS)}")
    if int8:
        from harvest.export.quantize import check_int8_options

        check_int8_options(task, fmt, data)
    if fmt in ("onnx", "openvino"):
        _require_onnx()  # fail before the (slow) model build when the extra is missing
    if fmt == "openvino":
        from harvest.export.openvino import require_openvino

        require_openvino()


def export_model(task: str, weights: str | Path, fmt: str, out: str | Path | None = None,
                 imgsz: int | None = None, onnx_exporter: str | None = None, int8: bool = False,
                 data: str | Path | None = None, calib: int = 100, log=None, overwrite: bool = False,
                 nms: bool = False) -> ExportResult:
    """Export the checkpoint ``weights`` of ``task`` to ``fmt`` and check it against the eager model.

    Args:
        task: ``srrnet`` | ``grasp`` | ``slip``. weights: a harvest checkpoint (``best.pt``).
        fmt: ``torchscript`` | ``exported`` | ``aoti`` | ``onnx``. out: output file (default:
            ``weights`` with suffix ``.torchscript`` / ``.pt2`` / ``.aoti.pt2`` / ``.onnx``, or
            ``.int8.onnx`` / ``.int8.xml`` with ``int8``). imgsz: square input side (default: the run's
            ``train.imgsz``); not for slip. onnx_exporter: ``dynamo`` (default) | ``legacy``.
        int8: ONNX only: static INT8 quantization calibrated on ``calib`` training images of
            ``data`` and evaluated on its val split (:func:`harvest.export.quantize.quantize_export`).
        log: progress messages (callable taking a str), e.g. ``typer.echo``; None: quiet.
        overwrite: replace an existing ``out`` even when it is not an earlier export of this model.
        nms: srrnet, YOLO26 family: export the one-to-many head in the per-anchor layout (NMS by the
            consumer) instead of the one-to-one head with the top-k inside; no effect on YOLO11.

    Raises:
        HarvestError: bad checkpoint, wrong task, bad imgsz, unknown format or option, ONNX extra
            missing, or an output folder that cannot be written.
    """
    start = time.perf_counter()
    _check_options(task, fmt, onnx_exporter, int8, data)
    if nms and task != "srrnet":
        raise HarvestError(f"--nms applies to srrnet only (a {task} model has no detection head); drop --nms")
    module, ckpt, imgsz, window = prepare(task, weights, imgsz, nms)
    suffix = ".int8" + SUFFIX[fmt] if int8 else SUFFIX[fmt]
    path = Path(out) if out is not None else Path(weights).with_suffix(suffix)
    if path.is_dir():
        raise HarvestError("--out is a folder; give a file name, e.g. model" + suffix, path)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise HarvestError(f"cannot create the output folder ({exc.strerror}); choose another --out",
                           path.parent) from None
    example = _example(task, imgsz, window, batch=1, seed=0)
    with torch.no_grad():
        outputs = module(example)
    outputs = outputs if isinstance(outputs, tuple) else (outputs,)
    meta = build_metadata(task, ckpt, weights, list(example.shape),
                          {n: list(t.shape) for n, t in zip(module.output_names, outputs)},
                          end_to_end=_end_to_end(module), reg_max=getattr(module, "reg_max", None))
    from harvest.export.formats import check_replace

    check_replace(path, meta, overwrite)
    if fmt == "openvino":  # its .bin is written too: never over a file of something else
        from harvest.export.openvino import weights_path

        if weights_path(path).exists() and not overwrite and not path.is_file():
            raise HarvestError(f"{weights_path(path).name} exists beside --out and is not part of an earlier export "
                               "of this model; choose another --out, or pass --overwrite", weights_path(path))
    check_input = _example(task, imgsz, window, batch=2, seed=1)
    if int8:
        from harvest.export.quantize import quantize_export

        with _writing(path):  # quantize_export writes and checks in a temporary folder, --out last
            errors, record = quantize_export(task, module, meta, path, data, calib, imgsz, window,
                                             onnx_exporter or "dynamo", log, config=run_config(ckpt), fmt=fmt)
            opencv = (check_opencv(module, path, meta, check_input, int8=True)  # removes --out if it disagrees
                      if fmt == "onnx" else None)
        return ExportResult(path, fmt, task, meta, errors, TOLERANCE[fmt], time.perf_counter() - start, record,
                            opencv)
    # written under a temporary name beside --out, checked there (parity, then OpenCV DNN for ONNX), renamed
    # last: an export killed or failing while its file is written or checked leaves no file at --out (an
    # earlier one stays) and no temporary file (it is removed on every exception)
    with _writing(path), durable_path(path, keep_suffix=True) as staging, weights_beside(fmt, staging, path):
        write_file(fmt, module, task, imgsz, window, meta, staging, onnx_exporter or "dynamo")
        errors = check_parity(module, staging, fmt, check_input)
        opencv = check_opencv(module, staging, meta, check_input) if fmt == "onnx" else None
    return ExportResult(path, fmt, task, meta, errors, TOLERANCE[fmt], time.perf_counter() - start, opencv=opencv)


def check_opencv(module: torch.nn.Module, path: Path, meta: dict, x: torch.Tensor, int8: bool = False) -> dict:
    """Run the ONNX file at ``path`` in OpenCV DNN and ONNX Runtime on ``x`` and record the comparison
    in its ``meta.json`` as ``opencv_dnn`` (:func:`harvest.export.opencv_parity.opencv_record`).

    Raises:
        HarvestError: OpenCV reads the file but disagrees with ONNX Runtime; the file is removed.
    """
    from harvest.export.opencv_parity import int8_tolerance, opencv_record

    names = list(module.output_names)
    session = load_onnx(path)[0]
    ort_out = session.run(None, {session.get_inputs()[0].name: x.numpy()})
    if int8:  # the INT8 file's own error against its fp32 graph (eager, equal to 1e-4)
        with torch.no_grad():
            tolerance = int8_tolerance(ort_out, _as_list(module(x)), names)
    else:
        tolerance = {name: TOLERANCE["onnx"] for name in names}
    record = opencv_record(path, x.numpy(), names, ort_out, tolerance, getattr(module, "align_rows", None))
    meta["opencv_dnn"] = record
    if record["loads"] and not record["ok"]:
        path.unlink(missing_ok=True)
        worst = record["worst_output"]
        raise HarvestError(f"OpenCV DNN {record['version']} reads this ONNX file but disagrees with ONNX Runtime "
                           f"(output '{worst}': relative error {record['max_rel_error'][worst]:.2e} > "
                           f"{record['tolerance'][worst]:.0e}), so the file is not written; run the model with ONNX "
                           "Runtime, or export with the other --onnx-exporter",
                           path)
    set_onnx_metadata(path, meta)
    return record


@contextlib.contextmanager
def _writing(path: Path) -> Iterator[None]:
    """Any write failure inside the block becomes one error naming ``path`` (--out), not the temporary
    file it happened in: a :class:`~harvest.engine.durable.WriteError` (full disk, permissions) with
    its hint, any other OSError with 'choose another --out'."""
    try:
        yield
    except OSError as exc:
        error = write_error(exc, path)
        if error is not None:
            raise error from None
        raise HarvestError(f"cannot write the exported file ({exc.strerror or exc}); choose another --out",
                           path) from None


def summary_lines(result: ExportResult) -> list[str]:
    """What ``harvest export`` prints: the file, its input and outputs, and the parity check."""
    meta = result.metadata
    size_mb = result.path.stat().st_size / 1e6
    if result.fmt == "openvino":  # the .xml and its .bin
        from harvest.export.openvino import weights_path

        size_mb += weights_path(result.path).stat().st_size / 1e6
    kind = result.fmt + (" int8" if result.quantization else "")
    batch = f"batch fixed to {meta['input']['fixed_batch']}" if "fixed_batch" in meta["input"] else "batch free"
    lines = [f"wrote {result.path} ({kind}, {size_mb:.1f} MB, {result.seconds:.1f} s)",
             f"input  {meta['input']['name']} {meta['input']['shape']} ({batch}); metadata in '{META_FILE}'"]
    lines += [f"output {o['name']} {o['shape']}: {o['meaning']}" for o in meta["outputs"]]
    worst = max(result.max_rel_error.values()) if result.max_rel_error else 0.0
    verdict = "ok" if result.parity_ok else "EXCEEDS the tolerance"
    graph = "fp32 graph before quantization: " if result.quantization else ""
    lines.append(f"{graph}parity vs eager on a fixed batch of 2: max relative error {worst:.2e} "
                 f"(tolerance {result.tolerance:.0e}) {verdict}")
    if result.opencv is not None:
        from harvest.export.opencv_parity import summary_line

        lines.append(summary_line(result.opencv))
    if result.quantization:
        from harvest.export.quantize import evaluation_lines

        lines += evaluation_lines(result.quantization)
    return lines


def warning_lines(result: ExportResult) -> list[str]:
    """Warnings ``harvest export`` prints to stderr: parity beyond the tolerance, a runtime that cannot
    read the file."""
    lines = []
    if not result.parity_ok:
        lines.append(f"warning: exported outputs differ from the eager model beyond {result.tolerance:.0e}")
    if result.opencv is not None:
        from harvest.export.opencv_parity import warning_line

        line = warning_line(result.opencv, result.path)
        lines += [line] if line else []
    return lines
