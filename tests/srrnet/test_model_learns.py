"""Sanity check that SRR-Net learns: overfit 4 tiny synthetic images drawn with cv2 (slow)."""

import cv2
import numpy as np
import pytest
import torch

from harvest.srrnet.loss import SRRLoss
from harvest.srrnet.metrics import box_iou
from harvest.srrnet.model import SRRNet
from harvest.srrnet.postprocess import postprocess

SIZE = 64


def draw_batch(seed: int = 0):
    """4 images of 64×64: a strawberry (class 0, a disc coloured from green to red by its ripeness)
    and a grey gripper bar (class 1, no ripeness) each. Returns images (4, 3, 64, 64) in [0, 1] and
    targets in the collate's layout (masks at stride 4)."""
    rng = np.random.default_rng(seed)
    images, batch_idx, classes, boxes, ripeness, masks = [], [], [], [], [], []
    for b, ripe in enumerate([0.1, 0.4, 0.7, 1.0]):
        img = np.full((SIZE, SIZE, 3), (40, 90, 40), np.uint8)  # leafy background
        berry = np.zeros((SIZE, SIZE), np.uint8)
        centre = (18 + 26 * (b % 2), 18 + 18 * (b // 2))
        cv2.circle(img, centre, 9, (int(60 + 190 * ripe), int(200 - 170 * ripe), 30), -1)
        cv2.circle(berry, centre, 9, 1, -1)
        hand = np.zeros((SIZE, SIZE), np.uint8)
        x0 = int(rng.integers(4, 20))
        cv2.rectangle(img, (x0, 48), (x0 + 36, 60), (150, 150, 150), -1)
        cv2.rectangle(hand, (x0, 48), (x0 + 36, 60), 1, -1)
        for cls, mask, value in ((0, berry, ripe), (1, hand, float("nan"))):
            ys, xs = np.nonzero(mask)
            boxes.append([xs.min(), ys.min(), xs.max() + 1, ys.max() + 1])
            batch_idx.append(b)
            classes.append(cls)
            ripeness.append(value)
            masks.append(cv2.resize(mask, (SIZE // 4, SIZE // 4), interpolation=cv2.INTER_NEAREST))
        images.append(img)
    images = torch.from_numpy(np.stack(images)).permute(0, 3, 1, 2).float() / 255
    targets = {"images": images, "batch_idx": torch.tensor(batch_idx), "classes": torch.tensor(classes),
               "boxes": torch.tensor(boxes, dtype=torch.float32),
               "ripeness": torch.tensor(ripeness, dtype=torch.float32), "masks": torch.from_numpy(np.stack(masks))}
    return images, targets


def flip(images, targets, flags):
    """Mirror the images whose ``flags`` (B,) bool are set left-right, with their boxes and masks."""
    images = torch.where(flags[:, None, None, None], images.flip(-1), images)
    inst = flags[targets["batch_idx"]]
    boxes = targets["boxes"].clone()
    width = images.shape[-1]
    boxes[inst, 0], boxes[inst, 2] = width - targets["boxes"][inst, 2], width - targets["boxes"][inst, 0]
    masks = torch.where(inst[:, None, None], targets["masks"].flip(-1), targets["masks"])
    return images, {**targets, "images": images, "boxes": boxes, "masks": masks}


def overfit(iterations: int = 150, seed: int = 0):
    """Train srrnet_n (srr) on the 4 images with random left-right flips (as training augments;
    without them 4 images let the net key on context and learn some images only late).
    Returns (per-iteration loss parts, model, images, targets)."""
    torch.manual_seed(seed)
    images, targets = draw_batch(seed)
    model = SRRNet(2, "n", "srr")
    criterion = SRRLoss(2, "srr", no_ripeness_classes=(1,))
    optimiser = torch.optim.AdamW(model.parameters(), lr=2e-3, weight_decay=0.0)
    history = []
    model.train()
    for _ in range(iterations):
        batch_images, batch_targets = flip(images, targets, torch.rand(images.shape[0]) < 0.5)
        parts = criterion(model(batch_images), batch_targets)
        optimiser.zero_grad()
        parts["loss"].backward()
        torch.nn.utils.clip_grad_norm_(model.parameters(), 10.0)
        optimiser.step()
        history.append({k: float(v.detach()) for k, v in parts.items()})
    return history, model, images, targets


@pytest.mark.slow
def test_overfits_four_images():
    """The loss falls by more than 4x in 300 iterations and the eval-mode model finds the gripper in
    every image and at least one strawberry. (Measured: loss 43.8 → 6.1, strawberries found in 3
    of 4 images; after 150 iterations, 43.8 → 8.7, the eval-mode scores still lag the train-mode
    ones, whose BatchNorm statistics are the batch's, and a gripper is missed. The small strawberries
    pick up slowly because the task-aligned weights start near IoU⁶ of the initial, image-sized
    boxes, so each instance learns only once one of its anchors gets a usable box.)"""
    torch.set_num_threads(1)
    history, model, images, targets = overfit(300)
    first = np.mean([h["loss"] for h in history[:5]])
    last = np.mean([h["loss"] for h in history[-5:]])
    assert last < 0.25 * first, (first, last)
    model.eval()
    with torch.no_grad():
        dets = postprocess(model(images), (SIZE, SIZE), conf=0.3)
    strawberries = 0
    for b, d in enumerate(dets):
        gt_boxes = targets["boxes"][targets["batch_idx"] == b].numpy()  # [strawberry, hand]
        hands = d.boxes[d.classes == 1]
        assert len(hands) and box_iou(hands[:1], gt_boxes[1:])[0, 0] > 0.5
        found = d.boxes[d.classes == 0]
        strawberries += int(len(found) > 0 and box_iou(found[:1], gt_boxes[:1])[0, 0] > 0.5)
    assert strawberries >= 1
