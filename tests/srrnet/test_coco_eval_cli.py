"""`harvest eval detections` end to end on a tiny YOLO-layout dataset written to tmp_path."""

import json

import cv2
import numpy as np
import pytest
from typer.testing import CliRunner

from harvest.cli import app
from harvest.srrnet.coco import detections_to_coco, write_coco_results
from harvest.srrnet.metrics import DetectionEvaluator
from harvest.datasets.rle import polygons_to_mask

runner = CliRunner()
H, W = 64, 96


@pytest.fixture(autouse=True)
def _private_cache(tmp_path, monkeypatch):
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))


def _dataset(root):
    """3 val images: each a strawberry (ripeness 0.3 / 0.5 / 0.7) and a hand; one train image."""
    gt = {}
    for split, count in (("train", 1), ("val", 3)):
        for i in range(count):
            # off-integer vertices: no pixel centre lies on an edge, so the label's 6-decimal
            # rounding cannot flip a boundary pixel between the CLI and the direct computation
            berry = np.array([[10 + 3 * i, 8], [38, 10 + i], [36, 40], [12, 36]], float) + 0.23
            hand = np.array([[55, 15], [90, 18], [88, 60], [57, 58]], float) + 0.23
            stem = f"{split}_{i:02d}"
            image = np.full((H, W, 3), 30, np.uint8)
            for poly, colour in ((berry, (40, 40, 220)), (hand, (200, 200, 200))):
                cv2.fillPoly(image, [np.round(poly).astype(np.int32)], colour)
            (root / "images" / split).mkdir(parents=True, exist_ok=True)
            (root / "labels" / split).mkdir(parents=True, exist_ok=True)
            cv2.imwrite(str(root / "images" / split / f"{stem}.png"), image)
            rows = []
            for cls, poly, rip in ((0, berry, 0.3 + 0.2 * i), (1, hand, 2)):
                coords = " ".join(f"{v:.6f}" for v in (poly / [W, H]).ravel())
                rows.append(f"{cls} {rip:g} {coords}")
            (root / "labels" / split / f"{stem}.txt").write_text("\n".join(rows) + "\n")
            gt[stem] = ([berry, hand], [0, 1], [0.3 + 0.2 * i, np.nan])
    (root / "data.yaml").write_text("path: .\ntrain: images/train\nval: images/val\nnames: [strawberry, hand]\n")
    return root / "data.yaml", {k: v for k, v in gt.items() if k.startswith("val")}


def _box(poly):
    return [poly[:, 0].min(), poly[:, 1].min(), poly[:, 0].max(), poly[:, 1].max()]


def _predictions(gt, shift=0.0, masks=True):
    """Predictions from the labels: boxes shifted by ``shift`` px, one extra FP per image."""
    entries, raw = [], {}
    for k, (stem, (polys, classes, ripeness)) in enumerate(sorted(gt.items())):
        polys = [p + shift for p in polys] + [np.array([[70, 2], [80, 2], [80, 8], [70, 8]], float)]
        classes = classes + [0]
        scores = [0.9 - 0.1 * k, 0.8, 0.3]
        rip = [ripeness[0] + 0.1, np.nan, 0.5]
        mask_stack = np.stack([polygons_to_mask(p, H, W) for p in polys]) if masks else None
        boxes = [_box(p) for p in polys]
        entries += detections_to_coco(stem, boxes, scores, classes, masks=mask_stack, ripeness=rip)
        raw[stem] = (polys, classes, scores, rip)
    return entries, raw


def _direct(gt, raw):
    """The same scoring straight through DetectionEvaluator, for comparison."""
    ev = DetectionEvaluator(2, ["strawberry", "hand"])
    for stem, (polys, classes, ripeness) in sorted(gt.items()):
        ppolys, pclasses, scores, rip = raw[stem]
        ev.add(stem, {"boxes": np.array([_box(p) for p in polys]), "classes": np.array(classes),
                      "polygons": polys, "ripeness": np.array(ripeness), "hw": (H, W)},
               {"boxes": np.array([_box(p) for p in ppolys]), "classes": np.array(pclasses),
                "scores": np.array(scores), "ripeness": np.array(rip), "polygons": ppolys})
    return ev.compute()


def test_eval_detections_writes_json_matching_the_evaluator(tmp_path):
    data, gt = _dataset(tmp_path / "ds")
    entries, raw = _predictions(gt, shift=1.37)
    pred = write_coco_results(tmp_path / "pred.json", entries)
    result = runner.invoke(app, ["eval", "detections", str(pred), "--data", str(data), "--out",
                                 str(tmp_path / "res.json")])
    assert result.exit_code == 0, result.output
    assert "mask mAP50-95" in result.output and "strawberry" in result.output
    written = json.loads((tmp_path / "res.json").read_text())
    expected = _direct(gt, raw)
    assert set(written) == {"strawberry", "hand", "all"}
    assert written["all"]["images"] == 3 and written["strawberry"]["instances"] == 3
    for name in ("strawberry", "hand", "all"):
        for kind in ("box", "mask"):
            for key in ("P", "R", "mAP50", "mAP50_95"):
                assert written[name][kind][key] == pytest.approx(expected[name][kind][key], abs=1e-3), (name, kind)
    # the shifted boxes lose AP at strict thresholds but keep mAP50; one FP per image ranks last
    assert written["all"]["box"]["mAP50"] == pytest.approx(1.0)
    assert 0.3 < written["all"]["box"]["mAP50_95"] < 1.0
    assert written["strawberry"]["ripeness_MAE"] == pytest.approx(0.1, abs=1e-4)
    assert written["hand"]["ripeness_MAE"] is None


def test_eval_detections_boxes_only_and_markdown(tmp_path):
    data, gt = _dataset(tmp_path / "ds")
    entries, _ = _predictions(gt, masks=False)
    pred = write_coco_results(tmp_path / "pred.json", entries)
    result = runner.invoke(app, ["eval", "detections", str(pred), "--data", str(data), "--out",
                                 str(tmp_path / "res.md")])
    assert result.exit_code == 0, result.output
    text = (tmp_path / "res.md").read_text()
    assert "box mAP50-95" in text and "mask" not in text.split("\n")[2]
    assert "box metrics only" in text


def test_zero_based_categories_need_the_offset(tmp_path):
    # the toolkit's convention is COCO's 1-based category ids; a 0-based file needs --category-offset 0
    data, gt = _dataset(tmp_path / "ds")
    entries, _ = _predictions(gt, masks=False)
    assert {e["category_id"] for e in entries} == {1, 2}
    for e in entries:
        e["category_id"] -= 1
    pred = write_coco_results(tmp_path / "pred.json", entries)
    result = runner.invoke(app, ["eval", "detections", str(pred), "--data", str(data)])
    assert result.exit_code == 2
    assert "category_id 0 is not a class of the dataset" in result.output
    assert "use --category-offset 0" in result.output and "Traceback" not in result.output
    result = runner.invoke(app, ["eval", "detections", str(pred), "--data", str(data), "--category-offset", "0"])
    assert result.exit_code == 0, result.output


def test_unknown_image_and_bad_entry_are_one_line_errors(tmp_path):
    data, gt = _dataset(tmp_path / "ds")
    pred = tmp_path / "pred.json"
    pred.write_text(json.dumps([{"image_id": "train_00", "category_id": 1, "bbox": [0, 0, 5, 5], "score": 0.5}]))
    result = runner.invoke(app, ["eval", "detections", str(pred), "--data", str(data)])
    assert result.exit_code == 2
    lines = [ln for ln in result.output.splitlines() if ln.strip()]
    assert lines == [f"error: {pred}: entry 0: image_id 'train_00' is not an image of split 'val' of "
                     f"{data} (its image ids are file stems such as 'val_00', 'val_01', 'val_02'); score "
                     "against the split the predictions came from (--split) or remove entries of other images"]
    result = runner.invoke(app, ["eval", "detections", str(pred), "--data", str(data), "--split", "train"])
    assert result.exit_code == 0, result.output
    pred.write_text(json.dumps([{"image_id": "val_00", "category_id": 1, "bbox": [0, 0, 5], "score": 0.5}]))
    result = runner.invoke(app, ["eval", "detections", str(pred), "--data", str(data)])
    assert result.exit_code == 2 and f"error: {pred}: entry 0: 'bbox' must be" in result.output


def test_rle_of_wrong_size_is_reported(tmp_path):
    data, gt = _dataset(tmp_path / "ds")
    entries = detections_to_coco("val_00", [[0, 0, 5, 5]], [0.5], [0], masks=np.ones((1, 32, 32), bool))
    pred = write_coco_results(tmp_path / "pred.json", entries)
    result = runner.invoke(app, ["eval", "detections", str(pred), "--data", str(data)])
    assert result.exit_code == 2
    assert "entry 0: RLE size [32, 32] differs from the image's size [64, 96]" in result.output
