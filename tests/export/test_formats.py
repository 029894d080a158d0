"""Every export format in the runtime adapters; files recognised by content; AOTInductor packages;
INT8 ONNX with its evaluation in meta.json; no TorchScript deprecation notice from our code; CLI options."""

import json
import shutil
import subprocess
import sys
import warnings

import numpy as np
import pytest
import torch

from conftest import make_checkpoint
from harvest.export import adapters
from harvest.errors import HarvestError
from harvest.export.export import export_model
from harvest.export.files import relative_error
from harvest.engine.trust import file_kind
from harvest.export.formats import SUFFIX, load_exported_file
from harvest.export.wrappers import example_input

TORCH_FORMATS = ("torchscript", "exported")  # aoti (a C++ compile per model) has its own tests below


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    """{(task, fmt): exported file} for grasp, slip and a SnapData SRR-Net (classes strawberry, background)."""
    root = tmp_path_factory.mktemp("formats")
    ckpts = {"grasp": make_checkpoint(root / "grasp.pt", "grasp", config={"train": {"imgsz": 64}}),
             "slip": make_checkpoint(root / "slip.pt", "slip"),
             "srrnet": make_checkpoint(root / "snap.pt", "srrnet", config={"train": {"imgsz": 64}},
                                       names=["strawberry", "background"])}
    out = {(task, "checkpoint"): path for task, path in ckpts.items()}
    for task, path in ckpts.items():
        for fmt in (*TORCH_FORMATS, "onnx"):
            out[(task, fmt)] = export_model(task, path, fmt, out=root / f"{task}{SUFFIX[fmt]}").path
    return out


def _frames(n, size=(96, 72), seed=0):
    rng = np.random.default_rng(seed)
    return [rng.integers(0, 256, (size[1], size[0], 3), dtype=np.uint8) for _ in range(n)]


@pytest.mark.parametrize("fmt", [*TORCH_FORMATS, "onnx"])
def test_grasp_adapter_runs_every_format_like_eager(files, fmt):
    eager, other = adapters.load_grasp(files[("grasp", "checkpoint")]), adapters.load_grasp(files[("grasp", fmt)], trust_code=True)
    for image in _frames(3):
        np.testing.assert_allclose(other(image), eager(image), atol=1e-5)


@pytest.mark.parametrize("fmt", [*TORCH_FORMATS, "onnx"])
def test_slip_adapter_runs_every_format_like_eager(files, fmt):
    eager, other = adapters.load_slip(files[("slip", "checkpoint")]), adapters.load_slip(files[("slip", fmt)], trust_code=True)
    rng = np.random.default_rng(1)
    for i in range(7):
        features = rng.random(7)
        a, b = eager.push(features), other.push(features)
        assert (a is None) == (b is None) == (i < 4)
        if a is not None:
            np.testing.assert_allclose(b, a, atol=1e-5)


@pytest.mark.parametrize("fmt", [*TORCH_FORMATS, "onnx"])
def test_snap_features_run_every_format_like_eager(files, fmt):
    eager = adapters.load_snap_features(files[("srrnet", "checkpoint")], conf=0.0)
    other = adapters.load_snap_features(files[("srrnet", fmt)], conf=0.0, trust_code=True)
    assert adapters.load_model(files[("srrnet", fmt)], "srrnet", trust_code=True).kind == fmt
    for image in _frames(2):
        a, b = eager(image).copy(), other(image).copy()
        # outputs agree to ~1e-5 (the parity tests); at conf 0 an NMS tie among near-equal random
        # scores may still keep one box more or less, so the count and shares agree loosely
        assert eager.detections > 0 and abs(other.detections - eager.detections) <= 1
        np.testing.assert_allclose(b, a, atol=0.02)
    with pytest.raises(HarvestError, match="fixed to imgsz 64"):
        adapters.load_snap_features(files[("srrnet", fmt)], imgsz=96, trust_code=True)


def test_file_kind_reads_the_content_not_the_name(files, tmp_path):
    expected = {"checkpoint": "checkpoint", "torchscript": "torchscript", "exported": "exported", "onnx": "onnx"}
    for fmt, kind in expected.items():
        renamed = shutil.copy(files[("slip", fmt)], tmp_path / f"slip_{fmt}.bin")
        assert file_kind(renamed) == kind
    (tmp_path / "notes.txt").write_text("not a model")
    assert file_kind(tmp_path / "notes.txt") == "unknown"
    with pytest.raises(HarvestError, match="training checkpoint"):
        load_exported_file(files[("slip", "checkpoint")])
    with pytest.raises(HarvestError, match="not a file harvest export writes"):
        load_exported_file(tmp_path / "notes.txt")


def test_exported_file_without_meta_is_a_user_error(tmp_path):
    program = torch.export.export(torch.nn.Linear(7, 3).eval(), (torch.zeros(2, 7),))
    torch.export.save(program, str(tmp_path / "foreign.pt2"))
    with pytest.raises(HarvestError, match=r"foreign\.pt2.*no readable meta\.json.*harvest export slip --format exported"):
        adapters.load_slip(tmp_path / "foreign.pt2", trust_code=True)


def test_wrong_task_exported_file_is_refused(files):
    with pytest.raises(HarvestError, match="exported model is for task 'grasp', expected 'slip'"):
        adapters.load_slip(files[("grasp", "exported")], trust_code=True)


def test_our_torchscript_calls_show_no_deprecation_notice(files, tmp_path, checkpoint_factory):
    ckpt = checkpoint_factory(tmp_path / "grasp.pt", "grasp", config={"train": {"imgsz": 64}})
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        path = export_model("grasp", ckpt, "torchscript", out=tmp_path / "g.torchscript").path
        adapters.load_grasp(path, trust_code=True)(_frames(1)[0])
        load_exported_file(files[("slip", "torchscript")], trust_code=True)
    assert not [w for w in caught if "deprecated" in str(w.message)], [str(w.message) for w in caught]
    # the notice torch itself shows outside our code is still there (we only filter our own calls)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        torch.jit.load(str(path))
    assert any("`torch.jit.load` is deprecated" in str(w.message) for w in caught)


# ------------------------------------------------------------------------------------- AOTInductor

def _aoti_case(task, checkpoint_factory, tmp_path):
    config = {} if task == "slip" else {"train": {"imgsz": 64}}
    names = ["strawberry", "background"] if task == "srrnet" else None
    ckpt = checkpoint_factory(tmp_path / f"{task}.pt", task, config=config, names=names)
    result = export_model(task, ckpt, "aoti", out=tmp_path / f"{task}.aoti.pt2")
    assert result.parity_ok and result.tolerance == 1e-4, result.max_rel_error
    assert file_kind(result.path) == "aoti" and result.metadata["compiled_threads"] == torch.get_num_threads()
    # loadable with torch alone, metadata inside the package; the batch stays free
    package = torch._inductor.aoti_load_package(str(result.path))
    assert json.loads(package.get_metadata()["meta.json"]) == result.metadata
    eager = load_exported_file(result.path, trust_code=True)
    x = example_input(task, 64, batch=3, seed=5)
    whole, single = eager.numpy(x), eager.numpy(x[2:3])
    for a, b in zip(whole, single):
        assert relative_error(a[2:3], b) <= 1e-4
    return ckpt, result.path


def test_aoti_slip_package_runs_in_the_slip_adapter(checkpoint_factory, tmp_path):
    ckpt, path = _aoti_case("slip", checkpoint_factory, tmp_path)
    eager, compiled = adapters.load_slip(ckpt), adapters.load_slip(path, trust_code=True)
    for features in np.random.default_rng(2).random((6, 7)):
        a, b = eager.push(features), compiled.push(features)
        if a is not None:
            np.testing.assert_allclose(b, a, atol=1e-5)


@pytest.mark.slow
@pytest.mark.parametrize("task", ["grasp", "srrnet"])
def test_aoti_image_models_run_in_their_adapters(checkpoint_factory, tmp_path, task):
    ckpt, path = _aoti_case(task, checkpoint_factory, tmp_path)
    if task == "grasp":
        eager, compiled = adapters.load_grasp(ckpt), adapters.load_grasp(path, trust_code=True)
    else:
        eager, compiled = adapters.load_snap_features(ckpt, conf=0.0), adapters.load_snap_features(path, conf=0.0, trust_code=True)
    for image in _frames(2):
        np.testing.assert_allclose(compiled(image), eager(image), atol=2e-3)


# --------------------------------------------------------------------------------------------- INT8

@pytest.fixture(scope="module")
def tiny_data(tmp_path_factory):
    """Synthetic FaultData (64 px, 6 + 3 images) and GraspData (64 x 64, 9 + 6 images)."""
    root = tmp_path_factory.mktemp("int8_data")
    for kind, size, n_train, n_val in (("fault", "64", 6, 3), ("grasp", "64x64", 9, 6)):
        proc = subprocess.run([sys.executable, "-m", "harvest.cli", "data", "synth", kind, "--out", str(root / kind),
                               "--train", str(n_train), "--val", str(n_val), "--size", size, "--seed", "0"],
                              capture_output=True, text=True, timeout=300)
        assert proc.returncode == 0, proc.stderr
    return root


def _int8_deviation(int8_path, fp32_path) -> tuple[str, float]:
    """The float output on which the INT8 file strays furthest from the fp32 one, on 16 fixed inputs:
    (name, mean |int8 - fp32| / SD of fp32). Quantization noise keeps it near 0.1 at most; a model
    that computes something else (garbage weights) lands near 0.3 or far above."""
    import onnxruntime as ort

    x = np.random.default_rng(1).random((16, 3, 64, 64)).astype(np.float32)

    def run(path):
        session = ort.InferenceSession(str(path), providers=["CPUExecutionProvider"])
        return {o.name: v for o, v in zip(session.get_outputs(), session.run(None, {session.get_inputs()[0].name: x}))}

    want, got = run(fp32_path), run(int8_path)
    deviations = {k: float(np.abs(got[k] - v).mean() / (v.std() + 1e-12)) for k, v in want.items() if v.dtype.kind == "f"}
    return max(deviations.items(), key=lambda kv: kv[1])


def _garbled(path, out):
    """The broken variant: the same INT8 graph with its int8 weights shuffled (same values, wrong places)."""
    import onnx
    from onnx import numpy_helper

    model, rng = onnx.load(str(path)), np.random.default_rng(0)
    for init in model.graph.initializer:
        if init.data_type == onnx.TensorProto.INT8:
            flat = numpy_helper.to_array(init).copy().reshape(-1)
            rng.shuffle(flat)
            init.CopyFrom(numpy_helper.from_array(flat.reshape(init.dims), init.name))
    onnx.save(model, str(out))
    return out


@pytest.mark.parametrize("task", ["grasp", "srrnet"])
def test_int8_onnx_carries_its_evaluation(checkpoints, tiny_data, tmp_path, task):
    data = tiny_data / ("fault" if task == "srrnet" else "grasp")
    result = export_model(task, checkpoints[task], "onnx", out=tmp_path / "m.int8.onnx", int8=True, data=data, calib=4)
    assert result.parity_ok  # the fp32 graph it was quantized from
    # the INT8 file computes what the fp32 file computes, up to quantization noise; garbage weights do not
    fp32 = export_model(task, checkpoints[task], "onnx", out=tmp_path / "m.onnx").path
    name, deviation = _int8_deviation(result.path, fp32)
    assert deviation <= 0.2, f"INT8 output {name} strays {deviation:.3f} SD from fp32"
    assert _int8_deviation(_garbled(result.path, tmp_path / "garbled.onnx"), fp32)[1] > 0.2
    meta = load_exported_file(result.path).meta
    record = meta["quantization"]
    assert record == json.loads(json.dumps(result.quantization))
    assert record["format"] == "QDQ" and record["calibration"] == {"method": "MinMax", "split": "train", "images": 4,
                                                                     "seed": 0, "data": data.name}
    evaluation = record["evaluation"]
    keys = ["accuracy"] if task == "grasp" else ["box_mAP50_95", "mask_mAP50_95"]
    for key in keys:
        assert 0.0 <= evaluation["int8"][key] <= 1.0
        assert evaluation["drop"][key] == pytest.approx(evaluation["fp32"][key] - evaluation["int8"][key])
    assert evaluation["fp32"]["images"] == (3 if task == "srrnet" else 6)
    # really quantized: integer weights, and smaller than the fp32 file
    import onnx

    proto = onnx.load(str(result.path))
    assert {"QuantizeLinear", "DequantizeLinear"} <= {n.op_type for n in proto.graph.node}
    if task == "srrnet":
        assert record["float_nodes"] > 0  # the decoding tail stays float
        # the boxes leave the graph through float ops, not through a DequantizeLinear
        producer = {o: n for n in proto.graph.node for o in n.output}
        assert producer["boxes"].op_type != "DequantizeLinear"
    if task == "srrnet":  # the onnxruntime + numpy consumer runs the INT8 file as it stands
        from test_consumer import _run_consumer, _write_image

        image = _frames(1, size=(96, 64))[0]
        got = _run_consumer("onnx", result.path, _write_image(image, tmp_path, "onnx"), 0.0, tmp_path)
        assert 0 < len(got) <= 300 and all(0 <= d["box"][0] <= d["box"][2] <= 96 for d in got)
    # the runtime adapters take the INT8 file as any other
    if task == "grasp":
        probs = adapters.load_grasp(result.path)(_frames(1)[0])
        assert probs.shape == (3,) and probs.sum() == pytest.approx(1.0, abs=1e-5)


@pytest.mark.parametrize("kwargs, message", [
    ({"fmt": "torchscript", "int8": True, "data": "x"}, "--int8 applies to --format onnx or openvino only"),
    ({"fmt": "onnx", "int8": True}, "--int8 needs --data"),
    ({"fmt": "exported", "onnx_exporter": "legacy"}, "--onnx-exporter 'legacy' needs --format onnx"),
    ({"fmt": "onnx", "onnx_exporter": "tf"}, "--onnx-exporter 'tf' needs --format onnx and one of dynamo, legacy"),
])
def test_bad_format_options_are_user_errors(checkpoints, kwargs, message):
    fmt = kwargs.pop("fmt")
    with pytest.raises(HarvestError, match=message):
        export_model("grasp", checkpoints["grasp"], fmt, **kwargs)


def test_int8_refuses_the_slip_model(checkpoints):
    with pytest.raises(HarvestError, match="--int8 supports srrnet, grasp"):
        export_model("slip", checkpoints["slip"], "onnx", int8=True, data="x")


def test_cli_exports_a_pt2_and_refuses_bad_options_in_one_line(checkpoints, tmp_path):
    out = tmp_path / "slip.pt2"
    proc = subprocess.run([sys.executable, "-m", "harvest.cli", "export", "slip", "--weights", str(checkpoints["slip"]),
                           "--format", "exported", "--out", str(out)], capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    assert f"wrote {out} (exported" in proc.stdout and "(batch free)" in proc.stdout
    assert "(tolerance 1e-04) ok" in proc.stdout
    assert "deprecated" not in proc.stderr
    proc = subprocess.run([sys.executable, "-m", "harvest.cli", "export", "grasp", "--weights", str(checkpoints["grasp"]),
                           "--format", "torchscript", "--int8", "--data", str(tmp_path)],
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 2
    assert proc.stderr.strip() == "error: --int8 applies to --format onnx or openvino only (got --format torchscript)"
