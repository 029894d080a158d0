"""Relocatable datasets (issue 14): a copied dataset reads its own files, never the original's."""

from __future__ import annotations

import shutil

from typer.testing import CliRunner

from harvest.cli import app
from harvest.datasets.synth import generate
from harvest.datasets.yolo import load_data_yaml


def _damage_six(root):
    """Plant six problems, each in a different file; returns the problem kinds expected."""
    labels = sorted((root / "labels" / "train").glob("*.txt"))
    (labels[0]).write_text("0 0.5 0.1 0.1 abc 0.2 0.3 0.3\n")                  # non-numeric value
    (labels[1]).write_text("7 0.5 0.1 0.1 0.2 0.1 0.2 0.2\n")                  # class out of range
    (labels[2]).write_text("0 0.5 0.1 0.1 0.2 0.1 nan 0.2\n")                  # non-finite value
    (labels[3]).write_text("0 0.5 10 10 20 10 20 20\n")                        # pixel coordinates
    image = sorted((root / "images" / "val").glob("*.jpg"))[0]
    image.write_bytes(image.read_bytes()[: len(image.read_bytes()) // 2])    # truncated image
    (root / "labels" / "val" / "stray.txt").write_text("0 0.5 0.1 0.1 0.2 0.1 0.2 0.2\n")  # label, no image
    return {"non_numeric_value", "class_out_of_range", "non_finite_value", "coords_out_of_range",
            "label_without_image"}


def test_copied_and_damaged_dataset_reports_the_six_problems_of_the_copy(tmp_path):
    generate("fault", tmp_path / "f", 4, 2, "64x48", seed=0)
    assert "path:" not in (tmp_path / "f" / "data.yaml").read_text().replace("'path:'", "")
    shutil.copytree(tmp_path / "f", tmp_path / "bad")
    kinds = _damage_six(tmp_path / "bad")
    runner = CliRunner()
    result = runner.invoke(app, ["data", "check", str(tmp_path / "bad"), "--strict"])
    assert result.exit_code == 2, result.output
    assert "6 problem(s) found" in result.stderr
    assert f"dataset root: {tmp_path / 'bad'}" in result.stdout
    for kind in kinds:
        assert kind in result.stdout
    assert "warning:" not in result.output
    clean = runner.invoke(app, ["data", "check", str(tmp_path / "f"), "--strict"])  # the original is intact
    assert clean.exit_code == 0 and "problems: none" in clean.stdout


def test_missing_relative_and_outside_paths(tmp_path):
    generate("fault", tmp_path / "f", 2, 1, "64x48", seed=0)
    yaml_text = (tmp_path / "f" / "data.yaml").read_text()
    assert load_data_yaml(tmp_path / "f").root == tmp_path / "f"  # no path: = the YAML's folder
    (tmp_path / "f" / "sub").mkdir()
    (tmp_path / "f" / "sub" / "d.yaml").write_text("path: ..\n" + yaml_text)  # relative to the YAML's folder
    spec = load_data_yaml(tmp_path / "f" / "sub" / "d.yaml")
    assert spec.root == tmp_path / "f" and spec.root_outside
    # an old dataset: an absolute path written by an earlier version, then copied
    shutil.copytree(tmp_path / "f", tmp_path / "copy")
    (tmp_path / "copy" / "data.yaml").write_text(f"path: {tmp_path / 'f'}\n" + yaml_text)
    result = CliRunner().invoke(app, ["data", "check", str(tmp_path / "copy")])
    assert result.exit_code == 0
    warnings = [line for line in result.stdout.splitlines() if "warning:" in line]
    assert len(warnings) == 1 and "points outside the YAML's folder" in warnings[0]
    assert f"dataset root: {tmp_path / 'f'}" in result.stdout
