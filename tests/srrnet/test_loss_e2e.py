"""The end-to-end (YOLO26) loss: ProgLoss schedule, semantic targets and loss, branches, learning."""

import math

import pytest
import torch

from harvest.srrnet.assign import task_aligned_assign
from harvest.srrnet.loss import SRRLoss, pad_targets
from harvest.srrnet.loss_e2e import E2ELoss, bce_dice_loss, one_to_many_weight, semantic_targets
from harvest.srrnet.metrics import DetectionEvaluator
from harvest.srrnet.model26 import SRRNet26
from harvest.srrnet.ops import dist2bbox
from harvest.srrnet.postprocess import postprocess

from test_model_learns import SIZE, draw_batch, flip


def test_one_to_many_weight_falls_linearly_per_epoch():
    assert one_to_many_weight(0, 10) == pytest.approx(0.8)
    assert one_to_many_weight(9, 10) == pytest.approx(0.1)
    assert one_to_many_weight(3, 8) == pytest.approx(0.8 - 0.7 * 3 / 7)
    weights = [one_to_many_weight(e, 25) for e in range(25)]
    assert all(a > b for a, b in zip(weights, weights[1:]))
    assert one_to_many_weight(0, 1) == pytest.approx(0.8)  # a 1-epoch run stays at the start
    assert one_to_many_weight(30, 10) == pytest.approx(0.1)  # past the end: the final weight


def test_semantic_targets_smallest_instance_wins_and_uncovered_is_zero():
    masks = torch.zeros(3, 8, 8)
    masks[0, :6, :6] = 1  # image 0, class 0, large
    masks[1, 2:4, 2:4] = 1  # image 0, class 1, small, on top of the large one
    masks[2, 4:, 4:] = 1  # image 1, class 1
    t = semantic_targets(masks, torch.tensor([0, 1, 1]), torch.tensor([0, 0, 1]), 2, 2, (8, 8))
    assert t.shape == (2, 2, 8, 8)
    assert t[0, 1, 2:4, 2:4].eq(1).all() and t[0, 0, 2:4, 2:4].eq(0).all()  # the small instance wins
    assert t[0, 0].sum() == 36 - 4 and t[0, 1].sum() == 4
    assert t[0, :, 6:, 6:].sum() == 0 and t[1, 0].sum() == 0 and t[1, 1].sum() == 16
    # at half resolution the masks are area-resized, then thresholded
    assert semantic_targets(masks, torch.tensor([0, 1, 1]), torch.tensor([0, 0, 1]), 2, 2, (4, 4))[1, 1].sum() == 4


def test_bce_dice_by_hand():
    # p = 0.5 everywhere on a 2×2 map whose target is all 1: BCE ln 2, Dice 1 − (2·2 + 1)/(2 + 4 + 1) = 2/7
    value = bce_dice_loss(torch.zeros(1, 1, 2, 2), torch.ones(1, 1, 2, 2))
    assert float(value) == pytest.approx(0.5 * math.log(2) + 0.5 * 2 / 7, rel=1e-6)
    # an absent class predicted absent costs (almost) nothing
    assert float(bce_dice_loss(torch.full((1, 1, 4, 4), -20.0), torch.zeros(1, 1, 4, 4))) < 1e-6


def _outputs(b=2, a=84, c=2, nm=4, requires_grad=True):
    """Random outputs in the model26 interface for a 64×64 input (84 anchors)."""
    g = torch.Generator().manual_seed(0)
    shapes = {"box_logits": (b, a, 4), "cls_logits": (b, a, c), "mask_coeffs": (b, a, nm), "protos": (b, nm, 16, 16),
              "ripeness": (b, a, 1), "semantic": (b, c, 8, 8)}
    out = {}
    for key, shape in shapes.items():
        out[key] = torch.rand(shape, generator=g)
        if key != "protos" and key != "semantic":
            out["o2o_" + key] = torch.rand(shape, generator=g)
    out["box_logits"] = out["box_logits"] * 3
    out["o2o_box_logits"] = out["o2o_box_logits"] * 3
    return {k: v.requires_grad_(requires_grad) for k, v in out.items()}


def _targets():
    _, targets = draw_batch()
    keep = targets["batch_idx"] < 2
    return {k: (v[keep] if k != "images" else v[:2]) for k, v in targets.items()}


@pytest.mark.parametrize("variant,parts", [
    ("srr", {"box", "cls", "l1", "mask", "ripeness", "semantic"}),
    ("seg", {"box", "cls", "l1", "mask", "semantic"}),
    ("det", {"box", "cls", "l1"}),
])
@pytest.mark.parametrize("mask_assign", [False, True], ids=["box-assign", "mask-assign"])
def test_parts_present_finite_and_summing_to_the_total(variant, parts, mask_assign):
    loss = E2ELoss(SRRLoss(2, variant, reg_max=1, no_ripeness_classes=(1,), mask_assign=mask_assign), epochs=10)
    out = loss(_outputs(), _targets(), epoch=3)
    assert set(out) == {"loss"} | parts | {"o2o", "o2m_weight"}
    assert all(bool(torch.isfinite(v)) for v in out.values())
    assert float(out["loss"].detach()) == pytest.approx(2 * sum(float(out[k]) for k in parts), rel=1e-5)
    assert float(out["o2m_weight"]) == pytest.approx(one_to_many_weight(3, 10))


def test_constant_ripeness_weighting_keeps_both_branches_at_full_gain():
    """loss.ripeness_weighting constant: the ripeness part is gain·(o2m + o2o) in every epoch, the
    gradient reaching the one-to-many ripeness does not fall with ProgLoss; the other parts do."""
    base = SRRLoss(2, "srr", reg_max=1, no_ripeness_classes=(1,))
    grads = {}
    for weighting in ("progloss", "constant"):
        for epoch in (0, 9):
            outputs = _outputs()
            out = E2ELoss(base, epochs=10, ripeness_weighting=weighting)(outputs, _targets(), epoch=epoch)
            out["loss"].backward()
            grads[weighting, epoch] = float(outputs["ripeness"].grad.abs().sum())
            if weighting == "constant":
                prog = E2ELoss(base, epochs=10, ripeness_weighting="progloss")(_outputs(), _targets(), epoch=epoch)
                assert float(out["box"]) == pytest.approx(float(prog["box"]))  # only ripeness changes
    assert grads["constant", 0] == pytest.approx(grads["constant", 9]) and grads["constant", 0] > 0
    assert grads["progloss", 9] == pytest.approx(grads["progloss", 0] * 0.1 / 0.8, rel=1e-5)
    with pytest.raises(ValueError, match="ripeness_weighting"):
        E2ELoss(base, epochs=10, ripeness_weighting="other")


def test_family_defaults_from_the_config():
    from harvest.engine.config import default_config

    cfg = default_config("srrnet")
    yolo11 = SRRLoss.from_config(cfg, 2, "seg")
    assert (yolo11.min_box_side, yolo11.mask_assign, yolo11.overlap, yolo11.reg_max) == (0.0, False, "ciou", 16)
    cfg["model"]["arch"] = "yolo26"
    e2e = E2ELoss.from_config(cfg, 2, "seg")
    assert (e2e.base.min_box_side, e2e.base.mask_assign, e2e.base.reg_max) == (16.0, True, 1)
    assert (e2e.topk_o2o, e2e.topk2_o2o, e2e.o2m_start, e2e.o2m_end, e2e.epochs) == (7, 1, 0.8, 0.1, 100)
    assert not E2ELoss.from_config(cfg, 2, "det").base.mask_assign  # no masks to score
    cfg["loss"]["min_box_side"], cfg["loss"]["mask_assign"] = 0, False  # explicit values win
    e2e = E2ELoss.from_config(cfg, 2, "seg")
    assert (e2e.base.min_box_side, e2e.base.mask_assign) == (0.0, False)


def test_one_to_one_branch_does_not_train_the_prototypes():
    """With the one-to-many weight at 0 only the one-to-one parts count: their mask loss reads
    protos.detach() (YOLO26), so the prototypes get no gradient while the o2o coefficients do."""
    outputs = _outputs()
    loss = E2ELoss(SRRLoss(2, "seg", reg_max=1), epochs=2, o2m_start=0.0, o2m_end=0.0)
    loss(outputs, _targets())["loss"].backward()
    assert outputs["protos"].grad is None or float(outputs["protos"].grad.abs().sum()) == 0.0
    assert float(outputs["o2o_mask_coeffs"].grad.abs().sum()) > 0
    assert outputs["mask_coeffs"].grad is None or float(outputs["mask_coeffs"].grad.abs().sum()) == 0.0


def test_one_to_one_assignment_keeps_one_anchor_per_object():
    """Top-k 7 then 1 (YOLO26's one-to-one setting): every GT keeps at most one positive anchor."""
    outputs, targets = _outputs(requires_grad=False), _targets()
    points, stride = SRRLoss(2, "det", reg_max=1).anchors(outputs, (64, 64))
    gt = pad_targets(targets, 2)
    pred = dist2bbox(outputs["o2o_box_logits"], points) * stride
    a = task_aligned_assign(outputs["o2o_cls_logits"].sigmoid(), pred, points * stride, gt.labels, gt.boxes, gt.valid,
                            topk=7, topk2=1, min_box_side=16.0)
    per_gt = torch.stack([torch.bincount(a.gt_index[i][a.fg_mask[i]], minlength=gt.valid.shape[1]) for i in range(2)])
    assert bool((per_gt <= 1).all()) and int(per_gt.sum()) >= 1


def test_loss_falls_when_overfitting_two_images():
    """srrnet26_n (srr) on 2 images of 64 px: the loss halves within 25 AdamW steps."""
    torch.manual_seed(0)
    images, targets = draw_batch()
    keep = targets["batch_idx"] < 2
    targets = {k: (v[keep] if k != "images" else v[:2]) for k, v in targets.items()}
    images = images[:2]
    model = SRRNet26(2, "n", "srr")
    criterion = E2ELoss(SRRLoss(2, "srr", reg_max=1, no_ripeness_classes=(1,), min_box_side=16.0), epochs=4)
    optimiser = torch.optim.AdamW(model.parameters(), lr=2e-3, weight_decay=0.0)
    model.train()
    history = []
    for step in range(25):
        parts = criterion(model(images), targets, epoch=step // 7)
        optimiser.zero_grad()
        parts["loss"].backward()
        torch.nn.utils.clip_grad_norm_(model.parameters(), 10.0)
        optimiser.step()
        history.append({k: float(v.detach()) for k, v in parts.items()})
    assert all(math.isfinite(h["loss"]) for h in history)
    first, last = history[0], history[-5:]
    mean_last = sum(h["loss"] for h in last) / len(last)
    assert mean_last < 0.5 * first["loss"], (first["loss"], mean_last)
    # both branches learn: the one-to-one sum falls too
    assert sum(h["o2o"] for h in last) / len(last) < 0.7 * first["o2o"]


@pytest.mark.slow
def test_yolo26_overfits_four_images_nms_free():
    """srrnet26_n (srr) trained on the 4 images of the YOLO11 overfit test with the end-to-end loss
    (ProgLoss over 10 pseudo-epochs) finds them again without NMS: train-set box mAP50 ≥ 0.8 from the
    one-to-one head's top-k in eval mode. (Measured: box mAP50 1.0, mAP50-95 0.875.)"""
    torch.manual_seed(0)
    torch.set_num_threads(1)
    images, targets = draw_batch()
    model = SRRNet26(2, "n", "srr")
    iterations = 300
    criterion = E2ELoss(SRRLoss(2, "srr", reg_max=1, no_ripeness_classes=(1,), min_box_side=16.0), epochs=10)
    optimiser = torch.optim.AdamW(model.parameters(), lr=2e-3, weight_decay=0.0)
    model.train()
    for step in range(iterations):
        batch_images, batch_targets = flip(images, targets, torch.rand(images.shape[0]) < 0.5)
        parts = criterion(model(batch_images), batch_targets, epoch=step * 10 // iterations)
        optimiser.zero_grad()
        parts["loss"].backward()
        torch.nn.utils.clip_grad_norm_(model.parameters(), 10.0)
        optimiser.step()
    model.eval()
    with torch.no_grad():
        dets = postprocess(model(images), (SIZE, SIZE), conf=0.001)
    evaluator = DetectionEvaluator(2, ["strawberry", "hand"])
    for b, d in enumerate(dets):
        rows = targets["batch_idx"] == b
        evaluator.add(b, {"boxes": targets["boxes"][rows], "classes": targets["classes"][rows]},
                      {"boxes": d.boxes, "scores": d.scores, "classes": d.classes})
    box = evaluator.compute()["all"]["box"]
    assert box["mAP50"] >= 0.8, box
