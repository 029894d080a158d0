"""predict srrnet: letterbox + inverse exact through the Predictor; images, folders and video to JSON/COCO."""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np
import pytest
import torch
from torch import nn

from harvest.engine.checkpoint import FORMAT, FORMAT_VERSION, save_checkpoint
from harvest.engine.config import load_config
from harvest.engine.registry import build_model
from harvest.errors import HarvestError
from harvest.srrnet.ops import make_anchors
from harvest.srrnet.predict import Predictor, mask_polygons, predict_srrnet

IMGSZ = 64


class OneBox(nn.Module):
    """Raw outputs with exactly one confident anchor: class ``cls`` at grid cell (gx, gy) of stride 8,
    DFL logits one-hot at distances ``ltrb`` (stride units); ripeness 0.9 everywhere."""

    def __init__(self, gx: int, gy: int, ltrb: tuple[int, int, int, int], cls: int = 0, reg_max: int = 16):
        super().__init__()
        self.gx, self.gy, self.ltrb, self.cls, self.reg_max = gx, gy, ltrb, cls, reg_max

    def forward(self, images):
        size = tuple(images.shape[-2:])
        points, _ = make_anchors(size)
        anchors = points.shape[0]
        box = torch.zeros(1, anchors, 4, self.reg_max)
        cls = torch.full((1, anchors, 2), -30.0)
        index = self.gy * (size[1] // 8) + self.gx
        for side, dist in enumerate(self.ltrb):
            box[0, index, side, dist] = 60.0  # softmax ≈ one-hot: expectation = dist exactly in float32
        cls[0, index, self.cls] = 5.0
        return {"box_logits": box.reshape(1, anchors, 4 * self.reg_max), "cls_logits": cls,
                "ripeness": torch.full((1, anchors, 1), 0.9)}


def test_letterbox_inverse_is_exact_through_predict():
    # a 100 × 50 (W × H) image → scale 0.64, resized 64 × 32, 16 px grey above and below
    image = np.zeros((50, 100, 3), np.uint8)
    predictor = Predictor(OneBox(gx=3, gy=4, ltrb=(2, 1, 3, 1)), ["strawberry", "hand"], IMGSZ, conf=0.5)
    det = predictor(image)
    assert len(det) == 1 and det.image_size == (50, 100)
    # anchor centre (28, 36) input px; box (12, 28, 52, 44) input px → minus pad (0, 16), divided by 0.64
    expected = np.array([12 / 0.64, (28 - 16) / 0.64, 52 / 0.64, (44 - 16) / 0.64], np.float32)
    np.testing.assert_allclose(det.boxes[0], expected, atol=1e-3)
    assert det.classes[0] == 0 and det.ripe[0] and abs(det.ripeness[0] - 0.9) < 1e-6


def test_hand_has_no_ripeness():
    predictor = Predictor(OneBox(gx=2, gy=2, ltrb=(1, 1, 1, 1), cls=1), ["strawberry", "hand"], IMGSZ, conf=0.5)
    det = predictor(np.zeros((64, 64, 3), np.uint8))
    assert det.classes[0] == 1 and np.isnan(det.ripeness[0]) and not det.ripe[0]


def test_mask_polygons_outline_the_mask():
    mask = np.zeros((20, 30), bool)
    mask[5:10, 4:12] = True
    (poly,) = mask_polygons(mask)
    xs, ys = [p[0] for p in poly], [p[1] for p in poly]
    assert (min(xs), max(xs), min(ys), max(ys)) == (4, 11, 5, 9)


@pytest.fixture(scope="module")
def untrained(tmp_path_factory) -> Path:
    """A harvest checkpoint of a fresh srrnet_n (srr, 2 classes) with the run config at imgsz 64."""
    torch.manual_seed(0)
    model = build_model("srrnet_n", num_classes=2, variant="srr")
    cfg = load_config("srrnet", ["train.imgsz=64"])
    path = tmp_path_factory.mktemp("ckpt") / "fresh.pt"
    save_checkpoint({"format": FORMAT, "format_version": FORMAT_VERSION, "task": "srrnet", "model": "srrnet_n",
                     "model_kwargs": {"num_classes": 2, "variant": "srr"}, "names": ["strawberry", "hand"],
                     "state_dict": model.state_dict(), "ema": None, "config": cfg}, path)
    return path


def _write_images(folder: Path, count: int, size=(48, 80)) -> list[Path]:
    folder.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(0)
    paths = []
    for i in range(count):
        path = folder / f"img{i}.png"
        cv2.imwrite(str(path), rng.integers(0, 255, (*size, 3), dtype=np.uint8))
        paths.append(path)
    return paths


def test_predict_folder_writes_json_images_and_coco(untrained, tmp_path):
    _write_images(tmp_path / "src", 2)
    (tmp_path / "src" / "broken.jpg").write_bytes(b"\xff\xd8\xff not a jpeg")
    summary = predict_srrnet(untrained, tmp_path / "src", out=tmp_path / "out", conf=0.0005, save_coco=True)
    assert summary.images == 2 and len(summary.skipped) == 1 and summary.detections > 0
    record = json.loads((tmp_path / "out" / "img0.json").read_text())
    assert (record["width"], record["height"]) == (80, 48)
    item = record["detections"][0]
    assert set(item) == {"class", "name", "score", "box", "polygons", "ripeness", "ripe"}
    assert 0 <= item["box"][0] <= item["box"][2] <= 80 and 0 <= item["box"][1] <= item["box"][3] <= 48
    assert cv2.imread(str(tmp_path / "out" / "img0.png")).shape == (48, 80, 3)
    coco = json.loads((tmp_path / "out" / "predictions.json").read_text())
    assert {e["image_id"] for e in coco} == {"img0", "img1"} and "segmentation" in coco[0]


def test_predict_video_writes_annotated_video_and_frame_json(untrained, tmp_path):
    video = tmp_path / "clip.mp4"
    writer = cv2.VideoWriter(str(video), cv2.VideoWriter_fourcc(*"mp4v"), 5.0, (64, 48))
    rng = np.random.default_rng(1)
    for _ in range(3):
        writer.write(rng.integers(0, 255, (48, 64, 3), dtype=np.uint8))
    writer.release()
    summary = predict_srrnet(untrained, video, out=tmp_path / "out", conf=0.5)
    assert summary.frames == 3
    frames = sorted((tmp_path / "out" / "clip_frames").glob("frame_*.json"))
    assert [json.loads(p.read_text())["frame"] for p in frames] == [0, 1, 2]
    capture = cv2.VideoCapture(str(tmp_path / "out" / "clip.mp4"))
    assert int(capture.get(cv2.CAP_PROP_FRAME_COUNT)) == 3
    capture.release()


def test_bad_sources_are_harvest_errors(untrained, tmp_path):
    with pytest.raises(HarvestError, match="not found"):
        predict_srrnet(untrained, tmp_path / "missing.jpg", out=tmp_path / "o1")
    (tmp_path / "notes.txt").write_text("x")
    with pytest.raises(HarvestError, match="not an image or a video"):
        predict_srrnet(untrained, tmp_path / "notes.txt", out=tmp_path / "o2")
    with pytest.raises(HarvestError, match="positive number of pixels"):
        predict_srrnet(untrained, tmp_path / "notes.txt", out=tmp_path / "o3", imgsz=0)



def test_image_linking_out_of_the_source_folder_is_skipped_unread(untrained, tmp_path, capsys):
    outside = _write_images(tmp_path / "elsewhere", 1)[0]
    _write_images(tmp_path / "src", 1)
    (tmp_path / "src" / "linked.png").symlink_to(outside)
    summary = predict_srrnet(untrained, tmp_path / "src", out=tmp_path / "out", conf=0.5)
    assert summary.images == 1 and summary.skipped == [str(tmp_path / "src" / "linked.png")]
    assert not (tmp_path / "out" / "linked.json").exists()
    warning = capsys.readouterr().err
    assert "'linked.png' is a symbolic link" in warning and "copy the file into the folder instead" in warning


@pytest.mark.skipif(not Path("/proc/self/fd").is_dir(), reason="names a file descriptor through /proc")
def test_full_disk_while_predicting_stops_with_complete_files_only(untrained, tmp_path, monkeypatch):
    """ENOSPC on the second image's output: one error line naming it, exit 2; the output folder holds
    the first image's complete outputs and nothing of the second (no partial, no temporary file)."""
    import errno
    import os

    from typer.testing import CliRunner

    from harvest.cli import app
    from harvest.engine import durable

    _write_images(tmp_path / "src", 2)
    real_fsync = durable.os.fsync

    def full_for_img1(fd):
        if "img1" in os.readlink(f"/proc/self/fd/{fd}"):
            raise OSError(errno.ENOSPC, "No space left on device")
        return real_fsync(fd)

    monkeypatch.setattr(durable.os, "fsync", full_for_img1)
    out = tmp_path / "out"
    result = CliRunner().invoke(app, ["predict", "srrnet", "--weights", str(untrained), "--source",
                                      str(tmp_path / "src"), "--out", str(out), "--device", "cpu"])
    monkeypatch.undo()
    errors = [line for line in result.stderr.splitlines() if line.startswith("error: ")]
    assert result.exit_code == 2 and len(errors) == 1 and "Traceback" not in result.output, result.output
    assert errors[0].startswith(f"error: {out / 'img1.png'}: cannot write (No space left on device, ENOSPC)")
    assert sorted(p.name for p in out.iterdir()) == ["img0.json", "img0.png"]
    assert json.loads((out / "img0.json").read_text())["width"] == 80
    assert cv2.imread(str(out / "img0.png")).shape == (48, 80, 3)
