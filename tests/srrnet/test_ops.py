"""Box, DFL and mask helpers against hand-computed and torchvision values."""

import math

import pytest
import torch
import torchvision

from harvest.srrnet.ops import (bbox2dist, box_ciou, box_iou_pairwise, crop_mask, decode_boxes, dfl_expectation,
                                dfl_loss, dist2bbox, feature_sizes, make_anchors)


def test_make_anchors_order_and_units():
    points, stride = make_anchors((64, 96))
    assert feature_sizes((64, 96)) == [(8, 12), (4, 6), (2, 3)]
    assert points.shape == (8 * 12 + 4 * 6 + 2 * 3, 2) and stride.shape == (points.shape[0], 1)
    # first anchor: top-left cell of stride 8; second: the cell to its right (row-major)
    torch.testing.assert_close(points[:2], torch.tensor([[0.5, 0.5], [1.5, 0.5]]))
    assert stride[0].item() == 8 and stride[96].item() == 16 and stride[-1].item() == 32
    torch.testing.assert_close(points[-1] * stride[-1], torch.tensor([80.0, 48.0]))


def test_dist_bbox_round_trip():
    points = torch.tensor([[2.5, 3.5], [10.5, 1.5]])
    boxes = torch.tensor([[1.0, 2.0, 5.0, 7.0], [8.0, 0.0, 12.0, 4.0]])
    dist = bbox2dist(points, boxes, 15.0)
    torch.testing.assert_close(dist, torch.tensor([[1.5, 1.5, 2.5, 3.5], [2.5, 1.5, 1.5, 2.5]]))
    torch.testing.assert_close(dist2bbox(dist, points), boxes)


def test_ciou_hand_computed():
    # same aspect ratio: IoU 1/7, centre distance² 2, enclosing diagonal² 18 → 1/7 − 1/9
    ciou = box_ciou(torch.tensor([0.0, 0, 2, 2]), torch.tensor([1.0, 1, 3, 3]))
    assert ciou.item() == pytest.approx(1 / 7 - 2 / 18, abs=1e-5)
    # different aspect ratio: IoU 0.5, ρ²/c² = 1/20, v = 4/π²·(atan 1 − atan 2)², α = v/(0.5 + v)
    v = 4 / math.pi ** 2 * (math.atan(1) - math.atan(2)) ** 2
    expected = 0.5 - 1 / 20 - v * v / (0.5 + v)
    assert box_ciou(torch.tensor([0.0, 0, 4, 2]), torch.tensor([0.0, 0, 2, 2])).item() == pytest.approx(expected, abs=1e-5)
    assert box_ciou(torch.tensor([1.0, 2, 5, 9]), torch.tensor([1.0, 2, 5, 9])).item() == pytest.approx(1.0, abs=1e-5)


def test_ciou_and_iou_match_torchvision():
    g = torch.Generator().manual_seed(1)
    xy = torch.rand(20, 2, generator=g) * 50
    b1 = torch.cat((xy, xy + torch.rand(20, 2, generator=g) * 30 + 1), 1)
    xy = torch.rand(20, 2, generator=g) * 50
    b2 = torch.cat((xy, xy + torch.rand(20, 2, generator=g) * 30 + 1), 1)
    ref_ciou = torchvision.ops.complete_box_iou(b1, b2).diagonal()
    torch.testing.assert_close(box_ciou(b1, b2), ref_ciou, atol=1e-4, rtol=1e-4)
    torch.testing.assert_close(box_iou_pairwise(b1[:, None], b2[None]), torchvision.ops.box_iou(b1, b2),
                               atol=1e-5, rtol=1e-5)


def test_dfl_loss_hand_computed():
    # uniform logits: CE = log 16 for both neighbouring bins whatever the weights
    uniform = torch.zeros(1, 4, 16)
    assert dfl_loss(uniform, torch.tensor([[2.5, 0.0, 7.25, 14.0]])).item() == pytest.approx(math.log(16), abs=1e-5)
    # two bins with logits 0 and log 3 (probabilities 1/4, 3/4 of the pair, others −inf-ish)
    logits = torch.full((1, 4, 16), -100.0)
    logits[..., 2], logits[..., 3] = 0.0, math.log(3.0)
    target = torch.full((1, 4), 2.75)  # weights 0.25 on bin 2, 0.75 on bin 3
    expected = -(0.25 * math.log(0.25) + 0.75 * math.log(0.75))
    assert dfl_loss(logits, target).item() == pytest.approx(expected, abs=1e-5)
    torch.testing.assert_close(dfl_expectation(logits.view(1, 64)), target)


def test_decode_boxes_from_peaked_logits():
    points, stride = make_anchors((32, 32))
    dist = torch.tensor([1, 2, 3, 4]).repeat(points.shape[0], 1)
    logits = torch.full((1, points.shape[0], 4, 16), -40.0)
    logits.scatter_(-1, dist[None, :, :, None], 40.0)
    boxes = decode_boxes(logits.view(1, -1, 64), points, stride)
    expected = dist2bbox(dist.float(), points) * stride
    torch.testing.assert_close(boxes[0], expected)


def test_crop_mask_zeroes_outside_box():
    masks = torch.ones(2, 6, 8)
    out = crop_mask(masks, torch.tensor([[1.0, 2.0, 4.0, 5.0], [0.0, 0.0, 8.0, 6.0]]))
    assert out[0].sum() == 3 * 3 and out[0, 2:5, 1:4].all()
    assert out[1].sum() == 48
