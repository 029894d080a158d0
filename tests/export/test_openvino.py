"""``harvest export --format openvino`` (issue 24): the IR pair, its parity, its loaders, its refusals."""

import json

import numpy as np
import pytest
import torch

from harvest.engine.trust import check_trust, file_kind
from harvest.errors import HarvestError
from harvest.export.export import export_model, prepare
from harvest.export.formats import load_exported_file, stored_meta
from harvest.export.openvino import weights_path
from harvest.export.wrappers import example_input

pytest.importorskip("openvino")
pytest.importorskip("onnx")

from harvest_cli import run_harvest  # noqa: E402


@pytest.fixture(scope="module")
def ir(checkpoints, tmp_path_factory):
    """task -> ExportResult of one OpenVINO export per classifier (SRR-Net in its own test: slower)."""
    root = tmp_path_factory.mktemp("openvino")
    return {task: export_model(task, checkpoints[task], "openvino", out=root / f"{task}.xml") for task in ("grasp", "slip")}


@pytest.mark.parametrize("task", ["grasp", "slip"])
def test_ir_pair_matches_eager_and_is_safe(ir, checkpoints, task):
    result = ir[task]
    xml, weights = result.path, weights_path(result.path)
    assert xml.is_file() and weights.is_file() and weights.name == f"{task}.bin"
    assert result.parity_ok and max(result.max_rel_error.values()) <= 1e-4
    assert file_kind(xml) == "openvino" and check_trust(xml, trust_code=False) == "openvino"  # no code in an IR
    loaded = load_exported_file(xml)
    assert loaded.kind == "openvino" and loaded.meta == stored_meta(xml) == result.metadata
    module = prepare(task, checkpoints[task])[0]
    x = example_input(task, loaded.meta["input"]["shape"][-1] if task != "slip" else 0, batch=3, seed=5)
    with torch.no_grad():
        want = module(x)
    got = loaded(x)[0]
    assert got.shape == want.shape  # batch 3: the batch stays free
    assert float((got - want).abs().max() / want.abs().max()) <= 1e-4


def test_swapped_or_missing_bin_is_refused(ir, tmp_path):
    xml = tmp_path / "grasp.xml"
    xml.write_bytes(ir["grasp"].path.read_bytes())
    with pytest.raises(HarvestError, match="no grasp.bin beside this .xml"):
        load_exported_file(xml)
    data = bytearray(weights_path(ir["grasp"].path).read_bytes())
    data[len(data) // 2] ^= 0xFF  # one flipped byte: same size, other numbers
    weights_path(xml).write_bytes(bytes(data))
    with pytest.raises(HarvestError, match="not the weights file this .xml was exported with"):
        load_exported_file(xml)


def test_xml_without_harvest_meta_is_one_error(tmp_path):
    xml = tmp_path / "other.xml"
    xml.write_text('<?xml version="1.0"?>\n<net name="x" version="11"><layers/></net>\n')
    assert file_kind(xml) == "openvino"
    with pytest.raises(HarvestError, match="no harvest meta.json"):
        load_exported_file(xml)
    (tmp_path / "plain.xml").write_text('<?xml version="1.0"?>\n<annotation/>\n')
    assert file_kind(tmp_path / "plain.xml") == "unknown"


def test_unrelated_bin_beside_out_is_not_replaced(checkpoints, tmp_path):
    (tmp_path / "model.bin").write_bytes(b"someone else's data")
    proc = run_harvest("export", "slip", "--weights", checkpoints["slip"], "--format", "openvino",
                       "--out", tmp_path / "model.xml", check=False)
    assert proc.returncode == 2 and "model.bin exists beside --out" in proc.stderr
    assert (tmp_path / "model.bin").read_bytes() == b"someone else's data"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["model.bin"]


def test_failed_check_leaves_neither_file(checkpoints, tmp_path, monkeypatch):
    import harvest.export.export as export

    def broken(*args, **kwargs):
        raise HarvestError("parity check failed (test)")

    monkeypatch.setattr(export, "check_parity", broken)
    with pytest.raises(HarvestError, match="parity check failed"):
        export_model("slip", checkpoints["slip"], "openvino", out=tmp_path / "m.xml")
    assert list(tmp_path.iterdir()) == []


def test_reexport_replaces_both_files(checkpoints, tmp_path):
    out = tmp_path / "m.xml"
    first = export_model("slip", checkpoints["slip"], "openvino", out=out)
    sha = first.metadata["openvino"]["weights_sha256"]
    second = export_model("slip", checkpoints["slip"], "openvino", out=out)  # an earlier export of this model
    assert second.metadata["openvino"]["weights_sha256"] == sha and load_exported_file(out).kind == "openvino"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["m.bin", "m.xml"]


def test_grasp_adapter_runs_the_ir_like_onnx(ir, checkpoints, tmp_path):
    from harvest.export.adapters import load_grasp

    onnx = export_model("grasp", checkpoints["grasp"], "onnx", out=tmp_path / "g.onnx").path
    image = np.random.default_rng(0).integers(0, 255, (48, 64, 3), dtype=np.uint8)
    want = np.array(load_grasp(onnx)(image))
    got = np.array(load_grasp(ir["grasp"].path)(image))
    np.testing.assert_allclose(got, want, atol=1e-5)
    assert json.loads(json.dumps(ir["grasp"].metadata["openvino"]))["inference_precision"] == "f32"


@pytest.mark.slow
def test_srrnet_ir_matches_eager_and_feeds_locate(checkpoints, tmp_path):
    from harvest.export.adapters import load_model
    from harvest.locate import srrnet_detector

    result = export_model("srrnet", checkpoints["srrnet"], "openvino", out=tmp_path / "s.xml")
    assert result.parity_ok and set(result.max_rel_error) == {"boxes", "scores", "mask_coeffs", "protos", "ripeness"}
    onnx = export_model("srrnet", checkpoints["srrnet"], "onnx", out=tmp_path / "s.onnx").path
    x = example_input("srrnet", 64, batch=1, seed=2)
    for got, want in zip(load_model(result.path, "srrnet").module(x), load_model(onnx, "srrnet").module(x)):
        np.testing.assert_allclose(got.numpy(), want.numpy(), rtol=1e-4, atol=1e-4)
    detect, names, ripe = srrnet_detector(result.path)  # harvest locate --weights s.xml
    assert names == load_model(onnx, "srrnet").names and 0 < ripe <= 1
    detect(np.random.default_rng(0).integers(0, 255, (48, 64, 3), dtype=np.uint8))


# ------------------------------------------------------------------------------------------- INT8 (NNCF)

from test_formats import tiny_data  # noqa: E402,F401  (the synthetic FaultData / GraspData fixture)


def _ir_outputs(model, x: np.ndarray) -> list[np.ndarray]:
    import openvino as ov

    compiled = ov.Core().compile_model(model, "CPU", {"INFERENCE_PRECISION_HINT": "f32"})
    return [np.array(v) for v in compiled(x).values()]


def _garbled(model):
    """The broken variant: the IR with its int8 weights shuffled (same values, wrong places)."""
    import openvino as ov
    from openvino import opset13

    rng = np.random.default_rng(0)
    for op in model.get_ops():
        if op.get_type_name() == "Constant" and op.get_element_type() == ov.Type.i8:
            values = op.get_data().copy().reshape(-1)
            rng.shuffle(values)
            op.output(0).replace(opset13.constant(values.reshape(op.get_data().shape), ov.Type.i8).output(0))
    return model


def test_openvino_int8_is_quantized_scored_and_loads(checkpoints, tiny_data, tmp_path):
    pytest.importorskip("nncf")
    import openvino as ov

    data = tiny_data / "grasp"
    result = export_model("grasp", checkpoints["grasp"], "openvino", out=tmp_path / "g.int8.xml", int8=True,
                          data=data, calib=4)
    fp32 = export_model("grasp", checkpoints["grasp"], "openvino", out=tmp_path / "g.xml").path
    assert result.parity_ok  # the fp32 graph it was quantized from
    assert sorted(p.name for p in tmp_path.iterdir()) == ["g.bin", "g.int8.bin", "g.int8.xml", "g.xml"]
    # really INT8: FakeQuantize ops and int8 weight constants, a smaller weights file
    core = ov.Core()
    model = core.read_model(str(result.path))
    types = {op.get_type_name() for op in model.get_ops()}
    assert "FakeQuantize" in types
    assert any(op.get_type_name() == "Constant" and op.get_element_type() == ov.Type.i8 for op in model.get_ops())
    assert weights_path(result.path).stat().st_size < 0.5 * weights_path(fp32).stat().st_size
    # it computes what the fp32 IR computes, up to quantization noise; shuffled int8 weights do not
    x = example_input("grasp", 64, batch=8, seed=3).numpy()
    want = _ir_outputs(core.read_model(str(fp32)), x)[0]

    def deviation(m):
        return float(np.abs(_ir_outputs(m, x)[0] - want).mean() / (want.std() + 1e-12))

    assert deviation(model) <= 0.2
    assert deviation(_garbled(core.read_model(str(result.path)))) > 0.2
    # the record: NNCF, the calibration, both evaluations and the drop between them
    loaded = load_exported_file(result.path)
    record = loaded.meta["quantization"]
    assert record == json.loads(json.dumps(result.quantization)) and record["method"] == "nncf quantize"
    assert record["calibration"]["images"] == 4 and record["calibration"]["split"] == "train"
    ev = record["evaluation"]
    assert ev["fp32"]["images"] == 6 and 0.0 <= ev["int8"]["accuracy"] <= 1.0
    assert ev["drop"]["accuracy"] == pytest.approx(ev["fp32"]["accuracy"] - ev["int8"]["accuracy"])
    # the runtime adapter takes it as any other file
    from harvest.export.adapters import load_grasp

    probs = load_grasp(result.path)(np.random.default_rng(0).integers(0, 255, (48, 64, 3), dtype=np.uint8))
    assert probs.shape == (3,) and probs.sum() == pytest.approx(1.0, abs=1e-5)


def test_openvino_int8_default_out_and_cli_lines(checkpoints, tiny_data, tmp_path):
    pytest.importorskip("nncf")
    weights = tmp_path / "best.pt"
    weights.write_bytes(checkpoints["grasp"].read_bytes())
    proc = run_harvest("export", "grasp", "--weights", weights, "--format", "openvino", "--int8",
                       "--data", tiny_data / "grasp", "--calib", "4")
    assert (tmp_path / "best.int8.xml").is_file() and (tmp_path / "best.int8.bin").is_file()
    assert "int8: OpenVINO IR (FakeQuantize)" in proc.stdout and "accuracy fp32" in proc.stdout


@pytest.mark.slow
def test_srrnet_openvino_int8_keeps_the_decoding_tail_float(checkpoints, tiny_data, tmp_path):
    pytest.importorskip("nncf")
    import openvino as ov

    result = export_model("srrnet", checkpoints["srrnet"], "openvino", out=tmp_path / "s.int8.xml", int8=True,
                          data=tiny_data / "fault", calib=4)
    record = result.quantization
    assert record["float_nodes"] > 0 and set(record["evaluation"]["drop"]) >= {"box_mAP50_95", "mask_mAP50_95"}
    model = ov.Core().read_model(str(result.path))
    assert "FakeQuantize" in {op.get_type_name() for op in model.get_ops()}
    # the boxes leave the graph through float arithmetic: no FakeQuantize on the path from the DFL bins
    boxes = next(o for o in model.outputs if "boxes" in o.get_names()).get_node()
    seen, frontier = set(), [boxes]
    for _ in range(6):  # the last few ops before the output
        frontier = [v.get_node() for n in frontier for v in n.input_values()]
        seen |= {n.get_type_name() for n in frontier}
    assert "FakeQuantize" not in seen
    x = example_input("srrnet", 64, batch=1, seed=2)
    fp32 = export_model("srrnet", checkpoints["srrnet"], "openvino", out=tmp_path / "s.xml").path
    got, want = load_exported_file(result.path)(x), load_exported_file(fp32)(x)
    np.testing.assert_allclose(got[0].numpy(), want[0].numpy(), atol=2.0)  # boxes in px at 64: within 2 px
