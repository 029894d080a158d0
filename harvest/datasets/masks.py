"""``harvest data masks``: instance-ID PNGs (StrawDI_Db1 style) → the FaultData layout.

Input: ``IMG_DIR/<name>.<ext>`` images and ``LABEL_DIR/<name>.png`` label images of the same size
whose pixel value is the instance id (0 = background). 8- or 16-bit single-channel PNGs are read
as they are; a colour PNG whose three channels agree is read as one channel, otherwise its id is
``R·65536 + G·256 + B`` (colour-coded instance maps).

Each instance id becomes one label line: the polygon of its **visible** pixels (an instance hidden
behind another has only its uncovered part in the PNG, so nothing else is possible). A YOLO-seg
line holds one polygon, so **Decision: an instance in several parts (cut by a stem or a finger) or
with holes is one line whose parts and hole contours are joined by zero-width bridges**
(``polygons.mask_to_polygon``, shared with the synthetic generators): even-odd filling, which the
loader uses, gives back the pieces minus the holes, and the instance stays one instance for the
matcher, the mask loss and the metrics (one line per part would count a split fruit twice). Pieces
under ``MIN_PIECE_AREA`` pixels are dropped (counted).

Classes: every instance is class 0 (``strawberry``), or ``--class-map "1-99=strawberry,100-199=hand"``
maps id ranges (``A-B`` inclusive, or one id ``A``) to classes; an id no range covers is an error.
The rows carry no ripeness (the PNGs hold none; masked out of the ripeness loss), except the
placeholder 2 of classes without ripeness (hand).

Every image and PNG is checked before anything is written: a missing or unreadable PNG, one of
another size than its image, a file that is a symbolic link out of IMG_DIR or LABEL_DIR, or an
unmapped id stops with one error naming the file (and id).
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from harvest.datasets.images import is_image_file, outside_folder
from harvest.datasets.polygons import mask_to_polygon
from harvest.datasets.writer import (PLACEHOLDER, ImportReport, Item, Shape, check_val_fraction, compile_group, parse_pairs, split_note, read_source_image,
                                     require_new_folder, resolve_classes, unique_names, write_dataset)
from harvest.datasets.yolo import NO_RIPENESS_CLASSES
from harvest.engine.durable import durable_folder
from harvest.errors import HarvestError


@dataclass
class MasksReport(ImportReport):
    """What ``data masks`` did (:class:`~harvest.datasets.writer.ImportReport`)."""

    def to_text(self) -> str:
        c = self.counts
        return "\n".join([
            *self.summary_lines("masks"),
            f"  instances in several parts (bridged into one line): {c['multipart']}, with holes: {c['holes']}",
            f"  left out (fewer visible pixels than a traceable piece): {c['empty']}",
            f"  wrote {self.yaml_path}"])


def parse_class_map(text: str | None, names: list[str] | None) -> tuple[list[tuple[int, int, int]], list[str]]:
    """``"1-99=strawberry,100-199=hand"`` → ([(low, high, class id), ...], names)."""
    if not text:
        return [(1, 2 ** 32, 0)], list(names or ["strawberry"])
    pairs = parse_pairs(text, "--class-map")
    ids, names = resolve_classes(pairs, names, "--class-map")
    ranges = []
    for key, _ in pairs:
        low, sep, high = key.partition("-")
        try:
            lo, hi = int(low), int(high) if sep else int(low)
        except ValueError:
            raise HarvestError(f"--class-map: '{key}' is not an id range A-B or an id A (pixel values)") from None
        if lo < 1 or hi < lo:
            raise HarvestError(f"--class-map: range '{key}' must satisfy 1 <= A <= B (0 is the background)")
        ranges.append((lo, hi, ids[key]))
    return ranges, names


def read_id_png(path: Path) -> np.ndarray:
    """(H, W) int64 instance ids of one label PNG.

    Raises:
        HarvestError: missing, not a regular file or not decodable.
    """
    from harvest.datasets.images import PIXELS_ENV, not_a_regular_file, pixel_limit, probe_bytes

    refused = not_a_regular_file(path) if path.exists() else "label PNG not found"
    if refused:
        raise HarvestError(f"{refused}; every image needs LABEL_DIR/<its name>.png", path)
    data = path.read_bytes()
    info = probe_bytes(data)  # the header's size, before anything is decoded
    if info.width * info.height > pixel_limit():
        raise HarvestError(f"header claims {info.width}x{info.height} pixels (> {pixel_limit()}); refusing to decode "
                           f"a possible decompression bomb (raise {PIXELS_ENV} if the label is real)", path)
    array = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_UNCHANGED)
    if array is None or array.ndim not in (2, 3) or array.size == 0:
        raise HarvestError("cannot decode this instance-ID PNG; it must be a PNG whose pixel values are "
                           "instance ids", path)
    if array.ndim == 2:
        return array.astype(np.int64)
    channels = array[:, :, :3].astype(np.int64)  # BGR(A): alpha is not part of the id
    if (channels == channels[:, :, :1]).all():
        return channels[:, :, 0]
    return channels[:, :, 2] * 65536 + channels[:, :, 1] * 256 + channels[:, :, 0]


def _shapes(ids: np.ndarray, path: Path, ranges, names: list[str], counts: Counter) -> list[Shape]:
    height, width = ids.shape
    shapes = []
    for value in np.unique(ids):
        if value == 0:
            continue
        cls = next((c for lo, hi, c in ranges if lo <= value <= hi), None)
        if cls is None:
            raise HarvestError(f"instance id {value} is not covered by --class-map; add a range for it", path)
        mask = ids == value
        n_parts, _ = cv2.connectedComponents(mask.astype(np.uint8), connectivity=8)
        _, hierarchy = cv2.findContours(mask.astype(np.uint8), cv2.RETR_CCOMP, cv2.CHAIN_APPROX_SIMPLE)
        counts["multipart"] += n_parts - 1 > 1
        counts["holes"] += hierarchy is not None and bool((hierarchy[0][:, 3] >= 0).any())
        poly = mask_to_polygon(mask)
        if poly is None:
            counts["empty"] += 1
            continue
        norm = np.clip(poly.astype(np.float64) / np.array([width, height], np.float64), 0.0, 1.0)
        ripeness = PLACEHOLDER if names[cls].lower() in NO_RIPENESS_CLASSES else None
        shapes.append(Shape(int(cls), ripeness, norm.astype(np.float32)))
    return shapes


def convert_masks(img_dir: str | Path, label_dir: str | Path, dst: str | Path, class_map: str | None = None,
                  names: list[str] | None = None, val_fraction: float = 0.2, seed: int = 0,
                  group: str | None = None) -> MasksReport:
    """Convert images + instance-ID PNGs into a new dataset ``dst`` (see the module docstring).

    Raises:
        HarvestError: any bad input (nothing is written then).
    """
    img_dir, label_dir, dst = Path(img_dir), Path(label_dir), Path(dst)
    check_val_fraction(val_fraction)
    pattern = compile_group(group)
    require_new_folder(dst)
    for folder, what in ((img_dir, "IMG_DIR"), (label_dir, "LABEL_DIR")):
        if not folder.is_dir():
            raise HarvestError(f"{what} folder not found", folder)
    ranges, names = parse_class_map(class_map, names)
    images = sorted(p for p in img_dir.rglob("*") if p.is_file() and is_image_file(p))
    if not images:
        raise HarvestError("no images found (searched recursively)", img_dir)
    labels = {p.relative_to(img_dir).with_suffix(".png") for p in images}
    for extra in sorted(label_dir.rglob("*.png")):
        if extra.relative_to(label_dir) not in labels:
            raise HarvestError("label PNG has no image of the same name in IMG_DIR; add the image or remove it", extra)
    counts, items = Counter(), []
    for image in images:
        rel = image.relative_to(img_dir)
        label = label_dir / rel.with_suffix(".png")
        for folder, file in ((img_dir, image), (label_dir, label)):
            escape = outside_folder(folder, file, file.relative_to(folder).as_posix())
            if escape:  # a link out of IMG_DIR / LABEL_DIR is never read
                raise HarvestError(escape, file)
        ids = read_id_png(label)
        data, width, height, ext = read_source_image(image)
        if ids.shape != (height, width):
            raise HarvestError(f"label PNG is {ids.shape[1]}x{ids.shape[0]} but its image {image} is "
                               f"{width}x{height}; the instance map must have the image's size", label)
        items.append(Item("_".join(rel.with_suffix("").parts), data, ext, _shapes(ids, label, ranges, names, counts)))
    for item, name in zip(items, unique_names([item.name for item in items])):
        item.name = name
    with durable_folder(dst) as staging:  # built beside --out, renamed last: a failed write leaves no half dataset
        written = write_dataset(staging, items, names, f"converted from instance-ID PNGs in {label_dir} "
                                                   f"({split_note(val_fraction, seed, group)})", val_fraction, seed, pattern)
    return MasksReport(f"{img_dir} + {label_dir}", str(dst), written.images, written.instances, written.backgrounds,
                       counts, yaml_path=str(dst / written.yaml_path.name))
