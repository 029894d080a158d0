"""harvest info srrnet: parameters, GFLOPs against YOLO11's published figures, CLI JSON keys."""

import json

import pytest
from typer.testing import CliRunner

from harvest.cli import app
from harvest.errors import HarvestError
from harvest.srrnet.info import srrnet_info


def test_n_seg_80_classes_matches_yolo11_figures():
    table = srrnet_info("n", "seg", 80, 320)
    assert table.data["params"] == 2_876_848
    # GFLOPs scale with the pixel count: YOLO11n-seg's 10.5 at 640 is ~2.63 at 320 (thop convention)
    assert table.data["gflops_thop"] == pytest.approx(10.5 / 4, rel=0.03)
    assert table.data["gflops"] < table.data["gflops_thop"]  # the real count has no transposed-conv overcount
    assert sum(row["params"] for row in table.data["layers"]) == table.data["params"]


def test_rejects_bad_options():
    with pytest.raises(HarvestError, match="multiple of 32"):
        srrnet_info("n", "srr", 2, 100)
    with pytest.raises(HarvestError, match="variant"):
        srrnet_info("n", "both", 2, 64)


def test_cli_writes_json(tmp_path):
    out = tmp_path / "info.json"
    result = CliRunner().invoke(app, ["info", "srrnet", "--model", "n", "--variant", "srr", "--nc", "2",
                                      "--imgsz", "64", "--out", str(out)])
    assert result.exit_code == 0, result.output
    data = json.loads(out.read_text())
    assert data["params"] == 2_857_321 and data["gflops"] > 0
    assert "C2PSA" in result.output and "Head[srr]" in result.output
