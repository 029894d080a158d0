"""Task-aligned assignment on hand-made cases."""

import torch

from harvest.srrnet.assign import (MaskInputs, anchors_in_boxes, mask_overlaps, pair_overlaps, resolve_multiple,
                                    task_aligned_assign, topk_mask, widen_small_boxes)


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


# --- cases with overlaps below 1 (issue 11: α and β must matter) ------------------------------------

_FAR = torch.tensor([20.0, 20.0, 21.0, 21.0])  # a prediction that misses every GT below: CIoU < 0 → metric 0


def _one_gt_three_predictions():
    """GT [0, 0, 8, 8] on the unit 8×8 grid; three anchors predict squares concentric with it (so CIoU
    equals IoU exactly: no centre distance, no aspect-ratio gap), every other anchor misses.

    anchor  centre      prediction          IoU with the GT   score
    P = 9   (1.5, 1.5)  side 6 [1, 1, 7, 7]  36/64 = 0.5625    0.9
    R = 18  (2.5, 2.5)  side 7               49/64 = 0.765625  0.6
    Q = 27  (3.5, 3.5)  side 8 (the GT)      1                 0.2
    """
    points = _grid(8)
    gt = torch.tensor([[[0.0, 0.0, 8.0, 8.0]]])
    pred = _FAR.expand(64, 4).clone()
    pred[9] = torch.tensor([1.0, 1.0, 7.0, 7.0])
    pred[18] = torch.tensor([0.5, 0.5, 7.5, 7.5])
    pred[27] = gt[0, 0]
    scores = torch.full((1, 64, 1), 0.99)
    scores[0, [9, 18, 27], 0] = torch.tensor([0.9, 0.6, 0.2])
    return points, pred[None], scores, gt


def _positives(assignment):
    return assignment.fg_mask[0].nonzero().flatten().tolist()


def test_alpha_and_beta_change_which_anchors_are_positive():
    points, pred, scores, gt = _one_gt_three_predictions()
    labels, valid = torch.tensor([[0]]), torch.tensor([[True]])

    def assign(alpha, beta, topk):
        return task_aligned_assign(scores, pred, points, labels, gt, valid, topk=topk, alpha=alpha, beta=beta)

    # t = s^α·u^β by hand.  α 0.5, β 6: P 0.949·0.0317 = 0.030, R 0.775·0.201 = 0.156, Q 0.447·1 = 0.447
    assert _positives(assign(0.5, 6.0, 1)) == [27]
    # α 1, β 2: P 0.9·0.316 = 0.285, R 0.6·0.586 = 0.352, Q 0.2 → the middle anchor wins
    assert _positives(assign(1.0, 2.0, 1)) == [18]
    # α 3, β 1: P 0.729·0.5625 = 0.410, R 0.216·0.766 = 0.165, Q 0.008 → the most confident wins
    assert _positives(assign(3.0, 1.0, 1)) == [9]
    # top 2 differ too, and no anchor that misses (metric 0) is ever positive
    assert _positives(assign(0.5, 6.0, 2)) == [18, 27]
    assert _positives(assign(3.0, 1.0, 2)) == [9, 18]
    assert _positives(assign(0.5, 6.0, 10)) == [9, 18, 27]


def test_soft_targets_scale_with_the_metric_and_the_best_overlap():
    points, pred, scores, gt = _one_gt_three_predictions()
    labels, valid = torch.tensor([[0]]), torch.tensor([[True]])
    a = task_aligned_assign(scores, pred, points, labels, gt, valid, topk=2, alpha=0.5, beta=6.0)
    # best positive Q gets the best overlap (1); R gets t_R / t_Q = sqrt(0.6/0.2)·(49/64)^6 = 0.348865
    torch.testing.assert_close(a.scores[0, [18, 27], 0], torch.tensor([0.348865, 1.0]), atol=1e-5, rtol=0)
    a = task_aligned_assign(scores, pred, points, labels, gt, valid, topk=2, alpha=3.0, beta=1.0)
    # best positive P; the best overlap among the positives is R's 49/64 = 0.765625
    # R: (0.6/0.9)^3·(0.765625/0.5625)·0.765625 = 0.308771
    torch.testing.assert_close(a.scores[0, [9, 18], 0], torch.tensor([0.765625, 0.308771]), atol=1e-5, rtol=0)


def test_second_stage_keeps_the_best_of_each_gt():
    points, pred, scores, gt = _one_gt_three_predictions()
    a = task_aligned_assign(scores, pred, points, torch.tensor([[0]]), gt, torch.tensor([[True]]), topk=3, topk2=1,
                            alpha=0.5, beta=6.0)
    assert _positives(a) == [27]


def test_overlap_is_ciou_clamped_at_zero():
    gt = torch.tensor([[[0.0, 0.0, 8.0, 8.0]]])
    # both predictions have IoU 36/64 with the GT; B's centre is off by (1, 1): ρ² = 2, enclosing diagonal² = 128
    pred = torch.tensor([[[1.0, 1.0, 7.0, 7.0], [0.0, 0.0, 6.0, 6.0], [20.0, 20.0, 21.0, 21.0]]])
    candidates = torch.ones(1, 1, 3, dtype=torch.bool)
    ciou = pair_overlaps(gt, pred, candidates, "ciou")[0, 0]
    torch.testing.assert_close(ciou, torch.tensor([0.5625, 0.5625 - 2 / 128, 0.0]), atol=1e-6, rtol=0)
    iou = pair_overlaps(gt, pred, candidates, "iou")[0, 0]
    torch.testing.assert_close(iou, torch.tensor([0.5625, 0.5625, 0.0]), atol=1e-6, rtol=0)
    # B is a little more confident: plain IoU ranks it first, CIoU's centre penalty ranks A first
    # (sqrt(0.6/0.5) = 1.095 < (0.5625 / 0.546875)^6 = 1.184)
    points = torch.tensor([[3.5, 3.5], [4.5, 4.5], [5.5, 5.5]])
    scores = torch.tensor([[[0.5], [0.6], [0.9]]])
    args = (scores, pred, points, torch.tensor([[0]]), gt, torch.tensor([[True]]))
    assert _positives(task_aligned_assign(*args, topk=1)) == [0]
    assert _positives(task_aligned_assign(*args, topk=1, overlap="iou")) == [1]


def test_conflict_goes_to_the_best_overlapping_gt_among_all_that_contain_the_anchor():
    """Anchor X = 9 (1.5, 1.5) lies in G0 [0,0,4,4], G1 [0,0,5,5] and G2 [0,0,6,6] and predicts G2
    exactly; anchor Y = 45 (5.5, 5.5) lies in G2 only and predicts it too, more confidently.
    With top-1: G0 and G1 pick X (their only anchor with a positive metric), G2 picks Y. X's
    overlaps are G0 0.417, G1 0.6875, G2 1 → X goes to G2 although G2's top-1 did not pick it."""
    points = _grid(8)
    gts = torch.tensor([[[0.0, 0.0, 4.0, 4.0], [0.0, 0.0, 5.0, 5.0], [0.0, 0.0, 6.0, 6.0]]])
    pred = _FAR.expand(64, 4).clone()
    pred[[9, 45]] = gts[0, 2]
    scores = torch.full((1, 64, 2), 0.99)
    scores[0, 9] = torch.tensor([0.5, 0.5])
    scores[0, 45] = torch.tensor([0.5, 0.9])
    a = task_aligned_assign(scores, pred[None], points, torch.tensor([[0, 0, 1]]), gts,
                            torch.tensor([[True, True, True]]), topk=1)
    assert _positives(a) == [9, 45]
    assert a.gt_index[0, [9, 45]].tolist() == [2, 2] and a.labels[0, [9, 45]].tolist() == [1, 1]
    # G2's targets: Y (best metric) gets G2's best overlap 1, X gets sqrt(0.5/0.9) = 0.745356
    torch.testing.assert_close(a.scores[0, [9, 45], 1], torch.tensor([0.745356, 1.0]), atol=1e-5, rtol=0)
    assert float(a.scores[0, :, 0].abs().sum()) == 0.0


def test_small_box_floor_gives_tiny_gts_candidates():
    torch.testing.assert_close(widen_small_boxes(torch.tensor([10.0, 10.0, 14.0, 30.0]), 16.0),
                               torch.tensor([4.0, 10.0, 20.0, 30.0]))  # only the short side grows
    points = _grid(4)
    tiny = torch.tensor([[[1.1, 1.1, 1.4, 1.4]]])  # between anchor centres: no candidate without the floor
    args = (torch.full((1, 16, 1), 0.9), _perfect_boxes(points, tiny[0, 0])[None], points, torch.tensor([[0]]), tiny,
            torch.tensor([[True]]))
    assert not task_aligned_assign(*args).fg_mask.any()
    # widened to 2 × 2 about (1.25, 1.25): centres 0.5 and 1.5 on both axes → 4 candidates, all predicting the GT
    assert _positives(task_aligned_assign(*args, min_box_side=2.0)) == [0, 1, 4, 5]
    # the metric still uses the real box: its target is the real CIoU (1 here), not that of the widened box
    a = task_aligned_assign(*args, min_box_side=2.0)
    torch.testing.assert_close(a.boxes[0, 0], tiny[0, 0])


def _left_right_masks():
    """One prototype, +1 on the left half of an 8×8 grid and −1 on the right: coefficient +1 draws
    the left half, −1 the right half. The GT's mask is the left half."""
    protos = torch.ones(1, 1, 8, 8)
    protos[..., 4:] = -1.0
    gt_masks = torch.zeros(1, 1, 8, 8, dtype=torch.bool)
    gt_masks[..., :4] = True
    return protos, gt_masks


def test_mask_overlaps_by_hand():
    protos, gt_masks = _left_right_masks()
    candidates = torch.ones(1, 1, 3, dtype=torch.bool)
    metric = torch.tensor([[[0.5, 0.4, 0.3]]])
    coeffs = torch.tensor([[[1.0], [-1.0], [1.0]]])
    boxes = torch.tensor([[[0.0, 0.0, 8.0, 8.0], [0.0, 0.0, 8.0, 8.0], [0.0, 0.0, 2.0, 8.0]]])
    masks = MaskInputs(coeffs, protos, gt_masks, scale=1.0)
    # left half = the GT mask: 1; right half: 0; left half cropped to the box [0, 2]: 16 / 32
    torch.testing.assert_close(mask_overlaps(metric, candidates, 3, boxes, masks)[0, 0], torch.tensor([1.0, 0.0, 0.5]))
    # only each GT's k best candidates by box metric are scored
    torch.testing.assert_close(mask_overlaps(metric, candidates, 1, boxes, masks)[0, 0], torch.tensor([1.0, 0.0, 0.0]))


def test_mask_aware_assignment_prefers_the_accurate_mask():
    """Two anchors predict the GT box exactly; anchor 1 is far more confident but draws the wrong half.
    Box overlap alone picks anchor 1; averaged with the mask IoU (1 vs 0) anchor 0's overlap is 1 and
    anchor 1's 0.5, so t = s^0.5·u^6 picks anchor 0 (0.3 > 0.95^0.5 / 64)."""
    protos, gt_masks = _left_right_masks()
    gt = torch.tensor([[[0.0, 0.0, 4.0, 8.0]]])
    points = torch.tensor([[1.5, 3.5], [2.5, 4.5]])
    pred = gt[0, 0].expand(1, 2, 4).clone()
    scores = torch.tensor([[[0.09], [0.95]]])
    args = (scores, pred, points, torch.tensor([[0]]), gt, torch.tensor([[True]]))
    assert _positives(task_aligned_assign(*args, topk=1)) == [1]
    masks = MaskInputs(torch.tensor([[[1.0], [-1.0]]]), protos, gt_masks, scale=1.0)
    a = task_aligned_assign(*args, topk=1, masks=masks)
    assert _positives(a) == [0]
    torch.testing.assert_close(a.scores[0, 0, 0], torch.tensor(1.0))  # its combined overlap (1 + 1) / 2
