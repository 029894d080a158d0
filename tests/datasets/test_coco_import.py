"""``harvest data coco`` / ``export-coco`` (issue 14): polygons, RLE, iscrowd, mapping, round trip, errors."""

from __future__ import annotations

import json

import numpy as np
import pytest
from typer.testing import CliRunner

from harvest.cli import app
from harvest.datasets.check import check_dataset
from harvest.datasets.coco import convert_coco, export_coco
from harvest.datasets.synth.common import rasterize_polygon
from harvest.datasets.yolo import load_data_yaml, read_label_file
from harvest.errors import HarvestError
from harvest.datasets.rle import polygons_to_mask, rle_encode

from conftest import make_dataset
from import_fixtures import CLASSES, H, RIPENESS_MAP, W, write_coco


def _iou(a, b):
    return (a & b).sum() / max((a | b).sum(), 1)


def _rows(root, split, stem, names):
    rows, problems = read_label_file(root / "labels" / split / f"{stem}.txt", names)
    assert not problems
    return rows


def _find(root, stem):
    for split in ("train", "val"):
        if (root / "labels" / split / f"{stem}.txt").is_file():
            return split
    raise AssertionError(stem)


def test_import_polygons_rle_crowd_ripeness_and_background(tmp_path):
    facts = write_coco(tmp_path / "src")
    report = convert_coco(tmp_path / "src" / "instances.json", tmp_path / "src" / "images", tmp_path / "out",
                          classes=CLASSES, ripeness_map=RIPENESS_MAP, val_fraction=0.25, seed=0)
    c = report.counts
    assert (c["polygon"], c["multipart"], c["rle"], c["crowd"]) == (3, 1, 2, 1)
    assert (c["rip_attr"], c["rip_map"], c["rip_placeholder"]) == (1, 3, 1)
    assert report.crowd_images == 1 and report.backgrounds == 1
    assert report.instances == {"strawberry": 4, "hand": 1}
    assert sum(report.images.values()) == 4 and report.images["val"] == 1
    out = tmp_path / "out"
    assert check_dataset(out).ok, check_dataset(out).to_text()
    assert "path:" not in (out / "data.yaml").read_text().replace("'path:'", "")
    names = load_data_yaml(out).names
    assert names == ["strawberry", "hand"]
    for stem, expected in facts.items():
        rows = _rows(out, _find(out, stem), stem, names)
        assert len(rows) == len(expected), stem
        for k, (cls, rip, mask) in enumerate(expected):
            assert rows.classes[k] == cls
            assert (np.isnan(rows.ripeness[k]) if rip is None else rows.ripeness[k] == pytest.approx(rip))
            pts = rows.polygons[k] * np.array([W, H])
            # traced RLE masks are pixel-index polygons (cv2.fillPoly); COCO polygons are continuous
            # outlines (pixel centres inside): each source agrees with its own convention
            iou = max(_iou(rasterize_polygon(pts, W, H), mask), _iou(polygons_to_mask(pts, H, W), mask))
            assert iou > 0.9, (stem, k, iou)


def test_default_classes_are_the_categories_and_split_from_files(tmp_path):
    write_coco(tmp_path / "src")
    doc = json.loads((tmp_path / "src" / "instances.json").read_text())
    val = {**doc, "images": doc["images"][3:], "annotations": []}
    train = {**doc, "images": doc["images"][:3]}
    (tmp_path / "train.json").write_text(json.dumps(train))
    (tmp_path / "val.json").write_text(json.dumps(val))
    report = convert_coco(tmp_path / "train.json", tmp_path / "src" / "images", tmp_path / "out",
                          val_annotations=tmp_path / "val.json")
    assert report.images == {"train": 3, "val": 1}
    assert list(report.instances) == ["b_green", "b_half_ripened", "b_fully_ripened", "gripper"]
    assert report.counts["rip_none"] == 3  # no map: ripeness unknown except the attribute
    assert check_dataset(tmp_path / "out").ok


def test_round_trip_yolo_coco_yolo(tmp_path):
    make_dataset(tmp_path / "d")
    paths = export_coco(tmp_path / "d", tmp_path / "coco")
    assert sorted(p.name for p in paths) == ["train.json", "val.json"]
    doc = json.loads(paths[0].read_text())
    assert doc["categories"][0] == {"id": 1, "name": "strawberry", "supercategory": "harvest"}
    convert_coco(tmp_path / "coco" / "train.json", tmp_path / "d", tmp_path / "back",
                 val_annotations=tmp_path / "coco" / "val.json")
    names = load_data_yaml(tmp_path / "d").names
    assert load_data_yaml(tmp_path / "back").names == names
    for split in ("train", "val"):
        images = sorted(p.name for p in (tmp_path / "d" / "images" / split).iterdir())
        assert sorted(p.name for p in (tmp_path / "back" / "images" / split).iterdir()) == images
        for name in images:
            stem = name.rsplit(".", 1)[0]
            a, _ = read_label_file(tmp_path / "d" / "labels" / split / f"{stem}.txt", names)
            b = _rows(tmp_path / "back", split, stem, names)
            assert a.classes.tolist() == b.classes.tolist()
            np.testing.assert_allclose(a.ripeness, b.ripeness, atol=1e-6)  # NaN == NaN here
            for pa, pb in zip(a.polygons, b.polygons):
                np.testing.assert_allclose(pa, pb, atol=1e-4)  # polygon rounding (1/1000 px, 6 decimals)


def _edit(path, change):
    doc = json.loads(path.read_text())
    change(doc)
    path.write_text(json.dumps(doc))


@pytest.mark.parametrize("change, message", [
    (lambda d: d["annotations"][2].update(segmentation=rle_encode(np.ones((32, 48), bool))),
     "annotations entry 2 (id 3): RLE size [32, 48] differs from its image's [64, 96]"),
    (lambda d: d["annotations"][2]["segmentation"].update(size=[32, 32]), "not a valid RLE (RLE counts add up"),
    (lambda d: d["categories"].append({"id": 9, "name": "leaf"}) or d["annotations"].append(
        {"id": 99, "image_id": 1, "category_id": 9, "segmentation": [[1, 1, 5, 1, 5, 5]]}),
     "annotations entry 6 (id 99): category 'leaf' is not in --classes"),
    (lambda d: d["images"][0].update(width=200), "images entry 0 (id 1): width x height 200x64 disagree"),
    (lambda d: d["annotations"][0].update(image_id=77), "annotations entry 0 (id 1): image_id 77 is not in"),
])
def test_bad_input_names_file_and_entry_and_writes_nothing(tmp_path, change, message):
    write_coco(tmp_path / "src")
    _edit(tmp_path / "src" / "instances.json", change)
    with pytest.raises(HarvestError, match="instances.json") as err:
        convert_coco(tmp_path / "src" / "instances.json", tmp_path / "src" / "images", tmp_path / "out",
                     classes=CLASSES, ripeness_map=RIPENESS_MAP)
    assert message in str(err.value)
    assert not (tmp_path / "out").exists()


def test_ripeness_map_must_cover_the_categories_and_cli_errors(tmp_path):
    write_coco(tmp_path / "src")
    src = tmp_path / "src"
    result = CliRunner().invoke(app, ["data", "coco", str(src / "instances.json"), "--images", str(src / "images"),
                                      "--out", str(tmp_path / "o"), "--classes", CLASSES,
                                      "--ripeness-map", "b_green=0.0,b_fully_ripened=1.0"])
    assert result.exit_code == 2
    assert "annotations entry 2 (id 3): category 'b_half_ripened'" in result.stderr
    assert "not in --ripeness-map" in result.stderr
    (src / "broken.json").write_text('{"images": [\n  {"id": 1,,}]}')
    result = CliRunner().invoke(app, ["data", "coco", str(src / "broken.json"), "--images", str(src / "images"),
                                      "--out", str(tmp_path / "o")])
    assert result.exit_code == 2 and "broken.json:2: not valid JSON" in result.stderr
    assert not (tmp_path / "o").exists()


def test_classes_by_id_into_names_and_unknown_category(tmp_path):
    write_coco(tmp_path / "src")
    src = tmp_path / "src"
    report = convert_coco(src / "instances.json", src / "images", tmp_path / "ids",
                          classes="b_green=0,b_half_ripened=0,b_fully_ripened=0,gripper=1")
    assert report.instances == {"strawberry": 4, "hand": 1}  # ids index the default names strawberry, hand
    with pytest.raises(HarvestError, match="--classes: 'b_red' is not a category of the COCO file"):
        convert_coco(src / "instances.json", src / "images", tmp_path / "x", classes="b_red=strawberry")
    with pytest.raises(HarvestError, match="class id 2 for 'gripper' is beyond the names"):
        convert_coco(src / "instances.json", src / "images", tmp_path / "x", classes="b_green=0,gripper=2")
    assert not (tmp_path / "x").exists()


@pytest.mark.parametrize("existing_out", [False, True])
def test_full_disk_mid_import_leaves_no_half_dataset(tmp_path, monkeypatch, existing_out):
    """ENOSPC after half of an image's bytes (the second file written): one error line naming --out,
    exit 2, --out as it was (absent, or the empty folder given), no temporary folder beside it."""
    import errno
    import pathlib

    write_coco(tmp_path / "src")
    src, out = tmp_path / "src", tmp_path / "data" / "out"
    out.parent.mkdir()
    if existing_out:
        out.mkdir()
    real_write_bytes, calls = pathlib.Path.write_bytes, []

    def write_until_full(self, data):
        calls.append(self)
        if len(calls) == 2:
            real_write_bytes(self, data[: len(data) // 2])
            raise OSError(errno.ENOSPC, "No space left on device")
        return real_write_bytes(self, data)

    monkeypatch.setattr(pathlib.Path, "write_bytes", write_until_full)
    result = CliRunner().invoke(app, ["data", "coco", str(src / "instances.json"), "--images", str(src / "images"),
                                      "--out", str(out), "--classes", CLASSES])
    monkeypatch.undo()
    errors = [line for line in result.stderr.splitlines() if line.startswith("error: ")]
    assert result.exit_code == 2 and len(errors) == 1 and "Traceback" not in result.output, result.output
    assert errors[0].startswith(f"error: {out}: cannot write (No space left on device, ENOSPC)"), errors[0]
    assert len(calls) == 2, "the failure was not reached"
    assert sorted(p.name for p in out.parent.iterdir()) == (["out"] if existing_out else [])
    assert not existing_out or not any(out.iterdir())


def _roboflow_coco(tmp_path):
    """Roboflow's COCO export: train/ and valid/, each with its images and _annotations.coco.json."""
    import shutil

    write_coco(tmp_path / "src")
    doc = json.loads((tmp_path / "src" / "instances.json").read_text())
    for split, images in (("train", doc["images"][:3]), ("valid", doc["images"][3:])):
        folder = tmp_path / "rf" / split
        folder.mkdir(parents=True)
        ids = {img["id"] for img in images}
        part = {**doc, "images": images, "annotations": [a for a in doc["annotations"] if a["image_id"] in ids]}
        (folder / "_annotations.coco.json").write_text(json.dumps(part))
        for img in images:
            (folder / img["file_name"]).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy(tmp_path / "src" / "images" / img["file_name"], folder / img["file_name"])
    return tmp_path / "rf"


def test_val_images_default_to_the_folder_of_the_val_json(tmp_path):
    # issue 23: the val JSON's images are not under --images; they sit beside the JSON (Roboflow)
    rf = _roboflow_coco(tmp_path)
    report = convert_coco(rf / "train" / "_annotations.coco.json", rf / "train", tmp_path / "out",
                          val_annotations=rf / "valid" / "_annotations.coco.json")
    assert report.images == {"train": 3, "val": 1}
    assert check_dataset(tmp_path / "out").ok


def test_val_images_not_found_anywhere_names_val_images(tmp_path):
    rf = _roboflow_coco(tmp_path)
    for image in (rf / "valid").rglob("*.png"):
        image.rename(tmp_path / image.name)  # the val images are neither under --images nor beside the JSON
    result = CliRunner().invoke(app, ["data", "coco", str(rf / "train" / "_annotations.coco.json"), "--images",
                                      str(rf / "train"), "--out", str(tmp_path / "out"), "--val-annotations",
                                      str(rf / "valid" / "_annotations.coco.json")])
    assert result.exit_code == 2
    line = result.output.strip().splitlines()[-1]
    assert line.startswith("error: ") and "--val-images" in line and str(rf / "valid") in line, line
    assert not (tmp_path / "out").exists()
    result = CliRunner().invoke(app, ["data", "coco", str(rf / "train" / "_annotations.coco.json"), "--images",
                                      str(rf / "train"), "--out", str(tmp_path / "out"), "--val-annotations",
                                      str(rf / "valid" / "_annotations.coco.json"), "--val-images", str(tmp_path)])
    assert result.exit_code == 0, result.output
