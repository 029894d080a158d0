"""Export of the end-to-end (YOLO26) SRR-Net: top-k inside the graph, parity, the same detections as
harvest's post-processing, the consumer examples, and the snap-features adapter / extract CLI."""

import numpy as np
import pytest
import torch

from harvest.export.adapters import load_snap_features
from harvest.datasets.synth import generate, render_grasp_frame
from harvest.engine.checkpoint import build_from_checkpoint, load_checkpoint
from harvest.export.export import export_model
from harvest.export.files import load_onnx, load_torchscript
from harvest.export.wrappers import srrnet_export_module
from harvest.srrnet.postprocess import Letterbox, postprocess

from e2e_models import e2e_checkpoint
from harvest_cli import run_harvest
from test_consumer import _run_consumer, _write_image

E2E_OUTPUTS = ["boxes", "scores", "classes", "mask_coeffs", "protos", "ripeness", "anchors"]


@pytest.fixture(scope="module")
def e2e(tmp_path_factory):
    root = tmp_path_factory.mktemp("e2e_export")
    ckpt = e2e_checkpoint(root / "srrnet26.pt")
    files = {fmt: export_model("srrnet", ckpt, fmt, out=root / f"srrnet26.{fmt}") for fmt in ("torchscript", "onnx")}
    return {"ckpt": ckpt, "results": files, "root": root}


@pytest.mark.parametrize("fmt", ["torchscript", "onnx"])
def test_export_has_the_top_k_inside_and_passes_parity(e2e, fmt):
    result = e2e["results"][fmt]
    assert result.parity_ok, result.max_rel_error
    meta = result.metadata
    assert meta["model"] == "srrnet26_n" and meta["postprocess"]["end2end"] is True
    assert meta["postprocess"]["reg_max"] == 1
    outputs = {o["name"]: o["shape"] for o in meta["outputs"]}
    # 64 px: 84 anchors, so k = min(max_det 300, 84)
    assert list(outputs) == E2E_OUTPUTS
    assert outputs["boxes"] == [1, 84, 4] and outputs["scores"] == outputs["classes"] == outputs["ripeness"] == [1, 84]
    assert outputs["mask_coeffs"] == [1, 84, 32] and outputs["protos"] == [1, 32, 16, 16]
    assert "top-k" in dict((o["name"], o["meaning"]) for o in meta["outputs"])["boxes"]


def test_wrapper_detections_are_harvests_postprocess(e2e):
    # the graph's top-k and harvest's post-processing select the same rows, in the same order
    x = torch.rand(2, 3, 64, 64, generator=torch.Generator().manual_seed(5))
    model = build_from_checkpoint(load_checkpoint(e2e["ckpt"]), e2e["ckpt"])
    wrapper = srrnet_export_module(model, 64, max_det=50)
    with torch.no_grad():
        boxes, scores, classes, _, _, ripeness, anchors = wrapper(x)
        want = postprocess(wrapper.model(x), (64, 64), conf=0.0, max_det=50, with_masks=False)
    for b, det in enumerate(want):
        assert len(det) == 50 and boxes.shape == (2, 50, 4)
        torch.testing.assert_close(scores[b], torch.from_numpy(det.scores))
        assert classes[b].tolist() == det.classes.tolist()
        torch.testing.assert_close(boxes[b].clamp(0, 64), torch.from_numpy(det.boxes))
        torch.testing.assert_close(ripeness[b], torch.from_numpy(det.ripeness))
        assert anchors[b].max() < 84


@pytest.mark.parametrize("fmt", ["torchscript", "onnx"])
def test_exported_rows_match_eager_by_anchor_and_class(e2e, fmt):
    x = torch.rand(3, 3, 64, 64, generator=torch.Generator().manual_seed(5))  # a batch of 3: batch is free
    path = e2e["results"][fmt].path
    if fmt == "torchscript":
        with torch.no_grad():
            got = [t.numpy() for t in load_torchscript(path, trust_code=True)[0](x)]
    else:
        got = load_onnx(path)[0].run(None, {"images": x.numpy()})
    wrapper = srrnet_export_module(build_from_checkpoint(load_checkpoint(e2e["ckpt"]), e2e["ckpt"]), 64)
    with torch.no_grad():
        eager = [t.numpy() for t in wrapper(x)]
    assert got[2].dtype == got[6].dtype == np.int64
    aligned_x, aligned_e = wrapper.align_rows(got, eager)
    assert aligned_x[0].shape[0] >= 0.9 * 3 * 84  # rows matched by (anchor, class)
    for name, a, b in zip(wrapper.output_names, aligned_x, aligned_e):
        np.testing.assert_allclose(a, b, rtol=1e-3, atol=1e-3 * max(1.0, float(np.abs(b).max())), err_msg=name)
    # a broken file is not hidden by the matching: shuffled anchors match too few rows
    broken = list(got)
    broken[6] = np.roll(got[6], 7, axis=1)
    assert wrapper.align_rows(broken, eager)[0][0].shape == got[0].shape


def test_align_rows_forgives_exchanges_only_among_ties_at_the_cutoff(e2e):
    """Rows without a partner are allowed only at the k-th score (where two runtimes may keep
    different members of a tie); an unmatched row above it means the files disagree."""
    wrapper = srrnet_export_module(build_from_checkpoint(load_checkpoint(e2e["ckpt"]), e2e["ckpt"]), 64)
    names = wrapper.output_names

    def outputs(anchors, scores):
        k = len(anchors)
        values = {"boxes": np.zeros((1, k, 4), np.float32), "scores": np.array([scores], np.float32),
                  "classes": np.zeros((1, k), np.int64), "mask_coeffs": np.zeros((1, k, 32), np.float32),
                  "protos": np.zeros((1, 32, 16, 16), np.float32), "ripeness": np.zeros((1, k), np.float32),
                  "anchors": np.array([anchors], np.int64)}
        return [values[n] for n in names]

    eager = outputs([5, 9, 2, 7], [0.9, 0.5, 0.1, 0.1])
    tie = outputs([9, 5, 2, 3], [0.5, 0.9, 0.1, 0.1])  # reordered, and anchor 3 kept instead of 7: a tie
    aligned_x, aligned_e = wrapper.align_rows(tie, eager)
    i = names.index("anchors")
    assert aligned_x[i].tolist() == aligned_e[i].tolist() == [5, 9, 2]
    above = outputs([5, 3, 2, 7], [0.9, 0.5, 0.1, 0.1])  # anchor 3 replaces anchor 9 at score 0.5
    assert wrapper.align_rows(above, eager)[0][i].tolist() == [[5, 3, 2, 7]]  # returned unchanged


@pytest.mark.parametrize("fmt", ["torchscript", "onnx"])
def test_consumer_examples_read_the_end_to_end_layout(e2e, tmp_path, fmt):
    # as tests/export/test_consumer.py: a 32 x 64 image letterboxes into 64 x 64 at scale 1
    image = np.random.default_rng(0).integers(0, 256, (32, 64, 3), dtype=np.uint8)
    path = _write_image(image, tmp_path, fmt)
    canvas = np.full((64, 64, 3), 114, np.uint8)
    canvas[16:48] = image
    x = torch.from_numpy(canvas).permute(2, 0, 1)[None].float() / 255
    model = build_from_checkpoint(load_checkpoint(e2e["ckpt"]), e2e["ckpt"]).fuse()
    with torch.no_grad():
        raw = model(x)
    # a threshold in the widest gap among the top 5-20 scores, so runtimes' last-bit differences
    # cannot move a detection across it
    top = raw["cls_logits"].sigmoid().flatten().sort(descending=True).values[:21]
    gap = int((top[5:20] - top[6:21]).argmax()) + 5
    conf = float(top[gap] + top[gap + 1]) / 2
    want = postprocess(raw, (64, 64), [Letterbox((1.0, 1.0), (0.0, 16.0), (32, 64))], conf=conf,
                       no_ripeness_classes=(1,))[0]
    got = _run_consumer(fmt, e2e["results"][fmt].path, path, conf, tmp_path)
    assert len(got) == len(want) == gap + 1
    unused = list(range(len(want)))
    for det in got:  # near-equal scores may come in another order: match by class and box
        j = min((j for j in unused if want.classes[j] == det["class_id"]),
                key=lambda j: np.abs(want.boxes[j] - np.array(det["box"])).max() + abs(want.scores[j] - det["score"]))
        unused.remove(j)
        np.testing.assert_allclose(det["box"], want.boxes[j], atol=1e-3)
        assert det["score"] == pytest.approx(float(want.scores[j]), rel=1e-4)
        rip = want.ripeness[j]
        assert (det["ripeness"] is None) == bool(np.isnan(rip))
        if det["ripeness"] is not None:
            assert det["ripeness"] == pytest.approx(float(rip), rel=1e-4)
        assert abs(det["mask_area"] - int(want.masks[j].sum())) <= max(2, 0.02 * want.masks[j].sum())


def test_snap_features_eager_equals_exported_end_to_end(tmp_path):
    ckpt = e2e_checkpoint(tmp_path / "snap26.pt", names=("strawberry", "background"))
    exported = export_model("srrnet", ckpt, "torchscript", out=tmp_path / "snap26.torchscript").path
    eager, scripted = load_snap_features(ckpt, conf=0.0), load_snap_features(exported, conf=0.0, trust_code=True)
    assert eager.end2end and scripted.end2end
    rng = np.random.default_rng(3)
    for _ in range(2):
        frame = render_grasp_frame(0, rng, (96, 72))
        np.testing.assert_allclose(eager(frame).copy(), scripted(frame), atol=1e-5)
        assert eager.detections == scripted.detections > 0
        assert eager.features[:3].sum() == pytest.approx(1.0)


def test_extract_slip_features_cli_with_an_end_to_end_model(tmp_path):
    generate("snap", tmp_path / "snap", train=3, val=1, size=(64, 48), seed=2)
    ckpt = e2e_checkpoint(tmp_path / "snap26.pt", names=("strawberry", "background"))
    out = tmp_path / "slip.csv"
    run_harvest("extract", "slip-features", "--weights", ckpt, "--source", tmp_path / "snap", "--out", out,
                "--conf", "0.0")
    lines = out.read_text().splitlines()
    assert lines[0].startswith("sequence,frame,strawberry_area") and len(lines) == 1 + 4
