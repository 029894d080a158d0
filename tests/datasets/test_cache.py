"""Label cache: written beside the labels without pickle, reused, rebuilt on any change."""

import os

import numpy as np

from harvest.datasets import cache as cache_mod
from harvest.datasets.cache import CACHE_SUFFIX, load_split
from harvest.datasets.yolo import load_data_yaml


def test_cache_written_beside_labels_reused_and_pickle_free(dataset):
    spec = load_data_yaml(dataset)
    first = load_split(spec, "train")
    assert not first.from_cache
    assert first.cache_path == dataset.parent / "labels" / f"train{CACHE_SUFFIX}"
    with np.load(first.cache_path, allow_pickle=False) as z:  # loads without pickle
        assert "verts" in z.files
    second = load_split(spec, "train")
    assert second.from_cache
    assert [e.image for e in second.entries] == [e.image for e in first.entries]
    for a, b in zip(first.entries, second.entries):
        assert (a.width, a.height) == (b.width, b.height)
        np.testing.assert_array_equal(a.rows.classes, b.rows.classes)
        np.testing.assert_array_equal(a.rows.ripeness, b.rows.ripeness)
        for p, q in zip(a.rows.polygons, b.rows.polygons):
            np.testing.assert_array_equal(p, q)


def test_cache_keeps_problems(dataset):
    label = dataset.parent / "labels" / "train" / "train_1.txt"
    label.write_text(label.read_text() + "7 0.5 0.1 0.1 0.5 0.1 0.3 0.4\n")
    spec = load_data_yaml(dataset)
    fresh = load_split(spec, "train").problems()
    cached = load_split(spec, "train")
    assert cached.from_cache and cached.problems() == fresh and fresh[0].kind == "class_out_of_range"


def test_rebuilt_when_a_label_changes(dataset):
    spec = load_data_yaml(dataset)
    load_split(spec, "train")
    label = dataset.parent / "labels" / "train" / "train_0.txt"
    stat = label.stat()
    label.write_text(label.read_text().splitlines()[0] + "\n")  # drop the hand
    os.utime(label, ns=(stat.st_atime_ns, stat.st_mtime_ns + 1_000_000))
    scan = load_split(spec, "train")
    assert not scan.from_cache
    entry = next(e for e in scan.entries if e.image.stem == "train_0")
    assert entry.rows.classes.tolist() == [0]
    assert load_split(spec, "train").from_cache


def test_rebuilt_when_files_added_names_or_version_change(dataset, monkeypatch):
    spec = load_data_yaml(dataset)
    load_split(spec, "train")
    (dataset.parent / "labels" / "train" / "orphan.txt").write_text("0 0.5 0.1 0.1 0.5 0.1 0.3 0.4\n")
    assert not load_split(spec, "train").from_cache
    spec.names = ["strawberry", "gripper"]
    assert not load_split(spec, "train").from_cache
    monkeypatch.setattr(cache_mod, "LOADER_VERSION", 999)
    assert not load_split(spec, "train").from_cache


def test_corrupt_cache_is_rebuilt(dataset):
    spec = load_data_yaml(dataset)
    path = load_split(spec, "train").cache_path
    path.write_bytes(b"not an npz")
    scan = load_split(spec, "train")
    assert not scan.from_cache and scan.cache_path == path
    assert load_split(spec, "train").from_cache


def test_unwritable_label_folder_falls_back_to_user_cache(dataset, tmp_path, monkeypatch):
    beside = dataset.parent / "labels" / f"train{CACHE_SUFFIX}"
    real_write = cache_mod._write
    monkeypatch.setattr(cache_mod, "_write", lambda path, arrays: path != beside and real_write(path, arrays))
    spec = load_data_yaml(dataset)
    scan = load_split(spec, "train")
    assert scan.cache_path.is_relative_to(tmp_path / "xdg-cache") and not beside.exists()
    assert load_split(spec, "train").from_cache
