"""The consumer example of docs/export.md runs where harvest cannot be imported, and agrees with harvest;
the ``harvest export`` CLI."""

import json
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest
import torch

from harvest.engine.checkpoint import build_from_checkpoint, load_checkpoint
from harvest.export.export import export_model
from harvest.export.formats import SUFFIX
from harvest.srrnet.postprocess import Letterbox, postprocess

REPO = Path(__file__).resolve().parents[2]
CONSUMER = REPO / "docs" / "export_consumer.py"
CONSUMER_ONNX = REPO / "docs" / "export_consumer_onnx.py"

# -I: no PYTHONPATH, no user site, no script/cwd on sys.path; harvest blocked even though the venv
# has it installed, and the block is verified before the consumer runs
HARNESS = """
import runpy, sys
blocked = sys.argv[1].split(",")
for name in blocked:
    sys.modules[name] = None
for name in blocked:
    try:
        __import__(name)
        raise SystemExit(name + " is importable in the consumer process")
    except ImportError:
        pass
sys.argv = sys.argv[2:]
runpy.run_path(sys.argv[0], run_name="__main__")
"""


# every format with its consumer; aoti compiles C++ (a minute or more), so it runs in the slow suite
FORMATS = ["torchscript", "exported", pytest.param("aoti", marks=pytest.mark.slow), "onnx"]


@pytest.fixture(scope="module")
def srrnet_files(checkpoints, tmp_path_factory):
    """{fmt: exported SRR-Net file}, each exported on first use."""
    root = tmp_path_factory.mktemp("consumer")

    class Files(dict):
        def __missing__(self, fmt):
            self[fmt] = export_model("srrnet", checkpoints["srrnet"], fmt, out=root / f"srrnet{SUFFIX[fmt]}").path
            return self[fmt]

    return Files()


def _write_image(image: np.ndarray, folder: Path, fmt: str) -> Path:
    """The frame as the consumer of ``fmt`` reads it: a PNG (torch) or a .npy RGB array (onnx)."""
    if fmt != "onnx":
        path = folder / "frame.png"
        cv2.imwrite(str(path), cv2.cvtColor(image, cv2.COLOR_RGB2BGR))
    else:
        path = folder / "frame.npy"
        np.save(path, image)
    return path


def _run_consumer(fmt: str, model: Path, image: Path, conf: float, cwd: Path) -> list[dict]:
    # torch consumer: harvest blocked; ONNX consumer: harvest, torch and torchvision blocked
    blocked, script = ("harvest", CONSUMER) if fmt != "onnx" else ("harvest,torch,torchvision", CONSUMER_ONNX)
    proc = subprocess.run([sys.executable, "-I", "-c", HARNESS, blocked, str(script), str(model), str(image),
                           str(conf)], capture_output=True, text=True, cwd=cwd, timeout=300)
    assert proc.returncode == 0, proc.stderr[-2000:]
    return json.loads(proc.stdout.strip().splitlines()[-1])


@pytest.mark.parametrize("fmt", FORMATS)
def test_consumer_example_matches_harvest_postprocess(srrnet_files, checkpoints, tmp_path, fmt):
    # a 32 x 64 image fits a 64 x 64 input at scale 1 with 16 px of grey above and below: the
    # consumer's letterbox then reproduces harvest's input exactly, so detections must agree
    rng = np.random.default_rng(0)
    image = rng.integers(0, 256, (32, 64, 3), dtype=np.uint8)
    path = _write_image(image, tmp_path, fmt)
    canvas = np.full((64, 64, 3), 114, np.uint8)
    canvas[16:48] = image
    x = torch.from_numpy(canvas).permute(2, 0, 1)[None].float() / 255

    ckpt = load_checkpoint(checkpoints["srrnet"])
    model = build_from_checkpoint(ckpt, checkpoints["srrnet"])
    with torch.no_grad():
        raw = model(x)
    scores = raw["cls_logits"].sigmoid().amax(-1).flatten().sort(descending=True).values
    conf = float((scores[11] + scores[12]) / 2)  # 12 candidates enter NMS
    want = postprocess(raw, (64, 64), [Letterbox((1.0, 1.0), (0.0, 16.0), (32, 64))], conf=conf, iou=0.7,
                       no_ripeness_classes=(1,))[0]

    got = _run_consumer(fmt, srrnet_files[fmt], path, conf, tmp_path)
    assert len(got) == len(want) > 0
    for det, box, score, cls, rip, mask in zip(got, want.boxes, want.scores, want.classes, want.ripeness,
                                               want.masks):
        assert det["class_id"] == int(cls) and det["class"] == ["strawberry", "hand"][int(cls)]
        np.testing.assert_allclose(det["box"], box, atol=1e-3)
        assert det["score"] == pytest.approx(float(score), rel=1e-4)
        if np.isnan(rip):
            assert det["ripeness"] is None and det["ripe"] is False
        else:
            assert det["ripeness"] == pytest.approx(float(rip), rel=1e-4)
            assert det["ripe"] == bool(rip >= 0.8)
        assert abs(det["mask_area"] - int(mask.sum())) <= max(2, 0.02 * mask.sum())


@pytest.mark.parametrize("fmt", FORMATS)
def test_consumer_letterboxes_a_larger_image(srrnet_files, tmp_path, fmt):
    image = np.random.default_rng(1).integers(0, 256, (90, 160, 3), dtype=np.uint8)
    path = _write_image(image, tmp_path, fmt)
    got = _run_consumer(fmt, srrnet_files[fmt], path, 0.0, tmp_path)
    assert 0 < len(got) <= 300
    for det in got:
        x1, y1, x2, y2 = det["box"]
        assert 0 <= x1 <= x2 <= 160 and 0 <= y1 <= y2 <= 90
        assert 0 <= det["mask_area"] <= (x2 - x1 + 1) * (y2 - y1 + 1)


def test_cli_export_prints_layout_and_parity(checkpoints, tmp_path):
    out = tmp_path / "grasp.torchscript"
    proc = subprocess.run([sys.executable, "-m", "harvest.cli", "export", "grasp", "--weights",
                           str(checkpoints["grasp"]), "--out", str(out)], capture_output=True, text=True,
                          timeout=300)
    assert proc.returncode == 0, proc.stderr
    assert f"wrote {out} (torchscript" in proc.stdout
    assert "input  images [1, 3, 64, 64]" in proc.stdout
    assert "output logits [1, 3]" in proc.stdout
    assert "(tolerance 1e-04) ok" in proc.stdout
    loaded = torch.jit.load(str(out))
    assert loaded(torch.zeros(1, 3, 64, 64)).shape == (1, 3)


def test_cli_export_user_error_is_one_line(checkpoints, tmp_path):
    proc = subprocess.run([sys.executable, "-m", "harvest.cli", "export", "slip", "--weights",
                           str(checkpoints["slip"]), "--imgsz", "64"], capture_output=True, text=True, timeout=300)
    assert proc.returncode == 2
    assert proc.stderr.strip() == ("error: --imgsz does not apply to slip: its input is a window of frames x "
                                   "7 features; drop --imgsz")
