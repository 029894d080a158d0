"""CI proves learning: each model, trained briefly on a tiny easy set, must reach a figure it can
only reach by learning (chance is far below each threshold). Fast enough for ``make test``."""

import sys
from pathlib import Path

import cv2
import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parent / "srrnet"))

from test_model_learns import SIZE, overfit  # noqa: E402

from harvest.engine.batchnorm import recalibrate_batchnorm  # noqa: E402
from harvest.srrnet.metrics import DetectionEvaluator  # noqa: E402
from harvest.srrnet.postprocess import postprocess  # noqa: E402


def test_srrnet_overfits_four_images():
    """300 steps on four 64 px images (a strawberry and a gripper each): train-set box mAP50 >= 0.8
    after the BatchNorm statistics are recomputed on the images (the untrained network scores ~0).
    Measured on an Intel Xeon: 0.88 after 100 steps, 1.00 after 200; on an AMD EPYC the small
    strawberries learn later (strawberry AP50 0.505 after 120 and 200 steps, 0.752 after 300; hand 1.0),
    so mean 0.876 at 300 — the step count leaves room on both."""
    torch.set_num_threads(1)
    _, model, images, targets = overfit(300)
    recalibrate_batchnorm(model, [(images,)], torch.device("cpu"), len(images))
    model.eval()
    with torch.no_grad():
        detections = postprocess(model(images), (SIZE, SIZE), conf=0.001)
    evaluator = DetectionEvaluator(2, ["strawberry", "hand"])
    for b, det in enumerate(detections):
        here = targets["batch_idx"] == b
        pred = {k: v for k, v in det.as_prediction().items() if k in ("boxes", "scores", "classes")}
        evaluator.add(b, {"boxes": targets["boxes"][here], "classes": targets["classes"][here]}, pred)
    results = evaluator.compute()
    assert results["all"]["box"]["mAP50"] >= 0.8, results


def _easy_grasp_set(root: Path, per_class: int) -> Path:
    """Micro-camera-like 48 px frames: a red disc (0 ripe held), nothing (1 empty), a green disc
    (2 unripe held), at random positions and sizes on a noisy grey chamber wall."""
    rng = np.random.default_rng(0)
    colours = {0: (40, 40, 200), 2: (60, 190, 60)}  # BGR
    for split, n in (("train", per_class), ("val", per_class // 2)):
        for label in (0, 1, 2):
            folder = root / split / str(label)
            folder.mkdir(parents=True)
            for i in range(n):
                img = np.clip(rng.normal(150, 20, (48, 48, 3)), 0, 255).astype(np.uint8)
                if label != 1:
                    centre = tuple(int(v) for v in rng.integers(14, 34, 2))
                    cv2.circle(img, centre, int(rng.integers(8, 14)), colours[label], -1)
                cv2.imwrite(str(folder / f"{i}.png"), img)
    return root


def test_grasp_classifier_learns_an_easy_set(tmp_path):
    """MobileNetV3-Small from scratch, 8 epochs on 60 frames: validation accuracy >= 0.9 (chance 0.33)."""
    from harvest.classifiers.train_grasp import train_grasp

    torch.set_num_threads(1)
    data = _easy_grasp_set(tmp_path / "grasp", per_class=20)
    result = train_grasp(data, epochs=8, imgsz=48, batch=12, seed=0, out=tmp_path / "run", device="cpu")
    assert result["metrics"]["accuracy"] >= 0.9, result["metrics"]


def _separable_slip_csv(path: Path, sequences: int = 60) -> Path:
    """SlipData whose state is visible in every frame: episodes that stay in one state each, the
    fruit big and centred (normal), shrinking and sliding down (slipping) or gone (slipped)."""
    from harvest.datasets.slip import COLUMNS

    rng = np.random.default_rng(0)
    lines = [",".join(COLUMNS)]
    for s in range(sequences):
        label = s % 3
        for t in range(int(rng.integers(12, 18))):
            area, y = {0: (0.45, 0.5), 1: (0.25 - 0.01 * t, 0.65 + 0.01 * t), 2: (0.0, 0.0)}[label]
            area = max(area + rng.normal(0, 0.01), 0.0) if label != 2 else 0.0
            background = 0.3 + (0.45 - area) * 0.9
            w, h, x = (0.6, 0.7, 0.5) if label != 2 else (0.0, 0.0, 0.0)
            lines.append(f"ep{s},{t},{area:.4f},{1 - area - background:.4f},{background:.4f},"
                         f"{w:.4f},{h:.4f},{x:.4f},{y:.4f},{label}")
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    return path


def test_slip_lstm_learns_a_separable_set(tmp_path):
    """The paper's LSTM on 60 episodes whose state shows in every frame: validation macro-F1 >= 0.9
    after 15 epochs (a constant prediction scores <= 0.33)."""
    from harvest.classifiers.train_slip import train_slip

    torch.set_num_threads(1)
    csv_path = _separable_slip_csv(tmp_path / "slip.csv")
    result = train_slip(csv_path, out=tmp_path / "run", epochs=15, seed=0, device="cpu", log=lambda *_: None)
    assert result["best_fitness"] >= 0.9, result["metrics"]
