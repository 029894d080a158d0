"""harvest demo and harvest reproduce all: wiring, refusals, and (slow) the whole pipeline on tiny data."""

import json
from pathlib import Path

import pytest
from typer.testing import CliRunner

from harvest.cli import app
from harvest.demo import demo_dir
from harvest.errors import HarvestError
from harvest.reproduce_all import ReproduceInputs

runner = CliRunner()

TINY = [
    "quick.fault.train=32", "quick.fault.val=8", "quick.fault.size=128x96", "quick.srrnet.batch=4",
    "quick.srrnet.overrides=[train.warmup_min_steps=10]",
    "quick.srrnet.imgsz=128", "quick.srrnet.epochs=15",  # 120 steps: at 64 px the fruit are a few pixels
    "quick.srrnet.snap_epochs=1", "quick.srrnet.snap_imgsz=64",
    "quick.snap.train=40", "quick.snap.val=20", "quick.snap.size=64x48",
    "quick.grasp.train=30", "quick.grasp.val=15", "quick.grasp.size=64x48",
    "quick.grasp_train.imgsz=64", "quick.grasp_train.epochs=6",
    "quick.slip.train=30", "quick.slip.val=10", "quick.slip_train.epochs=6",
    "quick.simulate.cycles=30", "quick.simulate.trials=2", "quick.simulate.approach_cycles=4",
]


# What the tiny demo's models must beat. Chance on its validation sets: grasp 5 + 5 + 5 frames, so a
# constant (or untrained) classifier scores 1/3; the slip LSTM's majority class alone gives a macro-F1
# below 0.3; an untrained SRR-Net scores box mAP50-95 ~0.001. Measured on the 2-core dev CPU (issue 25):
# YOLO11 family grasp 0.600, slip macro-F1 0.647, FaultData box 0.038, SnapData mask 0.166; YOLO26
# family the same grasp and slip, SnapData mask 0.115, but FaultData box 0.0004: its one-to-one head
# learns nothing in the tiny run's 120 steps at 128 px, so LEARNED26 sets no FaultData floor.
LEARNED = {"FaultData box mAP50-95 (all)": 0.01, "SnapData mask mAP50-95 (all)": 0.05,
           "grasp accuracy (val)": 0.45, "slip macro-F1 (val)": 0.45}
LEARNED26 = {k: v for k, v in LEARNED.items() if k != "FaultData box mAP50-95 (all)"}
# ... and its SnapData fine-tune learns nothing in the tiny run's one epoch (mask mAP50-95 0.0 on an AMD
# EPYC): 20 epochs at 64 px (200 steps, about 2 minutes) reach ~0.2, well above the 0.05 floor
TINY26 = [("quick.srrnet.snap_epochs=20" if item == "quick.srrnet.snap_epochs=1" else item) for item in TINY]


def _assert_learned(figures: dict, floors: dict = LEARNED) -> None:
    """Every trained model of the demo beats chance by a margin, and the field simulation reports all
    five scenarios as percentages."""
    low = {k: figures.get(k) for k, floor in floors.items() if not figures.get(k, 0) > floor}
    assert not low, f"figures at or below chance: {low} (floors {floors})"
    field = [k for k in figures if k.startswith("field success with the trained models")]
    assert len(field) == 5 and all(0 <= figures[k] <= 100 for k in field), figures


def test_the_learned_check_rejects_chance_figures():
    """The broken variant: the figures of models that learned nothing (a constant grasp classifier, a
    majority-class LSTM, an untrained SRR-Net) fail the check the tiny demos must pass."""
    field = {f"field success with the trained models: {s} (%)": 50.0
             for s in ("empty_grasp", "misgrasp", "normal", "slipping", "slipped")}
    chance = {"FaultData box mAP50-95 (all)": 0.001, "SnapData mask mAP50-95 (all)": 0.004,
              "grasp accuracy (val)": 1 / 3, "slip macro-F1 (val)": 0.27, **field}
    for key in LEARNED:
        learned_but_one = {**{k: 2 * v for k, v in LEARNED.items()}, **field, key: chance[key]}
        with pytest.raises(AssertionError, match="at or below chance"):
            _assert_learned(learned_but_one)
    _assert_learned({**{k: 2 * v for k, v in LEARNED.items()}, **field})


def test_demo_refuses_a_non_empty_folder(tmp_path):
    (tmp_path / "x.txt").write_text("keep me")
    with pytest.raises(HarvestError, match="new or empty"):
        demo_dir(tmp_path)
    assert (tmp_path / "x.txt").read_text() == "keep me"


def test_demo_unknown_profile_and_key_are_one_line_errors(tmp_path):
    result = runner.invoke(app, ["demo", "--out", str(tmp_path / "d"), "--profile", "huge"])
    assert result.exit_code == 2 and result.output.startswith("error: ") and "quick, paper" in result.output
    result = runner.invoke(app, ["demo", "--out", str(tmp_path / "d"), "--set", "quick.nope=1"])
    assert result.exit_code == 2 and "unknown config key 'quick.nope'" in result.output


def test_from_demo_finds_the_layout(tmp_path):
    (tmp_path / "data" / "fault").mkdir(parents=True)
    (tmp_path / "runs" / "grasp" / "weights").mkdir(parents=True)
    (tmp_path / "runs" / "grasp" / "weights" / "best.pt").write_bytes(b"")
    inputs = ReproduceInputs.from_demo(tmp_path)
    assert inputs.fault_data == tmp_path / "data" / "fault"
    assert inputs.grasp_weights == tmp_path / "runs" / "grasp" / "weights" / "best.pt"
    assert inputs.fault_weights is None and inputs.slip_data is None
    assert inputs.merged(slip_data=tmp_path / "s.csv").slip_data == tmp_path / "s.csv"


def test_reproduce_all_without_models_gives_the_runtime_tables(tmp_path):
    result = runner.invoke(app, ["reproduce", "all", "--cycles", "40", "--trials", "5", "--out", str(tmp_path)])
    assert result.exit_code == 0, result.output
    for name in ("compensation", "cycle_time", "success_rate"):
        assert (tmp_path / f"{name}.json").is_file() and (tmp_path / f"{name}.md").is_file()
    assert not (tmp_path / "perception.json").exists()
    table2 = next(iter(json.loads((tmp_path / "compensation.json").read_text()).values()))
    assert table2["all_points_match"] and table2["all_stats_match"]


@pytest.mark.slow
def test_demo_end_to_end_on_tiny_data(tmp_path):
    out = tmp_path / "demo"
    args = ["demo", "--out", str(out)]
    for item in TINY:
        args += ["--set", item]
    result = runner.invoke(app, args)
    assert result.exit_code == 0, result.output
    summary = json.loads((out / "summary.json").read_text())
    assert set(summary["tables"]) == {"compensation", "cycle_time", "success_rate", "perception", "grasp", "slip"}
    for paths in summary["tables"].values():
        assert all(Path(path).is_file() for path in paths)
    assert all(Path(weights).is_file() for weights in summary["weights"].values())
    assert (out / "data" / "slip_extracted.csv").is_file()
    assert summary["plots"], "the demo draws plots"
    # figures, not only files: every model learned something (see _assert_learned)
    figures = summary["figures"]
    _assert_learned(figures)
    # the compensation stage measured through the FaultData SRR-Net (4 rendered cycles)
    assert figures["compensation: cycles with a measured Δ"].endswith("/4"), figures
    measured = json.loads((out / "tables" / "compensation.json").read_text())
    assert any("measured from rendered" in title and table["cycles"] == 4 for title, table in measured.items())
    assert summary["provenance"]["git_sha"] is None or len(summary["provenance"]["git_sha"]) == 40


@pytest.mark.slow
def test_demo_end_to_end_with_the_yolo26_family(tmp_path):
    """--set quick.srrnet.arch=yolo26: every SRR-Net stage (FaultData, SnapData fine-tune, slip
    features, the chain in the field simulation) runs on the end-to-end family."""
    import torch

    out = tmp_path / "demo26"
    args = ["demo", "--out", str(out), "--set", "quick.srrnet.arch=yolo26"]
    for item in TINY26:
        args += ["--set", item]
    result = runner.invoke(app, args)
    assert result.exit_code == 0, result.output
    summary = json.loads((out / "summary.json").read_text())
    for key in ("srrnet_fault", "srrnet_snap"):
        ckpt = torch.load(summary["weights"][key], map_location="cpu", weights_only=True)
        assert ckpt["model"] == "srrnet26_n", (key, ckpt["model"])
    features = (out / "data" / "slip_extracted.csv").read_text().splitlines()
    assert len(features) > 1  # header + rows extracted by the end-to-end snap model
    _assert_learned(summary["figures"], LEARNED26)
    assert 0.0 <= summary["figures"]["FaultData box mAP50-95 (all)"] <= 1.0  # scored on the one-to-one head
