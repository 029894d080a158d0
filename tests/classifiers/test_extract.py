"""harvest extract slip-features: SlipData format, ground truth carried, zeros without fruit, areas sum to 1."""

import csv
import json
import shutil

import numpy as np
import pytest
from typer.testing import CliRunner

from harvest.cli import app

from harvest.classifiers.extract import find_frames
from harvest.datasets.slip import COLUMNS, read_slip_csv
from harvest.datasets.synth import generate
from harvest.errors import HarvestError

from test_adapters import tiny_checkpoint


@pytest.fixture(scope="module")
def snap(tmp_path_factory):
    root = tmp_path_factory.mktemp("extract")
    generate("snap", root / "snap", train=10, val=4, size=(64, 48), seed=2)
    return {"data": root / "snap", "weights": tiny_checkpoint(root / "snap.pt", "srrnet"), "root": root}


def harvest(*args):
    return CliRunner().invoke(app, [str(a) for a in args])


def rows(path):
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))


def test_cli_writes_slipdata_with_states_and_reports_truth(snap, tmp_path):
    out, report = tmp_path / "slip.csv", tmp_path / "report.json"
    result = harvest("extract", "slip-features", "--weights", snap["weights"], "--source", snap["data"],
                     "--out", out, "--conf", "0.0", "--report", report)
    assert result.exit_code == 0, result.output
    with open(out, newline="") as fh:
        assert next(csv.reader(fh)) == list(COLUMNS)
    states = rows(snap["data"] / "states.csv")
    written = rows(out)
    assert len(written) == len(states) == 14
    assert [(r["sequence"], r["frame"], r["label"]) for r in written] == \
        [(s["sequence"], s["frame"], s["state"]) for s in states]
    features = np.array([[float(r[c]) for c in COLUMNS[2:9]] for r in written])
    np.testing.assert_allclose(features[:, :3].sum(1), 1.0, atol=2e-6)
    assert ((features >= 0) & (features <= 1)).all()
    sequences = read_slip_csv(out)  # the SlipData reader accepts it as is
    assert sum(len(s) for s in sequences) == 14
    truth = json.loads(report.read_text())["truth"]
    assert truth["frames"] == 14
    gt = np.array([[float(r[c]) for c in COLUMNS[2:9]] for r in rows(snap["data"] / "slip.csv")])
    assert truth["mae"]["strawberry_area"] == pytest.approx(np.abs(features[:, 0] - gt[:, 0]).mean(), abs=1e-5)


def test_no_detection_gives_zero_strawberry_features(snap, tmp_path):
    out = tmp_path / "slip.csv"
    result = harvest("extract", "slip-features", "--weights", snap["weights"], "--source", snap["data"],
                     "--out", out, "--conf", "1.0")
    assert result.exit_code == 0, result.output
    for row in rows(out):
        assert [float(row[c]) for c in COLUMNS[2:9]] == [0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0]


def test_frame_layouts_without_states(snap, tmp_path):
    named, folders = tmp_path / "named", tmp_path / "folders"
    named.mkdir()
    for image in sorted((snap["data"] / "images" / "train").glob("*.jpg")):
        shutil.copy(image, named / image.name)  # seqSSSS_fFFF.jpg
        seq = image.stem.split("_f")[0]
        (folders / seq).mkdir(parents=True, exist_ok=True)
        shutil.copy(image, folders / seq / image.name)
    by_name, by_folder = find_frames(named), find_frames(folders)
    assert len(by_name) == len(by_folder) == 10
    assert [(f.sequence, f.frame) for f in by_name] == [(f.sequence, f.frame) for f in by_folder]
    assert all(f.state is None for f in by_name)
    out = tmp_path / "slip.csv"
    result = harvest("extract", "slip-features", "--weights", snap["weights"], "--source", named, "--out", out)
    assert result.exit_code == 0, result.output
    assert all(r["label"] == "" for r in rows(out))
    assert "label cell is empty" in result.output


def test_bad_sources_are_one_error_line(snap, tmp_path):
    result = harvest("extract", "slip-features", "--weights", snap["weights"], "--source", tmp_path / "nope",
                     "--out", tmp_path / "x.csv")
    assert result.exit_code == 2 and result.output.startswith("error: ") and "Traceback" not in result.output
    broken = tmp_path / "broken"
    broken.mkdir()
    (broken / "states.csv").write_text("sequence,frame,split,image,state\n0,0,train,images/missing.jpg,0\n")
    with pytest.raises(HarvestError, match="not found") as info:
        find_frames(broken)
    assert info.value.line == 2
    result = harvest("extract", "slip-features", "--weights", snap["weights"], "--source", snap["data"],
                     "--out", tmp_path / "slip.txt")
    assert result.exit_code == 2 and ".csv" in result.output
