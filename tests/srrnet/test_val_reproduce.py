"""Fitness and results.csv scalars (val.py); the perception table and its paper rows (reproduce.py)."""

from __future__ import annotations

import json
import math

import pytest

from harvest.srrnet.reproduce import paper_dataset, perception_table
from harvest.srrnet.val import check_imgsz, fitness, metrics_row
from harvest.errors import HarvestError


def _record(box, mask=None, mae=None, instances=5):
    keys = ("P", "R", "mAP50", "mAP50_95")
    out = {"box": dict(zip(keys, box)), "ripeness_MAE": mae, "instances": instances}
    if mask is not None:
        out["mask"] = dict(zip(keys, mask))
    return out


def _results(with_masks=True):
    mask = (0.5, 0.4, 0.6, 0.3) if with_masks else None
    return {"strawberry": _record((0.8, 0.7, 0.9, 0.5), mask, 0.05),
            "hand": _record((0.9, 0.9, 0.95, 0.7), mask, None),
            "all": {**_record((0.85, 0.8, 0.925, 0.6), mask, 0.05), "images": 3}}


def test_fitness_is_yolo_weighted_box_plus_mask():
    assert fitness(_results()) == pytest.approx(0.1 * 0.925 + 0.9 * 0.6 + 0.1 * 0.6 + 0.9 * 0.3)
    assert fitness(_results(with_masks=False)) == pytest.approx(0.1 * 0.925 + 0.9 * 0.6)
    undefined = _results()
    undefined["all"]["box"]["mAP50"] = None
    assert math.isnan(fitness(undefined))


def test_metrics_row_names_every_column():
    row = metrics_row(_results())
    assert row["box_mAP50_95"] == 0.6 and row["mask_P"] == 0.5 and row["ripeness_MAE"] == 0.05
    per_class = {f"{c}_{k}_mAP50_95" for c in ("strawberry", "hand") for k in ("box", "mask")}
    assert set(row) == {f"{k}_{m}" for k in ("box", "mask") for m in ("P", "R", "mAP50", "mAP50_95")} | {
        "ripeness_MAE", "fitness"} | per_class
    assert row["strawberry_box_mAP50_95"] == 0.5 and row["hand_box_mAP50_95"] == 0.7
    assert row["hand_mask_mAP50_95"] == 0.3
    assert "mask_P" not in metrics_row(_results(with_masks=False))
    assert "hand_mask_mAP50_95" not in metrics_row(_results(with_masks=False))


def test_imgsz_is_rounded_up_to_a_multiple_of_32(capsys):
    assert check_imgsz(64) == 64 and capsys.readouterr().err == ""
    assert (check_imgsz(100), check_imgsz(31), check_imgsz(50)) == (128, 32, 64)
    assert "--imgsz 100 is not a multiple" in capsys.readouterr().err
    for bad in (0, -32):
        with pytest.raises(HarvestError, match="positive number of pixels"):
            check_imgsz(bad)


def test_paper_dataset_by_class_names():
    assert paper_dataset(["strawberry", "hand"]) == "FaultData"
    assert paper_dataset(["background", "strawberry"]) == "SnapData"
    assert paper_dataset(["apple"]) is None


def test_perception_table_puts_paper_beside_measured():
    measured = {"YOLOv11": _results(with_masks=False), "YOLOv11-seg": _results(), "SRR-Net": _results()}
    table = perception_table(measured, ["strawberry", "hand"], "FaultData", {"YOLOv11": 60.0}, "budget")
    sources = [(r[0], r[1], r[2]) for r in table.rows]
    assert ("SRR-Net", "strawberry", "paper") in sources and ("SRR-Net", "all", "measured") in sources
    paper_row = next(r for r in table.rows if r[:3] == ["SRR-Net", "strawberry", "paper"])
    assert paper_row[3:7] == [0.90, 0.81, 0.88, 0.63] and paper_row[-1] == 0.04
    det_row = next(r for r in table.rows if r[:3] == ["YOLOv11", "hand", "measured"])
    assert math.isnan(det_row[7])  # no masks for the det variant
    data = json.loads(table.to_json())
    assert data["models"]["SRR-Net"]["strawberry"]["measured"]["box"]["mAP50_95"] == 0.5
    assert data["models"]["YOLOv11-seg"]["hand"]["paper"]["mask"]["mAP50_95"] == 0.65
    assert data["dataset"] == "FaultData" and data["train_seconds"] == {"YOLOv11": 60.0}


@pytest.mark.slow
def test_reproduce_perception_cli_trains_three_variants(tmp_path):
    from typer.testing import CliRunner

    from harvest.cli import app
    from harvest.datasets.synth import generate

    data = tmp_path / "data"
    generate("fault", data, train=4, val=2, size="96x64", seed=4)
    out = tmp_path / "perception.json"
    result = CliRunner().invoke(app, ["reproduce", "perception", "--data", str(data), "--epochs", "1", "--imgsz",
                                      "64", "--batch", "4", "--runs", str(tmp_path / "runs"), "--out", str(out)])
    assert result.exit_code == 0, result.output
    assert sorted(p.name for p in (tmp_path / "runs").iterdir()) == ["det", "seg", "srr"]
    payload = json.loads(out.read_text())
    assert set(payload["models"]) == {"YOLOv11", "YOLOv11-seg", "SRR-Net"}
    assert "mask" not in payload["models"]["YOLOv11"]["strawberry"]["measured"]
    assert "mask" in payload["models"]["SRR-Net"]["strawberry"]["measured"]
