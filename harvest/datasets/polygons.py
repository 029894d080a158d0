"""Instance masks ↔ YOLO-seg polygons: one polygon per instance, pieces and holes bridged.

The YOLO-seg format has one polygon per label line, and the loader fills it with the even-odd
rule (``cv2.fillPoly``). An instance whose visible part is split in two (a stem across the fruit)
or has a hole (a leaf in front of it, SnapData's background ring) is therefore written as ONE
polygon: its pieces and hole contours are joined through zero-width two-way bridges between their
closest vertices, the way polygon-from-mask converters commonly merge COCO multi-part
segmentations. Filling such a polygon with the even-odd rule gives back the union of the pieces
minus the holes; the bridges themselves have no area. Used by the synthetic generators
(``synth``), ``harvest data coco`` (RLE and multi-part polygons) and ``harvest data masks``.
"""

from __future__ import annotations

import cv2
import numpy as np

# Smallest visible piece (pixels) of an instance that is traced into its polygon; crumbs below
# this (a few pixels between two leaves) are left out of the label, which costs < 1 % of IoU.
MIN_PIECE_AREA = 6.0


def bridge(merged: np.ndarray, piece: np.ndarray) -> np.ndarray:
    """Join ``piece`` (K, 2) into ``merged`` (M, 2) through a zero-width two-way bridge.

    The bridge runs between the closest pair of vertices, so filling the result with the even-odd
    rule (what cv2.fillPoly does) gives the union of both pieces, or a hole when ``piece`` is a
    hole's contour inside ``merged``.
    """
    d = ((merged[:, None, :].astype(np.float64) - piece[None, :, :].astype(np.float64)) ** 2).sum(-1)
    i, j = np.unravel_index(int(np.argmin(d)), d.shape)
    loop = np.concatenate([piece[j:], piece[: j + 1]])
    return np.concatenate([merged[: i + 1], loop, merged[i:]])


def mask_to_polygon(mask: np.ndarray, epsilon: float = 0.5) -> np.ndarray | None:
    """Trace a visible-instance mask into ONE polygon.

    Pieces and holes are all kept (pieces below MIN_PIECE_AREA pixels dropped) and joined by
    thin bridges, so a fruit split in two by a stem stays one instance and a ring (SnapData's
    background around the fruit) keeps its hole under even-odd filling.

    Args:
        mask: (H, W) bool or uint8, nonzero = instance.
        epsilon: largest Douglas-Peucker tolerance in pixels; small pieces get a finer one
            (0.02·sqrt(pixels)) so tiny instances keep their shape.

    Returns:
        (K, 2) int32 vertices (x, y) in pixel indices, or None when nothing is left.
    """
    mask_u8 = np.ascontiguousarray(mask, dtype=np.uint8)
    contours, hierarchy = cv2.findContours(mask_u8, cv2.RETR_CCOMP, cv2.CHAIN_APPROX_NONE)
    if not contours:
        return None
    hierarchy = hierarchy[0]
    outers: list[tuple[float, np.ndarray]] = []
    holes: list[tuple[float, np.ndarray]] = []
    kept_outer: set[int] = set()
    for idx, contour in enumerate(contours):
        parent = int(hierarchy[idx][3])
        if parent >= 0 and parent not in kept_outer:
            continue  # RETR_CCOMP lists an outer contour before its holes
        # polygon area through pixel centres + half the boundary ≈ the piece's pixel count
        pixels = cv2.contourArea(contour) + cv2.arcLength(contour, True) / 2 + 1
        if pixels < MIN_PIECE_AREA:
            continue
        eps = min(epsilon, 0.02 * float(np.sqrt(pixels)))
        poly = cv2.approxPolyDP(contour, eps, True).reshape(-1, 2) if eps > 0.05 else contour.reshape(-1, 2)
        if len(poly) < 3 and parent >= 0:
            continue
        if parent < 0:
            kept_outer.add(idx)
            outers.append((pixels, poly))
        else:
            holes.append((pixels, poly))
    if not outers:
        return None
    outers.sort(key=lambda k: -k[0])
    merged = outers[0][1]
    # then the other pieces by size, then the holes (each lies inside a kept piece)
    for _, poly in outers[1:] + sorted(holes, key=lambda k: -k[0]):
        merged = bridge(merged, poly)
    if len(merged) < 3:  # a lone 1-2 px wide sliver: repeat a vertex so it is a valid polygon
        merged = np.concatenate([merged, merged[:1], merged[:1]])[:3]
    return merged.astype(np.int32)




def join_parts(parts: list[np.ndarray]) -> np.ndarray:
    """Join several (K_i, 2) float polygons (COCO's multi-part ``segmentation``) into one.

    Parts are joined largest first (by shoelace area) through :func:`bridge`, so the even-odd
    fill of the result is the union of the parts (or a hole where a part lies inside another).

    Returns:
        (K, 2) float64 vertices in the parts' units.
    """
    parts = [np.asarray(p, np.float64).reshape(-1, 2) for p in parts if len(p) >= 3]
    if not parts:
        return np.zeros((0, 2), np.float64)
    parts.sort(key=lambda p: -shoelace_area(p))
    merged = parts[0]
    for part in parts[1:]:
        merged = bridge(merged, part)
    return merged


def shoelace_area(polygon: np.ndarray) -> float:
    """Area enclosed by a simple (K, 2) polygon, in its units squared (shoelace formula)."""
    x, y = polygon[:, 0], polygon[:, 1]
    return float(abs(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1))) / 2.0)
