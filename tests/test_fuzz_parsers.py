"""Fuzzing the toolkit's text parsers (issue 7): only ``HarvestError`` (or returned Problems) may escape.

Targets: label rows (``yolo.parse_label_text``), SlipData CSV (``slip.read_slip_csv``), Labelme
JSON files (``labelme._load_one``), COCO results (``coco.read_coco_results``), compensation trials
(``trials.parse_trials``), ``--set`` overrides (``config.apply_overrides``) and image headers
(``images.inspect_bytes`` / ``decode_image_bytes``). Inputs are built from near-valid pieces
(a valid row or header with one part replaced by junk) plus raw text, so most examples reach
deep into each parser rather than failing on the first character.

Short by default (``make test``); ``HARVEST_FUZZ_EXAMPLES=5000`` (``benchmarks/fuzz.py``) runs
the long version of the same properties.
"""

from __future__ import annotations

import base64
import json
import math
import os
import string

import cv2
import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from harvest.errors import HarvestError

EXAMPLES = int(os.environ.get("HARVEST_FUZZ_EXAMPLES", "120"))
FUZZ = settings(max_examples=EXAMPLES, deadline=None, derandomize=EXAMPLES <= 200,
                suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])
NAMES = ["strawberry", "hand"]

# numbers as a user's tools write them, and the junk that ends up in their place
number_text = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True).map(repr),
    st.integers(-10**30, 10**30).map(str),
    st.floats(-2, 2, allow_nan=False).map(lambda v: f"{v:.6f}"),
    st.sampled_from(["nan", "inf", "-inf", "1e999", "-0", "0x10", "1_000", "", " ", "٣", "1,5", "NaN", "+.5", "e5"]),
)
junk = st.one_of(number_text, st.text(max_size=8), st.text(alphabet=string.printable, max_size=8))


def _lines(cells: st.SearchStrategy, sep: str, min_cells: int, max_cells: int) -> st.SearchStrategy:
    return st.lists(st.lists(cells, min_size=min_cells, max_size=max_cells).map(sep.join), max_size=12).map(
        "\n".join)


# -- label rows ---------------------------------------------------------------------------------


label_text = st.one_of(_lines(number_text, " ", 0, 16), _lines(junk, " ", 0, 12),
                       st.text(max_size=200), st.binary(max_size=120).map(lambda b: b.decode("latin-1")))


@FUZZ
@given(text=label_text, names=st.sampled_from([NAMES, ["strawberry"], ["strawberry", "background", "hand"]]))
def test_label_rows_never_raise_and_keep_only_valid_instances(text, names):
    from harvest.datasets.yolo import RIPENESS_RANGE, parse_label_text

    rows, problems = parse_label_text(text, "x.txt", names)
    n_lines = len(text.splitlines())
    assert len(rows.polygons) == len(rows.classes) == len(rows.ripeness) == len(rows.lines)
    for cls, rip, poly, line in zip(rows.classes, rows.ripeness, rows.polygons, rows.lines):
        assert 0 <= cls < len(names) and 1 <= line <= n_lines
        assert poly.ndim == 2 and poly.shape[1] == 2 and poly.shape[0] >= 3
        assert np.isfinite(poly).all() and poly.min() >= 0 and poly.max() <= 1
        assert math.isnan(rip) or RIPENESS_RANGE[0] <= rip <= RIPENESS_RANGE[1]
    for p in problems:
        assert p.path == "x.txt" and p.line is not None and 1 <= p.line <= n_lines and p.message


# -- SlipData CSV -------------------------------------------------------------------------------

SLIP_HEADER = "sequence,frame,strawberry_area,gripper_area,background_area,w,h,x,y,label"


@st.composite
def slip_csv(draw) -> str:
    """A SlipData CSV: valid rows, each with a chance of one cell replaced, dropped or duplicated."""
    header = draw(st.one_of(st.just(SLIP_HEADER), st.permutations(SLIP_HEADER.split(",")).map(",".join),
                            _lines(junk, ",", 1, 11)))
    rows = []
    for seq in range(draw(st.integers(0, 3))):
        for frame in range(draw(st.integers(0, 12))):
            cells = [f"s{seq}", str(frame)] + [f"{draw(st.floats(0, 1)):.4f}" for _ in range(7)] + \
                    [str(draw(st.integers(0, 2)))]
            if draw(st.integers(0, 9)) == 0:
                cells[draw(st.integers(0, 9))] = draw(junk)
            if draw(st.integers(0, 19)) == 0:
                cells = cells[: draw(st.integers(0, 9))]
            rows.append(",".join(cells))
    if rows and draw(st.booleans()):
        rows = draw(st.permutations(rows))
    return "\n".join([header] + rows) + draw(st.sampled_from(["", "\n", "\n\n,,,\n", "\r\n"]))


@FUZZ
@given(text=st.one_of(slip_csv(), st.text(max_size=300)), bom=st.booleans())
def test_slip_csv_only_harvest_error_escapes(tmp_path, text, bom):
    import warnings

    from harvest.datasets.slip import NUM_CLASSES, check_slip, read_slip_csv

    path = tmp_path / "slip.csv"
    path.write_bytes((b"\xef\xbb\xbf" if bom else b"") + text.encode("utf-8", "surrogatepass"))
    problems = check_slip(path)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            sequences = read_slip_csv(path)
    except HarvestError as exc:
        assert str(path) in str(exc)
        assert any(p.skips_image for p in problems)  # read refuses exactly what check calls blocking
        return
    assert not any(p.skips_image for p in problems)
    for seq in sequences:
        assert len(seq.frames) == len(seq.labels) == seq.features.shape[0] and seq.features.shape[1] == 7
        assert np.all(np.diff(seq.frames) > 0) and np.isfinite(seq.features).all()
        assert seq.labels.min() >= 0 and seq.labels.max() < NUM_CLASSES


# -- Labelme JSON -------------------------------------------------------------------------------

_json_value = st.recursive(
    st.one_of(st.none(), st.booleans(), st.floats(), st.integers(-10**20, 10**20), st.text(max_size=6)),
    lambda inner: st.lists(inner, max_size=4) | st.dictionaries(st.text(max_size=6), inner, max_size=4),
    max_leaves=12)
_PNG = cv2.imencode(".png", np.full((24, 32, 3), 90, np.uint8))[1].tobytes()


@st.composite
def labelme_file(draw) -> str:
    """A Labelme 5 document with its image embedded; some fields replaced by any JSON value."""
    point = st.lists(st.one_of(st.floats(-50, 80), st.integers(-10, 40), _json_value), min_size=2, max_size=2)
    shape = st.fixed_dictionaries({
        "label": st.one_of(st.sampled_from(["strawberry", "hand", "strawberry_0.7", "strawberry 1.5", "leaf"]),
                           _json_value),
        "points": st.one_of(st.lists(point, max_size=6), _json_value),
        "shape_type": st.one_of(st.sampled_from(["polygon", "rectangle", "circle", "point"]), _json_value),
        "description": st.one_of(st.sampled_from(["0.8", "", "ripe", "2", "nan"]), _json_value),
        "flags": st.one_of(st.fixed_dictionaries({"ripeness": _json_value}), _json_value),
    })
    image = base64.b64encode(_PNG).decode()
    doc = {"version": "5.5.0", "shapes": draw(st.lists(shape, max_size=4)), "imagePath": "", "imageData": image,
           "imageHeight": 24, "imageWidth": 32}
    for key in draw(st.lists(st.sampled_from(sorted(doc)), max_size=2, unique=True)):
        if draw(st.booleans()):
            doc[key] = draw(_json_value)
        else:
            del doc[key]
    text = json.dumps(doc)
    if draw(st.integers(0, 9)) == 0:  # a file cut short or with a stray byte
        cut = draw(st.integers(0, len(text)))
        text = text[:cut] + draw(st.text(max_size=2))
    return text


@FUZZ
@given(text=st.one_of(labelme_file(), st.text(max_size=80)))
def test_labelme_files_only_problems_escape(tmp_path, text):
    from harvest.datasets.labelme import _load_one

    path = tmp_path / "a.json"
    path.write_text(text, encoding="utf-8", errors="surrogatepass")
    item, problems = _load_one(path, tmp_path, NAMES)
    if item is None:
        assert problems and all(p.path == str(path) for p in problems)
        return
    assert item.image_bytes and item.ext.startswith(".")
    for s in item.shapes:
        assert len(s.points) >= 3 and np.isfinite(s.points).all() and 0 <= s.points.min() <= s.points.max() <= 1


# -- COCO results -------------------------------------------------------------------------------


@st.composite
def coco_results(draw) -> str:
    """A results list of near-valid entries: each field may be replaced by any JSON value or removed."""
    entries = []
    for _ in range(draw(st.integers(0, 4))):
        entry = {"image_id": draw(st.sampled_from(["a", "b", 7, ""])), "category_id": draw(st.integers(-1, 3)),
                 "bbox": draw(st.lists(st.floats(-5, 70), min_size=4, max_size=4)),
                 "score": draw(st.floats(-0.5, 1.5))}
        if draw(st.booleans()):
            entry["segmentation"] = draw(st.one_of(
                st.fixed_dictionaries({"size": st.one_of(st.just([8, 8]), _json_value),
                                       "counts": st.one_of(st.text(alphabet=string.printable, max_size=12),
                                                           st.lists(st.integers(-2, 70), max_size=6),
                                                           _json_value)}),
                st.lists(st.lists(st.floats(-5, 70), max_size=8), max_size=2), _json_value))
        if draw(st.booleans()):
            entry["ripeness"] = draw(st.one_of(st.floats(), st.none(), _json_value))
        for key in draw(st.lists(st.sampled_from(sorted(entry)), max_size=2, unique=True)):
            if draw(st.booleans()):
                entry[key] = draw(_json_value)
            else:
                del entry[key]
        entries.append(entry)
    return json.dumps(entries)


@FUZZ
@given(text=st.one_of(coco_results(), _json_value.map(json.dumps), st.text(max_size=60)))
def test_coco_results_only_harvest_error_escapes(tmp_path, text):
    from harvest.srrnet.coco import read_coco_results, segmentation_to_mask

    path = tmp_path / "pred.json"
    path.write_text(text, encoding="utf-8", errors="surrogatepass")
    try:
        results = read_coco_results(path)
    except HarvestError as exc:
        assert str(path) in str(exc)
        return
    for preds in results.images.values():
        assert preds.boxes.shape == (len(preds.scores), 4) and np.isfinite(preds.boxes).all()
        assert ((preds.scores >= 0) & (preds.scores <= 1)).all()
        for index, seg in zip(preds.entries, preds.segmentations):
            try:
                mask = segmentation_to_mask(seg, (8, 8), path, int(index))
            except HarvestError:
                continue
            assert mask.shape == (8, 8) and mask.dtype == bool


# -- compensation trials, --set overrides, image headers ------------------------------------------

TRIALS_HEADER = "trial,xs,ys,zs,xe,ye,ze,xc,yc,zc"


@FUZZ
@given(header=st.one_of(st.just(TRIALS_HEADER), _lines(junk, ",", 1, 10)), body=_lines(number_text, ",", 0, 11))
def test_trials_csv_only_harvest_error_escapes(header, body):
    from harvest.runtime.compensation import compensate
    from harvest.runtime.trials import parse_trials

    try:
        trials = parse_trials(header + "\n" + body, "t.csv")
    except HarvestError as exc:
        assert "t.csv" in str(exc)
        return
    for trial in trials:
        result = compensate((trial["xs"], trial["ys"], trial["zs"]), (trial["xe"], trial["ye"], trial["ze"]))
        assert result.point is None or all(math.isfinite(v) for v in result.point)


@FUZZ
@given(overrides=st.lists(st.one_of(
    st.tuples(st.sampled_from(["compensation.tolerance_mm", "compensation.trigger", "controller", "scenarios.normal",
                               "monitors", "nope", "", "compensation.", ".x"]), junk).map("=".join),
    st.text(max_size=20)), max_size=4))
def test_config_overrides_only_harvest_error_escapes(overrides):
    from harvest.engine.config import apply_overrides, default_config, flatten

    base = default_config("harvestflex")
    try:
        cfg = apply_overrides(base, overrides)
    except HarvestError as exc:
        assert "--set" in str(exc)
        return
    flat, defaults = flatten(cfg), flatten(base)
    for item in overrides:  # accepted: an existing key, now holding a value of its default's type
        key = item.split("=", 1)[0].strip()
        assert key in defaults
        if defaults[key] is not None and key in flat:
            assert isinstance(flat[key], type(defaults[key])), (key, flat[key])


@st.composite
def image_bytes(draw) -> bytes:
    """A real PNG/JPEG, possibly cut, with header bytes overwritten, or bytes after a real magic number."""
    kind = draw(st.sampled_from([".png", ".jpg", ".bmp"]))
    data = bytearray(cv2.imencode(kind, np.full((8, 12, 3), 120, np.uint8))[1].tobytes())
    for _ in range(draw(st.integers(0, 3))):
        at = draw(st.integers(0, min(len(data) - 1, 40)))
        data[at] = draw(st.integers(0, 255))
    if draw(st.booleans()):
        data = data[: draw(st.integers(0, len(data)))]
    return bytes(data) if draw(st.integers(0, 4)) else bytes(data[:8]) + draw(st.binary(max_size=40))


@FUZZ
@given(data=st.one_of(image_bytes(), st.binary(max_size=64)))
def test_image_bytes_only_problems_or_harvest_error(data):
    from harvest.datasets.images import decode_image_bytes, inspect_bytes

    info, problems = inspect_bytes(data, "x.img", max_pixels=10_000)
    assert (info is None) == bool(problems)
    try:
        image = decode_image_bytes(data, "x.img", max_pixels=10_000)
    except HarvestError as exc:
        assert "x.img" in str(exc)
        return
    assert image.ndim == 3 and image.shape[2] == 3 and image.dtype == np.uint8
    assert image.shape[0] * image.shape[1] <= 10_000


def test_every_property_runs_the_configured_number_of_examples():
    """HARVEST_FUZZ_EXAMPLES reaches every property: each one carries the FUZZ settings (a property
    that forgot ``@FUZZ`` would run hypothesis' default 100), and a FUZZ property really runs
    EXAMPLES examples (not fewer, e.g. because of a filter or an exhausted strategy)."""
    properties = {name: fn for name, fn in globals().items()
                  if name.startswith("test_") and hasattr(fn, "hypothesis")}
    assert len(properties) >= 7, sorted(properties)
    wrong = {name: fn._hypothesis_internal_use_settings.max_examples for name, fn in properties.items()
             if fn._hypothesis_internal_use_settings.max_examples != EXAMPLES}
    assert not wrong, f"properties not run with HARVEST_FUZZ_EXAMPLES={EXAMPLES}: {wrong}"

    seen = []

    @FUZZ
    @given(value=st.integers())
    def count(value):
        seen.append(value)

    count()
    assert len(seen) >= EXAMPLES
