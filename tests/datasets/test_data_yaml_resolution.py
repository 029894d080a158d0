"""data.yaml resolved as ultralytics resolves it (issue 23): Roboflow's '../train/images' beside
train/, a 'path:' key, lists of folders, .txt image lists, labels under the last 'images' folder."""

from __future__ import annotations

import csv
import shutil
from pathlib import Path

from typer.testing import CliRunner

from harvest.cli import app
from harvest.datasets.check import check_dataset
from harvest.datasets.yolo import label_path_for, list_images, load_data_yaml, scan_split

from roboflow_fixtures import make_roboflow_export


def _harvest(*args):
    result = CliRunner().invoke(app, [str(a) for a in args])
    assert result.exit_code == 0, result.output
    return result


def test_roboflow_parent_relative_entries_are_read_beside_the_yaml(tmp_path):
    root = make_roboflow_export(tmp_path / "Strawberry-Seg.v3i.yolov11")
    spec = load_data_yaml(root)
    assert spec.root == root
    assert spec.splits == {"train": [root / "train" / "images"], "val": [root / "valid" / "images"],
                           "test": [root / "test" / "images"]}
    assert spec.names == ["hand", "strawberry"]
    entries, orphans = scan_split(spec, "train")
    assert len(entries) == 4 and not orphans
    assert all(e.label == root / "train" / "labels" / (e.image.stem + ".txt") for e in entries)
    assert all(e.label.is_file() and len(e.rows) == 2 and e.usable for e in entries)
    report = check_dataset(root)
    assert report.ok, report.to_text()
    assert report.images == {"train": 4, "val": 2, "test": 1}
    assert report.instances == {"hand": 7, "strawberry": 7}


def test_missing_roboflow_test_folder_is_left_out_with_a_note(tmp_path):
    root = make_roboflow_export(tmp_path / "rf", counts=(("train", 2), ("valid", 1)))
    spec = load_data_yaml(root)
    assert set(spec.splits) == {"train", "val"}
    assert any("test" in line and "left out" in line for line in spec.root_lines())
    assert check_dataset(root).ok


def test_parent_entry_that_exists_is_taken_as_written(tmp_path):
    # a YAML in a sub-folder whose '../train/images' really is its parent's: no stripping then
    root = make_roboflow_export(tmp_path / "rf", counts=(("train", 2), ("valid", 1)))
    (root / "configs").mkdir()
    (root / "configs" / "data.yaml").write_text("train: ../train/images\nval: ../valid/images\nnames: [hand, strawberry]\n")
    spec = load_data_yaml(root / "configs" / "data.yaml")
    assert spec.splits["train"] == [root / "train" / "images"]


def test_path_key_absolute_and_relative_to_the_yaml(tmp_path):
    root = make_roboflow_export(tmp_path / "rf", counts=(("train", 2), ("valid", 1)))
    elsewhere = tmp_path / "cfg"
    elsewhere.mkdir()
    (elsewhere / "abs.yaml").write_text(f"path: {root}\ntrain: train/images\nval: valid/images\nnames: [hand, strawberry]\n")
    (elsewhere / "rel.yaml").write_text("path: ../rf\ntrain: train/images\nval: valid/images\nnames: [hand, strawberry]\n")
    for name in ("abs.yaml", "rel.yaml"):
        spec = load_data_yaml(elsewhere / name)
        assert spec.root == root, name
        assert len(list_images(spec, "train")) == 2 and len(list_images(spec, "val")) == 1


def test_list_of_folders_and_txt_image_lists(tmp_path):
    root = make_roboflow_export(tmp_path / "rf", counts=(("train", 2), ("valid", 2), ("extra", 1)))
    train = sorted((root / "train" / "images").glob("*.jpg"))
    valid = sorted((root / "valid" / "images").glob("*.jpg"))
    (root / "lists").mkdir()
    # './' lines are relative to the list's folder, bare relative lines to the root, absolute as they are
    (root / "lists" / "val.txt").write_text(f"./../valid/images/{valid[0].name}\n{valid[1]}\n\n")
    (root / "train.txt").write_text("\n".join(f"train/images/{p.name}" for p in train) + "\n")
    (root / "data.yaml").write_text("path: .\ntrain: [train.txt, extra/images]\nval: lists/val.txt\n"
                                    "names: {0: hand, 1: strawberry}\n")
    spec = load_data_yaml(root)
    assert list_images(spec, "train") == sorted(train + list((root / "extra" / "images").glob("*.jpg")))
    assert list_images(spec, "val") == valid
    report = check_dataset(root)
    assert report.ok, report.to_text()
    assert report.images == {"train": 3, "val": 2} and report.instances == {"hand": 5, "strawberry": 5}


def test_label_is_found_under_the_last_images_folder(tmp_path):
    # the dataset itself lives under a folder called 'images': only the last 'images' is swapped
    root = make_roboflow_export(tmp_path / "images" / "rf", counts=(("train", 1), ("valid", 1)))
    image = next((root / "train" / "images").glob("*.jpg"))
    assert label_path_for(image) == root / "train" / "labels" / (image.stem + ".txt")
    entries, _ = scan_split(load_data_yaml(root), "train")
    assert len(entries[0].rows) == 2


def test_roboflow_folder_trains_without_edits(tmp_path):
    root = make_roboflow_export(tmp_path / "rf", counts=(("train", 2), ("valid", 1)))
    before = (root / "data.yaml").read_text()
    run = tmp_path / "run"
    _harvest("train", "srrnet", "--data", root, "--epochs", "1", "--imgsz", "64", "--batch", "2",
             "--out", run)
    assert (run / "weights" / "best.pt").is_file()
    with open(run / "results.csv", newline="") as fh:
        assert len(list(csv.DictReader(fh))) == 1
    assert (root / "data.yaml").read_text() == before
    shutil.rmtree(run)
