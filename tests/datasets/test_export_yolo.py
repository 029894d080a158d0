"""``harvest data export-yolo`` (issue 23): a plain ultralytics YOLO-seg copy whose ripeness lives in a
sidecar that harvest reads back; ``--ripeness inline`` goes back to the paper's rows."""

from __future__ import annotations

import json
import math
import os
import subprocess
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from harvest.cli import app
from harvest.datasets.cache import load_split
from harvest.datasets.yolo import load_data_yaml, scan_split

from conftest import make_dataset


def _harvest(*args, code=0):
    result = CliRunner().invoke(app, [str(a) for a in args])
    assert result.exit_code == code, result.output
    return result


def _by_stem(data, split):
    return {e.image.stem: e for e in scan_split(load_data_yaml(data), split)[0]}


def _same_ripeness(a, b):
    return np.array_equal(np.isnan(a), np.isnan(b)) and np.allclose(a[~np.isnan(a)], b[~np.isnan(b)], atol=1e-6)


def test_export_yolo_is_plain_ultralytics_passes_check_and_round_trips_ripeness(tmp_path):
    src = make_dataset(tmp_path / "src")
    out = tmp_path / "yolo"
    result = _harvest("data", "export-yolo", src, "--out", out)
    assert "hard-linked" in result.output
    # plain ultralytics rows: an even number of values after the class id on every line
    for label in (out / "labels").rglob("*.txt"):
        for line in label.read_text().splitlines():
            assert (len(line.split()) - 1) % 2 == 0, (label, line)
    assert (out / "ripeness" / "train" / "train_0.txt").read_text() == "0.2\n2\n"
    image = out / "images" / "train" / "train_0.png"
    assert image.stat().st_ino == (src.parent / "images" / "train" / "train_0.png").stat().st_ino  # a hard link
    check = _harvest("data", "check", out, "--strict")
    assert "problems: none" in check.output and "sidecar" in check.output
    for split in ("train", "val"):
        before, after = _by_stem(src, split), _by_stem(out, split)
        assert before.keys() == after.keys()
        for stem, entry in before.items():
            got = after[stem]
            assert np.array_equal(entry.rows.classes, got.rows.classes)
            assert _same_ripeness(entry.rows.ripeness, got.rows.ripeness), stem
            assert all(np.allclose(p, q, atol=1e-6) for p, q in zip(entry.rows.polygons, got.rows.polygons))
    # the training loader (label cache included) sees the ripeness too
    scan = load_split(load_data_yaml(out), "train", cache=True)
    assert any(not math.isnan(float(r)) for e in scan.entries for r in e.rows.ripeness)


def test_inline_is_the_reverse_path_and_edited_labels_are_reported(tmp_path):
    src = make_dataset(tmp_path / "src")
    _harvest("data", "export-yolo", src, "--out", tmp_path / "yolo", "--copy")
    _harvest("data", "export-yolo", tmp_path / "yolo", "--out", tmp_path / "paper", "--ripeness", "inline")
    assert not (tmp_path / "paper" / "ripeness").exists()
    assert (tmp_path / "paper" / "labels" / "val" / "val_1.txt").read_text().split("\n")[0].split()[1] == "0.3"
    original, back = _by_stem(src, "val"), _by_stem(tmp_path / "paper", "val")
    assert all(_same_ripeness(original[s].rows.ripeness, back[s].rows.ripeness) for s in original)
    # a label edited after the export (a row removed) no longer lines up with its sidecar: reported, ignored
    label = tmp_path / "yolo" / "labels" / "val" / "val_0.txt"
    label.write_text(label.read_text().splitlines()[1] + "\n")
    check = _harvest("data", "check", tmp_path / "yolo")
    assert "ripeness_sidecar_mismatch" in check.output and "val_0.txt" in check.output
    assert np.isnan(_by_stem(tmp_path / "yolo", "val")["val_0"].rows.ripeness).all()


def test_export_yolo_refuses_a_used_folder_and_a_bad_mode(tmp_path):
    src = make_dataset(tmp_path / "src")
    (tmp_path / "used").mkdir()
    (tmp_path / "used" / "x").write_text("keep")
    assert "not empty" in _harvest("data", "export-yolo", src, "--out", tmp_path / "used", code=2).output
    assert "--ripeness" in _harvest("data", "export-yolo", src, "--out", tmp_path / "n", "--ripeness", "x",
                                    code=2).output


def test_an_edited_sidecar_invalidates_the_label_cache(tmp_path):
    from harvest.datasets.export_yolo import export_yolo

    export_yolo(make_dataset(tmp_path / "src"), tmp_path / "yolo")
    spec = load_data_yaml(tmp_path / "yolo")
    load_split(spec, "train", cache=True)
    (tmp_path / "yolo" / "ripeness" / "train" / "train_0.txt").write_text("0.9\n2\n")
    scan = load_split(spec, "train", cache=True)
    assert not scan.from_cache
    assert [float(e.rows.ripeness[0]) for e in scan.entries if e.image.stem == "train_0"] == pytest.approx([0.9])


# ultralytics (AGPL) is never imported by harvest: its own loader runs in its own venv (`make ulvenv`)
ULTRALYTICS_PYTHON = Path(os.environ.get("HARVEST_ULTRALYTICS_PYTHON", "/work/ulvenv/bin/python"))
READ_WITH_ULTRALYTICS = """
import json, sys
from ultralytics.data.dataset import YOLODataset
from ultralytics.data.utils import check_det_dataset
data = check_det_dataset(sys.argv[1])
out = {}
for split in ("train", "val"):
    ds = YOLODataset(img_path=data[split], data=data, task="segment", imgsz=64, augment=False)
    for label in ds.labels:
        stem = label["im_file"].rsplit("/", 1)[-1].rsplit(".", 1)[0]
        out[stem] = {"cls": [int(c) for c in label["cls"].reshape(-1)],
                     "segments": [s.tolist() for s in label["segments"]]}
print(json.dumps({"names": data["names"], "labels": out}))
"""


@pytest.mark.skipif(not ULTRALYTICS_PYTHON.exists(), reason="no ultralytics venv: run `make ulvenv`")
def test_ultralytics_own_loader_reads_the_export(tmp_path):
    """ultralytics' YOLODataset (task=segment) reads every image of `data export-yolo`'s folder with the
    classes and polygons harvest has for it."""
    src = make_dataset(tmp_path / "src")
    out = tmp_path / "yolo"
    _harvest("data", "export-yolo", src, "--out", out)
    env = {**os.environ, "YOLO_CONFIG_DIR": str(tmp_path / "ulcfg"), "YOLO_OFFLINE": "1"}
    proc = subprocess.run([str(ULTRALYTICS_PYTHON), "-c", READ_WITH_ULTRALYTICS, str(out / "data.yaml")],
                          capture_output=True, text=True, env=env, cwd=tmp_path, timeout=300)
    assert proc.returncode == 0, proc.stderr[-2000:]
    read = json.loads(proc.stdout.strip().splitlines()[-1])
    assert list(read["names"].values()) == load_data_yaml(out).names
    seen = 0
    for split in ("train", "val"):
        for stem, entry in _by_stem(src, split).items():
            got = read["labels"][stem]
            assert got["cls"] == [int(c) for c in entry.rows.classes], stem
            for want, theirs in zip(entry.rows.polygons, got["segments"]):
                assert np.allclose(np.asarray(theirs), want, atol=1e-5), stem
            seen += len(got["cls"])
    assert seen > 0
