"""Symbolic links out of an input folder are refused unread; links that stay inside are fine (issue 21).

The CLI side (one error line or one problem line per command) is in the hostile corpus
(``*-link-outside`` cases); here the training/eval loader and the layouts that must keep working.
"""

from __future__ import annotations

import os
import shutil

import pytest

from harvest.datasets.check import check_dataset
from harvest.datasets.seg_dataset import YoloSegDataset

pytestmark = pytest.mark.skipif(not hasattr(os, "symlink") or os.name == "nt", reason="needs symbolic links")


def test_training_loader_skips_an_image_linking_out_of_its_split(dataset, tmp_path, capsys):
    outside = tmp_path / "elsewhere.png"
    shutil.copy(dataset.parent / "images" / "train" / "train_0.png", outside)
    (dataset.parent / "images" / "train" / "linked.png").symlink_to(outside)
    loaded = YoloSegDataset(dataset, "train", imgsz=64, cache=False)
    assert "linked.png" not in {e.image.name for e in loaded.entries}
    assert len(loaded.entries) == 4  # 3 labelled + 1 background, as before the link was added
    warning = capsys.readouterr().err
    assert "skipped 1 of 5 images" in warning and "'linked.png' is a symbolic link" in warning, warning


def test_cached_scan_refuses_the_link_too(dataset, tmp_path):
    """The label cache stores the problem: read back from the cache, the link is still refused."""
    outside = tmp_path / "elsewhere.png"
    shutil.copy(dataset.parent / "images" / "train" / "train_0.png", outside)
    (dataset.parent / "images" / "train" / "linked.png").symlink_to(outside)
    for _ in range(2):  # built, then read back from the cache
        loaded = YoloSegDataset(dataset, "train", imgsz=64, cache=True, verbose=False)
        assert loaded.skipped == 1 and "linked.png" not in {e.image.name for e in loaded.entries}


def test_links_that_stay_inside_and_linked_split_folders_are_accepted(dataset, tmp_path):
    root = dataset.parent
    # a link to another file of the same folder
    (root / "images" / "train" / "again.png").symlink_to("train_0.png")
    # the val images kept elsewhere and linked in as a folder (a dataset on another disk)
    real_val = tmp_path / "disk" / "val"
    shutil.move(root / "images" / "val", real_val)
    (root / "images" / "val").symlink_to(real_val, target_is_directory=True)
    report = check_dataset(dataset)
    assert report.ok, report.to_text()
