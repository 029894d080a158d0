"""harvest locate with a model: an SRR-Net checkpoint (.pt) and its ONNX export (.onnx), issue 22.

The checkpoint is an untrained srrnet_n (64 px) written through the toolkit's checkpoint writer.
An untrained head scores every anchor at its prior (~0), so nothing would be detected; its biases are
set instead so that it "fires everywhere" with deterministic, image-dependent boxes and masks:
strawberries (ripe, ripeness ~1.05) from the stride-8 level, hands from the stride-32 level, boxes
of a few strides. That exercises every stage after the network (NMS, masks in frame pixels, tracks,
points, target, error, decision) on the model path; what it detects is meaningless.
"""

import json
import shutil
import subprocess
import sys
import zipfile

import numpy as np
import pytest
import torch

from e2e_models import randomise_batchnorm
from harvest.datasets.synth import generate
from harvest.engine.checkpoint import FORMAT, FORMAT_VERSION, save_checkpoint
from harvest.engine.registry import build_model
from tests.harvest_cli import run_harvest

SIZE = (128, 96)
RECORD_KEYS = {"frame", "fruits", "gripper", "target", "error_mm", "compensate", "compensated_mm"}
INSTANCE_KEYS = {"track", "score", "box", "pixel", "camera_mm", "arm_mm"}
FRUIT_KEYS = INSTANCE_KEYS | {"ripeness", "ripe"}


def firing_checkpoint(path):
    torch.manual_seed(0)
    kwargs = {"num_classes": 2, "variant": "srr"}
    model = build_model("srrnet_n", **kwargs)
    randomise_batchnorm(model)
    with torch.no_grad():
        for branch, bias in zip(model.head.cls, ([1.0, -6.0], [-6.0, -6.0], [-6.0, 1.0])):
            branch[-1].bias.copy_(torch.tensor(bias))  # stride 8: strawberry; 16: nothing; 32: hand
        for branch in model.head.ripe:
            branch[-1].bias.fill_(3.0)  # sigmoid(3) * 1.1 = 1.05: ripe
        for branch in model.head.box:
            branch[-1].bias.copy_((-0.6 * torch.arange(16.0)).repeat(4))  # short DFL distances: small boxes
    ckpt = {"format": FORMAT, "format_version": FORMAT_VERSION, "task": "srrnet", "model": "srrnet_n",
            "model_kwargs": kwargs, "names": ["strawberry", "hand"], "state_dict": model.state_dict(), "ema": None,
            "epoch": 0, "config": {"train": {"imgsz": 64}, "postprocess": {"max_det": 12}}, "extra": {"imgsz": 64}}
    return save_checkpoint(ckpt, path)


@pytest.fixture(scope="module")
def model_files(tmp_path_factory):
    root = tmp_path_factory.mktemp("locate_model")
    data = root / "data"
    generate("fault", data, train=0, val=1, size=SIZE, seed=5, depth=True, approach=2)  # + 12 frames, split test
    ckpt = firing_checkpoint(root / "fire.pt")
    run_harvest("export", "srrnet", "--weights", ckpt, "--format", "onnx", "--out", root / "fire.onnx")
    return data, ckpt, root / "fire.onnx"


def locate(data, weights, out, extra=()):
    return run_harvest("locate", "--camera", data / "camera.yaml", "--depth", data / "depth" / "test",
                       "--weights", weights, "--source", data / "images" / "test", "--out", out, *extra, check=False)


def records(out):
    return [json.loads(line) for line in (out / "frames.jsonl").read_text().splitlines()]


def test_checkpoint_end_to_end_writes_one_documented_record_per_frame(model_files, tmp_path):
    data, ckpt, _ = model_files
    proc = locate(data, ckpt, tmp_path / "out")
    assert proc.returncode == 0, proc.stderr
    frames = sorted(p.name for p in (data / "images" / "test").iterdir())
    recs = records(tmp_path / "out")
    assert [r["frame"] for r in recs] == frames and len(frames) == 12
    for r in recs:
        assert set(r) == RECORD_KEYS
        assert all(set(f) == FRUIT_KEYS for f in r["fruits"])
        assert r["gripper"] is None or set(r["gripper"]) == INSTANCE_KEYS
    summary = json.loads((tmp_path / "out" / "summary.json").read_text())
    assert summary["counts"]["frames"] == 12 and summary["settings"]["ripe_threshold"] == 0.8
    # the firing model gives fruit, a gripper and an error on every frame: the whole chain ran
    assert summary["counts"]["with_error"] == 12 and all(r["fruits"] for r in recs)
    assert sorted(p.stem for p in (tmp_path / "out" / "overlays").iterdir()) == [f.rsplit(".", 1)[0] for f in frames]


def _close(a, b, tol):
    return (a is None) == (b is None) and (a is None or np.allclose(a, b, atol=tol))


def test_onnx_export_locates_as_the_checkpoint(model_files, tmp_path):
    data, ckpt, onnx_file = model_files
    for name, weights in (("pt", ckpt), ("onnx", onnx_file)):
        proc = locate(data, weights, tmp_path / name)
        assert proc.returncode == 0, proc.stderr
    for a, b in zip(records(tmp_path / "pt"), records(tmp_path / "onnx"), strict=True):
        assert a["frame"] == b["frame"] and a["target"] == b["target"] and a["compensate"] == b["compensate"]
        assert [f["track"] for f in a["fruits"]] == [f["track"] for f in b["fruits"]]
        for fa, fb in zip(a["fruits"] + [a["gripper"]], b["fruits"] + [b["gripper"]]):
            assert _close(fa["box"], fb["box"], 0.05) and _close(fa["arm_mm"], fb["arm_mm"], 1.0)
            assert fa.get("ripeness") == pytest.approx(fb.get("ripeness"), abs=1e-3)
        assert _close(a["error_mm"], b["error_mm"], 1.0)


def test_onnx_detector_needs_no_model_code_or_training_stack(model_files):
    _, _, onnx_file = model_files
    probe = ("import sys, numpy as np; from pathlib import Path; from harvest.locate import srrnet_detector; "
             f"det, names, ripe = srrnet_detector(Path({str(onnx_file)!r})); "
             "d = det(np.zeros((96, 128, 3), np.uint8)); "
             "bad = [m for m in ('harvest.srrnet.model', 'harvest.srrnet.train', 'harvest.engine.loop', "
             "'harvest.srrnet.loss', 'harvest.engine.checkpoint') if m in sys.modules]; "
             "print(names, ripe, len(d), bad)")
    proc = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True,
                          env={"PYTHONPATH": ":".join(sys.path), "OMP_NUM_THREADS": "1", "PATH": "/usr/bin:/bin"})
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip().endswith("[]"), proc.stdout
    assert proc.stdout.startswith("['strawberry', 'hand'] 0.8 ")


def test_perception_source_reads_the_onnx_detector(model_files, tmp_path):
    from harvest.datasets.images import read_image
    from harvest.locate import srrnet_detector
    from harvest.runtime.camera import load_camera
    from harvest.runtime.locate import LocateSettings, Locator, PerceptionSource
    from harvest.runtime.points import read_depth

    data, _, onnx_file = model_files
    proc = locate(data, onnx_file, tmp_path / "cli")
    assert proc.returncode == 0, proc.stderr
    first = [r for r in records(tmp_path / "cli") if r["frame"].startswith("seq0000_")]
    detector, names, ripe = srrnet_detector(onnx_file)
    images = sorted((data / "images" / "test").glob("seq0000_*"))
    frames = iter([(read_image(p), read_depth(data / "depth" / "test" / f"{p.stem}.png", SIZE[::-1]), 0.1 * k)
                   for k, p in enumerate(images)])
    source = PerceptionSource(lambda: next(frames, None), detector,
                              Locator(load_camera(data / "camera.yaml"), LocateSettings(ripe_threshold=ripe)))
    for k, record in enumerate(first):
        target, gripper = source.target(), source.gripper()
        expected = next(f["arm_mm"] for f in record["fruits"] if f["track"] == record["target"])
        assert target.stamp == gripper.stamp == pytest.approx(0.1 * k)
        assert np.allclose(target.value, expected) and np.allclose(gripper.value, record["gripper"]["arm_mm"])
    assert source.target() is None


def _torchscript_named_pt(path):
    with zipfile.ZipFile(path, "w") as archive:  # file_kind's TorchScript signature: a code/ folder
        archive.writestr("model/code/__torch__.py", "")
        archive.writestr("model/data.pkl", "")
    return path


@pytest.mark.parametrize("make", ["pt2_suffix", "torchscript_named_pt", "checkpoint_named_onnx"])
def test_other_formats_are_one_error_line(model_files, tmp_path, make):
    data, ckpt, onnx_file = model_files
    if make == "pt2_suffix":
        weights = shutil.copy(onnx_file, tmp_path / "model.pt2")
    elif make == "torchscript_named_pt":
        weights = _torchscript_named_pt(tmp_path / "model.pt")
    else:
        weights = shutil.copy(ckpt, tmp_path / "model.onnx")
    proc = locate(data, weights, tmp_path / "out")
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error:") and "model." in lines[0], proc.stderr
    assert ".pt" in lines[0] and ".onnx" in lines[0] and not (tmp_path / "out").exists()


@pytest.mark.parametrize("family", ["yolo11", "yolo26"])
def test_export_layout_predictor_matches_the_eager_predictor(model_files, tmp_path, family):
    """load_srrnet_predictor runs the export layout (per-anchor, or the end-to-end top-k rows widened to
    class scores) through the same post-processing as Predictor.from_checkpoint on the raw model."""
    from e2e_models import e2e_checkpoint

    from harvest.export.adapters import load_srrnet_predictor
    from harvest.datasets.images import read_image
    from harvest.srrnet.predict import Predictor

    data, ckpt, _ = model_files
    conf = None
    if family == "yolo26":  # untrained: scores at the prior; conf 0 keeps all top-k rows
        ckpt, conf = e2e_checkpoint(tmp_path / "e2e.pt", imgsz=64), 0.0
    image = read_image(sorted((data / "images" / "test").iterdir())[3])
    eager = Predictor.from_checkpoint(ckpt, conf=conf)(image)
    export_layout = load_srrnet_predictor(ckpt, conf=conf)(image)
    assert len(eager) == len(export_layout) > 0
    # rows of near-equal scores may come in another order (ties of the untrained head): compare the
    # rows sorted by class, box and score
    def rows(det):
        order = np.lexsort([*np.round(det.boxes, 2).T[::-1], np.round(det.scores, 4), det.classes][::-1])
        return det.classes[order], det.boxes[order], det.scores[order], det.ripeness[order], det.masks[order]

    (ca, ba, sa, ra, ma), (cb, bb, sb, rb, mb) = rows(eager), rows(export_layout)
    assert np.array_equal(ca, cb) and np.allclose(ba, bb, atol=1e-3) and np.allclose(sa, sb, atol=1e-5)
    assert np.allclose(ra, rb, atol=1e-5, equal_nan=True)
    assert np.abs(ma.sum((1, 2)) - mb.sum((1, 2))).max() <= 2
