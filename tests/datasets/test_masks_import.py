"""``harvest data masks`` (issue 14): instance-ID PNGs → one polygon per instance's visible part."""

from __future__ import annotations

import cv2
import numpy as np
import pytest
from typer.testing import CliRunner

from harvest.cli import app
from harvest.datasets.check import check_dataset
from harvest.datasets.masks import convert_masks
from harvest.datasets.synth.common import rasterize_polygon
from harvest.datasets.yolo import load_data_yaml, read_label_file
from harvest.errors import HarvestError

from import_fixtures import H, W, write_instance_pngs

CLASS_MAP = "1-99=strawberry,100-199=hand"


def _labels(root, stem, names):
    for split in ("train", "val"):
        path = root / "labels" / split / f"{stem}.txt"
        if path.is_file():
            rows, problems = read_label_file(path, names)
            assert not problems
            return rows
    raise AssertionError(stem)


def test_occluded_split_and_holed_instances(tmp_path):
    facts = write_instance_pngs(tmp_path / "src")
    report = convert_masks(tmp_path / "src" / "img", tmp_path / "src" / "label", tmp_path / "out",
                           class_map=CLASS_MAP, val_fraction=0.34)
    assert report.instances == {"strawberry": 4, "hand": 2}
    assert report.counts["multipart"] == 1 and report.counts["holes"] == 1
    assert report.images == {"train": 2, "val": 1}
    assert check_dataset(tmp_path / "out").ok
    names = load_data_yaml(tmp_path / "out").names
    for stem, expected in facts.items():
        rows = _labels(tmp_path / "out", stem, names)
        assert len(rows) == len(expected), stem  # a split fruit stays ONE instance
        for k, (cls, mask) in enumerate(expected):
            assert rows.classes[k] == cls
            assert np.isnan(rows.ripeness[k])  # no ripeness in the PNGs; hand's placeholder reads as NaN
            filled = rasterize_polygon(rows.polygons[k] * np.array([W, H]), W, H)
            iou = (filled & mask).sum() / (filled | mask).sum()
            assert iou > 0.9, (stem, k, iou)
    ring = _labels(tmp_path / "out", "m3", names).polygons[0] * np.array([W, H])
    assert not rasterize_polygon(ring, W, H)[32, 30]  # the hole stays a hole under even-odd filling


def test_default_one_class_and_errors(tmp_path):
    write_instance_pngs(tmp_path / "src")
    src = tmp_path / "src"
    report = convert_masks(src / "img", src / "label", tmp_path / "one")
    assert report.instances == {"strawberry": 6}
    with pytest.raises(HarvestError, match="instance id 100 is not covered by --class-map"):
        convert_masks(src / "img", src / "label", tmp_path / "o1", class_map="1-99=strawberry")
    small = np.zeros((32, 48), np.uint8)
    cv2.imwrite(str(src / "label" / "m2.png"), small)
    result = CliRunner().invoke(app, ["data", "masks", str(src / "img"), str(src / "label"),
                                      "--out", str(tmp_path / "o2")])
    assert result.exit_code == 2
    assert "m2.png: label PNG is 48x32 but its image" in result.stderr and "96x64" in result.stderr
    assert not (tmp_path / "o1").exists() and not (tmp_path / "o2").exists()
