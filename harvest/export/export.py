"""``harvest export``: checkpoint → TorchScript or ONNX file with ``meta.json``, checked against eager.

    result = export_model("srrnet", "runs/srrnet/exp/weights/best.pt", "torchscript", imgsz=640)
    result.path, result.max_rel_error   # {"boxes": 2e-7, ...}, each <= result.tolerance

TorchScript files are traced (the fused eval model has no data-dependent control flow; the slip
LSTM is scripted so its initial state follows the input's device) and carry
``meta.json`` as a TorchScript extra file: ``torch.jit.load(path, _extra_files={"meta.json": ""})``.
ONNX files (opset 17, legacy TorchScript-based exporter, which needs no onnxscript) carry the same
JSON in ``metadata_props["meta.json"]``. Both have a free batch dimension.

Parity: after writing, the file is loaded back (``torch.jit.load`` / ONNX Runtime) and run on a
fixed batch of 2 inputs other than the tracing input; each output's relative error
max|exported − eager| / max|eager| must be within 1e-4 (TorchScript) or 1e-3 (ONNX Runtime).
"""

from __future__ import annotations

import time
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch

from harvest.engine.durable import durable_path
from harvest.errors import HarvestError
from harvest.export.metadata import META_FILE, build_metadata, dumps
from harvest.export.wrappers import LogitsExport, example_input, srrnet_export_module

TASKS = ("srrnet", "grasp", "slip")
FORMATS = ("torchscript", "onnx")
SUFFIX = {"torchscript": ".torchscript", "onnx": ".onnx"}
TOLERANCE = {"torchscript": 1e-4, "onnx": 1e-3}
ONNX_OPSET = 17  # LSTM, HardSwish and the resize/concat ops all exist; ONNX Runtime >= 1.10 runs it
EXTRA_HINT = "pip install 'harvestflex[export]'"


@dataclass
class ExportResult:
    """What :func:`export_model` wrote and how close it is to the eager model.

    Attributes:
        path: the written file. fmt: ``torchscript`` | ``onnx``. task: ``srrnet`` | ``grasp`` | ``slip``.
        metadata: the ``meta.json`` payload. max_rel_error: output name → relative error on the check input.
        tolerance: the bound ``max_rel_error`` must respect. seconds: export + check wall time.
    """

    path: Path
    fmt: str
    task: str
    metadata: dict
    max_rel_error: dict[str, float] = field(default_factory=dict)
    tolerance: float = 0.0
    seconds: float = 0.0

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
    with warnings.catch_warnings():
        # the deprecation notice of torch.jit and the tracer's notes on shapes frozen at export
        # (the anchor grid is deliberately fixed to the input size) are not the user's concern
        warnings.simplefilter("ignore")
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
        entry = proto.metadata_props.add()
        entry.key, entry.value = META_FILE, dumps(meta)
        proto.producer_name = "harvest"
        onnx.checker.check_model(proto)
        onnx.save(proto, str(tmp))


def load_torchscript(path: str | Path) -> tuple[torch.jit.ScriptModule, dict]:
    """(module, metadata) of an exported TorchScript file (plain ``torch.jit.load``)."""
    import json

    extra = {META_FILE: ""}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", FutureWarning)  # torch.jit's deprecation notice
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

    _, ort = _require_onnx()
    options = ort.SessionOptions()
    if threads:
        options.intra_op_num_threads = int(threads)
        options.inter_op_num_threads = 1
    if allow_spinning is not None:
        options.add_session_config_entry("session.intra_op.allow_spinning", "1" if allow_spinning else "0")
    session = ort.InferenceSession(str(path), options, providers=["CPUExecutionProvider"])
    return session, json.loads(session.get_modelmeta().custom_metadata_map[META_FILE])


def _as_list(out) -> list[np.ndarray]:
    """A module's output (one tensor or a tuple of them) as a list of numpy arrays."""
    return [t.numpy() for t in (out if isinstance(out, (tuple, list)) else (out,))]


def run_exported(handle, fmt: str, x: torch.Tensor) -> list[np.ndarray]:
    """Run a loaded TorchScript module or ONNX Runtime session on ``x``; outputs as numpy arrays."""
    if fmt == "torchscript":
        with torch.no_grad():
            return _as_list(handle(x))
    name = handle.get_inputs()[0].name
    return handle.run(None, {name: x.numpy()})


def check_parity(module: torch.nn.Module, path: Path, fmt: str, x: torch.Tensor) -> dict[str, float]:
    """Relative error per output of the file at ``path`` against ``module`` on input ``x``."""
    with torch.no_grad():
        eager = _as_list(module(x))
    handle = load_torchscript(path)[0] if fmt == "torchscript" else load_onnx(path)[0]
    exported = run_exported(handle, fmt, x)
    if len(exported) != len(eager):
        raise RuntimeError(f"{path} returns {len(exported)} outputs, the eager model {len(eager)}")
    if hasattr(module, "align_rows"):  # end-to-end SRR-Net: match detections by (anchor, class) first
        exported, eager = module.align_rows(exported, eager)
    return {name: relative_error(a, b) for name, a, b in zip(module.output_names, exported, eager)}


def export_model(task: str, weights: str | Path, fmt: str, out: str | Path | None = None,
                 imgsz: int | None = None) -> ExportResult:
    """Export the checkpoint ``weights`` of ``task`` to ``fmt`` and check it against the eager model.

    Args:
        task: ``srrnet`` | ``grasp`` | ``slip``. weights: a harvest checkpoint (``best.pt``).
        fmt: ``torchscript`` | ``onnx``. out: output file (default: ``weights`` with suffix
            ``.torchscript`` / ``.onnx``). imgsz: square input side (default: the run's
            ``train.imgsz``); not for slip.

    Raises:
        HarvestError: bad checkpoint, wrong task, bad imgsz, unknown format, ONNX extra missing,
            or an output folder that cannot be written.
    """
    start = time.perf_counter()
    if fmt not in FORMATS:
        raise HarvestError(f"unknown --format '{fmt}'; valid: {', '.join(FORMATS)}")
    if fmt == "onnx":
        _require_onnx()  # fail before the (slow) model build when the extra is missing
    module, ckpt, imgsz, window = prepare(task, weights, imgsz)
    path = Path(out) if out is not None else Path(weights).with_suffix(SUFFIX[fmt])
    if path.is_dir():
        raise HarvestError("--out is a folder; give a file name, e.g. model" + SUFFIX[fmt], path)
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
    try:
        if fmt == "torchscript":
            write_torchscript(module, example, dumps(meta), path)
        else:
            write_onnx(module, example, meta, path)
    except OSError as exc:
        raise HarvestError(f"cannot write the exported file ({exc.strerror}); choose another --out", path) from None
    errors = check_parity(module, path, fmt, _example(task, imgsz, window, batch=2, seed=1))
    return ExportResult(path, fmt, task, meta, errors, TOLERANCE[fmt], time.perf_counter() - start)


def summary_lines(result: ExportResult) -> list[str]:
    """What ``harvest export`` prints: the file, its input and outputs, and the parity check."""
    meta = result.metadata
    size_mb = result.path.stat().st_size / 1e6
    lines = [f"wrote {result.path} ({result.fmt}, {size_mb:.1f} MB, {result.seconds:.1f} s)",
             f"input  {meta['input']['name']} {meta['input']['shape']} (batch free); metadata in '{META_FILE}'"]
    lines += [f"output {o['name']} {o['shape']}: {o['meaning']}" for o in meta["outputs"]]
    worst = max(result.max_rel_error.values()) if result.max_rel_error else 0.0
    verdict = "ok" if result.parity_ok else "EXCEEDS the tolerance"
    lines.append(f"parity vs eager on a fixed batch of 2: max relative error {worst:.2e} "
                 f"(tolerance {result.tolerance:.0e}) {verdict}")
    return lines
