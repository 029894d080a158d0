"""``harvest data labelme``: Labelme 5.x JSON annotations → the FaultData layout.

Input: a folder (searched recursively) of Labelme JSON files: ``shapes`` (each with ``label``,
``points``, ``shape_type``, ``description``, ``flags``), ``imagePath`` (relative to the JSON),
``imageHeight``, ``imageWidth`` and optionally the image embedded as base64 ``imageData``.

Output (a new, empty folder): the FaultData layout written by ``harvest.datasets.writer``
(``data.yaml`` without ``path:``, ``images/{train,val}/``, ``labels/{train,val}/``).

Ripeness (SPEC §6) is read from, in order: a numeric ``description``, a label suffix
(``strawberry_0.85``), a ``ripeness`` key in ``flags`` or ``attributes``. A strawberry without any
is written as a plain polygon row (ripeness unknown, masked out of the loss) and reported. ``hand``
gets the placeholder 2. ``rectangle`` shapes become 4-point polygons; other shape types and
unknown labels are reported and left out, never guessed; a malformed shape (no label, points that
are not numbers) or a missing ``shapes`` list leaves out the whole file. The split is a seeded permutation of the
sorted file names, so the same SRC and seed always give the same split.
"""

from __future__ import annotations

import base64
import binascii
import math
import re
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from harvest.datasets.images import inspect_bytes, outside_folder
from harvest.datasets.problems import Problem
from harvest.datasets.writer import (IMAGE_EXTS, PLACEHOLDER, Item, Shape, check_val_fraction, compile_group, require_new_folder, split_note,
                                     unique_names, write_dataset)
from harvest.datasets.yolo import NO_RIPENESS_CLASSES, RIPENESS_RANGE
from harvest.engine.jsontext import parse_json
from harvest.engine.durable import durable_folder
from harvest.errors import HarvestError

DEFAULT_NAMES = ("strawberry", "hand")
_SUFFIX = re.compile(r"^(.*?)[_ ]([-+]?\d*\.?\d+)$")
# a malformed shape drops its whole file: converting the rest would label that object as background
_FILE_LEFT_OUT = "file left out (fix the shape in Labelme)"
_EXT = {"jpeg": ".jpg", "png": ".png", "bmp": ".bmp", "webp": ".webp", "gif": ".gif"}


def _number(value) -> float | None:
    """A finite float from a number or numeric string, else None."""
    if isinstance(value, bool) or value is None:
        return None
    if isinstance(value, (int, float)):
        try:
            v = float(value)
        except OverflowError:  # an integer beyond float range
            return None
    elif isinstance(value, str):
        try:
            v = float(value.strip())
        except ValueError:
            return None
    else:
        return None
    return v if math.isfinite(v) else None


def _points(raw) -> np.ndarray | None:
    """(K, 2) float64 from Labelme's ``[[x, y], …]``, or None if malformed."""
    if not isinstance(raw, list):
        return None
    out = []
    for p in raw:
        if not isinstance(p, (list, tuple)) or len(p) != 2:
            return None
        x, y = _number(p[0]), _number(p[1])
        if x is None or y is None:
            return None
        out.append((x, y))
    return np.asarray(out, np.float64).reshape(-1, 2)


def _class_and_suffix(label: str, names: list[str]) -> tuple[int | None, float | None]:
    lowered = [n.lower() for n in names]
    text = label.strip().lower()
    if text in lowered:
        return lowered.index(text), None
    m = _SUFFIX.match(text)
    if m and m.group(1).strip() in lowered:
        return lowered.index(m.group(1).strip()), float(m.group(2))
    return None, None


def parse_shapes(doc, where: str, width: int, height: int,
                 names: list[str]) -> tuple[list[Shape], list[Problem]]:
    """Convert the ``shapes`` of one Labelme document (already JSON-decoded, any content).

    Args:
        width, height: the image size in pixels (points are divided by them).

    Returns:
        (shapes, problems); never raises on bad content.
    """
    shapes: list[Shape] = []
    problems: list[Problem] = []
    raw_shapes = doc.get("shapes") if isinstance(doc, dict) else None
    if not isinstance(raw_shapes, list):
        return [], [Problem("labelme_format", where, "no 'shapes' list; is this a Labelme JSON file?")]
    for k, shape in enumerate(raw_shapes, start=1):
        def report(kind, message, skips=False):
            problems.append(Problem(kind, where, f"shape {k}: {message}", None, skips))

        if not isinstance(shape, dict) or not isinstance(shape.get("label"), str):
            report("labelme_format", f"not a shape with a 'label' string; {_FILE_LEFT_OUT}", True)
            continue
        label = shape["label"]
        cls, suffix = _class_and_suffix(label, names)
        if cls is None:
            report("unknown_label", f"unknown label '{label[:40]}' (known: {', '.join(names)}); rename it in "
                                    "Labelme (ripeness as a suffix like strawberry_0.85 is fine); left out")
            continue
        kind = shape.get("shape_type") or "polygon"
        pts = _points(shape.get("points"))
        if pts is None:
            report("labelme_format", f"'points' must be a list of [x, y] numbers; {_FILE_LEFT_OUT}", True)
            continue
        if kind == "rectangle":
            if len(pts) != 2:
                report("labelme_format", f"a rectangle needs 2 points, has {len(pts)}; {_FILE_LEFT_OUT}", True)
                continue
            (x0, y0), (x1, y1) = pts
            pts = np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]], np.float64)
        elif kind != "polygon":
            report("unsupported_shape", f"shape_type '{str(kind)[:20]}' is not supported (polygon, rectangle); "
                                        "redraw it as a polygon; left out")
            continue
        if len(pts) < 3:
            report("polygon_too_few_points", f"polygon has {len(pts)} point(s); at least 3 are needed; left out")
            continue
        norm = np.clip(pts / np.array([width, height], np.float64), 0.0, 1.0)
        if float(np.ptp(norm[:, 0])) == 0.0 or float(np.ptp(norm[:, 1])) == 0.0:
            report("empty_polygon", "polygon has no area inside the image; left out")
            continue
        if names[cls].lower() in NO_RIPENESS_CLASSES:
            shapes.append(Shape(cls, PLACEHOLDER, norm.astype(np.float32)))
            continue
        found = []
        description = shape.get("description")
        if _number(description) is not None:
            found.append(("description", _number(description)))
        if suffix is not None:
            found.append(("label suffix", suffix))
        for key in ("flags", "attributes"):
            extra = shape.get(key)
            if isinstance(extra, dict) and _number(extra.get("ripeness")) is not None:
                found.append((f"{key}.ripeness", _number(extra["ripeness"])))
        ripeness = found[0][1] if found else None
        if len({v for _, v in found}) > 1:
            listed = ", ".join(f"{src} {v:g}" for src, v in found)
            report("conflicting_ripeness", f"ripeness given twice with different values ({listed}); "
                                           f"using {found[0][0]}")
        if ripeness is None:
            report("missing_ripeness", f"'{label[:40]}' has no ripeness (description, label suffix or "
                                       "flags.ripeness); written without it (ignored by the ripeness loss)")
        elif not RIPENESS_RANGE[0] <= ripeness <= RIPENESS_RANGE[1]:
            report("ripeness_out_of_range", f"ripeness {ripeness:g} is outside [0, 1.1]; written without it")
            ripeness = None
        shapes.append(Shape(cls, ripeness, norm.astype(np.float32)))
    return shapes, problems


@dataclass
class LabelmeReport:
    """Result of a conversion: files per split, instances per class, problems, the data YAML."""

    src: str
    dst: str
    yaml_path: str = ""
    images: dict[str, int] = field(default_factory=dict)
    instances: dict[str, int] = field(default_factory=dict)
    problems: list[Problem] = field(default_factory=list)

    def to_text(self) -> str:
        lines = [str(p) for p in self.problems]
        lines.append(f"labelme: {self.src} -> {self.dst}")
        lines.append("  images: " + ", ".join(f"{k} {v}" for k, v in self.images.items()))
        lines.append("  instances: " + ", ".join(f"{k} {v}" for k, v in self.instances.items()))
        kinds = Counter(p.kind for p in self.problems)
        lines.append("  problems: " + (", ".join(f"{k} {v}" for k, v in sorted(kinds.items())) or "none"))
        lines.append(f"  wrote {self.yaml_path}")
        return "\n".join(lines)


def _load_one(path: Path, src: Path, names: list[str]) -> tuple[Item | None, list[Problem]]:
    where = str(path)
    escape = outside_folder(src, path)
    if escape:  # a JSON that is a link out of SRC_DIR is not read
        return None, [Problem("path_outside", where, f"label file {escape}; file left out")]
    try:
        doc = parse_json(path.read_text(encoding="utf-8"), path)
    except (OSError, UnicodeDecodeError) as exc:
        return None, [Problem("invalid_json", where, f"not readable JSON ({str(exc)[:80]}); file left out")]
    except HarvestError as exc:  # bad syntax, an integer of thousands of digits, absurd nesting
        return None, [Problem("invalid_json", where, f"not readable JSON ({exc.message[:120]}); file left out",
                              exc.line)]
    if not isinstance(doc, dict):
        return None, [Problem("labelme_format", where, "top level is not an object; is this Labelme JSON?")]
    image_path = doc.get("imagePath")
    data = None
    ext = ""
    if isinstance(image_path, str) and image_path:
        candidate = path.parent / image_path.replace("\\", "/")
        escape = outside_folder(src, candidate, image_path)
        if escape:  # never read, and no imageData fallback: the file is refused as a whole
            return None, [Problem("path_outside", where, f"imagePath {escape}; file left out")]
        ext = candidate.suffix.lower()
        try:
            data = candidate.read_bytes() if candidate.is_file() else None
        except (OSError, ValueError):  # unreadable, name too long, NUL in the name
            data = None
    if data is None and isinstance(doc.get("imageData"), str) and doc["imageData"]:
        try:
            data = base64.b64decode(doc["imageData"], validate=False)
        except (binascii.Error, ValueError):
            return None, [Problem("missing_image", where, "imageData is not valid base64; file left out")]
    if data is None:
        return None, [Problem("missing_image", where, f"image '{str(image_path)[:80]}' not found and no "
                                                      "imageData embedded; put the image beside the JSON")]
    info, problems = inspect_bytes(data, where, decode=True)
    if info is None:
        return None, problems
    w_doc, h_doc = doc.get("imageWidth"), doc.get("imageHeight")
    if (isinstance(w_doc, int) and isinstance(h_doc, int) and not isinstance(w_doc, bool)
            and (w_doc, h_doc) != (info.width, info.height)):
        return None, [Problem("size_mismatch", where, f"imageWidth x imageHeight {w_doc}x{h_doc} disagree with "
                                                      f"the image ({info.width}x{info.height}); re-save it in "
                                                      "Labelme; file left out")]
    shapes, shape_problems = parse_shapes(doc, where, info.width, info.height, names)
    if any(p.skips_image for p in shape_problems):  # no shapes list, or a malformed shape
        return None, shape_problems
    ext = ext if ext in IMAGE_EXTS else \
        _EXT.get(info.format, ".png")
    name = "_".join(path.relative_to(src).with_suffix("").parts)
    return Item(name, data, ext, shapes), shape_problems


def convert_labelme(src: str | Path, dst: str | Path, val_fraction: float = 0.2, seed: int = 0,
                    names: tuple[str, ...] = DEFAULT_NAMES, group: str | None = None) -> LabelmeReport:
    """Convert a folder of Labelme JSON files into a new FaultData folder ``dst``.

    Raises:
        HarvestError: SRC missing or without JSON files, DST not empty, val_fraction outside [0, 1).
    """
    src, dst = Path(src), Path(dst)
    if not src.is_dir():
        raise HarvestError("Labelme folder not found; pass the folder holding the .json files", src)
    check_val_fraction(val_fraction)
    pattern = compile_group(group)
    require_new_folder(dst)
    files = sorted(p for p in src.rglob("*.json") if p.is_file() and dst.resolve() not in p.resolve().parents)
    if not files:
        raise HarvestError("no .json files found (searched recursively); is this a Labelme folder?", src)
    names = list(names)
    report = LabelmeReport(str(src), str(dst))
    items: list[Item] = []
    for path in files:
        item, problems = _load_one(path, src, names)
        report.problems += problems
        if item is not None:
            items.append(item)
    for item, name in zip(items, unique_names([item.name for item in items])):
        item.name = name
    if not items:
        raise HarvestError(f"none of the {len(files)} JSON files could be converted; see the problems above "
                           f"({'; '.join(str(p) for p in report.problems[:3])})", src)
    with durable_folder(dst) as staging:  # built beside --out, renamed last: a failed write leaves no half dataset
        written = write_dataset(staging, items, names, f"converted from Labelme JSON in {src} "
                                                   f"({split_note(val_fraction, seed, group)})", val_fraction, seed, pattern)
    report.images, report.instances, report.yaml_path = written.images, written.instances, str(dst / written.yaml_path.name)
    return report
