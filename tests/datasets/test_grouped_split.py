"""The import split keeps the versions of one source photo together (issue 26): Roboflow's
``<source>_jpg.rf.<hash>`` names detected, or a ``--group REGEX``; without groups a split by image."""

from __future__ import annotations

import re

import numpy as np
import pytest

from harvest.datasets.writer import Item, assign_splits, compile_group, split_group
from harvest.errors import HarvestError


def _roboflow(source: int, version: int) -> str:
    return f"{source:06d}_jpg.rf.{version:032x}"


def _items(names):
    return [Item(n, b"", ".jpg", []) for n in names]


def test_roboflow_versions_are_one_group():
    assert split_group("000040_jpg.rf.08ed5bc06fa3bad3f9f8d7a90005219c") == "000040"
    assert split_group("IMG_7_png.rf.0123456789abcdef0123456789abcdef") == "IMG_7"
    assert split_group("000040_jpg.rf.short") == "000040_jpg.rf.short"  # not the convention: its own group
    assert split_group("plain_name") == "plain_name"


def test_group_regex_first_group_or_whole_match():
    assert split_group("row3_plant12_v2", compile_group(r"^(.+)_v\d+$")) == "row3_plant12"
    assert split_group("row3_plant12_v2", compile_group(r"row\d+")) == "row3"
    assert split_group("other", compile_group(r"^(.+)_v\d+$")) == "other"


def test_bad_regex_is_a_harvest_error():
    with pytest.raises(HarvestError, match="--group"):
        compile_group("(unclosed")


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_versions_of_one_photo_never_cross_the_split(seed):
    names = [_roboflow(s, v) for s in range(40) for v in range(3)]
    rng = np.random.default_rng(seed)
    names = [names[i] for i in rng.permutation(len(names))]
    splits = assign_splits(_items(names), 0.2, seed)
    side: dict[str, set] = {}
    for name, split in zip(names, splits):
        side.setdefault(name[:6], set()).add(split)  # the source number, read independently of split_group
    assert all(len(s) == 1 for s in side.values())
    n_val = splits.count("val")
    assert n_val == 24  # 8 whole sources of 3 versions = round(120 × 0.2)
    assert splits.count("train") == 96


def test_custom_groups_and_forced_splits():
    names = [f"plant{p}_v{v}" for p in range(10) for v in range(2)]
    items = _items(names)
    items[0].split = "val"  # a forced split is kept as it is
    splits = assign_splits(items, 0.3, 0, re.compile(r"^(plant\d+)_"))
    assert splits[0] == "val"
    by_plant: dict[str, set] = {}
    for name, split in zip(names[1:], splits[1:]):
        by_plant.setdefault(name.split("_")[0], set()).add(split)
    assert all(len(s) == 1 for s in by_plant.values())


def test_ungrouped_names_split_by_image_and_keep_one_for_training():
    names = [f"img{i}" for i in range(10)]
    splits = assign_splits(_items(names), 0.3, 0)
    assert splits.count("val") == 3
    assert assign_splits(_items(["a", "b"]), 0.9, 0).count("train") == 1
    assert assign_splits(_items(["a", "b", "c"]), 0.0, 0) == ["train"] * 3
