"""Labelme import: round trip (polygon, rectangle, unknown label, every ripeness source), split, fuzzing."""

import base64
import json

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from typer.testing import CliRunner

from conftest import draw_image, tree_hashes
from harvest.cli import app
from harvest.datasets.check import check_dataset
from harvest.datasets.labelme import convert_labelme, parse_shapes, _load_one
from harvest.datasets.yolo import load_data_yaml, read_label_file
from harvest.errors import HarvestError

W, H = 96, 64


def shape(label, points, shape_type="polygon", description="", flags=None, **extra):
    return {"label": label, "points": points, "group_id": None, "description": description,
            "shape_type": shape_type, "flags": flags or {}, "mask": None, **extra}


def write_doc(folder, stem, shapes, embed=False):
    image = folder / f"{stem}.png"
    draw_image(image, [np.array([[10, 10], [40, 10], [30, 40]])], size=(H, W))
    doc = {"version": "5.5.0", "flags": {}, "shapes": shapes, "imagePath": f"{stem}.png",
           "imageData": None, "imageHeight": H, "imageWidth": W}
    if embed:
        doc["imageData"] = base64.b64encode(image.read_bytes()).decode()
        doc["imagePath"] = f"elsewhere/{stem}.png"
        image.unlink()
    (folder / f"{stem}.json").write_text(json.dumps(doc))


TRI = [[9.6, 6.4], [48.0, 6.4], [28.8, 32.0]]


@pytest.fixture
def labelme_dir(tmp_path):
    src = tmp_path / "src"
    src.mkdir()
    write_doc(src, "a", [shape("strawberry", TRI, description="0.85"),
                         shape("hand", [[0, 0], [48, 32]], shape_type="rectangle"),
                         shape("leaf", TRI)])
    write_doc(src, "b", [shape("strawberry_0.3", TRI), shape("Strawberry", TRI, flags={"ripeness": 1.05})])
    write_doc(src, "c", [shape("strawberry", TRI, attributes={"ripeness": "0.5"}),
                         shape("strawberry", TRI, shape_type="circle")], embed=True)
    write_doc(src, "d", [shape("strawberry", TRI)])
    return src


def rows_of(dst):
    out = {}
    for label in sorted((dst / "labels").rglob("*.txt")):
        out[label.stem] = label.read_text().splitlines()
    return out


def test_round_trip(labelme_dir, tmp_path):
    before = tree_hashes(labelme_dir)
    dst = tmp_path / "out"
    report = convert_labelme(labelme_dir, dst, val_fraction=0.25, seed=0)
    assert tree_hashes(labelme_dir) == before  # sources untouched
    assert report.images == {"train": 3, "val": 1}
    assert report.instances == {"strawberry": 5, "hand": 1}
    rows = rows_of(dst)
    tri = "0.100000 0.100000 0.500000 0.100000 0.300000 0.500000"
    assert rows["a"] == [f"0 0.85 {tri}", "1 2 0.000000 0.000000 0.500000 0.000000 0.500000 0.500000 0.000000 0.500000"]
    assert rows["b"] == [f"0 0.3 {tri}", f"0 1.05 {tri}"]
    assert rows["c"] == [f"0 0.5 {tri}"]
    assert rows["d"] == [tri.join(["0 ", ""])]  # no ripeness: plain ultralytics row
    kinds = sorted(p.kind for p in report.problems)
    assert kinds == ["missing_ripeness", "unknown_label", "unsupported_shape"]
    unknown = next(p for p in report.problems if p.kind == "unknown_label")
    assert str(unknown) == (f"{labelme_dir}/a.json: shape 3: unknown label 'leaf' (known: strawberry, hand); "
                            "rename it in Labelme (ripeness as a suffix like strawberry_0.85 is fine); left out")
    # the embedded image was decoded and written; the output is a valid dataset that loads back
    assert (dst / "images").rglob("c.png")
    assert check_dataset(dst).ok
    spec = load_data_yaml(dst)
    assert spec.names == ["strawberry", "hand"]
    label = next((dst / "labels").rglob("a.txt"))
    parsed, problems = read_label_file(label, spec.names)
    assert problems == [] and parsed.classes.tolist() == [0, 1] and np.isnan(parsed.ripeness[1])
    np.testing.assert_allclose(parsed.polygons[0] * [W, H], TRI, atol=1e-3)


def test_split_is_deterministic(labelme_dir, tmp_path):
    splits = []
    for name, seed in (("x", 3), ("y", 3), ("z", 4)):
        convert_labelme(labelme_dir, tmp_path / name, val_fraction=0.5, seed=seed)
        splits.append(sorted(p.stem for p in (tmp_path / name / "images" / "val").iterdir()))
    assert splits[0] == splits[1] and len(splits[0]) == 2


def test_conflicting_and_out_of_range_ripeness():
    doc = {"shapes": [shape("strawberry_0.4", TRI, description="0.6"), shape("strawberry", TRI, description="3")]}
    shapes, problems = parse_shapes(doc, "x.json", W, H, ["strawberry", "hand"])
    assert [s.ripeness for s in shapes] == [0.6, None]
    assert [p.kind for p in problems] == ["conflicting_ripeness", "ripeness_out_of_range"]
    assert str(problems[0]) == ("x.json: shape 1: ripeness given twice with different values "
                                "(description 0.6, label suffix 0.4); using description")


def test_bad_files_reported_and_refusals(tmp_path, labelme_dir):
    (labelme_dir / "broken.json").write_text("{not json")
    (labelme_dir / "noimage.json").write_text(json.dumps({"shapes": [], "imagePath": "gone.png"}))
    report = convert_labelme(labelme_dir, tmp_path / "out")
    kinds = {p.kind for p in report.problems}
    assert {"invalid_json", "missing_image"} <= kinds
    with pytest.raises(HarvestError, match="not empty"):
        convert_labelme(labelme_dir, tmp_path / "out")
    with pytest.raises(HarvestError, match="val-fraction"):
        convert_labelme(labelme_dir, tmp_path / "o2", val_fraction=1.0)
    with pytest.raises(HarvestError, match="no .json files"):
        convert_labelme(tmp_path / "out", tmp_path / "o3")


def test_size_mismatch_is_reported(tmp_path):
    src = tmp_path / "s"
    src.mkdir()
    write_doc(src, "a", [shape("strawberry", TRI)])
    doc = json.loads((src / "a.json").read_text())
    doc["imageWidth"] = 640
    (src / "a.json").write_text(json.dumps(doc))
    item, problems = _load_one(src / "a.json", src, ["strawberry", "hand"])
    assert item is None and problems[0].kind == "size_mismatch"


def test_cli(labelme_dir, tmp_path):
    result = CliRunner().invoke(app, ["data", "labelme", str(labelme_dir), "--out", str(tmp_path / "o"),
                                      "--val-fraction", "0.5", "--seed", "1"])
    assert result.exit_code == 0, result.output
    assert "images: train 2, val 2" in result.output and (tmp_path / "o" / "data.yaml").is_file()
    result = CliRunner().invoke(app, ["data", "labelme", str(tmp_path / "missing"), "--out", str(tmp_path / "p")])
    assert result.exit_code == 2 and result.output.startswith("error: ")


_json = st.recursive(st.one_of(st.none(), st.booleans(), st.floats(), st.integers(), st.text(max_size=8)),
                     lambda c: st.lists(c, max_size=4) | st.dictionaries(st.text(max_size=8), c, max_size=4),
                     max_leaves=20)
_point = st.lists(st.one_of(st.floats(), st.integers(), st.text(max_size=3)), min_size=0, max_size=3)
_shape = st.fixed_dictionaries({
    "label": st.one_of(st.sampled_from(["strawberry", "hand", "strawberry_0.5", "strawberry_9", "leaf", "hand_1"]),
                       st.text(max_size=10), _json),
    "points": st.one_of(st.lists(_point, max_size=6), _json),
    "shape_type": st.one_of(st.sampled_from(["polygon", "rectangle", "circle", None]), _json),
    "description": st.one_of(st.text(max_size=6), st.floats().map(str), _json),
    "flags": st.one_of(st.dictionaries(st.just("ripeness"), _json), _json),
})


@settings(max_examples=300, deadline=None)
@given(st.one_of(st.fixed_dictionaries({"shapes": st.lists(_shape, max_size=5)}), _json))
def test_fuzz_shapes_only_problems_escape(doc):
    shapes, problems = parse_shapes(doc, "f.json", W, H, ["strawberry", "hand"])
    for s in shapes:
        assert s.points.shape[1] == 2 and len(s.points) >= 3
        assert np.isfinite(s.points).all() and s.points.min() >= 0 and s.points.max() <= 1
        assert s.ripeness is None or 0 <= s.ripeness <= 1.1 or (s.cls == 1 and s.ripeness == 2)


@settings(max_examples=100, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(st.one_of(_json, st.fixed_dictionaries({"shapes": st.lists(_shape, max_size=3), "imagePath": _json,
                                                "imageData": st.one_of(st.text(max_size=12), _json),
                                                "imageWidth": _json, "imageHeight": _json})))
def test_fuzz_whole_file_only_problems_escape(tmp_path, doc):
    path = tmp_path / "f.json"
    path.write_text(json.dumps(doc))
    item, problems = _load_one(path, tmp_path, ["strawberry", "hand"])
    assert item is not None or problems
