"""A second runtime for every ONNX file ``harvest export`` writes: OpenCV DNN against ONNX Runtime.

Robots run the files as often through OpenCV DNN (C++/ROS) as through ONNX Runtime, and OpenCV's
importer rewrites graphs on its own (pattern fusions, constant folding): a file can load there and
still compute something else. So after the ONNX Runtime parity check, the export reads the file
with ``cv2.dnn.readNetFromONNX``, runs it on the same fixed batch of 2 and compares each output
with ONNX Runtime's:

- fp32: the exporter's tolerance, relative error max|opencv − ort| / max|ort| ≤ 1e-4;
- INT8: two runtimes may round each requantization differently, so they agree to the graph's own
  quantization error, not to float rounding: per output ≤ max(:data:`INT8_FLOOR`, 2 × the INT8
  file's relative error against its fp32 graph in ONNX Runtime).

The result goes into ``meta.json`` as ``opencv_dnn`` (:func:`opencv_record`); a file OpenCV reads but
disagrees with is an export error (:class:`OpenCVMismatch`). A file OpenCV cannot read is recorded
(``loads: false`` and the reason) and the export warns: such a graph runs in ONNX Runtime only.

OpenCV 4.10 (Ubuntu 24.04, ROS 2 Jazzy) reads less than the current wheel; what it cannot read is
known from the graph's ops (:data:`OPENCV_4_10_UNREADABLE`, measured with
``tests/export/opencv_check.py`` in a 4.10 venv: ``make cv410-venv``) and recorded as
``opencv_dnn.opencv_4_10``.
"""

from __future__ import annotations

from pathlib import Path
from typing import Callable, Sequence

import numpy as np

INT8_FLOOR = 0.05
FP32_TOLERANCE = 1e-4  # the exporter's fp32 tolerance (harvest.export.export.TOLERANCE)

# op type → why OpenCV 4.10.0 (opencv-python-headless 4.10.0.84) cannot import a graph holding it
OPENCV_4_10_UNREADABLE = {
    "TopK": "OpenCV 4.10 has no TopK layer (the end-to-end YOLO26 graph's top-k selection)",
}
# OpenCV's LSTM importer (lstm_extractConsts) needs the weights as constants: the dynamo exporter's
# graph slices them at run time (4.10: an assertion), the legacy exporter's stores them as initializers
LSTM_RUNTIME_WEIGHTS = ("OpenCV 4.10 cannot import an LSTM whose weights are computed at run time "
                        "(lstm_extractConsts; the dynamo exporter's slip graph): export slip with "
                        "--onnx-exporter legacy for OpenCV 4.10")


class OpenCVMismatch(Exception):
    """OpenCV DNN reads the file but its outputs differ from ONNX Runtime's beyond the tolerance."""


def _cv2():
    try:
        import cv2
    except ImportError:
        return None
    return cv2 if hasattr(cv2, "dnn") else None


def _first_line(exc: BaseException) -> str:
    """The informative line of an OpenCV error (its message ends with the failing node)."""
    lines = [line.strip(" >") for line in str(exc).strip().splitlines() if line.strip(" >")]
    detail = [line for line in lines if "Node [" in line or "error:" in line]
    return (detail[-1] if detail else (lines[-1] if lines else type(exc).__name__))[:300]


def opencv_4_10_reason(model) -> str | None:
    """Why OpenCV 4.10 cannot read ``model`` (an ``onnx.ModelProto``), or None when it can."""
    ops = {node.op_type for node in model.graph.node}
    reasons = [why for op, why in OPENCV_4_10_UNREADABLE.items() if op in ops]
    constants = {init.name for init in model.graph.initializer}
    constants |= {out for node in model.graph.node if node.op_type == "Constant" for out in node.output}
    if any(node.op_type == "LSTM" and not all(name in constants for name in node.input[1:3])
           for node in model.graph.node):
        reasons.append(LSTM_RUNTIME_WEIGHTS)
    scalars = {init.name for init in model.graph.initializer if len(init.dims) == 0}
    if any(node.op_type == "DequantizeLinear" and node.input[0] in scalars for node in model.graph.node):
        reasons.append("OpenCV 4.10 cannot import the DequantizeLinear of a 0-d tensor ('axis' is 1)")
    return "; ".join(reasons) or None


def run_opencv(path: str | Path, x: np.ndarray, output_names: Sequence[str]) -> list[np.ndarray]:
    """Outputs of the ONNX file at ``path`` in OpenCV DNN on input ``x`` (raises what OpenCV raises)."""
    cv2 = _cv2()
    net = cv2.dnn.readNetFromONNX(str(path))
    net.setInput(blob(cv2, x))
    return [np.asarray(out) for out in net.forward(list(output_names))]


def blob(cv2, x: np.ndarray):
    """``x`` as an N-d OpenCV blob. OpenCV's Python binding turns a 3-d array into a 2-d Mat with
    channels (slip's (B, window, 7) became a 1 x window Mat of 7 channels, which the graph then
    "fails" on); ``cv2.Mat(..., wrap_channels=False)`` keeps every axis, as C++'s ``Mat(3, sizes, CV_32F)``."""
    x = np.ascontiguousarray(x, dtype=np.float32)
    if x.ndim != 4 and hasattr(cv2, "Mat"):
        return cv2.Mat(x, wrap_channels=False)
    return x


def _relative(a: np.ndarray, b: np.ndarray) -> tuple[float, float]:
    """(max |a − b|, that / max |b|) with ``a`` reshaped to ``b`` (inf when the sizes differ)."""
    a, b = np.asarray(a, np.float64), np.asarray(b, np.float64)
    if a.size != b.size:
        return float("inf"), float("inf")
    diff = float(np.abs(a.reshape(b.shape) - b).max()) if b.size else 0.0
    scale = float(np.abs(b).max()) if b.size else 0.0
    return diff, (diff / scale if scale > 0 else diff)


def opencv_record(path: Path, x: np.ndarray, output_names: Sequence[str], ort_outputs: list[np.ndarray],
                  tolerance: dict[str, float], align: Callable | None = None, model=None) -> dict:
    """Run the file in OpenCV DNN and compare with ONNX Runtime's ``ort_outputs`` on ``x``.

    Args:
        tolerance: output name → bound on the relative error. align: for end-to-end files, the
            export module's ``align_rows`` (matches detections by anchor and class first).
        model: the ``onnx.ModelProto`` (for the OpenCV 4.10 verdict; loaded from ``path`` if None).

    Returns:
        ``{"version", "loads", "ok", "max_abs_diff", "max_rel_error", "tolerance", "worst_output",
        "opencv_4_10"}`` or, when it cannot read or run the file, ``{"version", "loads": False,
        "reason", "opencv_4_10"}``; ``{"version": None, "loads": False, "reason": "cv2 ..."}`` when
        OpenCV is not installed.
    """
    import onnx

    model = model if model is not None else onnx.load(str(path))
    old = opencv_4_10_reason(model)
    record_410 = {"loads": False, "reason": old} if old else {"loads": True}
    cv2 = _cv2()
    if cv2 is None:
        return {"version": None, "loads": False, "reason": "OpenCV (cv2 with dnn) is not installed",
                "opencv_4_10": record_410}
    base = {"version": cv2.__version__}
    try:
        got = run_opencv(path, x, output_names)
    except cv2.error as exc:
        return {**base, "loads": False, "reason": _first_line(exc), "opencv_4_10": record_410}
    want = [np.asarray(o) for o in ort_outputs]
    if align is not None:
        got = [g.reshape(w.shape) if g.size == w.size else g for g, w in zip(got, want)]
        got, want = align(got, want)
    diffs = {name: _relative(g, w) for name, g, w in zip(output_names, got, want)}
    worst = max(diffs, key=lambda n: diffs[n][1] / tolerance[n])
    ok = all(rel <= tolerance[name] for name, (_, rel) in diffs.items())
    return {**base, "loads": True, "ok": ok, "max_abs_diff": max(d for d, _ in diffs.values()),
            "max_rel_error": {name: rel for name, (_, rel) in diffs.items()},
            "tolerance": dict(tolerance), "worst_output": worst, "opencv_4_10": record_410}


def int8_tolerance(int8_outputs: list[np.ndarray], fp32_outputs: list[np.ndarray],
                   output_names: Sequence[str]) -> dict[str, float]:
    """Per output: max(:data:`INT8_FLOOR`, 2 × relative error of the INT8 file against its fp32 graph)."""
    return {name: max(INT8_FLOOR, 2 * _relative(q, f)[1])
            for name, q, f in zip(output_names, int8_outputs, fp32_outputs)}


def summary_line(record: dict) -> str:
    """The line ``harvest export`` prints about OpenCV DNN."""
    if record.get("version") is None:
        return f"opencv dnn: not checked ({record['reason']})"
    head = f"opencv dnn {record['version']}"
    if not record["loads"]:
        return f"{head}: cannot read this file ({record['reason']})"
    worst = record["worst_output"]
    verdict = "ok" if record["ok"] else "DISAGREES"
    line = (f"{head} vs onnxruntime on the same batch of 2: max relative error "
            f"{record['max_rel_error'][worst]:.2e} ({worst}; tolerance {record['tolerance'][worst]:.0e}) {verdict}")
    return line


def warning_line(record: dict, path: Path) -> str | None:
    """The one-line warning when a runtime other than ONNX Runtime cannot read the file, else None."""
    if record.get("version") is not None and not record["loads"]:
        return (f"warning: OpenCV DNN {record['version']} cannot read {path.name} ({record['reason']}); "
                "run it with ONNX Runtime (docs/export.md, 'OpenCV DNN')")
    old = record.get("opencv_4_10", {})
    if not old.get("loads", True):
        return (f"warning: OpenCV DNN 4.10 (Ubuntu 24.04 / ROS 2 Jazzy) cannot read {path.name}: {old['reason']}; "
                "run it with ONNX Runtime or OpenCV 5 (docs/export.md, 'OpenCV DNN')")
    return None
