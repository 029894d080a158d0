"""Label rows: ripeness by parity, placeholders, every row problem with its exact message, fuzzing."""

import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from harvest.datasets.yolo import label_path_for, load_data_yaml, parse_label_text
from harvest.errors import HarvestError
from pathlib import Path

import pytest

NAMES = ["strawberry", "hand"]
TRI = "0.1 0.1 0.5 0.1 0.3 0.4"


def parse(text):
    return parse_label_text(text, "l.txt", NAMES)


def test_odd_count_has_ripeness_even_is_plain_ultralytics():
    rows, problems = parse(f"0 0.85 {TRI}\n0 {TRI} 0.2 0.3\n")
    assert problems == []
    assert rows.ripeness[0] == np.float32(0.85) and math.isnan(rows.ripeness[1])
    assert [len(p) for p in rows.polygons] == [3, 4]
    assert rows.lines.tolist() == [1, 2]


def test_hand_placeholder_is_nan():
    rows, problems = parse(f"1 2 {TRI}\n")
    assert problems == [] and rows.classes.tolist() == [1] and math.isnan(rows.ripeness[0])


def test_small_overshoot_is_clipped_silently():
    rows, problems = parse("0 0.5 -0.005 0.1 1.009 0.1 0.5 0.5\n")
    assert problems == [] and rows.polygons[0].min() == 0.0 and rows.polygons[0].max() == 1.0


CASES = [
    ("0 0.5 abc 0.1 0.2 0.3 0.4 0.5", "non_numeric_value",
     "l.txt:1: value 3 'abc' is not a number; rows are '<cls> [<ripeness>] x1 y1 x2 y2 …'"),
    (f"0 nan {TRI}", "non_finite_value", "l.txt:1: value 2 is nan; every value must be a finite number"),
    (f"0 0.5 {TRI} inf 0.2", "non_finite_value", "l.txt:1: value 9 is inf; every value must be a finite number"),
    (f"3 0.5 {TRI}", "class_out_of_range",
     "l.txt:1: class id 3 is not one of names (0: strawberry, 1: hand); fix the row or add the class to names in the data YAML"),
    (f"0.5 0.5 {TRI}", "class_out_of_range",
     "l.txt:1: class id 0.5 is not one of names (0: strawberry, 1: hand); fix the row or add the class to names in the data YAML"),
    ("0 0.5 0.5 0.2 0.2", "wrong_value_count",
     "l.txt:1: 4 values after the class id: a detection box (cx cy w h), not a polygon; convert boxes to 4-point polygons"),
    ("0 0.5", "wrong_value_count",
     "l.txt:1: 1 values after the class id: a row needs a polygon of at least 3 vertices after the class"),
    ("0 0.5 0.1 0.1", "polygon_too_few_points", "l.txt:1: polygon has 1 point(s); at least 3 are needed"),
    ("0 0.5 0.1 0.1 0.5 0.1 0.3 1.2", "coords_out_of_range",
     "l.txt:1: coordinate 1.2 is outside [0, 1] (beyond the 1 % tolerance); vertices must be normalised by the image width and height"),
    ("0 0.5 0.1 0.1 0.5 -0.02 0.3 0.5", "coords_out_of_range",
     "l.txt:1: coordinate -0.02 is outside [0, 1] (beyond the 1 % tolerance); vertices must be normalised by the image width and height"),
    (f"0 1.3 {TRI}", "ripeness_out_of_range",
     "l.txt:1: ripeness 1.3 of class 'strawberry' is outside [0, 1.1]; fix the value (it is ignored in training)"),
]


@pytest.mark.parametrize("text,kind,message", CASES, ids=[c[1] + str(i) for i, c in enumerate(CASES)])
def test_row_problem_messages(text, kind, message):
    _, problems = parse(text + "\n")
    assert [p.kind for p in problems] == [kind]
    assert str(problems[0]) == message


def test_duplicates_removed_and_counted():
    rows, problems = parse(f"0 0.5 {TRI}\n1 2 {TRI}\n0 0.5 {TRI}\n")
    assert len(rows) == 2
    assert [str(p) for p in problems] == ["l.txt:3: duplicate of line 1; removed (in memory only)"]
    assert not problems[0].skips_image


def test_bad_ripeness_keeps_instance_without_ripeness():
    rows, problems = parse(f"0 1.5 {TRI}\n")
    assert len(rows) == 1 and math.isnan(rows.ripeness[0]) and not problems[0].skips_image


def test_label_path_swaps_last_images_folder():
    assert label_path_for(Path("/d/images/x/images/train/a.jpg")) == Path("/d/images/x/labels/train/a.txt")
    assert label_path_for(Path("/d/flat/a.png")) == Path("/d/flat/a.txt")


def test_yaml_names_as_list_or_dict_and_folder(tmp_path):
    (tmp_path / "images" / "train").mkdir(parents=True)
    (tmp_path / "d.yaml").write_text("path: .\ntrain: images/train\nval: images/train\nnames: [strawberry, hand]\n")
    spec = load_data_yaml(tmp_path)  # the folder holding a single YAML
    assert spec.names == NAMES and spec.root == tmp_path and spec.has_ripeness().tolist() == [True, False]
    (tmp_path / "d.yaml").write_text("train: images/train\nval: images/train\nnames: {1: hand, 0: strawberry}\n")
    assert load_data_yaml(tmp_path / "d.yaml").names == NAMES


@pytest.mark.parametrize("text,match", [
    ("train: a\nval: b\n", "missing 'names'"),
    ("train: a\nnames: [x]\n", "missing 'val'"),
    ("train: a\nval: b\nnames: {0: x, 2: y}\n", "without gaps"),
    ("train: [a\n", "not valid YAML"),
    ("- a\n- b\n", "must be a mapping"),
    ("train: a\nval: b\nnames: [a, b]\nnc: 3\n", "disagrees"),
])
def test_bad_yaml_is_harvest_error(tmp_path, text, match):
    (tmp_path / "data.yaml").write_text(text)
    with pytest.raises(HarvestError, match=match):
        load_data_yaml(tmp_path / "data.yaml")


def test_missing_data_is_harvest_error(tmp_path):
    with pytest.raises(HarvestError, match="no dataset YAML"):
        load_data_yaml(tmp_path)
    with pytest.raises(HarvestError, match="not found"):
        load_data_yaml(tmp_path / "nope.yaml")


_token = st.one_of(st.floats(allow_nan=True, allow_infinity=True).map(repr), st.integers(-3, 5).map(str),
                   st.text(max_size=6), st.sampled_from(["nan", "inf", "-0", "1e400", "0x1", "２"]))


@settings(max_examples=300, deadline=None)
@given(st.lists(st.lists(_token, max_size=12).map(" ".join), max_size=6).map("\n".join))
def test_fuzz_label_rows_only_problems_escape(text):
    rows, problems = parse(text)
    assert len(rows.classes) == len(rows.ripeness) == len(rows.polygons) == len(rows.lines)
    for poly in rows.polygons:
        assert poly.shape[0] >= 3 and np.isfinite(poly).all() and poly.min() >= 0 and poly.max() <= 1
    ok = rows.ripeness[~np.isnan(rows.ripeness)]
    assert ((ok >= 0) & (ok <= 1.1)).all()
    assert all(p.line is not None for p in problems)
