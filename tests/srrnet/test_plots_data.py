"""The numbers behind the evaluation plots: detection confusion counts and the interpolated PR curve."""

import numpy as np

from harvest.srrnet.metrics import (COCO_IOU_THRESHOLDS, DetectionEvaluator, average_precision,
                                    detection_confusion, interpolated_pr)


def test_detection_confusion_counts_hits_swaps_misses_and_false_detections():
    gt_boxes = np.array([[0, 0, 10, 10], [20, 0, 30, 10], [40, 0, 50, 10]], float)
    gt_classes = np.array([0, 0, 1])
    pred_boxes = np.array([[0, 0, 10, 10],      # class 0 on a class-0 fruit: hit
                           [20, 0, 30, 11],     # class 1 on a class-0 fruit: swapped (IoU 0.91)
                           [80, 80, 90, 90]],   # nothing there: false detection
                          float)
    pred_classes = np.array([0, 1, 0])
    m = detection_confusion(gt_boxes, gt_classes, pred_boxes, pred_classes, num_classes=2)
    # rows true (0, 1, background), columns predicted (0, 1, background)
    assert m.tolist() == [[1, 1, 0], [0, 0, 1], [1, 0, 0]]
    # a box below the IoU threshold is a miss plus a false detection, not a hit
    m = detection_confusion(gt_boxes[:1], gt_classes[:1], np.array([[5, 5, 15, 15]], float), np.array([0]), 2)
    assert m.tolist() == [[0, 0, 1], [0, 0, 0], [1, 0, 0]]


def test_interpolated_pr_is_the_curve_whose_mean_is_ap50():
    rng = np.random.default_rng(0)
    tp = rng.random(40) < 0.6
    scores = rng.random(40)
    pr = interpolated_pr(tp, scores, num_gt=30)
    ap50 = average_precision(np.repeat(tp[:, None], len(COCO_IOU_THRESHOLDS), 1), scores, 30)[0]
    assert np.isclose(pr.mean(), ap50)
    assert np.all(np.diff(pr) <= 1e-12)  # an envelope: precision never rises with recall
    perfect = interpolated_pr(np.ones(5, bool), np.linspace(1, 0.5, 5), num_gt=5)
    assert np.allclose(perfect, 1.0)


def test_evaluator_curves_and_confusion_follow_what_was_added():
    ev = DetectionEvaluator(2, ["strawberry", "hand"])
    gt = {"boxes": np.array([[0, 0, 10, 10], [20, 20, 40, 40]], float), "classes": np.array([0, 1])}
    pred = {"boxes": np.array([[0, 0, 10, 10], [60, 60, 70, 70]], float), "scores": np.array([0.9, 0.8]),
            "classes": np.array([0, 1])}
    ev.add("a", gt, pred)
    curves = ev.curves()
    assert set(curves["box"]) == {"strawberry", "hand"} and "mask" not in curves
    assert np.isclose(curves["box"]["strawberry"]["ap50"], 1.0) and curves["box"]["hand"]["ap50"] == 0.0
    f1 = curves["box"]["strawberry"]["f1"]
    assert f1[0] == 1.0 and f1[-1] == 0.0  # found at every confidence below its 0.9 score, none at 1.0
    assert ev.confusion.tolist() == [[1, 0, 0], [0, 0, 1], [0, 1, 0]]
