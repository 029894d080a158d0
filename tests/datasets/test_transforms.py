"""Transforms keep polygons, boxes, classes and ripeness aligned; letterbox inverts exactly."""

import numpy as np
import pytest

from harvest.datasets.sample import Sample
from harvest.datasets.transforms import (AUGMENT_DEFAULTS, augment, clip_polygon, flip_lr, flip_ud, hsv_jitter,
                                         letterbox, mosaic, polygon_area, random_affine, tight_boxes,
                                         unletterbox_boxes, unletterbox_points)


def make_sample(seed=0, h=60, w=90, n=4) -> Sample:
    rng = np.random.default_rng(seed)
    polys = []
    for _ in range(n):
        cx, cy = rng.uniform(10, w - 10), rng.uniform(10, h - 10)
        r = min(rng.uniform(4, 15), cx - 1, w - cx - 1, cy - 1, h - cy - 1)  # inside the image
        t = np.sort(rng.uniform(0, 2 * np.pi, 7))
        polys.append(np.stack([cx + r * np.cos(t), cy + r * np.sin(t)], 1).astype(np.float32))
    img = rng.integers(0, 255, (h, w, 3), dtype=np.uint8)
    return Sample(img, polys, tight_boxes(polys), np.arange(n, dtype=np.int64) % 2,
                  np.linspace(0.1, 1.0, n).astype(np.float32), "x.png")


def assert_aligned(s: Sample, size=None):
    n = len(s)
    assert len(s.polygons) == n == len(s.ripeness) == s.boxes.shape[0]
    h, w = s.image.shape[:2]
    if size is not None:
        assert (h, w) == (size, size)
    for poly, box in zip(s.polygons, s.boxes):
        np.testing.assert_allclose(box, np.r_[poly.min(0), poly.max(0)], atol=1e-5)  # tight box of the polygon
        assert poly.min() >= -1e-4 and poly[:, 0].max() <= w + 1e-4 and poly[:, 1].max() <= h + 1e-4
        assert len(poly) >= 3


@pytest.mark.parametrize("shape,size", [((60, 90), 64), ((90, 60), 64), ((37, 101), 128), ((64, 64), 64)])
def test_letterbox_round_trip_exact(shape, size):
    s = make_sample(h=shape[0], w=shape[1])
    out, params = letterbox(s, size)
    assert out.image.shape == (size, size, 3)
    for before, after in zip(s.polygons, out.polygons):
        np.testing.assert_allclose(unletterbox_points(after, params), before, atol=1e-4)
    np.testing.assert_allclose(unletterbox_boxes(out.boxes, params), s.boxes, atol=1e-4)
    np.testing.assert_array_equal(out.ripeness, s.ripeness)


def test_letterbox_places_image_inside_padding():
    s = make_sample(h=30, w=60)
    s.image[:] = 200
    out, params = letterbox(s, 64)
    assert params.pad == (0, 16) and out.image[15, 10].tolist() == [114] * 3 and out.image[16, 10].tolist() == [200] * 3


def test_flips_are_involutions():
    s = make_sample()
    for flip in (flip_lr, flip_ud):
        back = flip(flip(s))
        np.testing.assert_array_equal(back.image, s.image)
        for a, b in zip(back.polygons, s.polygons):
            np.testing.assert_allclose(a, b, atol=1e-5)


def test_clip_drops_outside_and_cuts_partial():
    assert len(clip_polygon(np.array([[-10, -10], [-5, -10], [-5, -5]]), 10, 10)) == 0
    cut = clip_polygon(np.array([[-5, 2], [5, 2], [5, 8], [-5, 8]]), 10, 10)
    assert polygon_area(cut) == pytest.approx(30.0)


def test_affine_drops_vanished_instances_with_their_ripeness():
    s = make_sample(n=6)
    rng = np.random.default_rng(3)
    out = random_affine(s, 32, rng, degrees=30, translate=0.4, scale=0.5, shear=5)
    assert_aligned(out, 32)
    # every kept ripeness is one of the originals, in the original order
    idx = [int(np.where(np.isclose(s.ripeness, r))[0][0]) for r in out.ripeness]
    assert idx == sorted(idx) and len(out) <= len(s)
    assert (out.classes == s.classes[idx]).all()


def test_mosaic_keeps_all_visible_instances_aligned():
    samples = [make_sample(seed=i) for i in range(4)]
    out = mosaic(samples, 64, np.random.default_rng(0))
    assert out.image.shape == (128, 128, 3)
    assert_aligned(out)
    assert len(out) >= 1


def test_hsv_hue_off_by_default_keeps_hue():
    import cv2
    s = make_sample()
    s.image[:] = (200, 30, 30)
    out = hsv_jitter(s, np.random.default_rng(0), AUGMENT_DEFAULTS["hsv_h"], 0.7, 0.4)
    hue = cv2.cvtColor(out.image, cv2.COLOR_RGB2HSV)[..., 0]
    assert AUGMENT_DEFAULTS["hsv_h"] == 0.0 and (hue == cv2.cvtColor(s.image, cv2.COLOR_RGB2HSV)[..., 0]).all()


@pytest.mark.parametrize("seed", range(8))
def test_augment_pipeline_aligned_and_deterministic(seed):
    samples = [make_sample(seed=i, n=5) for i in range(5)]
    cfg = {**AUGMENT_DEFAULTS, "degrees": 15.0, "shear": 3.0, "flipud": 0.5, "mosaic": 0.5}
    a = augment(lambda i: samples[i], seed % 5, 5, 64, cfg, np.random.default_rng(seed))
    b = augment(lambda i: samples[i], seed % 5, 5, 64, cfg, np.random.default_rng(seed))
    assert_aligned(a, 64)
    np.testing.assert_array_equal(a.image, b.image)
    np.testing.assert_array_equal(a.boxes, b.boxes)
    assert set(np.round(a.ripeness, 4)) <= set(np.round(np.linspace(0.1, 1.0, 5), 4).astype(np.float32))


def test_clip_area_matches_rasterised_visible_part():
    from harvest.datasets.seg_dataset import polygon_masks

    rng = np.random.default_rng(5)
    for _ in range(10):
        t = np.sort(rng.uniform(0, 2 * np.pi, 11))
        r = rng.uniform(10, 30, 11)
        centre = rng.uniform(-10, 74, 2)
        poly = np.stack([centre[0] + r * np.cos(t), centre[1] + r * np.sin(t)], 1)
        clipped = clip_polygon(poly, 64, 48)
        visible = polygon_masks([poly.astype(np.float32)], 48, 64)[0].sum()  # rasteriser ignores outside pixels
        assert abs(polygon_area(clipped) - visible) <= 0.05 * max(visible, 40)
