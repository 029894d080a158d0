"""NMS-free post-processing of the end-to-end (YOLO26) SRR-Net: top-k cases by hand, masks and
ripeness read at the same indices, unfused outputs use the one-to-one head; predict/eval CLI."""

import json

import cv2
import numpy as np
import pytest
import torch

from harvest.srrnet.ops import make_anchors
from harvest.srrnet.postprocess import one_to_one, postprocess, topk_select

from e2e_models import e2e_checkpoint
from harvest_cli import run_harvest


def test_topk_over_anchors_then_classes_by_hand():
    scores = torch.tensor([[[0.9, 0.8], [0.1, 0.2], [0.7, 0.05], [0.3, 0.6]]])  # (1, 4 anchors, 2 classes)
    score, cls, anchor = topk_select(scores, max_det=3)
    # anchors by best class: 0 (0.9), 2 (0.7), 3 (0.6); anchor 1 (best 0.2) is out, so its 0.2 never
    # competes; the top 3 of those anchors' 6 scores: (a0, c0), (a0, c1), (a2, c0) — a0 gives two classes
    torch.testing.assert_close(score, torch.tensor([[0.9, 0.8, 0.7]]))
    assert cls.tolist() == [[0, 1, 0]] and anchor.tolist() == [[0, 0, 2]]
    assert cls.dtype == anchor.dtype == torch.int64


def test_topk_takes_at_most_the_anchor_count_and_works_per_image():
    scores = torch.rand(3, 5, 4)
    score, cls, anchor = topk_select(scores, max_det=300)
    assert score.shape == cls.shape == anchor.shape == (3, 5)
    for b in range(3):
        torch.testing.assert_close(score[b], scores[b][anchor[b], cls[b]])
        assert torch.all(score[b][:-1] >= score[b][1:])
    assert torch.all(score[:, 0] == scores.flatten(1).amax(1))


def _e2e_outputs(size=(64, 64), hits=(), o2o=True, distances=(1.0, 1.0, 1.0, 1.0)):
    """Raw end-to-end outputs (reg_max 1): every anchor a box of ``distances`` stride units around
    its centre, score ~0 except ``hits`` = [(anchor, class, score)]; ripeness = anchor index / 1000,
    mask coefficient 0 = 1 on a constant-1 prototype (a full mask inside each box)."""
    anchors = make_anchors(size)[0].shape[0]
    cls = torch.full((1, anchors, 2), -20.0)
    for a, c, s in hits:
        cls[0, a, c] = float(np.log(s / (1 - s)))
    out = {"box_logits": torch.tensor(distances).repeat(1, anchors, 1), "cls_logits": cls,
           "mask_coeffs": torch.zeros(1, anchors, 32), "protos": torch.zeros(1, 32, size[0] // 4, size[1] // 4),
           "ripeness": (torch.arange(anchors, dtype=torch.float32) / 1000).view(1, anchors, 1)}
    out["mask_coeffs"][..., 0] = 1.0
    out["protos"][:, 0] = 1.0
    if o2o:  # unfused layout: the one-to-many outputs are noise that must not be used
        noisy = {f"o2o_{k}": v for k, v in out.items() if k != "protos"}
        out = {"box_logits": torch.randn_like(out["box_logits"]), "cls_logits": torch.randn_like(cls) + 3,
               "mask_coeffs": torch.randn_like(out["mask_coeffs"]), "protos": out["protos"],
               "ripeness": torch.rand_like(out["ripeness"]), **noisy}
    return out


@pytest.mark.parametrize("o2o", [False, True])
def test_overlapping_detections_survive_without_nms_with_their_own_ripeness_and_masks(o2o):
    # anchors 0 and 1 (stride-8 cells (0, 0) and (1, 0)) overlap with IoU 0.33 at distances 1;
    # NMS at 0.3 would drop one, the one-to-one head's top-k keeps both
    outputs = _e2e_outputs(hits=[(0, 0, 0.9), (1, 0, 0.8), (5, 1, 0.1)], o2o=o2o)
    (det,) = postprocess(outputs, (64, 64), conf=0.25, iou=0.3)
    assert det.classes.tolist() == [0, 0]
    np.testing.assert_allclose(det.scores, [0.9, 0.8], rtol=1e-5)
    np.testing.assert_allclose(det.boxes, [[0, 0, 12, 12], [4, 0, 20, 12]], atol=1e-4)  # clipped at 0
    np.testing.assert_allclose(det.ripeness, [0.0, 0.001], atol=1e-6)  # the anchors' own values
    assert det.masks.shape == (2, 64, 64)
    assert det.masks[0, :12, :12].all() and not det.masks[0, :, 12:].any()
    assert det.masks[1, :12, 4:20].all() and not det.masks[1, :, :4].any()
    # the YOLO11 path (NMS) on the same per-anchor numbers keeps only one of the two
    plain = one_to_one(outputs)
    (nms_det,) = postprocess(plain, (64, 64), conf=0.25, iou=0.3, end2end=False, reg_max=1)
    assert len(nms_det) == 1


def test_conf_applies_after_the_top_k_and_max_det_caps_it():
    outputs = _e2e_outputs(hits=[(a, 0, 0.5 + a / 100) for a in range(10)], o2o=False)
    (det,) = postprocess(outputs, (64, 64), conf=0.25, max_det=4, with_masks=False)
    assert len(det) == 4 and det.masks is None
    np.testing.assert_allclose(det.scores, [0.59, 0.58, 0.57, 0.56], rtol=1e-5)
    (none,) = postprocess(outputs, (64, 64), conf=0.95)
    assert len(none) == 0 and none.masks.shape == (0, 64, 64)


def test_hand_ripeness_is_nan_on_the_end_to_end_path():
    outputs = _e2e_outputs(hits=[(3, 1, 0.9)], o2o=False)
    (det,) = postprocess(outputs, (64, 64), no_ripeness_classes=(1,))
    assert det.classes.tolist() == [1] and np.isnan(det.ripeness[0]) and not det.ripe[0]


@pytest.fixture(scope="module")
def e2e_ckpt(tmp_path_factory):
    return e2e_checkpoint(tmp_path_factory.mktemp("e2e") / "srrnet26.pt")


def test_predict_cli_with_an_end_to_end_checkpoint(e2e_ckpt, tmp_path):
    src = tmp_path / "src"
    src.mkdir()
    cv2.imwrite(str(src / "a.png"), np.random.default_rng(0).integers(0, 255, (48, 80, 3), dtype=np.uint8))
    result = run_harvest("predict", "srrnet", "--weights", e2e_ckpt, "--source", src, "--out", tmp_path / "out",
                         "--conf", "0.0")
    assert result.returncode == 0, result.stderr[-2000:]
    record = json.loads((tmp_path / "out" / "a.json").read_text())
    # conf 0: every one of the k = min(300, 84 anchors) top-k detections is reported (no NMS)
    assert len(record["detections"]) == 84
    assert all("polygons" in d and (d["ripeness"] is None) == (d["name"] == "hand")
               for d in record["detections"])


def test_eval_cli_with_an_end_to_end_checkpoint(e2e_ckpt, tmp_path):
    from harvest.datasets.synth import generate

    generate("fault", tmp_path / "fault", train=2, val=2, size=(64, 48), seed=0)
    result = run_harvest("eval", "srrnet", "--weights", e2e_ckpt, "--data", tmp_path / "fault",
                         "--out", tmp_path / "eval.json")
    assert result.returncode == 0, result.stderr[-2000:]
    data = json.loads((tmp_path / "eval.json").read_text())
    assert "strawberry" in json.dumps(data) and "srrnet26_n" in result.stdout
    assert "top-300 of the one-to-one scores, no NMS" in result.stdout


def test_one_to_many_uses_the_other_head_with_nms():
    # the one-to-one head finds anchors 0 and 1 (overlapping, IoU 0.33); the one-to-many head, here
    # made to differ, scores anchors 2 and 3 (also overlapping) and the noise of the other anchors low
    outputs = _e2e_outputs(hits=[(0, 0, 0.9), (1, 0, 0.8)], o2o=True)
    many = _e2e_outputs(hits=[(2, 1, 0.7), (3, 1, 0.6)], o2o=False)
    outputs.update({k: v for k, v in many.items() if k != "protos"})
    (default,) = postprocess(outputs, (64, 64), conf=0.25, iou=0.3)
    assert default.classes.tolist() == [0, 0]
    (o2m,) = postprocess(outputs, (64, 64), conf=0.25, iou=0.3, one_to_many=True)
    # anchor 2 only: NMS at IoU 0.3 drops the overlapping anchor 3, and its ripeness is anchor 2's
    assert o2m.classes.tolist() == [1] and len(o2m) == 1
    np.testing.assert_allclose(o2m.scores, [0.7], rtol=1e-5)
    np.testing.assert_allclose(o2m.ripeness, [0.002], atol=1e-6)
    (loose,) = postprocess(outputs, (64, 64), conf=0.25, iou=0.5, one_to_many=True)
    assert len(loose) == 2


def test_one_to_many_needs_the_unfused_outputs_and_leaves_yolo11_alone():
    fused = _e2e_outputs(hits=[(0, 0, 0.9)], o2o=False)
    with pytest.raises(ValueError, match="one-to-one head"):
        postprocess(fused, (64, 64), end2end=True, one_to_many=True)
    (plain,) = postprocess(fused, (64, 64), end2end=False, reg_max=1, one_to_many=True)
    (same,) = postprocess(fused, (64, 64), end2end=False, reg_max=1)
    np.testing.assert_array_equal(plain.boxes, same.boxes)


def test_eval_nms_scores_the_one_to_many_head(e2e_ckpt, tmp_path, monkeypatch):
    """``harvest eval srrnet --nms`` reaches the post-processing as the one-to-many choice (the
    post-processing itself is tested above), and the table says which head was scored."""
    import harvest.srrnet.postprocess as post
    from harvest.datasets.synth import generate
    from harvest.srrnet.val import evaluate_srrnet

    generate("fault", tmp_path / "fault", train=2, val=2, size=(64, 48), seed=0)
    seen, real = [], post.postprocess

    def recording(outputs, *args, **kwargs):
        seen.append(kwargs.get("one_to_many"))
        return real(outputs, *args, **kwargs)

    monkeypatch.setattr(post, "postprocess", recording)
    notes = {}
    for nms in (False, True):
        seen.clear()
        table = evaluate_srrnet(e2e_ckpt, tmp_path / "fault", nms=nms, progress=False)
        assert seen and set(seen) == {nms}
        notes[nms] = " ".join(table.notes)
    assert "the one-to-many head, NMS IoU 0.7" in notes[True]
    assert "top-300 of the one-to-one scores" in notes[False]
    result = run_harvest("eval", "srrnet", "--weights", e2e_ckpt, "--data", tmp_path / "fault", "--nms")
    assert result.returncode == 0 and "the one-to-many head" in result.stdout, result.stderr[-2000:]


def test_predict_nms_uses_the_one_to_many_head(e2e_ckpt, tmp_path):
    """`harvest predict srrnet --nms` on a YOLO26 checkpoint: the one-to-many head's detections after NMS
    (the same as the unfused model's one-to-many post-processing), not the one-to-one head's top-k."""
    from harvest.engine.checkpoint import build_from_checkpoint, load_checkpoint
    from harvest.srrnet.predict import Predictor

    image = np.random.default_rng(1).integers(0, 255, (64, 64, 3), dtype=np.uint8)
    many = Predictor.from_checkpoint(e2e_ckpt, conf=0.005, nms=True)
    one = Predictor.from_checkpoint(e2e_ckpt, conf=0.005)
    assert many.nms and not one.nms
    got, default = many(image), one(image)
    model = build_from_checkpoint(load_checkpoint(e2e_ckpt), e2e_ckpt).eval()
    tensor, box = many.prepare(image)
    with torch.no_grad():
        (want,) = postprocess(model(tensor), (64, 64), [box], conf=0.005, iou=many.iou, one_to_many=True,
                              no_ripeness_classes=many.no_ripeness)
    assert len(got) == len(want) > 0
    np.testing.assert_allclose(np.sort(got.scores), np.sort(want.scores), atol=1e-4)
    assert len(default) != len(got) or not np.allclose(np.sort(default.scores), np.sort(got.scores), atol=1e-4)
    src = tmp_path / "src"
    src.mkdir()
    cv2.imwrite(str(src / "a.png"), image)
    result = run_harvest("predict", "srrnet", "--weights", e2e_ckpt, "--source", src, "--out", tmp_path / "out",
                         "--conf", "0.005", "--nms")
    assert result.returncode == 0, result.stderr[-2000:]
    assert len(json.loads((tmp_path / "out" / "a.json").read_text())["detections"]) == len(got)
