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
import copy
import os
import tempfile
import time
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Iterator

import numpy as np
import torch

from harvest.engine.durable import durable_path, write_error
from harvest.errors import HarvestError
from harvest.export.formats import FORMATS, ONNX_EXPORTERS, SUFFIX, quiet_torchscript, write_program_format
from harvest.export.metadata import META_FILE, build_metadata, dumps
from harvest.export.onnx_rewrite import rewrite_exported
from harvest.export.wrappers import LogitsExport, example_input, srrnet_export_module

TASKS = ("srrnet", "grasp", "slip")
TOLERANCE = {fmt: 1e-4 for fmt in FORMATS}  # relative, fp32 file vs eager
ONNX_OPSET = 17  # legacy exporter: LSTM, HardSwish and the resize/concat ops all exist; ORT >= 1.10 runs it
EXTRA_HINT = "pip install 'harvestflex[export]'"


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


def _require_onnx():
    """Import onnx and onnxruntime, or say how to install them."""
    try:
        import onnx
        import onnxruntime
    except ImportError as exc:
        missing = getattr(exc, "name", None) or "onnx"
        raise HarvestError(f"ONNX export needs the 'export' extra ({missing} is not installed): "
                           f"{EXTRA_HINT}") from None
    return onnx, onnxruntime


def _default_imgsz(task: str, ckpt: dict) -> int | None:
    if task == "slip":
        return None
    train = (ckpt.get("config") or {}).get("train") or {}
    return int(train.get("imgsz", 640 if task == "srrnet" else 224))


def _check_imgsz(task: str, imgsz: int | None) -> None:
    if task == "slip" and imgsz is not None:
        raise HarvestError("--imgsz does not apply to slip: its input is a window of frames x 7 features; "
                           "drop --imgsz")
    if task == "srrnet" and (imgsz < 32 or imgsz % 32):
        raise HarvestError(f"--imgsz {imgsz} must be a positive multiple of 32 for SRR-Net (strides up to 32); "
                           f"e.g. --imgsz {max(32, round(imgsz / 32) * 32)}")
    if task == "grasp" and imgsz < 32:
        raise HarvestError(f"--imgsz {imgsz} is too small for MobileNetV3 (5 stride-2 stages); use >= 32")


def prepare(task: str, weights: str | Path, imgsz: int | None = None):
    """Load a checkpoint and build the module to export.

    Returns:
        (module, ckpt, imgsz, window): the eval-mode export module (SRR-Net fused and wrapped with
        its decoding), the checkpoint dict, the input size used (None for slip) and the slip window.
    """
    from harvest.engine.checkpoint import build_from_checkpoint, load_checkpoint

    if task not in TASKS:
        raise HarvestError(f"unknown model '{task}'; valid: {', '.join(TASKS)}")
    ckpt = load_checkpoint(weights, expect={"task": task})
    if imgsz is None:
        imgsz = _default_imgsz(task, ckpt)
    _check_imgsz(task, imgsz)
    model = build_from_checkpoint(ckpt, weights)
    window = int((ckpt.get("extra") or {}).get("window", 5))
    if task == "srrnet":
        post = (ckpt.get("config") or {}).get("postprocess") or {}
        module = srrnet_export_module(model, imgsz, int(post.get("max_det", 300)))
    else:
        module = LogitsExport(model)
        # a traced nn.LSTM creates its zero initial state on the tracing device (a CPU constant in
        # the file); scripted, it follows the input's device
        module.script = task == "slip"
    return module.eval(), ckpt, imgsz, window


def _example(task: str, imgsz: int | None, window: int, batch: int, seed: int) -> torch.Tensor:
    return example_input(task, imgsz or 0, batch=batch, window=window, seed=seed)


def relative_error(exported: np.ndarray, eager: np.ndarray) -> float:
    """max|exported − eager| / max|eager| (0 when both are all zero); inf on a shape mismatch."""
    exported, eager = np.asarray(exported, np.float64), np.asarray(eager, np.float64)
    if exported.shape != eager.shape:
        return float("inf")
    scale = float(np.abs(eager).max()) if eager.size else 0.0
    diff = float(np.abs(exported - eager).max()) if eager.size else 0.0
    return diff / scale if scale > 0 else diff


def write_torchscript(module: torch.nn.Module, example: torch.Tensor, meta_text: str, path: Path) -> None:
    """Trace (or, when ``module.script`` is set, script) ``module`` and save it with ``meta.json``
    as an extra file (atomic)."""
    with quiet_torchscript(), warnings.catch_warnings():
        # the tracer's notes on shapes frozen at export (the anchor grid is deliberately fixed to
        # the input size) are not the user's concern
        warnings.simplefilter("ignore", torch.jit.TracerWarning)
        with torch.no_grad():
            if getattr(module, "script", False):
                traced = torch.jit.script(module)
            else:
                traced = torch.jit.trace(module, (example,), check_trace=False)
        with durable_path(path) as tmp:
            torch.jit.save(traced, str(tmp), _extra_files={META_FILE: meta_text})


def write_onnx(module: torch.nn.Module, example: torch.Tensor, meta: dict, path: Path) -> None:
    """Export ``module`` to ONNX (dynamic batch) with ``meta.json`` in ``metadata_props`` (atomic)."""
    onnx, _ = _require_onnx()
    input_name = meta["input"]["name"]
    names = list(module.output_names)
    with durable_path(path) as tmp:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # legacy-exporter deprecation and tracer notes, as above
            with torch.no_grad():
                torch.onnx.export(module, (example,), str(tmp), dynamo=False, opset_version=ONNX_OPSET,
                                  input_names=[input_name], output_names=names, do_constant_folding=True,
                                  dynamic_axes={n: {0: "batch"} for n in [input_name, *names]})
        proto = onnx.load(str(tmp))
        rewrite_exported(proto)  # the same rewrites as the dynamo graph's (onnx_rewrite.py)
        entry = proto.metadata_props.add()
        entry.key, entry.value = META_FILE, dumps(meta)
        proto.producer_name = "harvest"
        onnx.checker.check_model(proto)
        onnx.save(proto, str(tmp))


def load_torchscript(path: str | Path, trust_code: bool = False) -> tuple[torch.jit.ScriptModule, dict]:
    """(module, metadata) of an exported TorchScript file (plain ``torch.jit.load``); its code runs
    when loaded, so only with ``trust_code`` (:func:`harvest.engine.trust.check_trust`)."""
    import json

    from harvest.engine.trust import check_trust

    check_trust(path, trust_code, loader="torchscript")
    extra = {META_FILE: ""}
    with quiet_torchscript():
        module = torch.jit.load(str(path), map_location="cpu", _extra_files=extra)
    return module.eval(), json.loads(extra[META_FILE])


def load_onnx(path: str | Path, threads: int | None = None, allow_spinning: bool | None = None):
    """(onnxruntime.InferenceSession, metadata) of an exported ONNX file, on the CPU.

    Args:
        threads: intra-op threads (None: ONNX Runtime's default, one per core).
        allow_spinning: False makes idle worker threads sleep instead of spin, which keeps latency
            stable on a CPU shared with other busy processes (None: ONNX Runtime's default, spin).
    """
    import json

    check_onnx_file(path)  # before onnxruntime is imported (importing it writes a device id to the user cache)
    _, ort = _require_onnx()
    options = ort.SessionOptions()
    if threads:
        options.intra_op_num_threads = int(threads)
        options.inter_op_num_threads = 1
    if allow_spinning is not None:
        options.add_session_config_entry("session.intra_op.allow_spinning", "1" if allow_spinning else "0")
    try:
        session = ort.InferenceSession(str(path), options, providers=["CPUExecutionProvider"])
    except Exception as exc:  # noqa: BLE001 - ONNX Runtime's own types (InvalidProtobuf, Fail, InvalidGraph, ...)
        if not type(exc).__module__.startswith("onnxruntime"):
            raise
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise HarvestError(f"ONNX Runtime cannot load this file ({type(exc).__name__}: {first[:200]}); it is "
                           "damaged or not an ONNX model — re-export it with 'harvest export'", path) from None
    return session, json.loads(session.get_modelmeta().custom_metadata_map[META_FILE])


def check_onnx_file(path: str | Path) -> None:
    """Parse ``path`` as an ONNX model without its external data and refuse what must not be opened.

    Raises:
        HarvestError: not a parseable ONNX protobuf (garbage, truncated), or a tensor whose external
            data file is absolute or lies outside the model's folder (``../``, a link out of it).
    """
    try:
        import onnx
    except ImportError:
        raise HarvestError(f"loading ONNX files needs the 'export' extra (onnx is not installed): {EXTRA_HINT}") from None
    path = Path(path)
    try:
        proto = onnx.load(str(path), load_external_data=False)
    except Exception as exc:  # noqa: BLE001 - protobuf's DecodeError and friends: the file is not ONNX
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise HarvestError(f"not a readable ONNX model ({type(exc).__name__}: {first[:160]}); the file is truncated "
                           "or damaged — re-export it with 'harvest export'", path) from None
    folder = path.resolve().parent
    tensors = list(proto.graph.initializer)
    tensors += [a.t for n in proto.graph.node for a in n.attribute if a.HasField("t")]
    for tensor in tensors:
        if tensor.data_location != onnx.TensorProto.EXTERNAL:
            continue
        location = {e.key: e.value for e in tensor.external_data}.get("location", "")
        target = (folder / location).resolve()
        if Path(location).is_absolute() or not target.is_relative_to(folder):
            raise HarvestError(f"refused: tensor '{tensor.name}' keeps its data in '{location}', outside the model's "
                               "folder; an ONNX file may only use external data beside it", path)


def _as_list(out) -> list[np.ndarray]:
    """A module's output (one tensor or a tuple of them) as a list of numpy arrays."""
    return [t.numpy() for t in (out if isinstance(out, (tuple, list)) else (out,))]


def run_exported(handle, fmt: str, x: torch.Tensor) -> list[np.ndarray]:
    """Run a loaded module (TorchScript, ExportedProgram, AOTInductor) or ONNX Runtime session on ``x``;
    outputs as numpy arrays."""
    if fmt != "onnx":
        with torch.no_grad():
            return _as_list(handle(x))
    name = handle.get_inputs()[0].name
    return handle.run(None, {name: x.numpy()})


def check_parity(module: torch.nn.Module, path: Path, fmt: str, x: torch.Tensor) -> dict[str, float]:
    """Relative error per output of the file at ``path`` against ``module`` on input ``x``."""
    with torch.no_grad():
        eager = _as_list(module(x))
    from harvest.export.formats import load_exported_file

    exported = load_exported_file(path, trust_code=True).numpy(x)  # the file this export just wrote
    if len(exported) != len(eager):
        raise RuntimeError(f"{path} returns {len(exported)} outputs, the eager model {len(eager)}")
    if hasattr(module, "align_rows"):  # end-to-end SRR-Net: match detections by (anchor, class) first
        exported, eager = module.align_rows(exported, eager)
    return {name: relative_error(a, b) for name, a, b in zip(module.output_names, exported, eager)}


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
                 data: str | Path | None = None, calib: int = 100, log=None, overwrite: bool = False) -> ExportResult:
    """Export the checkpoint ``weights`` of ``task`` to ``fmt`` and check it against the eager model.

    Args:
        task: ``srrnet`` | ``grasp`` | ``slip``. weights: a harvest checkpoint (``best.pt``).
        fmt: ``torchscript`` | ``exported`` | ``aoti`` | ``onnx``. out: output file (default:
            ``weights`` with suffix ``.torchscript`` / ``.pt2`` / ``.aoti.pt2`` / ``.onnx``, or
            ``.int8.onnx`` with ``int8``). imgsz: square input side (default: the run's
            ``train.imgsz``); not for slip. onnx_exporter: ``dynamo`` (default) | ``legacy``.
        int8: ONNX only: static INT8 quantization calibrated on ``calib`` training images of
            ``data`` and evaluated on its val split (:func:`harvest.export.quantize.quantize_export`).
        log: progress messages (callable taking a str), e.g. ``typer.echo``; None: quiet.
        overwrite: replace an existing ``out`` even when it is not an earlier export of this model.

    Raises:
        HarvestError: bad checkpoint, wrong task, bad imgsz, unknown format or option, ONNX extra
            missing, or an output folder that cannot be written.
    """
    start = time.perf_counter()
    _check_options(task, fmt, onnx_exporter, int8, data)
    module, ckpt, imgsz, window = prepare(task, weights, imgsz)
    suffix = ".int8.onnx" if int8 else SUFFIX[fmt]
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
                          end2end=getattr(module, "end2end", False))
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
                                             onnx_exporter or "dynamo", log, config=ckpt.get("config") or {})
            opencv = check_opencv(module, path, meta, check_input, int8=True)  # removes --out if it disagrees
        return ExportResult(path, fmt, task, meta, errors, TOLERANCE[fmt], time.perf_counter() - start, record,
                            opencv)
    # written under a temporary name beside --out, checked there (parity, then OpenCV DNN for ONNX), renamed
    # last: an export killed or failing while its file is written or checked leaves no file at --out (an
    # earlier one stays) and no temporary file (it is removed on every exception)
    with _writing(path), durable_path(path, keep_suffix=True) as staging, _weights_beside(fmt, staging, path):
        write_file(fmt, module, task, imgsz, window, meta, staging, onnx_exporter or "dynamo")
        errors = check_parity(module, staging, fmt, check_input)
        opencv = check_opencv(module, staging, meta, check_input) if fmt == "onnx" else None
    return ExportResult(path, fmt, task, meta, errors, TOLERANCE[fmt], time.perf_counter() - start, opencv=opencv)


def set_onnx_metadata(path: Path, meta: dict) -> None:
    """Replace the ``meta.json`` entry of the ONNX file at ``path`` (durable)."""
    onnx, _ = _require_onnx()
    proto = onnx.load(str(path))
    kept = [(p.key, p.value) for p in proto.metadata_props if p.key != META_FILE]
    del proto.metadata_props[:]
    for key, value in kept + [(META_FILE, dumps(meta))]:
        entry = proto.metadata_props.add()
        entry.key, entry.value = key, value
    with durable_path(path) as tmp:
        onnx.save(proto, str(tmp))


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
def _weights_beside(fmt: str, staging: Path, path: Path) -> Iterator[None]:
    """OpenVINO: the staged ``.xml``'s ``.bin`` gets its final name when the block succeeds (just before
    the ``.xml`` does) and is removed when it fails; nothing for the one-file formats."""
    if fmt != "openvino":
        yield
        return
    from harvest.export.openvino import weights_path

    try:
        yield
        os.replace(weights_path(staging), weights_path(path))
    except BaseException:
        weights_path(staging).unlink(missing_ok=True)
        raise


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


def write_file(fmt: str, module: torch.nn.Module, task: str, imgsz: int | None, window: int, meta: dict,
               path: Path, onnx_exporter: str = "dynamo") -> None:
    """Write ``module`` as ``fmt`` to ``path`` (TorchScript traced on a batch of 1, the
    ``torch.export`` formats on a batch of 2, so their batch stays free)."""
    if fmt == "openvino":  # from this module's ONNX graph (harvest/export/openvino.py)
        from harvest.export.openvino import write_openvino

        with tempfile.TemporaryDirectory(prefix="harvest-openvino-") as tmp:
            write_openvino(lambda onnx_path: write_file("onnx", module, task, imgsz, window, copy.deepcopy(meta),
                                                        onnx_path, onnx_exporter), meta, path, Path(tmp))
    elif fmt == "torchscript":
        write_torchscript(module, _example(task, imgsz, window, batch=1, seed=0), dumps(meta), path)
    elif fmt == "onnx" and onnx_exporter == "legacy":
        write_onnx(module, _example(task, imgsz, window, batch=1, seed=0), meta, path)
    else:
        write_program_format(fmt, module, _example(task, imgsz, window, batch=2, seed=0), meta, path)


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
