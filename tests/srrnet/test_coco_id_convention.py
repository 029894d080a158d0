"""One COCO id convention (issue 23): pycocotools' COCOeval scores a ``predict --save-coco`` file
against ``data export-coco`` of the same split directly, and agrees with ``harvest eval detections``."""

from __future__ import annotations

import contextlib
import io
import json
import math

import numpy as np
import pytest
from typer.testing import CliRunner

from harvest.cli import app
from harvest.datasets.synth import generate
from harvest.srrnet.coco import detections_to_coco, write_coco_results

pytest.importorskip("pycocotools")
from pycocotools.coco import COCO  # noqa: E402
from pycocotools.cocoeval import COCOeval  # noqa: E402


def _harvest(*args):
    result = CliRunner().invoke(app, [str(a) for a in args])
    assert result.exit_code == 0, result.output
    return result


def _cocoeval(gt_path, pred_path, kind):
    with contextlib.redirect_stdout(io.StringIO()):
        gt = COCO(str(gt_path))
        evaluator = COCOeval(gt, gt.loadRes(str(pred_path)), kind)
        evaluator.evaluate()
        evaluator.accumulate()
        evaluator.summarize()
    return evaluator.stats


@pytest.fixture(scope="module")
def scored(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("cocoids")
    data = tmp / "data"
    generate("fault", data, train=4, val=2, size="64x64", seed=1)
    _harvest("train", "srrnet", "--data", data, "--epochs", "1", "--imgsz", "64", "--batch", "2", "--out", tmp / "run")
    _harvest("data", "export-coco", data, "--out", tmp / "coco", "--split", "val")
    _harvest("predict", "srrnet", "--weights", tmp / "run" / "weights" / "best.pt", "--source", data / "images" / "val",
             "--out", tmp / "pred", "--conf", "0.001", "--save-coco")
    _harvest("eval", "detections", tmp / "pred" / "predictions.json", "--data", data, "--out", tmp / "ours.json")
    return data, tmp / "coco" / "val.json", tmp / "pred" / "predictions.json", tmp / "ours.json"


def test_predict_and_export_share_image_and_category_ids(scored):
    _, gt_path, pred_path, _ = scored
    gt, pred = json.loads(gt_path.read_text()), json.loads(pred_path.read_text())
    assert pred, "the model predicted nothing at conf 0.001"
    assert {p["image_id"] for p in pred} <= {i["id"] for i in gt["images"]}
    assert {p["category_id"] for p in pred} <= {c["id"] for c in gt["categories"]}
    assert [c["id"] for c in gt["categories"]] == [1, 2]  # class id + 1
    assert all(i["id"] == i["file_name"].rsplit("/", 1)[-1].rsplit(".", 1)[0] for i in gt["images"])  # stems


def test_cocoeval_scores_predict_against_export_coco_as_harvest_does(scored):
    _, gt_path, pred_path, ours_path = scored
    ours = json.loads(ours_path.read_text())["all"]
    for kind, key in (("bbox", "box"), ("segm", "mask")):
        stats = _cocoeval(gt_path, pred_path, kind)
        assert all(math.isfinite(v) for v in stats) and stats[0] >= 0, (kind, stats)
        assert stats[0] == pytest.approx(ours[key]["mAP50_95"], abs=0.01), kind
        assert stats[1] == pytest.approx(ours[key]["mAP50"], abs=0.01), kind


def test_ground_truth_written_as_predictions_scores_one(scored, tmp_path):
    # the writer predict uses, fed the export's own annotations: AP 1 only if every id lines up
    _, gt_path, _, _ = scored
    gt = json.loads(gt_path.read_text())
    entries = []
    for ann in gt["annotations"]:
        x, y, w, h = ann["bbox"]
        entries += detections_to_coco(ann["image_id"], [[x, y, x + w, y + h]], [0.9], [ann["category_id"] - 1])
    stats = _cocoeval(gt_path, write_coco_results(tmp_path / "perfect.json", entries), "bbox")
    assert stats[0] == pytest.approx(1.0) and stats[1] == pytest.approx(1.0)


def test_cocoeval_and_eval_detections_agree_on_imperfect_predictions(scored, tmp_path):
    # the trained-for-one-epoch model scores 0 everywhere; jittered, partly missed ground truth with
    # false positives gives numbers away from 0 and 1, written by predict's writer with its masks
    from harvest.datasets.rle import polygons_to_mask

    data, gt_path, _, _ = scored
    gt = json.loads(gt_path.read_text())
    sizes = {i["id"]: (i["height"], i["width"]) for i in gt["images"]}
    rng = np.random.default_rng(0)
    entries = []
    for k, ann in enumerate(gt["annotations"]):
        h, w = sizes[ann["image_id"]]
        poly = np.asarray(ann["segmentation"][0], np.float64).reshape(-1, 2)
        for copy in range(2):  # a good copy and a worse duplicate
            if copy == 0 and k % 4 == 3:
                continue  # missed
            moved = np.clip(poly * rng.normal(1.0, 0.04 * (1 + 2 * copy)) + rng.normal(0, 1 + copy, 2), 0, [w, h])
            mask = polygons_to_mask(moved, h, w)
            x0, y0 = moved.min(0)
            x1, y1 = moved.max(0)
            entries += detections_to_coco(ann["image_id"], [[x0, y0, x1, y1]], [rng.uniform(0.2, 0.95)],
                                          [ann["category_id"] - 1], masks=mask[None])
    first = gt["images"][0]
    fp = np.zeros((first["height"], first["width"]), bool)
    fp[2:12, 2:12] = True
    entries += detections_to_coco(first["id"], [[2, 2, 12, 12]], [0.99], [0], masks=fp[None])
    pred = write_coco_results(tmp_path / "noisy.json", entries)
    _harvest("eval", "detections", pred, "--data", data, "--out", tmp_path / "noisy_ours.json")
    ours = json.loads((tmp_path / "noisy_ours.json").read_text())["all"]
    stats = _cocoeval(gt_path, pred, "bbox")
    assert 0.05 < stats[0] < 0.95, stats[0]
    assert stats[0] == pytest.approx(ours["box"]["mAP50_95"], abs=0.01)
    assert stats[1] == pytest.approx(ours["box"]["mAP50"], abs=0.01)
    # masks: pycocotools rasterises the export's polygons with its own pixel convention and from
    # 3-decimal pixel coordinates; harvest from the label's float32 vertices by pixel centres
    # (rle.polygons_to_mask). The synthetic polygons are traced contours whose diagonal edges run
    # through pixel centres, so the two disagree on a few pixels per instance and, at 64 px, one
    # match at IoU 0.5 flips (AP50 0.626 vs 0.601 here). With the ground truth handed to COCOeval
    # as harvest's own masks (RLE, same image ids and categories) they must agree within 0.01.
    from harvest.datasets.yolo import load_data_yaml, scan_split
    from harvest.datasets.rle import rle_encode

    rle_gt = json.loads(gt_path.read_text())
    entries_by_id = {e.image.stem: e for e in scan_split(load_data_yaml(data), "val")[0]}
    for image_id, entry in entries_by_id.items():
        anns = [a for a in rle_gt["annotations"] if a["image_id"] == image_id]
        assert len(anns) == len(entry.rows)
        for ann, poly in zip(anns, entry.rows.polygons):
            pixels = poly * np.array([entry.width, entry.height], np.float32)
            ann["segmentation"] = rle_encode(polygons_to_mask(pixels, entry.height, entry.width))
    (tmp_path / "gt_rle.json").write_text(json.dumps(rle_gt))
    stats = _cocoeval(tmp_path / "gt_rle.json", pred, "segm")
    assert 0.05 < stats[0] < 0.95, stats[0]
    assert stats[0] == pytest.approx(ours["mask"]["mAP50_95"], abs=0.01)
    assert stats[1] == pytest.approx(ours["mask"]["mAP50"], abs=0.01)
    stats = _cocoeval(gt_path, pred, "segm")
    assert stats[0] == pytest.approx(ours["mask"]["mAP50_95"], abs=0.05)
    assert stats[1] == pytest.approx(ours["mask"]["mAP50"], abs=0.05)
