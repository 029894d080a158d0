"""``harvest data coco`` and ``harvest data export-coco``: COCO instance segmentation ↔ FaultData.

Import (CVAT, Roboflow, LaboroTomato style)::

    {"images":      [{"id": 1, "file_name": "a.jpg", "width": W, "height": H}, ...],
     "annotations": [{"id": 7, "image_id": 1, "category_id": 2, "iscrowd": 0,
                      "segmentation": [[x1, y1, x2, y2, ...], ...] | {"size": [H, W], "counts": str | [..]},
                      "bbox": [x, y, w, h], "attributes": {"ripeness": 0.8}}, ...],
     "categories":  [{"id": 2, "name": "b_fully_ripened"}, ...]}

- Polygons: one part is written as it is (normalised); several parts are joined into one polygon
  with zero-width bridges (``polygons.join_parts``), because a YOLO-seg line holds one polygon.
- RLE, compressed (string counts) or uncompressed (list counts), is decoded by the toolkit's own
  ``datasets.rle`` (no pycocotools) and traced into one polygon, pieces and holes bridged
  (``polygons.mask_to_polygon``). Its ``size`` must be the image's ``[height, width]``.
- An annotation without a segmentation becomes its ``bbox`` as a 4-point polygon (counted).
- **Decision: ``iscrowd: 1`` regions are dropped, with a count.** The YOLO layout and the loader
  have no ignore regions, and a crowd RLE covers several fruits at once, so training on it as one
  instance would be wrong; the images stay (their other instances are kept) and the summary says how
  many regions in how many images were dropped.
- Classes: every category is its own class (names = category names by id), or ``--classes
  "b_green=strawberry,l_green=strawberry,hand=hand"`` (several categories may map to one class; a
  value may be a class id into ``--names``, default strawberry, hand). A category used by an
  annotation and missing from ``--classes`` is an error.
- Ripeness: from the annotation's attribute (``--ripeness-attr``, default ``ripeness``, read from
  ``attributes`` or the annotation itself), else from ``--ripeness-map "b_green=0.0,..."`` by
  category name; with a map given, a category of a ripeness class missing from it is an error.
  Without either the row is written without ripeness (masked out of the loss). Classes without
  ripeness (hand) get the placeholder 2.
- Images without annotations are kept as backgrounds (an empty label file).
- Split: ``--val-annotations VAL.json`` gives the val split from its own file (Roboflow and
  LaboroTomato ship one JSON per split); otherwise a seeded ``--val-fraction`` of the images.
  Its images are looked up in ``--val-images``; without it, in ``--images`` and then in the folder
  of VAL.json (Roboflow's COCO export keeps ``_annotations.coco.json`` beside each split's images).

Every input is checked before anything is written: bad input (broken JSON, an unknown image or
category, an RLE whose size disagrees with the image, an image that is missing, a symbolic link out
of --images, or whose size disagrees with its entry) stops with one error naming the file and the entry, and --out stays
untouched.

Export writes ``annotations/<split>.json`` per split in the toolkit's one COCO id convention
(:mod:`harvest.srrnet.coco`, shared with ``predict --save-coco``): image ids = the image file's stem
(a string), category ids = class id + 1 (COCO numbers from 1). ``file_name`` is relative to the
dataset root, polygons are in pixels, ripeness is
``attributes.ripeness`` (what the import reads back), ``area`` = the polygon's pixel count.
"""

from __future__ import annotations

import json
import math
import os
from collections import Counter
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from harvest.datasets.images import outside_folder, pixel_limit
from harvest.datasets.polygons import join_parts, mask_to_polygon
from harvest.datasets.writer import (PLACEHOLDER, ImportReport, Item, Shape, check_val_fraction, compile_group, parse_pairs, split_note, read_source_image,
                                     require_new_folder, resolve_classes, unique_names, write_dataset)
from harvest.datasets.yolo import NO_RIPENESS_CLASSES, RIPENESS_RANGE
from harvest.engine.jsontext import parse_json
from harvest.engine.durable import durable_folder
from harvest.errors import HarvestError


@dataclass
class CocoImportReport(ImportReport):
    """What ``data coco`` did (:class:`~harvest.datasets.writer.ImportReport`), and the images that
    had iscrowd regions."""

    crowd_images: int = 0

    def to_text(self) -> str:
        c = self.counts
        return "\n".join([
            *self.summary_lines("coco"),
            f"  segmentations: polygon {c['polygon']} (multi-part, bridged: {c['multipart']}), "
            f"rle {c['rle']}, bbox only {c['bbox']}",
            f"  ripeness: attribute {c['rip_attr']}, category map {c['rip_map']}, unknown {c['rip_none']}, "
            f"placeholder {c['rip_placeholder']}",
            f"  iscrowd regions dropped: {c['crowd']} (in {self.crowd_images} images)",
            f"  left out (no area inside the image): {c['empty']}",
            f"  wrote {self.yaml_path}"])


def _load_json(path: Path) -> dict:
    from harvest.datasets.images import not_a_regular_file

    if not path.exists():
        raise HarvestError("COCO annotation file not found", path)
    refused = not_a_regular_file(path)  # a link to /dev/zero would be read forever
    if refused:
        raise HarvestError(refused, path)
    try:
        doc = parse_json(path.read_text(encoding="utf-8"), path)
    except UnicodeDecodeError:
        raise HarvestError("not UTF-8 text; is this a COCO JSON file?", path) from None
    if not isinstance(doc, dict) or not all(isinstance(doc.get(k), list) for k in ("images", "annotations")):
        raise HarvestError("a COCO file is an object with 'images' and 'annotations' lists (and 'categories'); "
                           "is this a COCO instance-segmentation export?", path)
    if not isinstance(doc.get("categories"), list) or not doc["categories"]:
        raise HarvestError("no 'categories' list; the COCO file must name its categories", path)
    return doc


def _is_int(v) -> bool:
    return isinstance(v, int) and not isinstance(v, bool)


def _finite(v) -> bool:
    """A JSON number usable as a float: not a bool, not inf/nan (``1e400`` parses as inf), not an
    integer beyond float range (a 400-digit integer)."""
    if not isinstance(v, (int, float)) or isinstance(v, bool):
        return False
    try:
        return math.isfinite(v)
    except OverflowError:
        return False


def _categories(doc: dict, path: Path) -> dict[int, str]:
    out = {}
    for k, cat in enumerate(doc["categories"]):
        if not (isinstance(cat, dict) and _is_int(cat.get("id")) and isinstance(cat.get("name"), str)):
            raise HarvestError(f"categories entry {k}: needs an integer 'id' and a 'name'", path)
        if cat["id"] in out:
            raise HarvestError(f"categories entry {k}: id {cat['id']} is used twice", path)
        out[cat["id"]] = cat["name"]
    return out


def _class_map(categories: dict[int, str], classes: str | None, names: list[str] | None):
    """category id → class id (None: not mapped), and the class names."""
    if not classes:
        if names:
            raise HarvestError("--names needs --classes (which category goes to which class)")
        ordered = sorted(categories)
        return {cid: i for i, cid in enumerate(ordered)}, [categories[c] for c in ordered]
    mapping, names = resolve_classes(parse_pairs(classes, "--classes"), names, "--classes")
    by_name = {n.lower(): cid for cid, n in categories.items()}
    out: dict[int, int | None] = {cid: None for cid in categories}
    for key, cls in mapping.items():
        if key.lower() in by_name:
            out[by_name[key.lower()]] = cls
        elif key.isdigit() and int(key) in categories:
            out[int(key)] = cls
        else:
            raise HarvestError(f"--classes: '{key}' is not a category of the COCO file "
                               f"({', '.join(sorted(categories.values()))})")
    return out, names


def _ripeness_map(text: str | None, categories: dict[int, str]) -> dict[str, float] | None:
    if not text:
        return None
    out = {}
    known = {n.lower() for n in categories.values()}
    for key, value in parse_pairs(text, "--ripeness-map"):
        try:
            v = float(value)
        except ValueError:
            raise HarvestError(f"--ripeness-map: '{value}' for '{key}' is not a number") from None
        if not RIPENESS_RANGE[0] <= v <= RIPENESS_RANGE[1]:
            raise HarvestError(f"--ripeness-map: ripeness {v:g} for '{key}' is outside [0, 1.1]")
        if key.lower() not in known:
            raise HarvestError(f"--ripeness-map: '{key}' is not a category of the COCO file "
                               f"({', '.join(sorted(categories.values()))})")
        out[key.lower()] = v
    return out


@dataclass
class _Options:
    class_of: dict
    names: list[str]
    categories: dict[int, str]
    ripeness_map: dict[str, float] | None
    ripeness_attr: str


def _image_entries(doc: dict, path: Path) -> dict:
    out = {}
    for k, img in enumerate(doc["images"]):
        ok = (isinstance(img, dict) and (_is_int(img.get("id")) or isinstance(img.get("id"), str))
              and isinstance(img.get("file_name"), str) and img["file_name"]
              and _is_int(img.get("width")) and _is_int(img.get("height"))
              and img["width"] > 0 and img["height"] > 0)
        if not ok:
            raise HarvestError(f"images entry {k}: needs 'id', 'file_name' and positive integer 'width', 'height'",
                               path)
        if img["width"] * img["height"] > pixel_limit():
            raise HarvestError(f"images entry {k}: {img['width']}x{img['height']} is larger than any image "
                               "harvest reads", path)
        if img["id"] in out:
            raise HarvestError(f"images entry {k}: id {img['id']} is used twice", path)
        out[img["id"]] = img
    return out


def _ripeness(ann: dict, where: str, path: Path, cls: int, cat_name: str, opts: _Options, counts: Counter):
    if opts.names[cls].lower() in NO_RIPENESS_CLASSES:
        counts["rip_placeholder"] += 1
        return PLACEHOLDER
    attrs = ann.get("attributes") if isinstance(ann.get("attributes"), dict) else {}
    value = attrs.get(opts.ripeness_attr, ann.get(opts.ripeness_attr))
    if value is not None:
        try:
            v = float(value)
        except (TypeError, ValueError, OverflowError):  # OverflowError: an integer beyond float range
            v = float("nan")
        if not (math.isfinite(v) and RIPENESS_RANGE[0] <= v <= RIPENESS_RANGE[1]):
            raise HarvestError(f"{where}: ripeness attribute '{opts.ripeness_attr}' = {str(value)[:20]} is not a "
                               "number in [0, 1.1]; fix it or drop --ripeness-attr", path)
        counts["rip_attr"] += 1
        return v
    if opts.ripeness_map is not None:
        if cat_name.lower() not in opts.ripeness_map:
            raise HarvestError(f"{where}: category '{cat_name}' (class '{opts.names[cls]}') is not in "
                               "--ripeness-map; add it, e.g. "
                               f"--ripeness-map \"{cat_name}=0.5,...\"", path)
        counts["rip_map"] += 1
        return opts.ripeness_map[cat_name.lower()]
    counts["rip_none"] += 1
    return None


def _points(ann: dict, where: str, path: Path, width: int, height: int, counts: Counter) -> np.ndarray | None:
    """The annotation's one polygon in normalised (K, 2), or None when it has no area in the image."""
    from harvest.datasets.rle import rle_decode, rle_runs

    seg = ann.get("segmentation")
    size = np.array([width, height], np.float64)
    if isinstance(seg, dict):
        try:
            h, w, _ = rle_runs(seg)
        except ValueError as exc:
            raise HarvestError(f"{where}: 'segmentation' is not a valid RLE ({exc})", path) from None
        if [h, w] != [height, width]:
            raise HarvestError(f"{where}: RLE size [{h}, {w}] differs from its image's [{height}, {width}] "
                               "([height, width]); masks must be at the image's resolution", path)
        counts["rle"] += 1
        poly = mask_to_polygon(rle_decode(seg))
        return None if poly is None else poly.astype(np.float64) / size
    if isinstance(seg, list) and seg:
        parts = seg if isinstance(seg[0], list) else [seg]
        arrays = []
        for part in parts:
            if not (isinstance(part, list) and all(_finite(v) for v in part)) or len(part) % 2 or len(part) < 6:
                raise HarvestError(f"{where}: a 'segmentation' polygon must be an even list of at least 6 finite "
                                   "numbers [x1, y1, x2, y2, ...] in pixels", path)
            arrays.append(np.asarray(part, np.float64).reshape(-1, 2))
        counts["polygon"] += 1
        counts["multipart"] += len(arrays) > 1
        return (join_parts(arrays) if len(arrays) > 1 else arrays[0]) / size
    if seg not in (None, [], {}):
        raise HarvestError(f"{where}: 'segmentation' must be polygons [[x1, y1, ...]] or an RLE {{size, counts}}",
                           path)
    box = ann.get("bbox")
    if not (isinstance(box, list) and len(box) == 4 and all(_finite(v) for v in box)):
        raise HarvestError(f"{where}: no 'segmentation' and no valid 'bbox' [x, y, w, h]", path)
    x, y, w, h = box
    counts["bbox"] += 1
    return np.array([[x, y], [x + w, y], [x + w, y + h], [x, y + h]], np.float64) / size


def _shapes_by_image(doc: dict, path: Path, images: dict, opts: _Options, counts: Counter) -> tuple[dict, set]:
    shapes: dict = {k: [] for k in images}
    crowd_images: set = set()
    for k, ann in enumerate(doc["annotations"]):
        where = f"annotations entry {k}" + (f" (id {ann['id']})" if isinstance(ann, dict) and "id" in ann else "")
        if not isinstance(ann, dict):
            raise HarvestError(f"{where}: not an object", path)
        if ann.get("image_id") not in images:
            raise HarvestError(f"{where}: image_id {str(ann.get('image_id'))[:20]} is not in 'images'", path)
        cat = ann.get("category_id")
        if not _is_int(cat) or cat not in opts.categories:
            raise HarvestError(f"{where}: category_id {str(cat)[:20]} is not in 'categories'", path)
        cls = opts.class_of[cat]
        if cls is None:
            raise HarvestError(f"{where}: category '{opts.categories[cat]}' is not in --classes; map it, e.g. "
                               f"--classes \"{opts.categories[cat]}=strawberry,...\"", path)
        if ann.get("iscrowd") not in (None, 0, 1, False, True):
            raise HarvestError(f"{where}: 'iscrowd' must be 0 or 1", path)
        img = images[ann["image_id"]]
        if ann.get("iscrowd"):
            counts["crowd"] += 1
            crowd_images.add(ann["image_id"])
            continue
        pts = _points(ann, where, path, img["width"], img["height"], counts)
        if pts is None or len(pts) < 3:
            counts["empty"] += 1
            continue
        pts = np.clip(pts, 0.0, 1.0)
        if float(np.ptp(pts[:, 0])) == 0.0 or float(np.ptp(pts[:, 1])) == 0.0:
            counts["empty"] += 1
            continue
        ripeness = _ripeness(ann, where, path, cls, opts.categories[cat], opts, counts)
        shapes[ann["image_id"]].append(Shape(cls, ripeness, pts.astype(np.float32)))
    return shapes, crowd_images


def _image_path(folders: list[tuple[Path, str]], file_name: str, where: str, path: Path,
                split: str | None = None) -> Path:
    """The image file of an entry, inside the first of ``folders`` ((folder, how the user names it))
    that holds it (as written, else by its base name); a link out of that folder is never read."""
    for images_dir, name in folders:
        root = Path(os.path.normpath(images_dir.absolute()))
        for candidate in (root / file_name.replace("\\", "/"), root / Path(file_name.replace("\\", "/")).name):
            candidate = Path(os.path.normpath(candidate))
            if root not in candidate.parents:
                raise HarvestError(f"{where}: file_name '{file_name[:80]}' points outside {name}", path)
            if candidate.is_file():
                escape = outside_folder(images_dir, candidate, candidate.relative_to(root).as_posix())
                if escape:  # a link out of the images folder is never read
                    raise HarvestError(f"{where}: image {escape}", path)
                return candidate
    looked = " nor in ".join(f"{name} {folder}" for folder, name in folders)
    hint = "pass --val-images DIR, the folder of this file's images" if split == "val" else "check --images"
    raise HarvestError(f"{where}: image '{file_name[:80]}' not found in {looked} (nor by its base name); {hint}",
                       path)


def _read_file(path: Path, folders: list[tuple[Path, str]], split: str | None, opts: _Options, counts: Counter,
               crowd: set) -> list[Item]:
    doc = _load_json(path)
    categories = _categories(doc, path)
    if categories != opts.categories:
        raise HarvestError("categories differ from the train file's; both files must list the same categories",
                           path)
    images = _image_entries(doc, path)
    shapes, crowd_images = _shapes_by_image(doc, path, images, opts, counts)
    crowd.update((str(path), i) for i in crowd_images)
    items = []
    for k, (image_id, img) in enumerate(images.items()):
        where = f"images entry {k} (id {image_id})"
        file = _image_path(folders, img["file_name"], where, path, split)
        data, width, height, ext = read_source_image(file)
        if (width, height) != (img["width"], img["height"]):
            raise HarvestError(f"{where}: width x height {img['width']}x{img['height']} disagree with the image "
                               f"{file} ({width}x{height}); fix the entry or the image", path)
        items.append(Item(Path(img["file_name"].replace("\\", "/")).stem, data, ext, shapes[image_id], split))
    return items


def convert_coco(annotations: str | Path, images: str | Path, dst: str | Path, classes: str | None = None,
                 names: list[str] | None = None, ripeness_map: str | None = None, ripeness_attr: str = "ripeness",
                 val_annotations: str | Path | None = None, val_images: str | Path | None = None,
                 val_fraction: float = 0.2, seed: int = 0, group: str | None = None) -> CocoImportReport:
    """Convert a COCO instance-segmentation file (and optionally its val file) into a new dataset ``dst``.

    Args:
        annotations: the COCO JSON (the train split when ``val_annotations`` is given).
        images: the folder its ``file_name`` entries are relative to.
        classes, names, ripeness_map, ripeness_attr: see the module docstring.
        val_fraction, seed: the seeded split, used when ``val_annotations`` is None.
        group: ``--group REGEX`` naming which images belong together (None: the Roboflow convention);
            see :func:`harvest.datasets.writer.assign_splits`.

    Raises:
        HarvestError: any bad input (nothing is written then).
    """
    annotations, images, dst = Path(annotations), Path(images), Path(dst)
    check_val_fraction(val_fraction)
    pattern = compile_group(group)
    require_new_folder(dst)
    if not images.is_dir():
        raise HarvestError("--images folder not found", images)
    doc = _load_json(annotations)
    categories = _categories(doc, annotations)
    class_of, out_names = _class_map(categories, classes, names)
    opts = _Options(class_of, out_names, categories, _ripeness_map(ripeness_map, categories), ripeness_attr)
    counts, crowd = Counter(), set()
    items = _read_file(annotations, [(images, "--images")], "train" if val_annotations else None, opts, counts,
                       crowd)
    if val_annotations is not None:
        val_annotations = Path(val_annotations)
        if val_images is not None:
            if not Path(val_images).is_dir():
                raise HarvestError("--val-images folder not found", val_images)
            folders = [(Path(val_images), "--val-images")]
        else:  # Roboflow / LaboroTomato: each split's JSON sits beside its images
            folders = [(images, "--images"), (val_annotations.parent, "the folder of --val-annotations")]
        items += _read_file(val_annotations, folders, "val", opts, counts, crowd)
    if not items:
        raise HarvestError("the COCO file lists no images", annotations)
    for item, name in zip(items, unique_names([item.name for item in items])):
        item.name = name
    source = f"{annotations}" + (f" + {val_annotations}" if val_annotations else "")
    note = "val from its own file" if val_annotations else split_note(val_fraction, seed, group)
    with durable_folder(dst) as staging:  # built beside --out, renamed last: a failed write leaves no half dataset
        written = write_dataset(staging, items, out_names, f"converted from COCO {source} ({note})",
                                val_fraction, seed, pattern)
    return CocoImportReport(source, str(dst), written.images, written.instances, written.backgrounds, counts,
                            yaml_path=str(dst / written.yaml_path.name), crowd_images=len(crowd))


# -- export -----------------------------------------------------------------------------------------


def dataset_to_coco(data: str | Path, split: str) -> dict:
    """The COCO instance-segmentation document of one split of a FaultData-layout dataset.

    Raises:
        HarvestError: an image or label of the split has a problem (run ``harvest data check``).
    """
    from harvest.datasets.yolo import load_data_yaml, scan_split
    from harvest.datasets.rle import polygons_to_mask

    spec = load_data_yaml(data)
    entries, _ = scan_split(spec, split)
    bad = [p for e in entries for p in e.problems if p.skips_image]
    if bad:
        raise HarvestError(f"{len(bad)} problem(s) in split '{split}', first {bad[0]}; run 'harvest data check' "
                           "and fix them before exporting", spec.yaml_path)
    from harvest.srrnet.coco import coco_category_id, coco_image_id

    images, annotations = [], []
    seen: dict[str, Path] = {}
    for entry in entries:
        image_id = coco_image_id(entry.image)
        if image_id in seen:
            raise HarvestError(f"split '{split}' has two images with the stem '{image_id}' ({seen[image_id]} and "
                               f"{entry.image}); COCO image ids are file stems — rename one", spec.yaml_path)
        seen[image_id] = entry.image
        rel = os.path.relpath(entry.image, spec.root).replace(os.sep, "/")
        images.append({"id": image_id, "file_name": rel, "width": entry.width, "height": entry.height})
        scale = np.array([entry.width, entry.height], np.float64)
        for cls, rip, poly in zip(entry.rows.classes, entry.rows.ripeness, entry.rows.polygons):
            pts = poly.astype(np.float64) * scale
            x0, y0 = pts.min(0)
            x1, y1 = pts.max(0)
            ann = {"id": len(annotations) + 1, "image_id": image_id, "category_id": coco_category_id(cls), "iscrowd": 0,
                   "segmentation": [[round(float(v), 3) for v in pts.reshape(-1)]],
                   "bbox": [round(float(x0), 3), round(float(y0), 3), round(float(x1 - x0), 3),
                            round(float(y1 - y0), 3)],
                   "area": int(polygons_to_mask(pts, entry.height, entry.width).sum())}
            if math.isfinite(float(rip)):
                ann["attributes"] = {"ripeness": round(float(rip), 6)}
            annotations.append(ann)
    categories = [{"id": coco_category_id(i), "name": n, "supercategory": "harvest"} for i, n in enumerate(spec.names)]
    return {"info": {"description": f"harvest export of {spec.yaml_path} ({split})"},
            "images": images, "annotations": annotations, "categories": categories}


def export_coco(data: str | Path, out: str | Path | None = None, splits: list[str] | None = None) -> list[Path]:
    """Write ``<out>/<split>.json`` (default out: ``<dataset root>/annotations``) for each split.

    Returns:
        The files written.
    """
    from harvest.datasets.yolo import load_data_yaml
    from harvest.engine.durable import durable_write_text as atomic_write_text

    spec = load_data_yaml(data)
    splits = splits or list(spec.splits)
    docs = {split: dataset_to_coco(data, split) for split in splits}  # all checked before any write
    folder = Path(out) if out is not None else spec.root / "annotations"
    folder.mkdir(parents=True, exist_ok=True)
    written = []
    for split, doc in docs.items():
        path = folder / f"{split}.json"
        atomic_write_text(path, json.dumps(doc, separators=(",", ":")) + "\n")
        written.append(path)
    return written
