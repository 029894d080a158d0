"""One polygon rasteriser (issue 20): the masks training learns from (``seg_dataset.polygon_masks``,
via ``collate``) and the ground truth evaluation scores against (``rle.polygons_to_mask``) are the
same pixels, and both agree with pycocotools' own polygon rasterisation except on pixels whose
centre lies on the polygon's edge."""

import cv2
import numpy as np
import pytest

from harvest.datasets.rle import polygons_to_mask
from harvest.datasets.sample import Sample
from harvest.datasets.seg_dataset import LoadedSample, collate, polygon_masks

SIZE = 96


def random_polygons(count: int, seed: int = 0) -> list[np.ndarray]:
    """Star-shaped polygons (3-11 vertices, 3-30 px radius), some clipped by the image edge."""
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(count):
        n, centre, radius = rng.integers(3, 12), rng.uniform(0, SIZE, 2), rng.uniform(3, 30)
        angles = np.sort(rng.uniform(0, 2 * np.pi, n))
        radii = radius * rng.uniform(0.5, 1.0, n)
        out.append(np.stack([centre[0] + radii * np.cos(angles), centre[1] + radii * np.sin(angles)], 1))
    return out


def test_training_and_evaluation_masks_are_the_same_pixels():
    polygons = random_polygons(300)
    training = polygon_masks(polygons, SIZE, SIZE).astype(bool)
    evaluation = np.stack([polygons_to_mask(p, SIZE, SIZE) for p in polygons])
    assert training.any(axis=(1, 2)).sum() > 250  # the test polygons are not empty
    assert np.array_equal(training, evaluation)


def test_collate_draws_the_training_masks_with_the_same_rasteriser():
    polygons = random_polygons(20, seed=1)
    item = LoadedSample(np.zeros((SIZE, SIZE, 3), np.uint8), [p.astype(np.float32) for p in polygons],
                        np.zeros((20, 4), np.float32), np.zeros(20, np.int64), np.zeros(20, np.float32),
                        "x.jpg", (1.0, 1.0), (0.0, 0.0), (SIZE, SIZE))
    masks = collate([item], mask_stride=1)["masks"].numpy().astype(bool)
    evaluation = np.stack([polygons_to_mask(p.astype(np.float32), SIZE, SIZE) for p in polygons])
    assert np.array_equal(masks, evaluation)


def test_masks_agree_with_pycocotools_off_the_edges():
    mask_api = pytest.importorskip("pycocotools.mask")
    ious = []
    for poly in random_polygons(300, seed=2):
        ours = polygons_to_mask(poly, SIZE, SIZE)
        theirs = mask_api.decode(mask_api.merge(mask_api.frPyObjects([poly.ravel().tolist()], SIZE, SIZE))) > 0
        if theirs.sum() < 30:
            continue
        ious.append((ours & theirs).sum() / (ours | theirs).sum())
        contour = poly.astype(np.float32).reshape(-1, 1, 2)
        for y, x in zip(*np.nonzero(ours ^ theirs)):  # a disagreement: a pixel centre on the edge
            distance = abs(cv2.pointPolygonTest(contour, (float(x) + 0.5, float(y) + 0.5), True))
            assert distance < 0.5, (poly.tolist(), (x, y), distance)
    assert len(ious) > 200 and np.mean(ious) > 0.97
