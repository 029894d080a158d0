"""COCO segmentation formats without pycocotools: run-length encoding and polygon rasterisation.

COCO stores an instance mask as a run-length encoding (RLE) of the (H, W) mask read in
column-major (Fortran) order, starting with a run of zeros (possibly of length 0):
``{"size": [H, W], "counts": [z0, o1, z2, ...]}`` ("uncompressed"), or with ``counts`` as a
string ("compressed"). The string form delta-codes each run against the run two places
earlier (from the third run on) and writes every signed value as little-endian groups of
5 bits, one ASCII character per group (``chr(48 + bits)``); bit 0x20 says another group
follows and bit 0x10 of the last group is the sign. pycocotools is a dev extra only, so the
toolkit decodes and encodes both forms itself; the tests check the round trip and agreement
with pycocotools where it is installed.
"""

from __future__ import annotations

import numpy as np


def rle_encode(mask: np.ndarray) -> dict:
    """Encode one mask as compressed COCO RLE.

    Args:
        mask: (H, W) bool (or 0/1) array.

    Returns:
        ``{"size": [H, W], "counts": str}``, the form pycocotools' ``mask.encode`` produces
        (with ``counts`` as ``str``, not ``bytes``, so it goes straight into JSON).
    """
    return {"size": [int(mask.shape[0]), int(mask.shape[1])], "counts": counts_to_string(mask_to_counts(mask))}


def rle_decode(rle: dict) -> np.ndarray:
    """Decode a COCO RLE (compressed string or uncompressed list counts) to an (H, W) bool mask.

    Raises:
        ValueError: malformed ``size``/``counts`` or runs that do not add up to H*W; the caller
            turns it into a HarvestError naming the file and entry.
    """
    height, width, runs = rle_runs(rle)
    return counts_to_mask(runs, height, width)


def rle_runs(rle: dict) -> tuple[int, int, np.ndarray]:
    """Validate a COCO RLE without decoding it: ``(height, width, (R,) int64 run lengths)``.

    Checking a results file this way costs nothing per pixel, so an RLE claiming a huge size
    cannot make validation allocate its mask (the size is compared with the image's later).

    Raises:
        ValueError: as :func:`rle_decode`.
    """
    size = rle.get("size")
    if not (isinstance(size, (list, tuple)) and len(size) == 2 and all(_is_int(v) and v >= 0 for v in size)):
        raise ValueError("RLE 'size' must be [height, width] with non-negative integers")
    height, width = int(size[0]), int(size[1])
    counts = rle.get("counts")
    if isinstance(counts, (bytes, str)):
        runs = string_to_counts(counts.decode("ascii") if isinstance(counts, bytes) else counts)
    elif isinstance(counts, (list, tuple)) and all(_is_int(v) and 0 <= v < 2 ** 62 for v in counts):
        runs = np.asarray(counts, dtype=np.int64)
    else:
        raise ValueError("RLE 'counts' must be a COCO counts string or a list of non-negative integers")
    if runs.size and runs.min() < 0:
        raise ValueError("RLE counts must be non-negative")
    total = int(runs.sum(dtype=object)) if runs.size else 0  # Python ints: no int64 wrap-around
    if total != height * width:
        raise ValueError(f"RLE counts add up to {total} pixels but size is {height}x{width} = {height * width}")
    return height, width, runs


def mask_to_counts(mask: np.ndarray) -> np.ndarray:
    """Run lengths of an (H, W) mask in column-major order, starting with zeros: (R,) int64."""
    flat = np.asarray(mask, dtype=bool).ravel(order="F")
    if flat.size == 0:
        return np.zeros((1,), np.int64)
    change = np.flatnonzero(flat[1:] != flat[:-1]) + 1  # index where each new run starts
    bounds = np.concatenate([[0], change, [flat.size]])
    runs = np.diff(bounds)
    if flat[0]:  # COCO's first run counts zeros; a mask starting with 1 begins with a 0-length run
        runs = np.concatenate([[0], runs])
    return runs.astype(np.int64)


def counts_to_mask(runs: np.ndarray, height: int, width: int) -> np.ndarray:
    """Inverse of :func:`mask_to_counts`: (R,) run lengths → (H, W) bool mask."""
    runs = np.asarray(runs, dtype=np.int64)
    if runs.size and runs.min() < 0:
        raise ValueError("RLE counts must be non-negative")
    if int(runs.sum()) != height * width:
        raise ValueError(f"RLE counts add up to {int(runs.sum())} pixels but size is {height}x{width}"
                         f" = {height * width}")
    values = np.zeros(runs.shape[0], dtype=bool)
    values[1::2] = True  # runs alternate zeros, ones, zeros, ...
    flat = np.repeat(values, runs)
    return flat.reshape((width, height)).T.copy()  # column-major → (H, W)


def counts_to_string(runs: np.ndarray) -> str:
    """COCO's compressed counts string for (R,) run lengths."""
    chars: list[str] = []
    runs = [int(v) for v in runs]
    for i, value in enumerate(runs):
        x = value - runs[i - 2] if i > 2 else value  # delta against the run of the same colour
        more = True
        while more:
            group = x & 0x1F
            x >>= 5  # arithmetic shift: negative values end at -1
            more = (x != -1) if (group & 0x10) else (x != 0)
            if more:
                group |= 0x20
            chars.append(chr(group + 48))
    return "".join(chars)


def string_to_counts(text: str) -> np.ndarray:
    """Inverse of :func:`counts_to_string`: compressed counts string → (R,) int64 run lengths."""
    runs: list[int] = []
    pos = 0
    while pos < len(text):
        x, shift, more = 0, 0, True
        while more:
            if pos >= len(text):
                raise ValueError("RLE counts string ends in the middle of a value")
            group = ord(text[pos]) - 48
            if not 0 <= group < 64:
                raise ValueError(f"RLE counts string has an invalid character {text[pos]!r}")
            x |= (group & 0x1F) << shift
            more = bool(group & 0x20)
            pos += 1
            shift += 5
            if shift > 60:  # beyond int64: no real mask has such a run
                raise ValueError("RLE counts string holds a value too large for a run length")
            if not more and (group & 0x10):
                x |= -1 << shift  # sign-extend
        if len(runs) > 2:
            x += runs[-2]
        runs.append(x)
    return np.asarray(runs, dtype=np.int64)


def polygons_to_mask(polygons, height: int, width: int) -> np.ndarray:
    """Rasterise one instance's polygon(s) at full resolution.

    Args:
        polygons: a (K, 2) array of (x, y) pixel vertices, or a list of such arrays / flat
            ``[x1, y1, x2, y2, ...]`` lists (COCO allows several parts per instance; the mask
            is their union).
        height, width: the image size in pixels.

    Returns:
        (H, W) bool. Pixel (r, c) covers [c, c+1) x [r, r+1) and is inside when its centre
        (c + 0.5, r + 0.5) is inside the polygon (even-odd rule), so the mask's area tends to
        the polygon's area. This is an exact scan-line fill, not OpenCV's, which also keeps
        every boundary pixel and so inflates small instances.
    """
    mask = np.zeros((height, width), bool)
    if isinstance(polygons, np.ndarray) and polygons.ndim == 2:
        polygons = [polygons]
    for poly in polygons:
        pts = np.asarray(poly, dtype=np.float64).reshape(-1, 2)
        if pts.shape[0] >= 3:  # fewer than 3 vertices enclose no area
            fill_polygon(mask, pts)
    return mask


def fill_polygon(mask: np.ndarray, pts: np.ndarray) -> None:
    """OR the even-odd interior of one (K, 2) polygon into ``mask`` (H, W) bool, in place."""
    height, width = mask.shape
    row0 = max(int(np.floor(pts[:, 1].min() - 0.5)), 0)
    row1 = min(int(np.ceil(pts[:, 1].max() - 0.5)), height - 1)
    if row1 < row0 or width == 0:
        return
    centres_y = np.arange(row0, row1 + 1, dtype=np.float64)[:, None] + 0.5  # (R, 1)
    x0, y0 = pts[:, 0], pts[:, 1]
    x1, y1 = np.roll(x0, -1), np.roll(y0, -1)
    # an edge crosses a row centre when the centre lies in [min y, max y) of the edge (half-open,
    # so a vertex shared by two edges is counted once)
    crosses = (np.minimum(y0, y1) <= centres_y) & (centres_y < np.maximum(y0, y1))  # (R, E)
    with np.errstate(divide="ignore", invalid="ignore"):
        xs = x0 + (centres_y - y0) * (x1 - x0) / (y1 - y0)
    xs = np.sort(np.where(crosses, xs, np.inf), axis=1)  # crossings first, inf padding after
    # interior spans are (xs[0], xs[1]), (xs[2], xs[3]), ...: pixel c is in when c + 0.5 in [a, b)
    starts, ends = xs[:, 0::2], xs[:, 1::2]
    width_pairs = min(starts.shape[1], ends.shape[1])
    starts, ends = starts[:, :width_pairs], ends[:, :width_pairs]
    valid = np.isfinite(ends)
    first = np.clip(np.ceil(np.where(valid, starts, 0) - 0.5), 0, width).astype(np.int64)
    stop = np.clip(np.ceil(np.where(valid, ends, 0) - 0.5), 0, width).astype(np.int64)
    runs = np.zeros((centres_y.shape[0], width + 1), np.int32)  # +1/-1 at span ends, then cumsum
    rows = np.broadcast_to(np.arange(centres_y.shape[0])[:, None], first.shape)
    keep = valid & (stop > first)
    np.add.at(runs, (rows[keep], first[keep]), 1)
    np.add.at(runs, (rows[keep], stop[keep]), -1)
    mask[row0:row1 + 1] |= np.cumsum(runs[:, :width], axis=1) > 0


def _is_int(value) -> bool:
    return isinstance(value, (int, np.integer)) and not isinstance(value, bool)
