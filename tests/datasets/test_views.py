"""``harvest data show`` / ``data stats`` (issue 14): the labels drawn, the numbers counted."""

from __future__ import annotations

import cv2
import numpy as np
from typer.testing import CliRunner

from harvest.cli import app
from harvest.datasets.coco import convert_coco
from harvest.datasets.views import dataset_stats, ripeness_colour

from conftest import make_dataset, tree_hashes
from import_fixtures import CLASSES, RIPENESS_MAP, write_coco


def test_show_draws_masks_and_writes_only_the_grid(tmp_path):
    make_dataset(tmp_path / "d")
    before = tree_hashes(tmp_path / "d")
    result = CliRunner().invoke(app, ["data", "show", str(tmp_path / "d"), "--split", "train", "-n", "3",
                                      "--out", str(tmp_path / "grid.png"), "--tile", "128"])
    assert result.exit_code == 0, result.output
    assert "3 images of split 'train'" in result.stdout
    grid = cv2.imread(str(tmp_path / "grid.png"))
    assert grid.shape == (2 * 130 + 2, 2 * 130 + 2, 3)  # 3 tiles in a 2 x 2 grid
    assert tree_hashes(tmp_path / "d") == before  # no cache, nothing changed in the dataset
    # the drawn copy differs from the plain image inside the labelled instances only
    from harvest.datasets.images import read_image
    from harvest.datasets.views import draw_labels
    from harvest.datasets.yolo import load_data_yaml, scan_split

    spec = load_data_yaml(tmp_path / "d")
    entry = next(e for e in scan_split(spec, "train")[0] if len(e.rows))
    image = read_image(entry.image)
    drawn = draw_labels(image, entry, spec.names, spec.has_ripeness())
    changed = (drawn != image).any(-1)
    assert changed.sum() > 0.05 * changed.size
    assert ripeness_colour(0.0)[1] > ripeness_colour(0.0)[0] and ripeness_colour(1.0)[0] > ripeness_colour(1.0)[1]


def test_stats_counts_and_figure(tmp_path):
    write_coco(tmp_path / "src")
    convert_coco(tmp_path / "src" / "instances.json", tmp_path / "src" / "images", tmp_path / "d",
                 classes=CLASSES, ripeness_map=RIPENESS_MAP)
    tables, facts = dataset_stats(tmp_path / "d")
    assert sum(facts["per_class"][s]["strawberry"] for s in facts["per_class"]) == 4
    assert sorted(facts["ripeness"].tolist()) == [0.0, 0.5, 0.9, 1.0]
    assert sorted(facts["per_image"].tolist()) == [0, 1, 2, 2]
    rip = {row[0]: row[1] for row in tables[1].rows}
    assert rip["[0.9, 1.0)"] == 1 and rip["[0.8, 0.9)"] == 0
    result = CliRunner().invoke(app, ["data", "stats", str(tmp_path / "d"), "--out", str(tmp_path / "s.png"),
                                      "--table", str(tmp_path / "s.json")])
    assert result.exit_code == 0, result.output
    assert "instances per class" in result.stdout and "instances per image" in result.stdout
    assert cv2.imread(str(tmp_path / "s.png")) is not None and (tmp_path / "s.json").is_file()
    bad = CliRunner().invoke(app, ["data", "show", str(tmp_path / "d"), "--split", "test", "--out", "x.png"])
    assert bad.exit_code == 2 and "split 'test' is not in the dataset YAML" in bad.stderr
    assert np.isfinite(facts["box_px"]).all()
