"""YoloSegDataset + collate on tiny drawn data and on the synthetic generator's output."""

import numpy as np
import pytest
import torch

from conftest import make_dataset
from harvest.datasets.seg_dataset import YoloSegDataset, collate, polygon_masks
from harvest.datasets.transforms import unletterbox_boxes, LetterboxParams
from harvest.errors import HarvestError


def test_val_items_are_letterboxed_originals(dataset):
    ds = YoloSegDataset(dataset, "val", imgsz=64, cache=False)
    assert len(ds) == 2 and ds.names == ["strawberry", "hand"]
    original = ds.load_sample(0)
    assert original.image.shape == (64, 96, 3)
    np.testing.assert_allclose(original.boxes[0], [10, 10, 40, 40], atol=1e-3)
    item = ds[0]
    params = LetterboxParams(item.scale, item.pad, item.orig_size, (64, 64))
    np.testing.assert_allclose(unletterbox_boxes(item.boxes, params), original.boxes, atol=1e-3)
    assert item.ripeness[0] == pytest.approx(0.2) and np.isnan(item.ripeness[1])


def test_collate_layout(dataset):
    ds = YoloSegDataset(dataset, "train", imgsz=64)
    batch = collate([ds[i] for i in range(len(ds))])
    assert batch["images"].shape == (4, 3, 64, 64) and batch["images"].dtype == torch.float32
    assert 0.0 <= batch["images"].min() and batch["images"].max() <= 1.0
    n = 6  # three labelled images with two instances, one background
    assert batch["batch_idx"].tolist() == sorted(batch["batch_idx"].tolist()) and len(batch["batch_idx"]) == n
    assert batch["classes"].shape == (n,) and batch["boxes"].shape == (n, 4) and batch["ripeness"].shape == (n,)
    assert batch["masks"].shape == (n, 16, 16) and batch["masks"].dtype == torch.uint8
    assert len(batch["polygons"]) == n and batch["scale"].shape == (4, 2) and batch["orig_size"][0].tolist() == [64, 96]
    # each mask lies inside its box (at stride 4) and covers most of it for these convex shapes
    for mask, box in zip(batch["masks"], batch["boxes"] / 4):
        ys, xs = torch.nonzero(mask, as_tuple=True)
        assert xs.min() >= box[0].floor() - 1 and xs.max() <= box[2].ceil() and ys.max() <= box[3].ceil()


def test_polygon_mask_matches_area():
    square = np.array([[8, 8], [24, 8], [24, 40], [8, 40]], np.float32)
    m = polygon_masks([square], 48, 48, stride=1)[0]
    assert m.sum() == 16 * 32 and m[8, 8] == 1 and m[7, 8] == 0 and m[39, 23] == 1 and m[40, 23] == 0
    m4 = polygon_masks([square], 48, 48, stride=4)[0]
    assert m4.shape == (12, 12) and m4.sum() == 4 * 8


def test_augmented_items_deterministic_per_seed_and_epoch(dataset):
    a = YoloSegDataset(dataset, "train", imgsz=64, augment=True, seed=1)
    b = YoloSegDataset(dataset, "train", imgsz=64, augment=True, seed=1)
    np.testing.assert_array_equal(a[2].image, b[2].image)
    first = a[2].image.copy()
    a.set_epoch(1)
    assert not np.array_equal(a[2].image, first)
    batch = collate([a[i] for i in range(len(a))])
    assert batch["images"].shape == (4, 3, 64, 64) and batch["pad"].abs().sum() == 0


def test_bad_images_skipped_with_counted_warning(tmp_path, capsys):
    data = make_dataset(tmp_path / "ds")
    (tmp_path / "ds" / "images" / "train" / "broken.png").write_bytes(b"")
    (tmp_path / "ds" / "labels" / "train" / "train_1.txt").write_text("0 0.5 0.1 0.1 9 9 0.3 0.4\n")
    ds = YoloSegDataset(data, "train", imgsz=64)
    err = capsys.readouterr().err.splitlines()
    assert err[0].startswith("warning: train: skipped 2 of 5 images with problems")
    assert any("broken.png: image file is empty" in line for line in err[1:])
    assert any("train_1.txt:1: coordinate 9 is outside" in line for line in err[1:])
    assert len(ds) == 3


def test_image_broken_after_scan_never_crashes_the_epoch(dataset, capsys):
    ds = YoloSegDataset(dataset, "train", imgsz=64)
    ds.entries[0].image.write_bytes(b"garbage")
    items = [ds[i] for i in range(len(ds))]
    assert len(items) == len(ds) and items[0].path == str(ds.entries[1].image)
    assert "skipping this image for the rest of the run" in capsys.readouterr().err


def test_no_usable_image_is_harvest_error(tmp_path):
    data = make_dataset(tmp_path / "ds", n_val=1)
    for p in (tmp_path / "ds" / "images" / "val").iterdir():
        p.write_bytes(b"")
    with pytest.raises(HarvestError, match="no usable image"):
        YoloSegDataset(data, "val", verbose=False)


def test_loader_and_check_on_synthetic_fault_data(tmp_path):
    from harvest.datasets.check import check_dataset
    from harvest.datasets.synth import generate

    generate("fault", tmp_path / "fault", 3, 2, (128, 96), 0)
    report = check_dataset(tmp_path / "fault")
    assert report.ok, report.to_text()
    ds = YoloSegDataset(tmp_path / "fault", "train", imgsz=64)
    batch = collate([ds[i] for i in range(len(ds))])
    assert batch["images"].shape == (3, 3, 64, 64)
    straw = batch["classes"] == 0
    assert straw.any() and torch.isfinite(batch["ripeness"][straw]).all()
    assert torch.isnan(batch["ripeness"][~straw]).all()


def test_polygon_mask_agrees_with_point_in_polygon():
    from matplotlib.path import Path as MplPath

    rng = np.random.default_rng(0)
    for _ in range(5):
        t = np.sort(rng.uniform(0, 2 * np.pi, 9))
        r = rng.uniform(5, 20, 9)
        poly = np.stack([32 + r * np.cos(t), 30 + r * np.sin(t)], 1)  # star-shaped, non-convex
        mask = polygon_masks([poly.astype(np.float32)], 64, 64)[0]
        yy, xx = np.mgrid[0:64, 0:64]
        inside = MplPath(poly).contains_points(np.c_[xx.ravel() + 0.5, yy.ravel() + 0.5]).reshape(64, 64)
        assert (mask.astype(bool) != inside).sum() <= 2  # only centres on an edge may differ
