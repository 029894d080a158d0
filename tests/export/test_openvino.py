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
