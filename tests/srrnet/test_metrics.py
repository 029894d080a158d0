"""AP, matching and P/R at max F1 on hand-computed cases; mask IoU on full-resolution masks."""

import numpy as np
import pytest

from harvest.srrnet.metrics import (CroppedMask, DetectionEvaluator, average_precision, box_iou, gt_from_sample,
                                    mask_iou, match_greedy, pr_at_max_f1, precision_recall_curves,
                                    smooth, to_cropped_masks)

NAMES = ["strawberry", "hand"]


def _gt(boxes, classes, ripeness=None, hw=(100, 100)):
    return {"boxes": np.array(boxes, float).reshape(-1, 4), "classes": np.array(classes),
            "ripeness": None if ripeness is None else np.array(ripeness, float), "hw": hw}


def _pred(boxes, scores, classes, ripeness=None):
    return {"boxes": np.array(boxes, float).reshape(-1, 4), "scores": np.array(scores, float),
            "classes": np.array(classes), "ripeness": None if ripeness is None else np.array(ripeness, float)}


def test_box_iou_hand_values():
    a = np.array([[0, 0, 10, 10]])
    b = np.array([[0, 0, 10, 10], [5, 0, 15, 10], [20, 20, 30, 30], [0, 0, 0, 0]])
    assert box_iou(a, b) == pytest.approx(np.array([[1.0, 50 / 150, 0.0, 0.0]]))
    assert box_iou(np.zeros((0, 4)), b).shape == (0, 4)


def test_perfect_predictions_give_one():
    ev = DetectionEvaluator(2, NAMES)
    ev.add("a", _gt([[10, 10, 40, 40], [50, 50, 90, 90]], [0, 1]),
           _pred([[10, 10, 40, 40], [50, 50, 90, 90]], [0.9, 0.8], [0, 1]))
    ev.add("b", _gt([[5, 5, 25, 30]], [0]), _pred([[5, 5, 25, 30]], [0.7], [0]))
    out = ev.compute()
    for key in ("strawberry", "hand", "all"):
        assert out[key]["box"]["mAP50"] == pytest.approx(1.0)
        assert out[key]["box"]["mAP50_95"] == pytest.approx(1.0)
        assert out[key]["box"]["P"] == pytest.approx(1.0)
        assert out[key]["box"]["R"] == pytest.approx(1.0)
    assert out["strawberry"]["instances"] == 2 and out["hand"]["instances"] == 1
    assert out["all"]["instances"] == 3 and out["all"]["images"] == 2
    assert "mask" not in out["all"]


def test_one_false_positive_above_a_true_positive():
    # ranks: FP (0.9), TP (0.8): precision 0, 1/2 at recall 0, 1 -> envelope 0.5 everywhere
    tp = np.array([[False], [True]])
    assert average_precision(tp, np.array([0.9, 0.8]), 1)[0] == pytest.approx(0.5)
    # the same through the evaluator with a real non-overlapping FP
    ev = DetectionEvaluator(1, ["strawberry"])
    ev.add(0, _gt([[0, 0, 10, 10]], [0]), _pred([[50, 50, 60, 60], [0, 0, 10, 10]], [0.9, 0.8], [0, 0]))
    assert ev.compute()["strawberry"]["box"]["mAP50"] == pytest.approx(0.5)


def test_missed_ground_truth_halves_recall():
    # 2 GT, one found with precision 1: recall points 0..0.5 (51 of 101) have precision 1
    tp = np.array([[True]])
    assert average_precision(tp, np.array([0.9]), 2)[0] == pytest.approx(51 / 101)
    assert average_precision(np.zeros((0, 1), bool), np.zeros(0), 3)[0] == 0.0
    assert np.isnan(average_precision(np.zeros((0, 1), bool), np.zeros(0), 0)[0])


def test_duplicate_detection_is_a_false_positive():
    iou = np.array([[0.9], [0.95]])  # two predictions on one GT, rows sorted by score
    tp, idx = match_greedy(iou, np.array([0.5]))
    assert tp[:, 0].tolist() == [True, False] and idx[:, 0].tolist() == [0, -1]
    ev = DetectionEvaluator(1, ["strawberry"])
    ev.add(0, _gt([[0, 0, 10, 10]], [0]), _pred([[0, 0, 10, 10], [0, 0, 10, 9]], [0.9, 0.8], [0, 0]))
    box = ev.compute()["strawberry"]["box"]
    assert box["mAP50"] == pytest.approx(1.0)  # the duplicate ranks below the TP: AP unaffected
    assert box["R"] == pytest.approx(1.0)


def test_greedy_matching_takes_best_unmatched_gt_per_threshold():
    # prediction 0 overlaps both GT; it takes GT 1 (higher IoU); prediction 1 then gets GT 0
    iou = np.array([[0.6, 0.8], [0.7, 0.0]])
    tp, idx = match_greedy(iou, np.array([0.5, 0.75]))
    assert idx.tolist() == [[1, 1], [0, -1]]
    assert tp.tolist() == [[True, True], [True, False]]


def test_mAP50_95_averages_thresholds():
    # one prediction with IoU 0.72 on the only GT: TP for thresholds 0.50..0.70 (5 of 10)
    ev = DetectionEvaluator(1, ["strawberry"])
    ev.add(0, _gt([[0, 0, 100, 100]], [0]), _pred([[0, 0, 100, 72]], [0.9], [0]))
    box = ev.compute()["strawberry"]["box"]
    assert box["mAP50"] == pytest.approx(1.0)
    assert box["mAP50_95"] == pytest.approx(0.5)


def test_precision_recall_at_max_f1():
    # scores 0.9 TP, 0.6 TP, 0.3 FP, 0.2 FP; 3 GT. Best F1 is at conf in (0.3, 0.6]: P=1, R=2/3
    tp50 = np.array([True, True, False, False])
    scores = np.array([0.9, 0.6, 0.3, 0.2])
    p, r = precision_recall_curves(tp50, scores, 3)
    conf_grid = np.linspace(0, 1, 1000)
    assert p[conf_grid <= 0.2].max() == pytest.approx(0.5) and r[0] == pytest.approx(2 / 3)
    assert p[(conf_grid > 0.6) & (conf_grid <= 0.9)] == pytest.approx(1.0)
    assert p[conf_grid > 0.9].max() == 0.0  # nothing passes: precision reported as 0
    conf, P, R = pr_at_max_f1([(p, r)])
    assert 0.3 < conf <= 0.6
    assert P[0] == pytest.approx(1.0) and R[0] == pytest.approx(2 / 3)


def test_max_f1_confidence_is_shared_by_classes():
    grid = np.linspace(0, 1, 1000)
    # class A is best at low conf, class B at high conf; the mean decides one confidence for both
    pa, ra = np.where(grid < 0.5, 0.9, 0.9), np.where(grid < 0.5, 0.9, 0.1)
    pb, rb = np.where(grid < 0.5, 0.2, 0.9), np.where(grid < 0.5, 0.9, 0.5)
    conf, P, R = pr_at_max_f1([(pa, ra), (pb, rb)])
    assert conf < 0.5
    assert P.tolist() == pytest.approx([0.9, 0.2]) and R.tolist() == pytest.approx([0.9, 0.9])


def test_smooth_keeps_length_and_constant():
    values = np.ones(1000) * 0.3
    assert smooth(values).shape == (1000,) and smooth(values) == pytest.approx(values)
    spike = np.zeros(1000)
    spike[500] = 1.0
    assert smooth(spike).max() < 0.02  # a single spike is averaged away


def test_ripeness_mae_matched_and_known_only():
    ev = DetectionEvaluator(2, NAMES)
    gt = _gt([[0, 0, 10, 10], [20, 20, 30, 30], [40, 40, 50, 50], [60, 60, 70, 70]], [0, 0, 0, 1],
             ripeness=[0.9, np.nan, 0.2, np.nan])
    pred = _pred([[0, 0, 10, 10], [20, 20, 30, 30], [80, 80, 90, 90], [60, 60, 70, 70]],
                 [0.9, 0.8, 0.7, 0.9], [0, 0, 0, 1], ripeness=[0.8, 0.5, 0.2, 0.3])
    ev.add(0, gt, pred)
    out = ev.compute()
    # only the first pair counts: the 2nd GT has unknown ripeness, the 3rd prediction is a FP, hand is NaN
    assert out["strawberry"]["ripeness_MAE"] == pytest.approx(0.1)
    assert out["hand"]["ripeness_MAE"] is None
    assert out["all"]["ripeness_MAE"] == pytest.approx(0.1)


def test_class_without_ground_truth_is_undefined_and_left_out_of_all():
    ev = DetectionEvaluator(2, NAMES)
    ev.add(0, _gt([[0, 0, 10, 10]], [0]), _pred([[0, 0, 10, 10], [50, 50, 60, 60]], [0.9, 0.9], [0, 1]))
    out = ev.compute()
    assert out["hand"]["box"]["mAP50"] is None and out["hand"]["box"]["P"] is None
    assert out["all"]["box"]["mAP50"] == pytest.approx(1.0)


def test_max_dets_keeps_top_scores_per_image_and_class():
    ev = DetectionEvaluator(1, ["strawberry"], max_dets=1)
    # the TP scores lower than a FP; with max_dets=1 it is dropped, AP 0
    ev.add(0, _gt([[0, 0, 10, 10]], [0]), _pred([[50, 50, 60, 60], [0, 0, 10, 10]], [0.9, 0.8], [0, 0]))
    assert ev.compute()["strawberry"]["box"]["mAP50"] == 0.0


def test_mask_iou_full_resolution_and_cropped():
    a = np.zeros((50, 60), bool)
    a[10:20, 10:30] = True  # 200 px
    b = np.zeros((50, 60), bool)
    b[15:25, 20:40] = True  # 200 px, overlap 5 x 10 = 50
    c = np.zeros((50, 60), bool)
    masks = to_cropped_masks(np.stack([a, b, c]), (50, 60))
    assert masks[0].box == (10, 10, 30, 20) and masks[2].area == 0
    iou = mask_iou(masks, masks)
    assert iou[0, 1] == pytest.approx(50 / 350)
    assert iou[0, 0] == 1.0 and iou[2, 2] == 0.0 and iou[0, 2] == 0.0
    # polygons rasterise at full resolution: a 20 x 10 rectangle equals mask a
    poly = to_cropped_masks([np.array([[10, 10], [30, 10], [30, 20], [10, 20]], float)], (50, 60))
    assert mask_iou(poly, masks[:1])[0, 0] == 1.0
    assert isinstance(poly[0], CroppedMask)


def test_masks_scored_separately_from_boxes():
    hw = (40, 40)
    gt_mask = np.zeros(hw, bool)
    gt_mask[0:20, 0:20] = True
    pred_mask = np.zeros(hw, bool)
    pred_mask[0:20, 0:10] = True  # box perfect, mask IoU 0.5
    ev = DetectionEvaluator(1, ["strawberry"])
    ev.add(0, {**_gt([[0, 0, 20, 20]], [0], hw=hw), "masks": gt_mask[None]},
           {**_pred([[0, 0, 20, 20]], [0.9], [0]), "masks": pred_mask[None]})
    out = ev.compute()["strawberry"]
    assert out["box"]["mAP50_95"] == pytest.approx(1.0)
    assert out["mask"]["mAP50"] == pytest.approx(1.0)
    assert out["mask"]["mAP50_95"] == pytest.approx(0.1)


def test_evaluator_rejects_inconsistent_input():
    ev = DetectionEvaluator(1, ["strawberry"])
    ev.add(0, _gt([[0, 0, 1, 1]], [0]), _pred([[0, 0, 1, 1]], [0.5], [0]))
    with pytest.raises(ValueError, match="added twice"):
        ev.add(0, _gt([], []), _pred([], [], []))
    with pytest.raises(ValueError, match="class ids"):
        ev.add(1, _gt([[0, 0, 1, 1]], [3]), _pred([], [], []))
    with pytest.raises(ValueError, match="masks on some images"):
        ev.add(2, {**_gt([[0, 0, 1, 1]], [0]), "masks": np.zeros((1, 100, 100), bool)},
               {**_pred([[0, 0, 1, 1]], [0.5], [0]), "masks": np.zeros((1, 100, 100), bool)})
    with pytest.raises(ValueError, match="0.5"):
        DetectionEvaluator(1, ["strawberry"], iou_thresholds=[0.75])


def test_evaluator_accepts_torch_tensors():
    torch = pytest.importorskip("torch")
    ev = DetectionEvaluator(1, ["strawberry"])
    ev.add(0, {"boxes": torch.tensor([[0.0, 0, 10, 10]]), "classes": torch.tensor([0]), "hw": (20, 20),
               "masks": torch.ones(1, 20, 20, dtype=torch.bool)},
           {"boxes": torch.tensor([[0.0, 0, 10, 10]]), "scores": torch.tensor([0.9]),
            "classes": torch.tensor([0]), "masks": torch.ones(1, 20, 20, dtype=torch.bool)})
    out = ev.compute()["all"]
    assert out["box"]["mAP50"] == pytest.approx(1.0) and out["mask"]["mAP50"] == pytest.approx(1.0)


def test_gt_from_sample_feeds_the_evaluator():
    from harvest.datasets.sample import Sample

    poly = np.array([[10, 10], [30, 10], [30, 20], [10, 20]], np.float32)
    sample = Sample(image=np.zeros((40, 50, 3), np.uint8), polygons=[poly],
                    boxes=np.array([[10, 10, 30, 20]], np.float32), classes=np.array([0]),
                    ripeness=np.array([0.5], np.float32))
    mask = np.zeros((1, 40, 50), bool)
    mask[0, 10:20, 10:30] = True
    ev = DetectionEvaluator(2, NAMES)
    ev.add(0, gt_from_sample(sample), {**_pred([[10, 10, 30, 20]], [0.9], [0], ripeness=[0.6]), "masks": mask})
    out = ev.compute()["strawberry"]
    assert out["mask"]["mAP50_95"] == pytest.approx(1.0) and out["ripeness_MAE"] == pytest.approx(0.1)
