"""`harvest export srrnet --nms`: a YOLO26 checkpoint exported with its one-to-many head gives, after
the consumer's NMS, the detections the checkpoint's one-to-many head gives (`eval srrnet --nms`)."""

import numpy as np
import pytest
import torch

from harvest.engine.checkpoint import build_from_checkpoint, load_checkpoint
from harvest.export.adapters import load_model
from harvest.export.export import export_model
from harvest.export.files import load_onnx
from harvest.srrnet.postprocess import postprocess

from e2e_models import e2e_checkpoint

pytest.importorskip("onnxruntime")
pytest.importorskip("onnxscript")


def test_one_to_many_file_matches_the_checkpoints_one_to_many_head(tmp_path):
    ckpt = e2e_checkpoint(tmp_path / "s26.pt")
    result = export_model("srrnet", ckpt, "onnx", out=tmp_path / "s26.nms.onnx", nms=True)
    assert result.metadata["postprocess"]["end2end"] is False
    model = build_from_checkpoint(load_checkpoint(ckpt), ckpt).eval()
    x = torch.rand(2, 3, 64, 64, generator=torch.Generator().manual_seed(5))
    session = load_onnx(result.path)[0]
    names = [o.name for o in session.get_outputs()]
    exported = dict(zip(names, (torch.from_numpy(a) for a in session.run(None, {"images": x.numpy()}))))
    family = load_model(result.path, "srrnet").info["family"]
    assert family.end_to_end is False  # the file's post-processing is NMS, as for YOLO11
    with torch.no_grad():
        raw = model(x)
    for conf in (0.0, 0.005):
        from_file = postprocess(exported, (64, 64), conf=conf, iou=0.7, family=family)
        many = postprocess(raw, (64, 64), conf=conf, iou=0.7, one_to_many=True)
        one = postprocess(raw, (64, 64), conf=conf, iou=0.7)
        assert sum(len(d) for d in from_file) > 0
        for a, b, c in zip(from_file, many, one):
            assert len(a) == len(b)
            # rows as a set: the two runtimes may order near-equal scores differently
            np.testing.assert_allclose(_rows(a), _rows(b), atol=1e-3)
        # and not what the one-to-one head gives (the heads differ: BatchNorm randomised per branch)
        assert any(len(a) != len(c) or not np.allclose(a.scores, c.scores, atol=1e-4) for a, c in zip(from_file, one))


def _rows(det) -> np.ndarray:
    rows = np.concatenate([np.round(det.scores[:, None], 3), np.round(det.boxes, 1), det.classes[:, None]], 1)
    return rows[np.lexsort(rows.T[::-1])]
