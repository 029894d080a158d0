"""SRR-Net loss: ~0 on a perfect prediction, finite without targets, ripeness masking, parts per variant."""

import math

import pytest
import torch

from harvest.engine.config import default_config
from harvest.srrnet.loss import SRRLoss, pad_targets
from harvest.srrnet.model import SRRNet
from harvest.srrnet.ops import make_anchors

SIZE = (64, 64)
GT_BOX = torch.tensor([4.0, 4.0, 36.0, 28.0])  # stride-8 grid [0.5, 0.5, 4.5, 3.5]: integer distances


def _targets(ripeness=0.7, cls=0, masks_res=(16, 16)):
    masks = torch.zeros(1, *masks_res, dtype=torch.uint8)
    masks[0, 1:7, 1:9] = 1  # the box at stride 4: a rectangular instance
    return {"images": torch.zeros(2, 3, *SIZE), "batch_idx": torch.tensor([0]), "classes": torch.tensor([cls]),
            "boxes": GT_BOX[None].clone(), "ripeness": torch.tensor([ripeness]), "masks": masks}


def _perfect_outputs(cls=0, ripeness=0.7):
    """Outputs that predict exactly the targets of ``_targets`` for a batch of 2 (image 1 empty)."""
    points, stride = make_anchors(SIZE)
    a = points.shape[0]
    box_logits = torch.full((2, a, 4, 16), -200.0)
    box_logits[..., 0] = 200.0  # distance 0: degenerate boxes (IoU 0) everywhere ...
    cls_logits = torch.full((2, a, 2), -30.0)
    grid = GT_BOX / 8
    for i in range(64):  # ... except the stride-8 anchors inside the GT, which predict it exactly
        x, y = points[i]
        if grid[0] < x < grid[2] and grid[1] < y < grid[3]:
            dist = torch.stack((x - grid[0], y - grid[1], grid[2] - x, grid[3] - y)).round().long()
            box_logits[0, i] = -200.0
            box_logits[0, i, torch.arange(4), dist] = 200.0
            cls_logits[0, i, cls] = 30.0
    protos = torch.full((2, 32, 16, 16), -30.0)
    protos[:, 0, 1:7, 1:9] = 30.0
    coeffs = torch.zeros(2, a, 32)
    coeffs[..., 0] = 1.0
    return {"box_logits": box_logits.view(2, a, 64), "cls_logits": cls_logits, "mask_coeffs": coeffs,
            "protos": protos, "ripeness": torch.full((2, a, 1), ripeness)}


def test_pad_targets_groups_by_image():
    t = {"batch_idx": torch.tensor([1, 0, 1]), "classes": torch.tensor([5, 6, 7]),
         "boxes": torch.arange(12.0).view(3, 4)}
    p = pad_targets(t, 3)
    assert p.labels.tolist() == [[6, 0], [5, 7], [0, 0]]
    assert p.valid.tolist() == [[True, False], [True, True], [False, False]]
    assert p.index.tolist()[:2] == [[1, 0], [0, 2]]


def test_perfect_prediction_gives_near_zero_loss():
    loss = SRRLoss(2, "srr")
    parts = loss(_perfect_outputs(), _targets())
    assert set(parts) == {"loss", "box", "cls", "dfl", "mask", "ripeness"}
    for key, value in parts.items():
        assert float(value) < 1e-3, (key, float(value))


def test_mask_targets_at_input_resolution_are_downsampled():
    t = _targets(masks_res=SIZE)
    t["masks"][0, 4:28, 4:36] = 1
    parts = SRRLoss(2, "srr")(_perfect_outputs(), t)
    assert float(parts["mask"]) < 1e-3


def test_imperfect_prediction_costs_more():
    out = _perfect_outputs()
    out["ripeness"] = out["ripeness"] - 0.2
    out["protos"] = -out["protos"]
    parts = SRRLoss(2, "srr")(out, _targets())
    assert float(parts["ripeness"]) == pytest.approx(5.0 * 0.2, abs=1e-4)  # gain 5 × L1 0.2
    assert float(parts["mask"]) > 1.0
    assert float(parts["loss"]) == pytest.approx(2 * sum(float(parts[k]) for k in parts if k != "loss"), rel=1e-4)


@pytest.mark.parametrize("ripeness, skip", [(float("nan"), ()), (0.3, (1,))])
def test_ripeness_never_learnt_for_unknown_or_hand(ripeness, skip):
    out = _perfect_outputs(cls=1, ripeness=0.9)
    parts = SRRLoss(2, "srr", no_ripeness_classes=skip)(out, _targets(ripeness=ripeness, cls=1))
    assert float(parts["ripeness"]) == 0.0


def test_no_targets_is_finite_and_reaches_every_parameter():
    model = SRRNet(2, "n", "srr")
    images = torch.rand(2, 3, 64, 64)
    empty = {"images": images, "batch_idx": torch.zeros(0, dtype=torch.long),
             "classes": torch.zeros(0, dtype=torch.long), "boxes": torch.zeros(0, 4), "ripeness": torch.zeros(0),
             "masks": torch.zeros(0, 16, 16, dtype=torch.uint8)}
    parts = SRRLoss(2, "srr")(model(images), empty)
    assert all(math.isfinite(float(v.detach())) for v in parts.values())
    assert float(parts["box"]) == float(parts["mask"]) == float(parts["ripeness"]) == 0.0
    assert float(parts["cls"]) > 0
    parts["loss"].backward()
    assert all(p.grad is not None for p in model.parameters() if p.requires_grad)


@pytest.mark.parametrize("dtype, rel", [(torch.float16, 0.03), (torch.bfloat16, 0.1)])  # bf16: 8-bit mantissa
def test_loss_under_autocast_is_float32_and_close_to_full_precision(dtype, rel):
    """Mixed precision (train.amp on CUDA runs float16 autocast): the network runs in low precision,
    the loss comes out float32 and finite with targets present, near the float32 value, and every
    parameter gets a finite gradient. Run with CPU autocast, as no GPU is available to the tests."""
    torch.manual_seed(0)
    model = SRRNet(2, "n", "srr")
    targets = _targets()
    targets["images"] = torch.rand(2, 3, *SIZE)
    criterion = SRRLoss(2, "srr")
    full = criterion(model(targets["images"]), targets)
    with torch.autocast("cpu", dtype=dtype):
        outputs = model(targets["images"])
        parts = criterion(outputs, targets)
    assert outputs["cls_logits"].dtype == dtype
    assert all(v.dtype == torch.float32 and math.isfinite(float(v.detach())) for v in parts.values())
    assert float(parts["loss"]) == pytest.approx(float(full["loss"]), rel=rel)
    parts["loss"].backward()
    grads = [p.grad for p in model.parameters() if p.requires_grad]
    assert all(g is not None and bool(torch.isfinite(g).all()) for g in grads)


@pytest.mark.parametrize("variant, keys", [("det", {"loss", "box", "cls", "dfl"}),
                                           ("seg", {"loss", "box", "cls", "dfl", "mask"})])
def test_parts_per_variant(variant, keys):
    out = {k: v for k, v in _perfect_outputs().items()
           if k in ("box_logits", "cls_logits") or (variant == "seg" and k in ("mask_coeffs", "protos"))}
    parts = SRRLoss(2, variant)(out, _targets())
    assert set(parts) == keys and float(parts["loss"]) < 1e-3


def test_from_config_reads_gains():
    cfg = default_config("srrnet")
    loss = SRRLoss.from_config(cfg, 2, "srr")
    assert loss.gains == {"box": 7.5, "cls": 0.5, "dfl": 1.5, "l1": 1.5, "mask": 7.5, "ripeness": cfg["loss"]["ripeness"],
                          "semantic": 7.5}
    assert (loss.topk, loss.alpha, loss.beta) == (10, 0.5, 6.0)
