"""Post-processing: decode round trip, NMS behaviour, masks through the inverse letterbox, ripeness."""

import numpy as np
import torch

from harvest.srrnet.ops import make_anchors
from harvest.srrnet.postprocess import Letterbox, assemble_masks, decode, nms, postprocess, unletterbox_boxes

SIZE = (64, 64)


def _outputs_with_box(anchor: int, dist, cls: int = 0, score_logit: float = 5.0, nc: int = 2, ripeness=0.9):
    """Raw outputs where only ``anchor`` is confident and predicts integer distances ``dist``."""
    points, _ = make_anchors(SIZE)
    a = points.shape[0]
    box = torch.full((1, a, 4, 16), -30.0)
    box[..., 1] = 30.0
    box[0, anchor] = -30.0
    box[0, anchor, torch.arange(4), torch.tensor(dist)] = 30.0
    cls_logits = torch.full((1, a, nc), -10.0)
    cls_logits[0, anchor, cls] = score_logit
    protos = torch.full((1, 32, 16, 16), -10.0)
    protos[0, 0, 4:12, 2:10] = 10.0  # input pixels x 8..40, y 16..48
    coeffs = torch.zeros(1, a, 32)
    coeffs[..., 0] = 1.0
    return {"box_logits": box.view(1, a, 64), "cls_logits": cls_logits, "mask_coeffs": coeffs, "protos": protos,
            "ripeness": torch.full((1, a, 1), ripeness)}


def test_decode_round_trip():
    anchor = 3 * 8 + 2  # stride 8, cell (x 2, y 3): centre (20, 28) px
    boxes, scores = decode(_outputs_with_box(anchor, [2, 1, 3, 2]), SIZE)
    torch.testing.assert_close(boxes[0, anchor], torch.tensor([20 - 16.0, 28 - 8.0, 20 + 24.0, 28 + 16.0]))
    assert float(scores[0, anchor, 0]) > 0.99 and float(scores[0, anchor, 1]) < 1e-4


def test_nms_suppresses_overlaps_within_a_class_only():
    boxes = torch.tensor([[0.0, 0, 10, 10], [1.0, 1, 10, 10], [0.0, 0, 10, 10], [20.0, 20, 30, 30]])
    scores = torch.tensor([[0.9, 0.0], [0.8, 0.0], [0.0, 0.7], [0.1, 0.0]])
    anchor, cls, score = nms(boxes, scores, conf=0.25, iou=0.7)
    assert anchor.tolist() == [0, 2] and cls.tolist() == [0, 1]  # 1 suppressed by 0; 3 below conf
    torch.testing.assert_close(score, torch.tensor([0.9, 0.7]))
    assert nms(boxes, scores, conf=0.25, iou=0.7, max_det=1)[0].tolist() == [0]
    # multi-label: anchor 0 also yields class 1 when that score passes conf
    scores[0, 1] = 0.5
    anchor, cls, _ = nms(boxes, scores, conf=0.25, iou=0.7, multi_label=True)
    # (0, 1) overlaps (2, 1) completely with a lower score (0.5 < 0.7) → suppressed
    assert sorted(zip(anchor.tolist(), cls.tolist())) == [(0, 0), (2, 1)]


def test_unletterbox_boxes_inverts_the_letterbox():
    lb = Letterbox(scale=(0.5, 0.5), pad=(0.0, 8.0), orig_size=(96, 128))
    original = torch.tensor([[10.0, 20.0, 100.0, 90.0]])
    letterboxed = original * 0.5 + torch.tensor([0.0, 8.0, 0.0, 8.0])
    torch.testing.assert_close(unletterbox_boxes(letterboxed, lb), original)


def test_masks_are_unletterboxed_and_cropped():
    # original 128×96 letterboxed into 64×64: scale 0.5, pad top 8
    lb = Letterbox(scale=(0.5, 0.5), pad=(0.0, 8.0), orig_size=(96, 128))
    protos = torch.full((1, 16, 16), -10.0)
    protos[0, 4:12, 2:10] = 10.0  # input px x 8..40, y 16..48 → original x 16..80, y 16..80
    coeffs = torch.ones(2, 1)
    boxes = torch.tensor([[0.0, 0.0, 128.0, 96.0], [0.0, 0.0, 48.0, 96.0]])  # second box cuts the mask at x 48
    masks = assemble_masks(coeffs, protos, boxes, SIZE, lb)
    assert masks.shape == (2, 96, 128) and masks.dtype == torch.bool
    expected = torch.zeros(96, 128, dtype=torch.bool)
    expected[16:80, 16:80] = True
    inter = (masks[0] & expected).sum().item()
    union = (masks[0] | expected).sum().item()
    assert inter / union > 0.9
    assert not masks[1][:, 48:].any() and masks[1][20:70, 20:44].all()


def test_postprocess_end_to_end():
    anchor = 3 * 8 + 2
    out = _outputs_with_box(anchor, [1, 1, 2, 2], cls=0, ripeness=0.9)
    lb = Letterbox(scale=(0.5, 0.5), pad=(0.0, 8.0), orig_size=(96, 128))
    dets = postprocess(out, SIZE, [lb], conf=0.25, ripe_threshold=0.8)
    assert len(dets) == 1 and len(dets[0]) == 1
    d = dets[0]
    np.testing.assert_allclose(d.boxes[0], [(20 - 8) * 2, (28 - 8 - 8) * 2, (20 + 16) * 2, (28 + 16 - 8) * 2])
    assert d.classes.tolist() == [0] and d.ripe.tolist() == [True] and abs(d.ripeness[0] - 0.9) < 1e-6
    assert d.masks.shape == (1, 96, 128) and d.image_size == (96, 128)
    assert set(d.as_prediction()) == {"boxes", "scores", "classes", "ripeness", "masks"}
    # class 0 declared without ripeness → NaN and never ripe; below threshold → unripe
    d = postprocess(out, SIZE, [lb], no_ripeness_classes=(0,))[0]
    assert np.isnan(d.ripeness[0]) and d.ripe.tolist() == [False]
    assert postprocess(out, SIZE, [lb], ripe_threshold=0.95)[0].ripe.tolist() == [False]


def test_det_outputs_have_no_masks_and_nan_ripeness():
    out = _outputs_with_box(5, [1, 1, 1, 1])
    det = {k: out[k] for k in ("box_logits", "cls_logits")}
    d = postprocess(det, SIZE)[0]
    assert d.masks is None and np.isnan(d.ripeness).all() and len(d) == 1
    # anchor 5: stride-8 cell (5, 0), centre (44, 4); 8 px each side, top clipped to the image
    np.testing.assert_allclose(d.boxes[0], [36, 0, 52, 12])


def _grid_sample_masks(coeffs, protos, boxes, input_size, lb):
    """The reference: the mask logits sampled with ``F.grid_sample`` at every original pixel's
    centre through the letterbox, over the whole frame, thresholded, then cropped by crop_mask."""
    import torch.nn.functional as F

    from harvest.srrnet.ops import crop_mask

    (hin, win), (h0, w0) = input_size, lb.orig_size
    xs = ((torch.arange(w0) + 0.5) * lb.scale[0] + lb.pad[0]) * (2 / win) - 1
    ys = ((torch.arange(h0) + 0.5) * lb.scale[1] + lb.pad[1]) * (2 / hin) - 1
    grid = torch.stack(torch.meshgrid(ys, xs, indexing="ij")[::-1], -1)[None]
    logits = torch.einsum("nk,khw->nhw", coeffs, protos)[:, None]
    full = F.grid_sample(logits, grid.expand(len(coeffs), -1, -1, -1), mode="bilinear", padding_mode="border",
                         align_corners=False)[:, 0]
    return crop_mask((full > 0).to(torch.uint8), boxes).bool()


def test_assemble_masks_equals_full_image_sampling_cropped_to_the_box():
    """Sampling only inside each box gives exactly the full-image masks cropped by crop_mask."""
    from harvest.srrnet.postprocess import Letterbox, assemble_masks

    g = torch.Generator().manual_seed(0)
    coeffs, protos = torch.randn(7, 32, generator=g), torch.randn(32, 16, 16, generator=g)
    lb = Letterbox(scale=(0.5, 0.5), pad=(0.0, 8.0), orig_size=(96, 128))  # 128x96 image in a 64x64 input
    xy = torch.rand(7, 2, generator=g) * torch.tensor([110.0, 80.0])
    boxes = torch.cat([xy - 3.3, xy + torch.rand(7, 2, generator=g) * 40 + 1], 1)
    boxes[0] = torch.tensor([-5.0, -5.0, 200.0, 200.0])  # beyond the image
    boxes[1] = torch.tensor([10.2, 10.7, 10.4, 10.9])    # no pixel centre inside
    got = assemble_masks(coeffs, protos, boxes, (64, 64), lb)
    assert torch.equal(got, _grid_sample_masks(coeffs, protos, boxes, (64, 64), lb))
    assert not got[1].any()


def test_assemble_masks_matches_grid_sample_at_an_odd_letterbox_scale():
    """A 200×150 frame in a 96×96 input (scale 0.48, pad top 12): the separable resampling of each
    box's prototype crop equals grid_sample over the whole frame, cropped to the box."""
    from harvest.srrnet.postprocess import Letterbox, assemble_masks

    g = torch.Generator().manual_seed(1)
    coeffs, protos = torch.randn(12, 32, generator=g), torch.randn(32, 24, 24, generator=g)
    lb = Letterbox(scale=(0.48, 0.48), pad=(0.0, 12.0), orig_size=(150, 200))
    xy = torch.rand(12, 2, generator=g) * torch.tensor([190.0, 140.0])
    boxes = torch.cat([xy, xy + torch.rand(12, 2, generator=g) * 90 + 2], 1)
    got = assemble_masks(coeffs, protos, boxes, (96, 96), lb)
    assert got.any(1).any(1).sum() >= 10  # most boxes hold mask pixels: the comparison is not of empty masks
    assert torch.equal(got, _grid_sample_masks(coeffs, protos, boxes, (96, 96), lb))
