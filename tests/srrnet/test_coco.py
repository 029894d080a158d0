"""COCO results I/O: our RLE codec, polygon fill, reading/validating PRED.json, writing it."""

import json

import numpy as np
import pytest

from harvest.errors import HarvestError
from harvest.srrnet.coco import detections_to_coco, read_coco_results, segmentation_to_mask, write_coco_results
from harvest.datasets.rle import (counts_to_string, mask_to_counts, polygons_to_mask, rle_decode, rle_encode,
                                string_to_counts)


def _random_masks(seed=0, count=40):
    rng = np.random.default_rng(seed)
    for i in range(count):
        h, w = (int(v) for v in rng.integers(1, 40, 2))
        if i % 3 == 0:
            mask = rng.random((h, w)) < rng.random()  # noise: many short runs
        else:
            mask = np.zeros((h, w), bool)  # blobs: long runs, large deltas (negative too)
            mask[rng.integers(0, h):, rng.integers(0, w):] = True
        yield mask
    yield np.zeros((0, 0), bool)
    yield np.ones((300, 400), bool)  # one run of 120000: multi-group values
    yield np.zeros((5, 7), bool)


def test_rle_round_trip_compressed_and_uncompressed():
    for mask in _random_masks():
        rle = rle_encode(mask)
        assert isinstance(rle["counts"], str)
        assert np.array_equal(rle_decode(rle), mask)
        plain = {"size": list(mask.shape), "counts": mask_to_counts(mask).tolist()}
        assert np.array_equal(rle_decode(plain), mask)
        assert np.array_equal(string_to_counts(counts_to_string(mask_to_counts(mask))), mask_to_counts(mask))


def test_rle_starts_with_zero_run_and_is_column_major():
    mask = np.array([[1, 0], [1, 1]], bool)  # column-major: 1 1 0 1
    assert mask_to_counts(mask).tolist() == [0, 2, 1, 1]
    assert rle_decode({"size": [2, 2], "counts": [0, 2, 1, 1]}).tolist() == mask.tolist()


def test_rle_matches_pycocotools():
    mask_api = pytest.importorskip("pycocotools.mask")
    for mask in _random_masks(seed=1):
        if mask.size == 0:
            continue
        theirs = mask_api.encode(np.asfortranarray(mask.astype(np.uint8)))
        assert rle_encode(mask)["counts"] == theirs["counts"].decode("ascii")
        assert np.array_equal(rle_decode(theirs), mask)  # bytes counts accepted too


def test_rle_decode_rejects_bad_input():
    with pytest.raises(ValueError, match="add up to 5 pixels"):
        rle_decode({"size": [2, 2], "counts": [1, 4]})
    with pytest.raises(ValueError, match="invalid character"):
        rle_decode({"size": [2, 2], "counts": "0 "})
    with pytest.raises(ValueError, match="size"):
        rle_decode({"size": [2], "counts": [4]})


def test_polygon_fill_uses_pixel_centres():
    square = np.array([[2, 2], [6, 2], [6, 5], [2, 5]], float)  # 4 x 3 px exactly
    mask = polygons_to_mask(square, 8, 8)
    assert mask.sum() == 12 and mask[2:5, 2:6].all()
    # a triangle's area tends to its geometric area; several parts are a union
    tri = [[0, 0, 40, 0, 0, 40]]
    assert abs(polygons_to_mask(tri, 50, 50).sum() - 800) < 25
    two = polygons_to_mask([[0, 0, 4, 0, 4, 4, 0, 4], [10, 10, 14, 10, 14, 14, 10, 14]], 20, 20)
    assert two.sum() == 32
    assert polygons_to_mask([[0, 0, 1, 1]], 5, 5).sum() == 0  # degenerate: no area


def _write(tmp_path, entries, name="pred.json"):
    path = tmp_path / name
    path.write_text(json.dumps(entries) if not isinstance(entries, str) else entries)
    return path


GOOD = {"image_id": "a", "category_id": 0, "bbox": [1, 2, 3, 4], "score": 0.5}


def test_read_groups_by_image_and_converts_boxes(tmp_path):
    mask = np.zeros((10, 12), bool)
    mask[2:5, 3:9] = True
    entries = [{**GOOD, "segmentation": rle_encode(mask), "ripeness": 0.9},
               {**GOOD, "image_id": "b", "score": 0.25, "segmentation": [[0, 0, 4, 0, 4, 4]]},
               {**GOOD, "category_id": 1, "segmentation": {"size": [10, 12], "counts": mask_to_counts(mask).tolist()}}]
    res = read_coco_results(_write(tmp_path, entries))
    assert res.count == 3 and res.has_segmentation and set(res.images) == {"a", "b"}
    a = res.images["a"]
    assert a.boxes.tolist() == [[1, 2, 4, 6], [1, 2, 4, 6]]
    assert a.category_ids.tolist() == [0, 1] and a.entries.tolist() == [0, 2]
    assert a.ripeness[0] == pytest.approx(0.9) and np.isnan(a.ripeness[1])
    assert np.array_equal(segmentation_to_mask(a.segmentations[0], (10, 12), res.path, 0), mask)
    assert np.array_equal(segmentation_to_mask(a.segmentations[1], (10, 12), res.path, 2), mask)
    with pytest.raises(HarvestError, match=r"entry 0: RLE size \[10, 12\] differs from the image's size \[20, 12\]"):
        segmentation_to_mask(a.segmentations[0], (20, 12), res.path, 0)


@pytest.mark.parametrize("entries, message", [
    ("[{", "pred.json:1: not valid JSON"),
    ({"annotations": []}, "pred.json: this is a COCO dataset file"),
    ({"a": 1}, "pred.json: a COCO results file must be a JSON list"),
    ([GOOD, 3], "pred.json: entry 1: must be an object with image_id, category_id, bbox, score, got int"),
    ([{"image_id": "a", "bbox": [0, 0, 1, 1]}],
     "pred.json: entry 0: missing 'category_id', 'score'; every entry needs image_id, category_id, bbox, score"),
    ([{**GOOD, "image_id": ""}], "pred.json: entry 0: 'image_id' must be the image file's stem"),
    ([{**GOOD, "category_id": "0"}], "pred.json: entry 0: 'category_id' must be an integer class id, got '0'"),
    ([{**GOOD, "bbox": [1, 2, 3]}],
     "pred.json: entry 0: 'bbox' must be [x, y, width, height] with 4 finite numbers in pixels, got [1, 2, 3]"),
    ([GOOD, {**GOOD, "bbox": [10, 10, 5, -2]}],
     "pred.json: entry 1: 'bbox' width and height must be >= 0, got [10, 10, 5, -2] (is it [x1, y1, x2, y2]?"),
    ([{**GOOD, "score": 1.5}], "pred.json: entry 0: 'score' must be a confidence in [0, 1], got 1.5"),
    ('[{"image_id": "a", "category_id": 0, "bbox": [0, 0, 1, 1], "score": NaN}]',
     "pred.json: entry 0: 'score' must be a confidence in [0, 1], got nan"),
    ([{**GOOD, "ripeness": "ripe"}], "pred.json: entry 0: 'ripeness' must be a finite number or null"),
    ([{**GOOD, "segmentation": [[0, 0, 1, 1]]}],
     "pred.json: entry 0: 'segmentation' polygon has 4 numbers; it needs an even count of at least 6"),
    ([{**GOOD, "segmentation": {"size": [2, 2], "counts": [1]}}],
     "pred.json: entry 0: 'segmentation' is not a valid RLE (RLE counts add up to 1 pixels but size is 2x2"),
    ([{**GOOD, "segmentation": 7}], "pred.json: entry 0: 'segmentation' must be an RLE object"),
    ([{**GOOD, "segmentation": [[0, 0, 4, 0, 4, 4]]}, GOOD],
     "pred.json: entry 1: has no 'segmentation' but entry 0 has a segmentation; give every entry a segmentation "
     "or none"),
])
def test_malformed_entries_give_exact_errors(tmp_path, entries, message):
    path = _write(tmp_path, entries)
    with pytest.raises(HarvestError) as info:
        read_coco_results(path)
    assert str(info.value).startswith(message.replace("pred.json", str(path), 1))


def test_missing_file(tmp_path):
    with pytest.raises(HarvestError, match="predictions file not found"):
        read_coco_results(tmp_path / "nope.json")


def test_write_then_read_round_trip(tmp_path):
    masks = np.zeros((2, 16, 20), bool)
    masks[0, 2:8, 3:9] = True
    masks[1, 10:, 12:] = True
    entries = detections_to_coco("img_1", [[3, 2, 9, 8], [12, 10, 20, 16]], [0.9, 0.4], [0, 1], masks=masks,
                                 ripeness=[0.75, float("nan")])
    assert entries[0]["bbox"] == [3.0, 2.0, 6.0, 6.0] and "ripeness" not in entries[1]
    path = write_coco_results(tmp_path / "out" / "pred.json", entries)
    res = read_coco_results(path)
    got = res.images["img_1"]
    assert got.boxes.tolist() == [[3, 2, 9, 8], [12, 10, 20, 16]]
    assert got.scores.tolist() == pytest.approx([0.9, 0.4]) and got.ripeness[0] == pytest.approx(0.75)
    for i in range(2):
        assert np.array_equal(segmentation_to_mask(got.segmentations[i], (16, 20), path, i), masks[i])
    assert [e["category_id"] for e in entries] == [1, 2]  # the toolkit's convention: class id + 1
    zero_based = detections_to_coco("img_1", [[0, 0, 1, 1]], [0.5], [1], category_offset=0)
    assert zero_based[0]["category_id"] == 1 and "segmentation" not in zero_based[0]
