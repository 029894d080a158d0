"""`harvest data check`: every problem kind planted once with its exact message; files never change."""

import numpy as np
import pytest
from typer.testing import CliRunner

from conftest import draw_image, make_dataset, tree_hashes
from harvest.cli import app
from harvest.datasets.check import check_dataset
from harvest.errors import HarvestError

runner = CliRunner()
TRI = "0.1 0.1 0.5 0.1 0.3 0.4"


def plant(ds, stem, text):
    """Give image images/train/<stem>.png the label text ``text``."""
    draw_image(ds / "images" / "train" / f"{stem}.png", [], seed=1)
    (ds / "labels" / "train" / f"{stem}.txt").write_text(text)


def test_clean_dataset_summary(dataset):
    report = check_dataset(dataset)
    assert report.ok and report.kind == "fault"
    assert report.images == {"train": 4, "val": 2} and report.backgrounds == 1
    assert report.instances == {"strawberry": 5, "hand": 5}
    assert report.summary_lines()[-1] == "  problems: none"


def test_every_problem_kind_with_exact_message(tmp_path):
    ds = tmp_path / "ds"
    make_dataset(ds)
    img = ds / "images" / "train"
    lab = ds / "labels" / "train"
    expected = {}

    (img / "empty.jpg").write_bytes(b"")
    expected["zero_size_image"] = f"{img}/empty.jpg: image file is empty (0 bytes); re-export or remove it"
    full = (img / "train_0.png").read_bytes()
    (img / "cut.png").write_bytes(full[: len(full) // 2])
    expected["truncated_image"] = f"{img}/cut.png: png file is truncated (no end marker); re-copy or re-export it"
    (img / "junk.png").write_bytes(b"\x89PNG\r\n\x1a\n" + b"\x00" * 40)
    expected["unreadable_image"] = f"{img}/junk.png: png header is broken or reports a zero size; re-export the image"
    (lab / "lonely.txt").write_text(f"0 0.5 {TRI}\n")
    expected["label_without_image"] = (f"{lab}/lonely.txt: label file has no image with the same name; "
                                       "add the image or remove the label")
    plant(ds, "count", "0 0.5 0.5 0.5 0.2 0.2\n")
    expected["wrong_value_count"] = (f"{lab}/count.txt:1: 5 values after the class id: a detection box (cx cy w h), "
                                     "not a polygon; convert boxes to 4-point polygons")
    plant(ds, "text", f"0 0.5 {TRI}\n0 ripe {TRI}\n")
    expected["non_numeric_value"] = (f"{lab}/text.txt:2: value 2 'ripe' is not a number; "
                                     "rows are '<cls> [<ripeness>] x1 y1 x2 y2 …'")
    plant(ds, "nan", f"0 0.5 0.1 nan {TRI}\n")
    expected["non_finite_value"] = f"{lab}/nan.txt:1: value 4 is nan; every value must be a finite number"
    plant(ds, "outside", "0 0.5 0.1 0.1 1.5 0.1 0.3 0.4\n")
    expected["coords_out_of_range"] = (f"{lab}/outside.txt:1: coordinate 1.5 is outside [0, 1] (beyond the 1 % "
                                       "tolerance); vertices must be normalised by the image width and height")
    plant(ds, "few", "1 2 0.1 0.1\n")
    expected["polygon_too_few_points"] = f"{lab}/few.txt:1: polygon has 1 point(s); at least 3 are needed"
    plant(ds, "cls", f"2 0.5 {TRI}\n")
    expected["class_out_of_range"] = (f"{lab}/cls.txt:1: class id 2 is not one of names (0: strawberry, 1: hand); "
                                      "fix the row or add the class to names in the data YAML")
    plant(ds, "ripe", f"0 1.2 {TRI}\n1 7 {TRI}\n")  # the hand's 7 is a placeholder, not a ripeness
    expected["ripeness_out_of_range"] = (f"{lab}/ripe.txt:1: ripeness 1.2 of class 'strawberry' is outside "
                                         "[0, 1.1]; fix the value (it is ignored in training)")
    plant(ds, "dup", f"0 0.5 {TRI}\n0 0.5 {TRI}\n")
    expected["duplicate_row"] = f"{lab}/dup.txt:2: duplicate of line 1; removed (in memory only)"

    before = tree_hashes(ds)
    report = check_dataset(ds / "data.yaml")
    assert tree_hashes(ds) == before  # the check never writes, not even a cache
    got = {}
    for p in report.problems:
        got.setdefault(p.kind, []).append(str(p))
    assert set(got) == set(expected)
    for kind, message in expected.items():
        assert got[kind] == [message], kind
    assert report.by_kind()["duplicate_row"] == 1
    text = report.to_text()
    assert f"problems: {len(expected)}" in text and "files unusable for training: 9" in text


def test_cli_strict_exit_codes_and_unchanged_files(tmp_path):
    ds = tmp_path / "ds"
    make_dataset(ds)
    (ds / "labels" / "train" / "train_0.txt").write_text(f"0 0.5 {TRI}\n0 0.5 {TRI}\n")
    before = tree_hashes(ds)
    result = runner.invoke(app, ["data", "check", str(ds)])
    assert result.exit_code == 0 and "train_0.txt:2: duplicate of line 1" in result.output
    result = runner.invoke(app, ["data", "check", str(ds), "--strict"])
    assert result.exit_code == 2
    assert tree_hashes(ds) == before
    clean = make_dataset(tmp_path / "clean")
    assert runner.invoke(app, ["data", "check", str(clean), "--strict"]).exit_code == 0


def test_missing_or_invalid_data_is_one_error_line(tmp_path):
    result = runner.invoke(app, ["data", "check", str(tmp_path / "nope")])
    assert result.exit_code == 2 and result.output.strip().startswith("error: ") and "not found" in result.output
    (tmp_path / "data.yaml").write_text("train: [\n")
    result = runner.invoke(app, ["data", "check", str(tmp_path / "data.yaml")])
    assert result.exit_code == 2 and "not valid YAML" in result.output
    with pytest.raises(HarvestError, match="unknown dataset kind"):
        check_dataset(tmp_path, kind="video")


def test_image_in_two_splits(tmp_path):
    ds = tmp_path / "ds"
    make_dataset(ds)
    (ds / "data.yaml").write_text("path: .\ntrain: images/train\nval: [images/val, images/train]\nnames: [strawberry, hand]\n")
    kinds = check_dataset(ds).by_kind()
    assert kinds["image_in_several_splits"] == 4


def test_snap_detected_from_names(tmp_path):
    ds = tmp_path / "snap"
    make_dataset(ds)
    (ds / "data.yaml").write_text("path: .\ntrain: images/train\nval: images/val\nnames: [strawberry, background]\n")
    report = check_dataset(ds)
    assert report.kind == "snap" and report.ok


def test_grasp_dispatch(tmp_path):
    root = tmp_path / "grasp"
    for split in ("train", "val"):
        for folder in ("0_ripe", "1_empty", "2_unripe"):
            draw_image(root / split / folder / "a.png", [np.array([[5, 5], [30, 5], [20, 30]])])
    (root / "train" / "3_leaf").mkdir()
    report = check_dataset(root)
    assert report.kind == "grasp"
    assert report.images == {"train": 3, "val": 3}
    assert [p.kind for p in report.problems] == ["unknown_folder"]
    assert runner.invoke(app, ["data", "check", str(root), "--kind", "grasp", "--strict"]).exit_code == 2


def test_slip_dispatch(tmp_path):
    csv = tmp_path / "slip.csv"
    header = "sequence,frame,strawberry_area,gripper_area,background_area,w,h,x,y,label\n"
    csv.write_text(header + "".join(f"0,{i},0.3,0.5,0.2,0.4,0.4,0.5,0.5,0\n" for i in range(8)))
    report = check_dataset(csv)
    assert report.kind == "slip" and report.ok and "frames (CSV rows): 8" in report.to_text()
    csv.write_text(header + "0,0,0.3,0.5,0.2,0.4,0.4,0.5,0.5,7\n")
    assert not check_dataset(csv, kind="slip").ok
