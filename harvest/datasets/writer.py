"""Write a new FaultData-layout dataset: the one writing path of the importers (and the generators' YAML).

``harvest data labelme``, ``data coco`` and ``data masks`` write through :func:`write_dataset`;
``data synth`` renders its own files but writes the same ``data.yaml`` (:func:`write_data_yaml`)::

    DST/data.yaml                         train: images/train  val: images/val  names (no 'path')
    DST/images/{train,val}/<name>.<ext>   copies of the images (sources are never moved or changed)
    DST/labels/{train,val}/<name>.txt     '<cls> [<ripeness>] x1 y1 …' normalised to [0, 1]

The YAML carries no ``path:`` key, so the dataset root is the YAML's own folder (how both this
toolkit and ultralytics read a missing ``path``): a copied or moved dataset reads its own files,
never the original's. Importers check every input before calling :func:`write_dataset`, so bad
input leaves nothing behind.
"""

from __future__ import annotations

import re
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from harvest.errors import HarvestError

SPLITS = ("train", "val")
PLACEHOLDER = 2.0  # ripeness column of classes without ripeness (hand, background; SPEC §6)
IMAGE_EXTS = (".jpg", ".jpeg", ".png", ".bmp", ".webp", ".gif", ".tif", ".tiff")
# Roboflow names every exported version of one source photo '<source>_<ext>.rf.<32 hex>': the versions
# (rotations, brightness changes of the same photo) must land on the same side of the split
ROBOFLOW_STEM = re.compile(r"^(?P<group>.+)_(?:jpe?g|png|bmp|webp|tiff?)\.rf\.[0-9a-f]{32}$", re.IGNORECASE)


@dataclass
class ImportReport:
    """What an importer (``data coco``, ``data masks``) did: images per split, instances per class,
    images without instances, counts of what was changed (importer-specific keys) and the YAML written."""

    src: str
    dst: str
    images: dict[str, int] = field(default_factory=dict)
    instances: dict[str, int] = field(default_factory=dict)
    backgrounds: int = 0
    counts: Counter = field(default_factory=Counter)
    yaml_path: str = ""

    def summary_lines(self, command: str) -> list[str]:
        """The first lines every importer prints: ``<command>: SRC -> DST``, images, instances."""
        return [f"{command}: {self.src} -> {self.dst}",
                "  images: " + ", ".join(f"{k} {v}" for k, v in self.images.items())
                + f", backgrounds: {self.backgrounds}",
                "  instances: " + ", ".join(f"{k} {v}" for k, v in self.instances.items())]


@dataclass
class Shape:
    """One instance to write: class id, ripeness (None = unknown) and (K, 2) normalised vertices."""

    cls: int
    ripeness: float | None
    points: np.ndarray

    def row(self) -> str:
        values = [str(self.cls)] + ([f"{self.ripeness:g}"] if self.ripeness is not None else [])
        return " ".join(values + [f"{v:.6f}" for v in self.points.reshape(-1)])


@dataclass
class Item:
    """One image to write: its output stem, encoded bytes, extension, instances, forced split."""

    name: str
    image_bytes: bytes
    ext: str
    shapes: list[Shape]
    split: str | None = None  # None: chosen by the seeded val fraction


def require_new_folder(dst: Path) -> None:
    """Refuse an output folder that exists and is not empty (nothing is ever overwritten)."""
    if dst.exists() and (not dst.is_dir() or any(dst.iterdir())):
        raise HarvestError("output folder exists and is not empty; choose a new folder (nothing is overwritten)",
                           dst)


def check_val_fraction(val_fraction: float) -> None:
    if not 0.0 <= val_fraction < 1.0:
        raise HarvestError(f"--val-fraction must be in [0, 1), got {val_fraction}")


def unique_names(names: list[str]) -> list[str]:
    """Case-insensitively unique output stems: ``a``, ``a`` → ``a``, ``a_2`` (sub/a and sub_a collide)."""
    taken: set[str] = set()
    out = []
    for base in names:
        name, n = base, 1
        while name.lower() in taken:
            n += 1
            name = f"{base}_{n}"
        taken.add(name.lower())
        out.append(name)
    return out


def compile_group(pattern: str | None):
    """``--group REGEX`` as a compiled pattern (None: detect the Roboflow convention).

    Raises:
        HarvestError: not a regular expression.
    """
    if pattern is None:
        return None
    try:
        return re.compile(pattern)
    except re.error as exc:
        raise HarvestError(f"--group: '{pattern}' is not a regular expression ({exc}); write e.g. "
                           "--group '^(.+?)_v[0-9]+$' (the first group, or the whole match, names the group)") from None


def split_group(stem: str, group: re.Pattern | None = None) -> str:
    """The group an image's file stem belongs to; images of one group go to the same split.

    ``group`` given: its first capture group (the whole match if it has none) searched in the stem; a stem it
    does not match is its own group. None: the Roboflow export convention ``<source>_jpg.rf.<hash>`` groups
    the versions of one source photo; any other stem is its own group.
    """
    if group is not None:
        found = group.search(stem)
        if found is None:
            return stem
        return found.group(1) if group.groups else found.group(0)
    found = ROBOFLOW_STEM.match(stem)
    return found.group("group") if found else stem


def split_note(val_fraction: float, seed: int, group: str | None) -> str:
    """How the free images were split, for the data YAML's first line."""
    by = f"groups by --group {group!r}" if group else "versions of one Roboflow source photo kept together"
    return f"seed {seed}, val fraction {val_fraction}, {by}"


def assign_splits(items: list[Item], val_fraction: float, seed: int, group: re.Pattern | None = None) -> list[str]:
    """The split of each item: its own ``split`` if set, else by group (:func:`split_group` of its name):
    a seeded permutation of the groups fills val with whole groups until it holds ``round(n · val_fraction)``
    of the n free images (at least one group when the fraction is > 0 and there are ≥ 2 groups), so no two
    versions of one source photo sit on both sides. Without repeated groups this is a split by image."""
    free = [i for i, item in enumerate(items) if item.split is None]
    members: dict[str, list[int]] = {}
    for i in free:
        members.setdefault(split_group(items[i].name, group), []).append(i)
    keys = list(members)
    order = np.random.default_rng(seed).permutation(len(keys))
    target = int(round(len(free) * val_fraction))
    val: set[int] = set()
    if val_fraction > 0 and len(keys) >= 2:
        for k in order[:-1].tolist():  # the permutation's last group always trains
            val.update(members[keys[k]])
            if len(val) >= target:
                break
    return [item.split or ("val" if i in val else "train") for i, item in enumerate(items)]


def data_yaml_text(names: list[str], comment: str) -> str:
    """A dataset YAML without ``path:`` (root = the YAML's folder), ``comment`` as its first line."""
    listed = "".join(f"  {i}: {n}\n" for i, n in enumerate(names))
    return (f"# {comment}\n# no 'path:': the dataset root is this file's folder, so the folder can be moved or copied\n"
            f"train: images/train\nval: images/val\nnames:\n{listed}")


def write_data_yaml(dst: Path, names: list[str], comment: str) -> Path:
    path = dst / "data.yaml"
    path.write_text(data_yaml_text(list(names), comment), encoding="utf-8")
    return path


@dataclass
class Written:
    """What :func:`write_dataset` wrote: images per split, instances per class name, the YAML."""

    images: dict[str, int]
    instances: dict[str, int]
    backgrounds: int
    yaml_path: Path


def write_dataset(dst: Path, items: list[Item], names: list[str], comment: str,
                  val_fraction: float = 0.2, seed: int = 0, group: re.Pattern | None = None) -> Written:
    """Write ``items`` (already validated, unique names) as a new dataset in ``dst``; the free items are
    split by :func:`assign_splits` (whole groups of versions of one photo)."""
    splits = assign_splits(items, val_fraction, seed, group)
    for split in SPLITS:
        (dst / "images" / split).mkdir(parents=True, exist_ok=True)
        (dst / "labels" / split).mkdir(parents=True, exist_ok=True)
    images, counts, backgrounds = Counter(), Counter(), 0
    for item, split in zip(items, splits):
        images[split] += 1
        (dst / "images" / split / f"{item.name}{item.ext}").write_bytes(item.image_bytes)
        text = "".join(s.row() + "\n" for s in item.shapes)
        (dst / "labels" / split / f"{item.name}.txt").write_text(text, encoding="utf-8")
        counts.update(s.cls for s in item.shapes)
        backgrounds += not item.shapes
    yaml_path = write_data_yaml(dst, names, comment)
    return Written({k: images.get(k, 0) for k in SPLITS}, {n: counts.get(i, 0) for i, n in enumerate(names)},
                   backgrounds, yaml_path)


def read_source_image(path: Path) -> tuple[bytes, int, int, str]:
    """Read and fully decode-check one source image to copy: ``(bytes, width, height, extension)``.

    Raises:
        HarvestError: missing, not a regular file, empty, truncated, oversized or undecodable (the
            importers' inputs are checked before anything is written).
    """
    from harvest.datasets.images import inspect_bytes, not_a_regular_file

    if not path.is_file():
        raise HarvestError("image not found; check --images and the file name", path)
    refused = not_a_regular_file(path)
    if refused:
        raise HarvestError(refused, path)
    try:
        data = path.read_bytes()
    except OSError as exc:
        raise HarvestError(f"cannot read image ({exc.strerror or exc})", path) from None
    info, problems = inspect_bytes(data, str(path), decode=True)
    if info is None:
        raise HarvestError(problems[0].message, path)
    ext = path.suffix.lower()
    return data, info.width, info.height, ext if ext in IMAGE_EXTS else ".png"


def parse_pairs(text: str | None, option: str) -> list[tuple[str, str]]:
    """``"a=b,c=d"`` → ``[("a", "b"), ("c", "d")]`` for options like --classes and --ripeness-map.

    Raises:
        HarvestError: an item without ``=`` or with an empty side.
    """
    if not text:
        return []
    pairs = []
    for item in text.split(","):
        if not item.strip():
            continue
        key, sep, value = item.partition("=")
        if not sep or not key.strip() or not value.strip():
            raise HarvestError(f"{option}: '{item.strip()}' is not KEY=VALUE; write e.g. {option} "
                               "\"b_green=strawberry,hand=hand\"")
        pairs.append((key.strip(), value.strip()))
    return pairs


def resolve_classes(pairs: list[tuple[str, str]], names: list[str] | None, option: str) -> tuple[dict, list[str]]:
    """Map source keys to class ids from ``KEY=CLASS`` pairs (CLASS a name or an id into ``names``).

    Args:
        pairs: from :func:`parse_pairs`.
        names: the output class names (--names), or None: the names in order of first appearance,
            or strawberry, hand when the pairs give ids.

    Returns:
        ({key: class id}, names).
    """
    names = list(names) if names else []
    if not names and any(v.isdigit() for _, v in pairs):
        names = ["strawberry", "hand"]
    fixed = bool(names)
    mapping = {}
    for key, value in pairs:
        if value.isdigit():
            if int(value) >= len(names):
                raise HarvestError(f"{option}: class id {value} for '{key}' is beyond the names "
                                   f"({', '.join(f'{i}: {n}' for i, n in enumerate(names))}); pass --names")
            mapping[key] = int(value)
            continue
        lowered = [n.lower() for n in names]
        if value.lower() not in lowered:
            if fixed:
                raise HarvestError(f"{option}: class '{value}' is not in --names ({', '.join(names)})")
            names.append(value)
            lowered.append(value.lower())
        mapping[key] = lowered.index(value.lower())
    return mapping, names
