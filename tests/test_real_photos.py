"""Real photos (issue 26): the shipped Roboflow export (data/real/strawberry_coco_1, MIT) imports with a
split by source photo, and SRR-Net-n trains on it without a mid-run collapse of its validation."""

from __future__ import annotations

import csv
import json
import re
import shutil
from pathlib import Path

import pytest

from harvest_cli import run_harvest

REAL = Path(__file__).resolve().parent.parent / "data" / "real" / "strawberry_coco_1"
IMPORT = ["--classes", "R_strawberry=strawberry,people=hand", "--names", "strawberry,hand",
          "--ripeness-map", "R_strawberry=1.0"]
SOURCE = re.compile(r"^(.+)_jpg\.rf\.[0-9a-f]{32}$")


def _subset(dst: Path, sources: int, versions: int) -> Path:
    """The first ``versions`` exported versions of the first ``sources`` source photos, as a COCO file + images."""
    doc = json.loads((REAL / "_annotations.coco.json").read_text())
    chosen: dict[str, list[dict]] = {}
    for image in sorted(doc["images"], key=lambda entry: entry["file_name"]):
        group = SOURCE.match(Path(image["file_name"]).stem).group(1)
        if group in chosen or len(chosen) < sources:
            if len(chosen.setdefault(group, [])) < versions:
                chosen[group].append(image)
    keep = {image["id"] for images in chosen.values() for image in images}
    doc["images"] = [image for image in doc["images"] if image["id"] in keep]
    doc["annotations"] = [a for a in doc["annotations"] if a["image_id"] in keep]
    dst.mkdir(parents=True)
    for image in doc["images"]:
        shutil.copy(REAL / image["file_name"], dst / image["file_name"])
    (dst / "_annotations.coco.json").write_text(json.dumps(doc))
    return dst / "_annotations.coco.json"


def _import(tmp_path: Path, sources: int, versions: int, fraction: float) -> Path:
    annotations = _subset(tmp_path / "src", sources, versions)
    out = tmp_path / "straw"
    run_harvest("data", "coco", annotations, "--images", annotations.parent, "--out", out, *IMPORT,
                "--val-fraction", fraction)
    return out


def _sources(folder: Path) -> list[str]:
    return [SOURCE.match(p.stem).group(1) for p in folder.iterdir()]


def test_coco_import_keeps_the_versions_of_a_source_photo_together(tmp_path):
    out = _import(tmp_path, sources=12, versions=3, fraction=0.25)
    train, val = _sources(out / "images" / "train"), _sources(out / "images" / "val")
    assert not set(train) & set(val)
    assert len(val) == 9 and len(set(val)) == 3  # 3 whole sources of 3 versions: round(36 × 0.25)
    assert len(train) == 27
    assert "versions of one Roboflow source photo kept together" in (out / "data.yaml").read_text()


def _curve(results_csv: Path) -> list[float]:
    with open(results_csv, newline="") as fh:
        return [float(row["val_fitness"]) for row in csv.DictReader(fh)]


@pytest.mark.slow
def test_srrnet_learns_real_photos_without_a_collapse(tmp_path):
    """SRR-Net-n seg, 150 real source photos (120 train / 30 val, split by source), 192 px, 15 epochs of
    8 steps, seed 1. Once the network detects (previous epoch's validation fitness >= 0.1: below it the
    all-class fitness is the noise of near-chance APs, e.g. 0.06 -> 0.02) and after the 3 warm-up epochs,
    no epoch's fitness is more than 30 % below the previous epoch's; and best.pt ends with strawberry box
    mAP50-95 >= 0.45 (measured 0.606, mAP50 0.984, largest fall 6 %, with precise BN on an AMD EPYC at 1
    thread, 2026-12-21; 0.53 with the first, letterboxed variant; the untrained network scores ~0).
    Before issue 26's fix the checkpoints carried BatchNorm running averages of older weights and the
    validation of the epoch after the warm-up fell to ~0 (docs/training.md); train.precise_bn=0 brings that
    trainer back."""
    data = _import(tmp_path, sources=150, versions=1, fraction=0.2)
    run = tmp_path / "run"
    run_harvest("train", "srrnet", "--data", data, "--variant", "seg", "--epochs", 15, "--imgsz", 192,
                "--batch", 16, "--seed", 1, "--device", "cpu", "--out", run, timeout=1800)
    curve = _curve(run / "results.csv")
    drops = [(prev - cur) / prev for prev, cur in zip(curve[3:], curve[4:]) if prev >= 0.1]
    assert drops and max(drops) <= 0.30, curve
    scored = tmp_path / "eval.json"
    run_harvest("eval", "srrnet", "--weights", run / "weights" / "best.pt", "--data", data, "--device", "cpu",
                "--out", scored)
    strawberry = json.loads(scored.read_text())["strawberry"]
    assert strawberry["box"]["mAP50_95"] >= 0.45, strawberry
