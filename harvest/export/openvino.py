"""OpenVINO IR (``--format openvino``): ``model.xml`` + ``model.bin``, what Intel's runtime loads natively
(issue 24). Needs the ``openvino`` extra (``pip install 'harvestflex[openvino]'``).

Written from the ONNX graph of the same module (the ``--onnx-exporter``'s, dynamo by default) by
``openvino.convert_model``, fp32 weights (no fp16 compression), the batch left free. ``meta.json``
is in the IR's ``rt_info`` (``<harvest><meta_json value=...>``), with the SHA-256 of the
``.bin`` (``openvino.weights_sha256``), so a ``.bin`` that is not the one the ``.xml`` was exported
with is refused instead of silently giving other numbers. The ``.bin`` has the ``.xml``'s stem, as OpenVINO's
own ``read_model("model.xml")`` (Python or C++) expects.

Loading compiles for the CPU with ``INFERENCE_PRECISION_HINT f32`` (on CPUs with bf16 or AMX units
OpenVINO would otherwise run bf16 and differ from the other formats) and the latency hint; the
thread count follows torch's unless given. An IR holds a graph of operators and weights, no code
(custom-op extensions are never loaded): safe from an untrusted source, like ONNX.

Staging (:func:`harvest.export.export.export_model`): the ``.xml`` is written under a temporary
name beside ``--out`` together with its ``.bin``, parity-checked there, then the ``.bin`` and last
the ``.xml`` get their names; an existing ``.bin`` of another model beside ``--out`` is refused
unless ``--overwrite``.
"""

from __future__ import annotations

import contextlib
import hashlib
import io
import json
import logging
import os
from pathlib import Path
from typing import Callable, Iterator

import numpy as np
import torch

from harvest.errors import HarvestError

EXTRA_HINT = "pip install 'harvestflex[openvino]'"
RT_INFO = ["harvest", "meta_json"]
MAX_XML_BYTES = 64 * 2 ** 20  # an IR's .xml is the graph only (SRR-Net-n: about 1 MB)


def require_openvino():
    try:
        import openvino
    except ImportError:
        raise HarvestError(f"--format openvino needs OpenVINO: {EXTRA_HINT}") from None
    return openvino


def weights_path(xml: str | Path) -> Path:
    """The ``.bin`` beside ``xml`` (its stem), where OpenVINO looks for it."""
    xml = Path(xml)
    return xml.with_name(xml.stem + ".bin")


def _sha256(path: Path) -> str:
    digest = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def write_openvino(write_onnx: Callable[[Path], None], meta: dict, path: Path, tmp_dir: Path) -> None:
    """Write the IR to ``path`` (and its ``.bin``) from the ONNX file ``write_onnx(onnx_path)`` makes
    in ``tmp_dir``; ``meta`` gets ``openvino`` (version, weights file and SHA-256) and goes into ``rt_info``."""
    ov = require_openvino()
    onnx_path = Path(tmp_dir) / "model.onnx"
    write_onnx(onnx_path)
    save_ir(ov.convert_model(str(onnx_path)), meta, path)


def save_ir(model, meta: dict, path: Path) -> None:
    """Save the OpenVINO ``model`` as ``path`` + its ``.bin``, ``meta`` (with an ``openvino`` record: version,
    weights SHA-256) in its ``rt_info``."""
    ov = require_openvino()
    meta["openvino"] = {"version": ov.__version__.split("-")[0], "inference_precision": "f32"}
    # the weights' hash goes into the .xml, so save twice (serialisation is deterministic; checked)
    for _ in range(2):
        model.set_rt_info(json.dumps(meta, sort_keys=True), RT_INFO)
        ov.save_model(model, str(path), compress_to_fp16=False)
        digest = _sha256(weights_path(path))
        if meta["openvino"].get("weights_sha256") == digest:
            return
        meta["openvino"]["weights_sha256"] = digest
    raise HarvestError("OpenVINO wrote different weights on two saves of one model; cannot record them", path)


@contextlib.contextmanager
def weights_beside(fmt: str, staging: Path, path: Path) -> Iterator[None]:
    """OpenVINO: the staged ``.xml``'s ``.bin`` gets its final name when the block succeeds (just before
    the ``.xml`` does) and is removed when it fails; nothing for the one-file formats."""
    if fmt != "openvino":
        yield
        return
    try:
        yield
        os.replace(weights_path(staging), weights_path(path))
    except BaseException:
        weights_path(staging).unlink(missing_ok=True)
        raise


def quantize_ir(onnx_path: Path, inputs: list[np.ndarray], float_nodes: list[str]):
    """NNCF post-training quantization (``nncf.quantize``, its default MinMax-style statistics, mixed
    preset: symmetric int8 weights per channel, asymmetric activations, fast bias correction) of the
    fp32 ONNX graph at ``onnx_path`` converted to OpenVINO, calibrated on ``inputs``; the ONNX nodes
    named in ``float_nodes`` (SRR-Net's decoding tail) stay float. Returns the quantized
    ``openvino.Model``."""
    ov = require_openvino()
    nncf = require_nncf()
    import onnx

    model = ov.convert_model(str(onnx_path))
    graph = onnx.load(str(onnx_path)).graph
    wanted = set(float_nodes) | {out for node in graph.node if node.name in set(float_nodes) for out in node.output}
    # the ONNX frontend names an op after its ONNX node, or its output where the node had no name
    ignored = [op.get_friendly_name() for op in model.get_ops() if op.get_friendly_name() in wanted]
    with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(io.StringIO()):
        return nncf.quantize(model, nncf.Dataset(inputs), subset_size=len(inputs),
                             preset=nncf.QuantizationPreset.MIXED,
                             ignored_scope=nncf.IgnoredScope(names=ignored, validate=False))


def require_nncf():
    """NNCF, quietly imported (its torch backend probes for CUDA on import) and logging errors only."""
    try:
        with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(io.StringIO()):
            import nncf
    except ImportError:
        raise HarvestError(f"--format openvino --int8 needs NNCF: {EXTRA_HINT}") from None
    nncf.set_log_level(logging.ERROR)
    return nncf


def stored_meta(path: str | Path) -> dict | None:
    """``meta.json`` of an IR ``.xml``, read from the XML alone (no weights, nothing run); None when
    ``path`` is not a harvest IR."""
    import xml.etree.ElementTree as ET

    path = Path(path)
    try:
        if path.stat().st_size > MAX_XML_BYTES:
            return None
        root = ET.parse(path).getroot()
    except (OSError, ET.ParseError):
        return None
    node = root.find("rt_info/harvest/meta_json")
    try:
        meta = json.loads(node.get("value")) if node is not None else None
    except (TypeError, json.JSONDecodeError):
        return None
    return meta if isinstance(meta, dict) else None


class OpenVinoRunner:
    """A compiled OpenVINO model as a torch callable: (B, ...) float32 tensor → tuple of tensors in
    the order of ``output_names``."""

    def __init__(self, compiled, output_names: list[str]):
        self.compiled = compiled
        self.request = compiled.create_infer_request()
        by_name = {name: i for i, out in enumerate(compiled.outputs) for name in out.get_names()}
        missing = [n for n in output_names if n not in by_name]
        if missing:
            raise HarvestError(f"the IR has no output named {', '.join(missing)}; re-export it with "
                               "'harvest export --format openvino'")
        self.order = [by_name[n] for n in output_names]

    def eval(self) -> "OpenVinoRunner":
        return self

    def __call__(self, x: torch.Tensor) -> tuple[torch.Tensor, ...]:
        feed = np.ascontiguousarray(x.detach().cpu().numpy(), dtype=np.float32)
        results = self.request.infer([feed])
        values = list(results.values())
        return tuple(torch.from_numpy(np.array(values[i])) for i in self.order)


def compile_config(threads: int | None = None) -> dict:
    """The CPU plugin settings every harvest IR is compiled with: f32 inference precision (so a CPU
    with AMX/bf16 does not silently run bf16), the latency hint, ``threads`` inference threads
    (default: torch's intra-op count). benchmarks/export_latency.py compiles ultralytics' IRs with
    the same settings."""
    return {"INFERENCE_PRECISION_HINT": "f32", "PERFORMANCE_HINT": "LATENCY",
            "INFERENCE_NUM_THREADS": int(threads or torch.get_num_threads() or os.cpu_count() or 1)}


def load_openvino(path: str | Path, threads: int | None = None) -> tuple[OpenVinoRunner, dict]:
    """(runner, metadata) of a ``harvest export --format openvino`` IR.

    Raises:
        HarvestError: OpenVINO missing; no ``.bin`` beside the ``.xml``, or not the one it was exported
            with; not a harvest IR; OpenVINO cannot read it.
    """
    ov = require_openvino()
    path = Path(path)
    meta = stored_meta(path)
    if meta is None:
        raise HarvestError("this OpenVINO IR has no harvest meta.json; pass a file from "
                           "'harvest export --format openvino'", path)
    record = meta.get("openvino") if isinstance(meta.get("openvino"), dict) else {}
    weights = weights_path(path)
    if not weights.is_file():
        raise HarvestError(f"no {weights.name} beside this .xml (an OpenVINO IR is the .xml and its .bin); copy "
                           "both, or re-export", path)
    if record.get("weights_sha256") != _sha256(weights):
        raise HarvestError(f"{weights.name} is not the weights file this .xml was exported with (SHA-256 differs); "
                           "copy the pair together, or re-export", path)
    try:
        model = ov.Core().read_model(str(path), str(weights))
        compiled = ov.Core().compile_model(model, "CPU", compile_config(threads))
    except RuntimeError as exc:
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise HarvestError(f"OpenVINO cannot read this IR ({first[:200]}); re-export it", path) from None
    outputs = [o["name"] for o in meta.get("outputs") or [] if isinstance(o, dict)]
    return OpenVinoRunner(compiled, outputs), meta
