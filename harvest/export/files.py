"""Reading and writing exported files, one job: the TorchScript and ONNX writers and loaders, the ONNX
file checks and the ``meta.json`` entry, and running a loaded file. ``formats.py`` (the format table
and ``load_exported_file``), ``quantize.py`` and ``export.py`` (running an export) import them; this
module imports none of them, so the export floor has no import circle.
"""

from __future__ import annotations

import contextlib
import warnings
from pathlib import Path
from typing import Iterator

import numpy as np
import torch

from harvest.engine.durable import durable_path
from harvest.errors import HarvestError
from harvest.export.metadata import META_FILE, dumps
from harvest.export.onnx_rewrite import rewrite_exported

ONNX_OPSET = 17  # legacy exporter: LSTM, HardSwish and the resize/concat ops all exist; ORT >= 1.10 runs it
EXTRA_HINT = "pip install 'harvestflex[export]'"
_JIT_DEPRECATION = r"`torch\.jit\.\w+` is deprecated"


@contextlib.contextmanager
def quiet_torchscript() -> Iterator[None]:
    """Suppress torch's TorchScript deprecation notice (only that FutureWarning) inside the block."""
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message=_JIT_DEPRECATION, category=FutureWarning)
        yield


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


def set_onnx_metadata(path: Path, meta: dict) -> None:
    """Replace the ``meta.json`` entry of the ONNX file at ``path`` (durable)."""
    onnx, _ = _require_onnx()
    proto = with_onnx_metadata(onnx.load(str(path)), meta)
    with durable_path(path) as tmp:
        onnx.save(proto, str(tmp))


def with_onnx_metadata(proto, meta: dict):
    """``proto`` (an ``onnx.ModelProto``) with its ``meta.json`` entry replaced by ``meta``, in place."""
    kept = [(p.key, p.value) for p in proto.metadata_props if p.key != META_FILE]
    del proto.metadata_props[:]
    for key, value in kept + [(META_FILE, dumps(meta))]:
        entry = proto.metadata_props.add()
        entry.key, entry.value = key, value
    return proto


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
