"""Every ONNX file ``harvest export`` writes loads in OpenCV DNN and agrees with ONNX Runtime (issue 23).

Each case is exported at 64 px with untrained (BatchNorm-randomised) weights, then run here through
``cv2.dnn`` (the installed OpenCV) and ONNX Runtime on the same input, independently of the record
the export wrote. A file OpenCV cannot read must be in the documented list below and the export must
have warned. The slow test does the same through OpenCV 4.10 (a separate venv: ``make cv410-venv``).
"""

import json
import os
import subprocess
from pathlib import Path

import numpy as np
import pytest

from harvest.errors import HarvestError
from harvest.export.export import export_model, prepare, warning_lines
from harvest.export.files import load_onnx
from harvest.export.opencv_parity import int8_tolerance, opencv_4_10_reason, run_opencv
from harvest.export.wrappers import example_input

from e2e_models import e2e_checkpoint
from test_formats import tiny_data  # noqa: F401  (fixture: synthetic FaultData + GraspData for INT8)

cv2 = pytest.importorskip("cv2")
onnx = pytest.importorskip("onnx")
pytest.importorskip("onnxruntime")
pytest.importorskip("onnxscript")

CV410_PYTHON = Path(os.environ.get("HARVEST_CV410_PYTHON", "/work/cv410/bin/python"))
CHECK_SCRIPT = Path(__file__).with_name("opencv_check.py")

# (model, exporter, precision) ; model: srrnet (yolo11), srrnet26 (yolo26), srrnet26nms (yolo26 exported
# with its one-to-many head, `--nms`), grasp, slip
FP32 = [(m, e, "fp32") for m in ("srrnet", "srrnet26", "srrnet26nms", "grasp", "slip") for e in ("dynamo", "legacy")]
INT8 = [(m, e, "int8") for m in ("srrnet", "grasp") for e in ("dynamo", "legacy")]  # yolo26, slip: no INT8
# files the installed OpenCV cannot read (measured with opencv-python-headless 5.1.0.95): the export
# must warn about each; docs/export.md, "OpenCV DNN", lists them with the file to use instead
KNOWN_UNREADABLE = {("grasp", "legacy", "int8"): "bufidx >= 0"}
# files OpenCV 4.10.0 cannot read: the export predicts these from the graph's ops (opencv_parity.py)
KNOWN_UNREADABLE_4_10 = {("srrnet26", e, "fp32") for e in ("dynamo", "legacy")} | {("slip", "dynamo", "fp32")}


def _task(model: str) -> str:
    return "srrnet" if model.startswith("srrnet") else model


@pytest.fixture(scope="module")
def exports(checkpoints, tiny_data, tmp_path_factory):  # noqa: F811
    """case → (ExportResult, checkpoint path), each exported once on first use."""
    root = tmp_path_factory.mktemp("opencv_parity")
    ckpts = dict(checkpoints, srrnet26=e2e_checkpoint(root / "srrnet26.pt"))
    ckpts["srrnet26nms"] = ckpts["srrnet26"]
    cache = {}

    def get(case):
        if case not in cache:
            model, exporter, precision = case
            task = _task(model)
            int8 = precision == "int8"
            data = (tiny_data / ("fault" if task == "srrnet" else "grasp")) if int8 else None
            out = root / f"{model}.{exporter}.{precision}.onnx"
            cache[case] = (export_model(task, ckpts[model], "onnx", out=out, onnx_exporter=exporter, int8=int8,
                                        data=data, calib=4, nms=model == "srrnet26nms"), ckpts[model])
        return cache[case]

    return get


def _input(result) -> np.ndarray:
    task, shape = result.task, result.metadata["input"]["shape"]
    return example_input(task, shape[-1] if task != "slip" else 0, batch=2, seed=7).numpy()


def _errors(result, ckpt, got: list, x: np.ndarray) -> dict[str, float]:
    """Relative error per output of ``got`` (another runtime's outputs on ``x``) against ONNX Runtime's."""
    session = load_onnx(result.path)[0]
    want = session.run(None, {session.get_inputs()[0].name: x})
    got = [np.asarray(g).reshape(w.shape) for g, w in zip(got, want)]
    if result.metadata.get("postprocess", {}).get("end2end"):  # detections matched by (anchor, class)
        got, want = prepare("srrnet", ckpt)[0].align_rows(got, want)
    errors = {}
    for o, g, w in zip(result.metadata["outputs"], got, want):
        scale = float(np.abs(w).max())
        diff = float(np.abs(np.asarray(g, np.float64) - w).max())
        errors[o["name"]] = diff / scale if scale > 0 else diff
    return errors


def _int8_tolerance(result, ckpt, x: np.ndarray) -> dict[str, float]:
    """The export's INT8 bound (for a file the installed OpenCV could not read, so none was recorded)."""
    import torch

    names = [o["name"] for o in result.metadata["outputs"]]
    session = load_onnx(result.path)[0]
    with torch.no_grad():
        eager = [t.numpy() for t in prepare(result.task, ckpt)[0](torch.from_numpy(x))]
    return int8_tolerance(session.run(None, {session.get_inputs()[0].name: x}), eager, names)


def _check_unreadable(result, case, known: dict | set, version_words: str) -> None:
    assert case in known, f"{case}: OpenCV {version_words} cannot read it and it is not a documented case"
    assert any(f"OpenCV DNN {version_words}" in line and "cannot read" in line and "ONNX Runtime" in line
               for line in warning_lines(result)), warning_lines(result)


def _cases(cases):
    return [pytest.param(c, marks=pytest.mark.slow) if c[2] == "int8" else c for c in cases]


@pytest.mark.parametrize("case", _cases(FP32 + INT8), ids="-".join)
def test_every_onnx_export_loads_in_opencv_and_agrees_with_onnxruntime(exports, case):
    result, ckpt = exports(case)
    record = json.loads(json.dumps(load_onnx(result.path)[1]["opencv_dnn"]))
    assert record == json.loads(json.dumps(result.opencv)) and record["version"] == cv2.__version__
    x = _input(result)
    names = [o["name"] for o in result.metadata["outputs"]]
    try:
        got = run_opencv(result.path, x, names)
    except cv2.error:
        assert record["loads"] is False and record["reason"]
        _check_unreadable(result, case, KNOWN_UNREADABLE, cv2.__version__)
        return
    assert record["loads"] and record["ok"], record
    errors = _errors(result, ckpt, got, x)
    assert all(errors[n] <= record["tolerance"][n] for n in names), (errors, record["tolerance"])
    if case[2] == "fp32":
        assert set(record["tolerance"].values()) == {1e-4}


@pytest.mark.parametrize("case", [("srrnet26", "dynamo", "fp32"), ("srrnet26", "legacy", "fp32")], ids="-".join)
def test_end_to_end_graph_has_no_bool_constant(exports, case):
    """OpenCV 4.10 cannot read BOOL tensors ("Unsupported data type: BOOL"); the top-k's index
    arithmetic once brought one in (the floor-division sign fix of ``%`` and ``//``)."""
    from onnx import TensorProto

    proto = onnx.load(str(exports(case)[0].path))
    tensors = list(proto.graph.initializer) + [a.t for n in proto.graph.node if n.op_type == "Constant"
                                               for a in n.attribute if a.name == "value"]
    assert not [t.name for t in tensors if t.data_type == TensorProto.BOOL]
    assert "Mod" not in {n.op_type for n in proto.graph.node}


def test_grasp_squeeze_excitation_gate_survives_opencv_import(exports):
    """The reported defect: the dynamo grasp file loaded in OpenCV and returned wrong logits (its SE
    gate HardSigmoid written with alpha 1/6 and beta 0.5 was fused with the Mul into a HardSwish of
    the gate alone). The file's HardSigmoids keep no default attribute, and OpenCV's logits match."""
    result, ckpt = exports(("grasp", "dynamo", "fp32"))
    proto = onnx.load(str(result.path))
    gates = [n for n in proto.graph.node if n.op_type == "HardSigmoid"]
    assert gates and all(a.name != "beta" for n in gates for a in n.attribute)
    x = _input(result)
    errors = _errors(result, ckpt, run_opencv(result.path, x, ["logits"]), x)
    assert errors["logits"] <= 1e-4, errors


def test_export_fails_and_leaves_no_file_when_opencv_disagrees(checkpoints, tmp_path, monkeypatch):
    """Without the HardSigmoid rewrite (the old behaviour) OpenCV reads the grasp file and disagrees:
    the export is an error naming OpenCV, and nothing is left at --out."""
    import harvest.export.onnx_rewrite as rewrite

    monkeypatch.setattr(rewrite, "drop_default_hardsigmoid_attributes", lambda model: 0)
    out = tmp_path / "grasp.onnx"
    with pytest.raises(HarvestError, match="OpenCV DNN .* disagrees with ONNX Runtime .*'logits'"):
        export_model("grasp", checkpoints["grasp"], "onnx", out=out)
    assert not out.exists() and not list(tmp_path.iterdir())


def test_drop_default_hardsigmoid_attributes_keeps_the_function():
    """Only attributes equal to the ONNX defaults go; ONNX Runtime's result is bit-equal."""
    import onnxruntime as ort
    from onnx import TensorProto, helper

    from harvest.export.onnx_rewrite import drop_default_hardsigmoid_attributes

    nodes = [helper.make_node("HardSigmoid", ["x"], ["a"], alpha=1 / 6, beta=0.5),
             helper.make_node("HardSigmoid", ["x"], ["b"], alpha=0.25, beta=0.4)]
    info = [helper.make_tensor_value_info(n, TensorProto.FLOAT, [2, 3]) for n in "xab"]
    model = helper.make_model(helper.make_graph(nodes, "g", info[:1], info[1:]),
                              opset_imports=[helper.make_opsetid("", 18)])
    x = np.linspace(-4, 4, 6, dtype=np.float32).reshape(2, 3)
    before = ort.InferenceSession(model.SerializeToString()).run(None, {"x": x})
    assert drop_default_hardsigmoid_attributes(model) == 1
    assert [[a.name for a in n.attribute] for n in model.graph.node] == [["alpha"], ["alpha", "beta"]]
    after = ort.InferenceSession(model.SerializeToString()).run(None, {"x": x})
    for b, a in zip(before, after):
        np.testing.assert_array_equal(a, b)


def _cases_4_10():
    return [pytest.param(c, marks=pytest.mark.slow) for c in FP32 + INT8]


@pytest.mark.slow
def test_int8_srrnet_has_no_quantized_scalar(exports):
    """OpenCV 4.10 stopped reading SRR-Net's INT8 files with "'axis' is 1": the DequantizeLinear of a
    0-d constant (the proto tail's scalar Mul/Add, the DFL's Div). Nodes taking a 0-d constant stay
    float (quantize.scalar_constant_nodes); the 4.10 verdict would name such a node otherwise."""
    for exporter in ("dynamo", "legacy"):
        result, _ = exports(("srrnet", exporter, "int8"))
        proto = onnx.load(str(result.path))
        scalars = {i.name for i in proto.graph.initializer if len(i.dims) == 0}
        quantized = [n.name for n in proto.graph.node if n.op_type == "DequantizeLinear" and n.input[0] in scalars]
        assert not quantized, (exporter, quantized)
        assert opencv_4_10_reason(proto) is None and result.opencv["opencv_4_10"] == {"loads": True}


def test_opencv_4_10_verdict_names_a_quantized_scalar():
    from onnx import TensorProto, helper

    nodes = [helper.make_node("DequantizeLinear", ["q", "s", "z"], ["c"]), helper.make_node("Mul", ["x", "c"], ["y"])]
    inits = [helper.make_tensor("q", TensorProto.UINT8, [], [3]), helper.make_tensor("s", TensorProto.FLOAT, [], [0.5]),
             helper.make_tensor("z", TensorProto.UINT8, [], [0])]
    io = [helper.make_tensor_value_info(n, TensorProto.FLOAT, [2]) for n in "xy"]
    graph = helper.make_graph(nodes, "g", io[:1], io[1:], initializer=inits)
    assert "0-d tensor" in opencv_4_10_reason(helper.make_model(graph))


@pytest.mark.parametrize("case", _cases_4_10(), ids="-".join)
def test_every_onnx_export_in_opencv_4_10(exports, case, tmp_path):
    """The same files through OpenCV 4.10 (Ubuntu 24.04 / ROS 2 Jazzy), run by tests/export/opencv_check.py
    in its own venv, at batch 1 (a robot's batch: 4.10 fails SRR-Net at batch 2 in a Permute, see
    docs/export.md). What 4.10 cannot read, the export predicted (meta ``opencv_dnn.opencv_4_10``)
    and warned about."""
    if not CV410_PYTHON.exists():
        pytest.skip(f"no OpenCV 4.10 interpreter at {CV410_PYTHON}: run 'make cv410-venv' "
                    "(or set HARVEST_CV410_PYTHON)")
    result, ckpt = exports(case)
    x = _input(result)[:1]
    np.save(tmp_path / "x.npy", x)
    proc = subprocess.run([str(CV410_PYTHON), str(CHECK_SCRIPT), str(tmp_path / "out"), str(result.path),
                           str(tmp_path / "x.npy")], capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-2000:]
    line = json.loads(proc.stdout.strip().splitlines()[-1])
    assert line["version"].startswith("4.10"), line
    predicted = result.opencv["opencv_4_10"]
    if not line["loads"]:
        assert predicted["loads"] is False, (line, predicted)
        _check_unreadable(result, case, KNOWN_UNREADABLE_4_10, "4.10")
        return
    assert predicted["loads"] is True and opencv_4_10_reason(onnx.load(str(result.path))) is None
    got = [np.load(tmp_path / "out" / f"{result.path.stem}.{i}.npy") for i in range(len(result.metadata["outputs"]))]
    errors = _errors(result, ckpt, got, x)
    tolerance = result.opencv.get("tolerance") or _int8_tolerance(result, ckpt, x)
    assert all(errors[n] <= tolerance[n] for n in errors), (errors, tolerance)


def test_opencv_4_10_verdict_tells_lstm_weights_apart():
    """An LSTM with its weights as initializers (the legacy exporter's) is readable; one whose weights
    come out of other nodes at run time (the dynamo exporter's) is named as unreadable."""
    from onnx import TensorProto, helper

    w = helper.make_tensor("W", TensorProto.FLOAT, [1, 8, 3], [0.0] * 24)
    r = helper.make_tensor("R", TensorProto.FLOAT, [1, 8, 2], [0.0] * 16)
    io = [helper.make_tensor_value_info("x", TensorProto.FLOAT, [5, 1, 3]),
          helper.make_tensor_value_info("y", TensorProto.FLOAT, [5, 1, 1, 2])]
    lstm = helper.make_node("LSTM", ["x", "W", "R"], ["y"], hidden_size=2)
    stored = helper.make_graph([lstm], "g", io[:1], io[1:], initializer=[w, r])
    assert opencv_4_10_reason(helper.make_model(stored)) is None
    sliced = helper.make_graph([helper.make_node("Identity", ["W0"], ["W"]), lstm], "g", io[:1], io[1:],
                               initializer=[helper.make_tensor("W0", TensorProto.FLOAT, [1, 8, 3], [0.0] * 24), r])
    assert "--onnx-exporter legacy" in opencv_4_10_reason(helper.make_model(sliced))


@pytest.mark.parametrize("exporter", ["dynamo", "legacy"])
def test_yolo26_one_to_many_export_has_no_topk_and_is_predicted_to_load_in_4_10(exports, exporter):
    """`harvest export srrnet --nms` on a YOLO26 checkpoint: the one-to-many head in the per-anchor
    layout (NMS outside), flagged as not end-to-end, with no TopK — so OpenCV 4.10 can read it (the
    one-to-one file's TopK is why 4.10 cannot)."""
    result, _ = exports(("srrnet26nms", exporter, "fp32"))
    post = result.metadata["postprocess"]
    assert post["end2end"] is False and post["reg_max"] == 1
    shapes = {o["name"]: o["shape"] for o in result.metadata["outputs"]}
    assert shapes["boxes"] == [1, 84, 4] and shapes["scores"] == [1, 84, 2] and "anchors" not in shapes
    ops = {n.op_type for n in onnx.load(str(result.path)).graph.node}
    assert "TopK" not in ops and result.opencv["opencv_4_10"] == {"loads": True}
    e2e, _ = exports(("srrnet26", exporter, "fp32"))
    assert "TopK" in {n.op_type for n in onnx.load(str(e2e.path)).graph.node}
