"""A checkpoint written before the issue-20 refactor (the family objects) still loads, builds the same
network and gives the same outputs (tests/data/checkpoints/make_legacy.py wrote the files)."""

import lzma
from pathlib import Path

import numpy as np
import pytest
import torch

from harvest.engine.checkpoint import build_from_checkpoint, load_checkpoint
from harvest.srrnet.predict import Predictor

DATA = Path(__file__).parents[1] / "data" / "checkpoints"
NAMES = ("srrnet_n", "srrnet26_n")


@pytest.fixture(scope="module", params=NAMES)
def legacy(request, tmp_path_factory):
    path = tmp_path_factory.mktemp("legacy") / f"{request.param}_srr.pt"
    path.write_bytes(lzma.decompress((DATA / f"{request.param}_srr.pt.xz").read_bytes()))
    return request.param, path, torch.load(DATA / f"{request.param}_srr.expected.pt", weights_only=True)


def test_legacy_checkpoint_builds_the_same_network(legacy):
    name, path, expected = legacy
    ckpt = load_checkpoint(path, expect={"task": "srrnet"})
    assert ckpt["model"] == name
    model = build_from_checkpoint(ckpt, path).fuse()  # strict: every tensor name and shape still fits
    image = torch.linspace(0, 1, 3 * 64 * 64).reshape(1, 3, 64, 64)
    with torch.no_grad():
        out = model(image)
    assert list(out) == list(expected)
    for key, value in expected.items():
        torch.testing.assert_close(out[key], value, rtol=1e-4, atol=1e-4)


def test_legacy_checkpoint_predicts(legacy):
    _name, path, _expected = legacy
    predictor = Predictor.from_checkpoint(path, imgsz=64, conf=0.0)
    image = (np.arange(48 * 64 * 3) % 251).astype(np.uint8).reshape(48, 64, 3)
    det = predictor(image)
    want = torch.load(DATA / f"{_name}_srr.predict.pt", weights_only=True)
    assert len(det) == len(want["scores"]) > 0
    np.testing.assert_array_equal(det.classes, want["classes"].numpy())
    np.testing.assert_allclose(det.scores, want["scores"].numpy(), rtol=1e-4, atol=1e-5)
    np.testing.assert_allclose(det.boxes, want["boxes"].numpy(), rtol=1e-4, atol=1e-3)
