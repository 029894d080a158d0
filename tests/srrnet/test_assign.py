"""Task-aligned assignment on hand-made cases."""

import torch

from harvest.srrnet.assign import anchors_in_boxes, resolve_multiple, task_aligned_assign, topk_mask


def _grid(n=8, step=1.0):
    """n×n anchor centres at (i + 0.5)·step, row-major."""
    ys, xs = torch.meshgrid(torch.arange(n) + 0.5, torch.arange(n) + 0.5, indexing="ij")
    return torch.stack((xs, ys), -1).reshape(-1, 2) * step


def _perfect_boxes(points, box):
    """Every anchor predicts ``box`` exactly."""
    return box.expand(points.shape[0], 4).clone()


def test_anchors_in_boxes_is_strict():
    points = torch.tensor([[0.5, 0.5], [1.5, 0.5], [1.0, 1.0]])
    inside = anchors_in_boxes(points, torch.tensor([[[0.0, 0.0, 1.0, 1.0]]]))
    assert inside.tolist() == [[[True, False, False]]]  # (1, 1) lies on the border: not inside


def test_topk_keeps_the_best_candidates_only():
    metric = torch.tensor([[[0.1, 0.9, 0.5, 0.0, 0.7]]])
    valid = torch.tensor([[[True, True, True, True, False]]])
    assert topk_mask(metric, 2, valid).tolist() == [[[False, True, True, False, False]]]
    # zero metric is never positive even if k allows it
    assert topk_mask(metric, 5, valid).tolist() == [[[True, True, True, False, False]]]


def test_resolve_multiple_picks_highest_iou():
    mask = torch.tensor([[[True, True], [True, False]]])  # anchor 0 claimed by both GTs
    overlaps = torch.tensor([[[0.3, 0.8], [0.6, 0.1]]])
    assert resolve_multiple(mask, overlaps).tolist() == [[[False, True], [True, False]]]


def test_single_gt_positives_labels_and_scores():
    points = _grid(8)  # 64 anchors on an 8×8 image
    gt = torch.tensor([2.0, 2.0, 6.0, 5.0])  # 4×3 = 12 anchor centres inside
    pred_boxes = _perfect_boxes(points, gt)[None]
    # anchors in column x = 2.5..5.5 have increasing confidence, so the top 10 are well defined
    scores = torch.zeros(1, 64, 3)
    scores[0, :, 1] = torch.linspace(0.05, 0.95, 64)
    a = task_aligned_assign(scores, pred_boxes, points, torch.tensor([[1]]), gt[None, None],
                            torch.tensor([[True]]), topk=10)
    inside = anchors_in_boxes(points, gt[None, None])[0, 0]
    assert int(a.fg_mask.sum()) == 10
    assert bool((a.fg_mask[0] <= inside).all())  # positives only inside the GT
    # the two inside anchors with the lowest score are the ones left out
    inside_idx = inside.nonzero().flatten()
    assert set(inside_idx[:2].tolist()).isdisjoint(a.fg_mask[0].nonzero().flatten().tolist())
    assert bool((a.labels[0][a.fg_mask[0]] == 1).all())
    torch.testing.assert_close(a.boxes[0][a.fg_mask[0]], gt.expand(10, 4))
    # normalised: the best anchor gets the best IoU (1.0), others scale with their metric
    target = a.scores[0, :, 1][a.fg_mask[0]]
    assert abs(float(target.max()) - 1.0) < 1e-5
    metric = scores[0, :, 1][a.fg_mask[0]].sqrt()
    torch.testing.assert_close(target, metric / metric.max())
    assert float(a.scores[0, :, [0, 2]].abs().sum()) == 0.0


def test_overlapping_gts_each_anchor_gets_one():
    points = _grid(8)
    gts = torch.tensor([[[0.0, 0.0, 6.0, 6.0], [2.0, 2.0, 8.0, 8.0]]])
    # predictions all equal to GT 1 → anchors in the overlap go to GT 1 (IoU 1 vs < 1)
    pred_boxes = _perfect_boxes(points, gts[0, 1])[None]
    scores = torch.full((1, 64, 2), 0.5)
    a = task_aligned_assign(scores, pred_boxes, points, torch.tensor([[0, 1]]), gts, torch.tensor([[True, True]]),
                            topk=64)
    in_both = (anchors_in_boxes(points, gts)[0].all(0))
    assert bool(in_both.any())
    assert bool((a.gt_index[0][in_both] == 1).all()) and bool((a.labels[0][in_both] == 1).all())
    # no anchor is positive for two GTs; every anchor inside either box is positive
    inside_any = anchors_in_boxes(points, gts)[0].any(0)
    assert a.fg_mask[0].tolist() == inside_any.tolist()


def test_no_gts_and_padding():
    points = _grid(4)
    scores = torch.rand(2, 16, 2)
    boxes = torch.rand(2, 16, 4)
    empty = task_aligned_assign(scores, boxes, points, torch.zeros(2, 0, dtype=torch.long), torch.zeros(2, 0, 4),
                                torch.zeros(2, 0, dtype=torch.bool))
    assert not empty.fg_mask.any() and empty.scores.abs().sum() == 0 and empty.boxes.shape == (2, 16, 4)
    # image 1 has one padding slot only: nothing assigned there
    gts = torch.tensor([[[0.0, 0.0, 2.0, 2.0]], [[0.0, 0.0, 4.0, 4.0]]])
    pred = _perfect_boxes(points, torch.tensor([0.0, 0.0, 2.0, 2.0]))[None].repeat(2, 1, 1)
    a = task_aligned_assign(scores, pred, points, torch.tensor([[0], [0]]), gts, torch.tensor([[True], [False]]))
    assert int(a.fg_mask[0].sum()) == 4 and not a.fg_mask[1].any()


def test_gt_without_anchor_centre_gets_nothing():
    points = _grid(4)
    tiny = torch.tensor([[[1.1, 1.1, 1.4, 1.4]]])  # between anchor centres 0.5 and 1.5
    a = task_aligned_assign(torch.full((1, 16, 1), 0.9), _perfect_boxes(points, tiny[0, 0])[None], points,
                            torch.tensor([[0]]), tiny, torch.tensor([[True]]))
    assert not a.fg_mask.any()
