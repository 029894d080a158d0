"""FaultData / SnapData on disk: the ultralytics dataset YAML, the image ↔ label layout, label rows.

Layouts read (as ultralytics reads them)::

    data.yaml               train: images/train   val: images/val   names: [strawberry, hand]
    images/train/x.jpg  ↔  labels/train/x.txt

    data.yaml               train: ../train/images   val: ../valid/images   test: ../test/images
    train/images/x.jpg  ↔  train/labels/x.txt           (Roboflow's "YOLOv8/11" export)

How the YAML is resolved:

- The dataset root is ``path:`` resolved against the YAML's own folder (absolute paths as they
  are), and the YAML's folder when ``path:`` is missing; the toolkit never writes an absolute
  ``path:``, so a copied dataset reads its own files. Readers print the root
  (``DatasetSpec.root_lines``) and warn in one line when ``path:`` points outside the YAML's folder.
- ``train`` / ``val`` / ``test`` are each a folder of images (searched recursively), a ``.txt``
  file listing images (one per line: absolute, ``./x.jpg`` relative to the list's folder, else
  relative to the root), or a list of those. An entry ``../x`` that does not exist is read as
  ``x`` (:func:`resolve_source`): Roboflow writes ``../train/images`` beside ``train/``.
- ``test`` is optional, and left out with a note when its source does not exist.
- An image's label is its path with the last ``images`` folder swapped for ``labels`` and the
  suffix for ``.txt`` (:func:`label_path_for`); an image under no ``images`` folder has it beside.

A label row is one instance: ``<cls> [<ripeness>] <x1> <y1> <x2> <y2> …`` with vertices normalised
to [0, 1]. An odd number of values after ``cls`` means the first one is the ripeness (the paper's
format); an even number is a plain ultralytics polygon whose ripeness is unknown (NaN). Classes
without ripeness (``hand``, ``background``) carry the placeholder 2, read as NaN. A missing label
file is a background image.

Ripeness sidecar (what ``harvest data export-yolo`` writes beside a plain ultralytics copy): the
label's path with its last ``labels`` folder swapped for ``ripeness`` (``labels/train/x.txt`` →
``ripeness/train/x.txt``, :func:`ripeness_path_for`) holds one value per line, line k being the
ripeness of line k of the label file (``nan`` unknown, ``2`` the placeholder of hand rows). It
fills in the ripeness of rows that have no ripeness column; a row's own column wins. A sidecar
whose line count differs from the label's (the labels were edited after the export) is reported
and ignored for that image. The YAML is read with ``yaml.safe_load`` and nothing in it is ever
downloaded or run (a ``download`` key is ignored). An image in a split folder that is a symbolic
link leading out of that folder (or a label that is one out of its label folder) is a problem
(``path_outside``, the image skipped) and is never read: copy the file into the dataset instead.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import yaml

from harvest.datasets.images import ImageInfo, inspect_image, is_image_file, not_a_regular_file, outside_folder
from harvest.datasets.problems import Problem
from harvest.errors import HarvestError

LOADER_VERSION = 3  # bump when parsing or checking changes: label caches built by older code are rebuilt
COORD_TOLERANCE = 0.01  # vertices up to 1 % outside the image are annotation slop: clipped, not reported
RIPENESS_RANGE = (0.0, 1.1)  # the paper's ripeness score range
NO_RIPENESS_CLASSES = ("hand", "background", "gripper")  # their ripeness column is a placeholder (2)
YAML_NAMES = ("data.yaml", "dataset.yaml", "data.yml", "dataset.yml")
RIPENESS_FOLDER = "ripeness"  # sidecar folder beside labels/ (harvest data export-yolo)


@dataclass
class DatasetSpec:
    """A resolved dataset YAML.

    Attributes:
        yaml_path: the YAML file.
        root: the dataset root (``path`` resolved against the YAML's folder).
        splits: split name → list of image sources (folders or .txt list files), absolute.
        names: class names by id.
        notes: what the reader decided on its own (an optional ``test`` source that does not exist).
    """

    yaml_path: Path
    root: Path
    splits: dict[str, list[Path]]
    names: list[str]
    notes: list[str] = field(default_factory=list)

    @property
    def root_outside(self) -> bool:
        """True when ``path:`` sends the reader outside the YAML's folder (an absolute path written
        elsewhere, or ``..``): a copied dataset then silently reads the original's files."""
        return not _inside(self.root, self.yaml_path.parent.absolute())

    def root_lines(self) -> list[str]:
        """What ``data check``, ``train`` and ``eval`` print: the root read, and one warning line
        when it lies outside the YAML's folder."""
        lines = [f"dataset root: {self.root}"]
        if self.root_outside:
            lines.append(f"warning: 'path: {self.root}' in {self.yaml_path} points outside the YAML's folder; "
                         "the files beside the YAML are NOT read (delete the 'path:' line to read them)")
        return lines + list(self.notes)

    def has_ripeness(self) -> np.ndarray:
        """(C,) bool: which classes carry a real ripeness value."""
        return np.array([n.lower() not in NO_RIPENESS_CLASSES for n in self.names], bool)


def _inside(path: Path, folder: Path) -> bool:
    path, folder = Path(os.path.normpath(path)), Path(os.path.normpath(folder))
    return path == folder or folder in path.parents


def find_data_yaml(data: str | Path) -> Path:
    """``data`` is a dataset YAML or a folder holding one (data.yaml, dataset.yaml or a single *.yaml)."""
    data = Path(data)
    if data.is_file():
        return data
    if data.is_dir():
        for name in YAML_NAMES:
            if (data / name).is_file():
                return data / name
        found = sorted(list(data.glob("*.yaml")) + list(data.glob("*.yml")))
        if len(found) == 1:
            return found[0]
        if not found:
            raise HarvestError("folder holds no dataset YAML; add a data.yaml with path, train, val and names "
                               "(or run 'harvest data labelme' / 'harvest data synth' to make one)", data)
        raise HarvestError(f"folder holds several YAML files ({', '.join(p.name for p in found)}); "
                           "pass the dataset YAML itself", data)
    raise HarvestError("dataset not found; pass a dataset YAML or a folder holding one", data)


def _names(raw, where: Path) -> list[str]:
    if isinstance(raw, list) and raw and all(isinstance(n, (str, int)) for n in raw):
        return [str(n) for n in raw]
    if isinstance(raw, dict) and raw:
        try:
            ids = sorted(int(k) for k in raw)
        except (TypeError, ValueError):
            raise HarvestError("names keys must be class ids 0, 1, …", where) from None
        if ids != list(range(len(ids))):
            raise HarvestError(f"names ids must be 0..{len(ids) - 1} without gaps, got {ids}", where)
        by_id = {int(k): str(v) for k, v in raw.items()}
        return [by_id[i] for i in ids]
    raise HarvestError("names must be a non-empty list [strawberry, hand] or a mapping {0: strawberry}", where)


def load_data_yaml(data: str | Path) -> DatasetSpec:
    """Read and resolve a dataset YAML (or the YAML in folder ``data``).

    Raises:
        HarvestError: missing file, invalid YAML, missing ``train``/``val``/``names``, bad ``names``.
    """
    path = find_data_yaml(data)
    try:
        raw = yaml.safe_load(path.read_text(encoding="utf-8", errors="replace"))
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        raise HarvestError(f"not valid YAML ({getattr(exc, 'problem', exc)}); fix the syntax",
                           path, mark.line + 1 if mark is not None else None) from None
    except OSError as exc:
        raise HarvestError(f"cannot read ({exc.strerror or exc})", path) from None
    if not isinstance(raw, dict):
        raise HarvestError("a dataset YAML must be a mapping with path, train, val and names", path)
    root = Path(str(raw.get("path") or "."))
    if not root.is_absolute():
        root = (path.parent / root)
    root = Path(os.path.normpath(root.absolute()))
    if "names" not in raw:
        raise HarvestError("missing 'names' (the class names, e.g. [strawberry, hand])", path)
    names = _names(raw["names"], path)
    if "nc" in raw and raw["nc"] != len(names):
        raise HarvestError(f"nc: {raw['nc']} disagrees with the {len(names)} names; fix one of them", path)
    splits: dict[str, list[Path]] = {}
    notes: list[str] = []
    for split in ("train", "val", "test"):
        value = raw.get(split)
        if value in (None, "", []):
            continue
        entries = value if isinstance(value, list) else [value]
        if not all(isinstance(e, str) for e in entries):
            raise HarvestError(f"'{split}' must be a folder, a .txt list of images, or a list of those", path)
        sources = [resolve_source(root, e) for e in entries]
        if split == "test" and not any(s.exists() for s in sources):
            # optional, as ultralytics reads it: Roboflow writes 'test: ../test/images' even without test images
            notes.append(f"note: test: {value} not found ({', '.join(map(str, sources))}); split 'test' left out")
            continue
        splits[split] = sources
    for split in ("train", "val"):
        if split not in splits:
            raise HarvestError(f"missing '{split}' (a folder of images relative to path, e.g. images/{split})", path)
    return DatasetSpec(path, root, splits, names, notes)


def resolve_source(root: Path, entry: str) -> Path:
    """One ``train``/``val``/``test`` entry → an absolute folder or .txt file, as ultralytics resolves it.

    The entry is relative to ``root`` (or absolute). When it starts with ``../`` and that path does
    not exist, the ``../`` is dropped: Roboflow's YOLO export writes ``train: ../train/images`` into
    a ``data.yaml`` that sits *beside* ``train/``, and ultralytics reads it so; harvest does the same.
    """
    direct = Path(os.path.normpath(root / entry))
    if not direct.exists():
        text = entry.replace("\\", "/")
        if text.startswith("../"):
            stripped = Path(os.path.normpath(root / text[3:]))
            if stripped.exists():
                return stripped
    return direct


def label_path_for(image: Path) -> Path:
    """``…/images/<split>/x.jpg`` → ``…/labels/<split>/x.txt`` (the last ``images`` folder is swapped);
    an image outside any ``images`` folder has its label beside it."""
    parts = list(image.parts)
    for i in range(len(parts) - 2, -1, -1):
        if parts[i] == "images":
            parts[i] = "labels"
            return Path(*parts).with_suffix(".txt")
    return image.with_suffix(".txt")


def list_images(spec: DatasetSpec, split: str) -> list[Path]:
    """All image files of ``split``, sorted; a .txt source lists one image path per line.

    Raises:
        HarvestError: unknown split, or a source that does not exist.
    """
    if split not in spec.splits:
        raise HarvestError(f"split '{split}' is not in the dataset YAML (has: {', '.join(spec.splits)})",
                           spec.yaml_path)
    images: list[Path] = []
    for source in spec.splits[split]:
        if source.is_dir():
            images += [p for p in source.rglob("*") if p.is_file() and is_image_file(p)]
        elif source.is_file() and source.suffix == ".txt":
            for line in source.read_text(encoding="utf-8", errors="replace").splitlines():
                line = line.strip()
                if line:
                    p = Path(line)
                    images.append(p if p.is_absolute() else Path(os.path.normpath(
                        (source.parent if line.startswith("./") else spec.root) / p)))
        else:
            raise HarvestError(f"{split} source {source} does not exist; fix '{split}' or 'path'", spec.yaml_path)
    return sorted(set(images))


@dataclass
class LabelRows:
    """The parsed instances of one label file.

    Attributes:
        classes: (N,) int64.
        ripeness: (N,) float32, NaN where unknown or for classes without ripeness.
        polygons: N arrays (K_i, 2) float32, normalised [0, 1] (clipped within the 1 % tolerance).
        lines: (N,) int64, the 1-based line each instance came from.
    """

    classes: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    ripeness: np.ndarray = field(default_factory=lambda: np.zeros(0, np.float32))
    polygons: list[np.ndarray] = field(default_factory=list)
    lines: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))

    def __len__(self) -> int:
        return int(self.classes.shape[0])


def _row_problem(kind: str, where: str, line: int, message: str, skips: bool = True) -> Problem:
    return Problem(kind, where, message, line, skips)


def parse_label_text(text: str, where: str, names: list[str],
                     sidecar: dict[int, float] | None = None) -> tuple[LabelRows, list[Problem]]:
    """Parse the text of one label file; never raises on bad content.

    Args:
        text: the file's content.
        where: the file's path, for messages.
        names: class names by id (bounds the class ids; names in ``NO_RIPENESS_CLASSES`` have no ripeness).
        sidecar: 1-based line → ripeness from the label's ripeness sidecar (:func:`read_ripeness_sidecar`),
            used for rows without a ripeness column.

    Returns:
        (rows, problems): rows holds only the valid, de-duplicated instances. Any problem except a
        duplicate row or an out-of-range ripeness sets ``skips_image`` (training skips the image:
        a dropped row would teach the model that a labelled object is background).
    """
    problems: list[Problem] = []
    classes, ripeness, polygons, lines = [], [], [], []
    seen: dict[tuple, int] = {}
    no_ripeness = {i for i, n in enumerate(names) if n.lower() in NO_RIPENESS_CLASSES}
    for number, raw_line in enumerate(text.splitlines(), start=1):
        tokens = raw_line.split()
        if not tokens:
            continue
        values = []
        bad = None
        for pos, token in enumerate(tokens, start=1):
            try:
                v = float(token)
            except ValueError:
                bad = _row_problem("non_numeric_value", where, number,
                                   f"value {pos} '{token[:20]}' is not a number; rows are '<cls> [<ripeness>] x1 y1 x2 y2 …'")
                break
            if not math.isfinite(v):
                bad = _row_problem("non_finite_value", where, number,
                                   f"value {pos} is {token[:20]}; every value must be a finite number")
                break
            values.append(v)
        if bad is not None:
            problems.append(bad)
            continue
        cls_value, rest = values[0], values[1:]
        if not cls_value.is_integer() or not 0 <= cls_value < len(names):
            listed = ", ".join(f"{i}: {n}" for i, n in enumerate(names))
            problems.append(_row_problem("class_out_of_range", where, number,
                                         f"class id {tokens[0]} is not one of names ({listed}); "
                                         "fix the row or add the class to names in the data YAML"))
            continue
        cls = int(cls_value)
        count = len(rest)
        if count < 2 or count in (4, 5):
            hint = ("a detection box (cx cy w h), not a polygon; convert boxes to 4-point polygons"
                    if count in (4, 5) else "a row needs a polygon of at least 3 vertices after the class")
            problems.append(_row_problem("wrong_value_count", where, number,
                                         f"{count} values after the class id: {hint}"))
            continue
        rip = float("nan")
        if count % 2 == 1:
            rip, rest = rest[0], rest[1:]
        elif sidecar is not None:
            rip = sidecar.get(number, float("nan"))
        if len(rest) < 6:
            problems.append(_row_problem("polygon_too_few_points", where, number,
                                         f"polygon has {len(rest) // 2} point(s); at least 3 are needed"))
            continue
        coords = np.asarray(rest, np.float64).reshape(-1, 2)
        low, high = coords.min(), coords.max()
        if low < -COORD_TOLERANCE or high > 1 + COORD_TOLERANCE:
            worst = low if -low > high - 1 else high
            problems.append(_row_problem("coords_out_of_range", where, number,
                                         f"coordinate {worst:g} is outside [0, 1] (beyond the 1 % tolerance); "
                                         "vertices must be normalised by the image width and height"))
            continue
        key = tuple(values)
        if key in seen:
            problems.append(_row_problem("duplicate_row", where, number,
                                         f"duplicate of line {seen[key]}; removed (in memory only)", skips=False))
            continue
        seen[key] = number
        if cls in no_ripeness:
            rip = float("nan")
        elif not math.isnan(rip) and not RIPENESS_RANGE[0] <= rip <= RIPENESS_RANGE[1]:
            problems.append(_row_problem("ripeness_out_of_range", where, number,
                                         f"ripeness {rip:g} of class '{names[cls]}' is outside [0, 1.1]; "
                                         "fix the value (it is ignored in training)", skips=False))
            rip = float("nan")
        classes.append(cls)
        ripeness.append(rip)
        polygons.append(np.clip(coords, 0.0, 1.0).astype(np.float32))
        lines.append(number)
    rows = LabelRows(np.asarray(classes, np.int64), np.asarray(ripeness, np.float32), polygons,
                     np.asarray(lines, np.int64))
    return rows, problems


def ripeness_path_for(label: Path) -> Path | None:
    """``…/labels/<split>/x.txt`` → ``…/ripeness/<split>/x.txt`` (the last ``labels`` folder swapped);
    None for a label under no ``labels`` folder (it has no sidecar)."""
    parts = list(label.parts)
    for i in range(len(parts) - 2, -1, -1):
        if parts[i] == "labels":
            parts[i] = RIPENESS_FOLDER
            return Path(*parts)
    return None


def read_ripeness_sidecar(label: Path, label_text: str) -> tuple[dict[int, float] | None, list[Problem]]:
    """The ripeness sidecar of ``label`` (module docstring) as 1-based line → value; (None, []) when
    there is none, (None, [problem]) when it is unusable (never raises)."""
    path = ripeness_path_for(label)
    if path is None or not path.is_file():
        return None, []
    try:
        lines = path.read_text(encoding="utf-8").splitlines()
    except (OSError, UnicodeDecodeError) as exc:
        return None, [Problem("bad_ripeness_sidecar", str(path), f"cannot read ({exc}); ripeness of "
                              f"{label.name} ignored", None, False)]
    while lines and not lines[-1].strip():
        lines.pop()
    label_lines = label_text.splitlines()
    while label_lines and not label_lines[-1].strip():
        label_lines.pop()
    if len(lines) != len(label_lines):
        return None, [Problem("ripeness_sidecar_mismatch", str(path),
                              f"{len(lines)} line(s) but {label.name} has {len(label_lines)}: were the labels "
                              "edited after 'harvest data export-yolo'? Ripeness of this image ignored "
                              "(re-export, or fix the lines so line k is the ripeness of label line k)",
                              None, False)]
    values: dict[int, float] = {}
    for number, line in enumerate(lines, start=1):
        token = line.strip()
        try:
            value = float(token) if token else math.nan
        except ValueError:
            return None, [Problem("bad_ripeness_sidecar", str(path), f"'{token[:20]}' is not a number (one "
                                  "ripeness per line, 'nan' when unknown); ripeness of this image ignored",
                                  number, False)]
        values[number] = value if math.isfinite(value) else math.nan
    return values, []


def read_label_file(path: Path, names: list[str]) -> tuple[LabelRows, list[Problem]]:
    """Parse one label file (and its ripeness sidecar, if any); a missing file is a background image
    (no rows, no problem)."""
    refused = not_a_regular_file(path)
    if refused:
        return LabelRows(), [Problem("unreadable_label", str(path), refused)]
    try:
        data = path.read_bytes()
    except FileNotFoundError:
        return LabelRows(), []
    except OSError as exc:
        return LabelRows(), [Problem("unreadable_label", str(path),
                                     f"cannot read label file ({exc.strerror or exc}); check its permissions")]
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError:
        return LabelRows(), [Problem("unreadable_label", str(path),
                                     "label file is not UTF-8 text; rows are '<cls> [<ripeness>] x1 y1 …'")]
    sidecar, sidecar_problems = read_ripeness_sidecar(path, text)
    rows, problems = parse_label_text(text, str(path), names, sidecar)
    return rows, problems + sidecar_problems


@dataclass
class ImageEntry:
    """One image of a split with its parsed label and problems.

    Attributes:
        image: image file.  label: its label file (may not exist: background).
        width, height: pixels from the image header (0 if unusable).
        rows: the valid instances.  problems: everything found in the image and its label.
    """

    image: Path
    label: Path
    width: int
    height: int
    rows: LabelRows
    problems: list[Problem]

    @property
    def usable(self) -> bool:
        return not any(p.skips_image for p in self.problems)


def _link_out(folder: Path, path: Path) -> Problem | None:
    """A ``path_outside`` problem when ``path`` (found in ``folder``) is a symbolic link leading out of it."""
    try:
        name = path.relative_to(folder).as_posix()
    except ValueError:  # not found by walking ``folder`` (a nested images/ folder): nothing to compare with
        return None
    escape = outside_folder(folder, path, name)
    return None if escape is None else Problem("path_outside", str(path), f"{escape}; file left out")


def scan_entry(image: Path, names: list[str], decode: bool = False,
               max_pixels: int | None = None, folder: Path | None = None) -> ImageEntry:
    """Inspect one image (header, end marker; decoded with ``decode``) and parse its label.

    ``folder``: the split's image folder ``image`` was found in; an image that is a symbolic link out
    of it, or a label that is one out of the matching label folder, is refused unread (``path_outside``).
    """
    label = label_path_for(image)
    image_out = label_out = None
    if folder is not None:
        image_out = _link_out(folder, image)
        label_out = _link_out(label_path_for(folder / "x.jpg").parent, label)
    info, problems = (None, [image_out]) if image_out else inspect_image(image, max_pixels, decode)
    rows, label_problems = (LabelRows(), [label_out]) if label_out else read_label_file(label, names)
    info = info or ImageInfo(0, 0, "other")
    return ImageEntry(image, label, info.width, info.height, rows, problems + label_problems)


def scan_entries(spec: DatasetSpec, split: str, images: list[Path], decode: bool = False) -> list[ImageEntry]:
    """:func:`scan_entry` for every image of ``split``, each with the split folder it was found in
    (an image named by a .txt list has none: the list names it explicitly)."""
    folders = [s for s in spec.splits[split] if s.is_dir()]
    return [scan_entry(p, spec.names, decode, folder=next((f for f in folders if _inside(p, f)), None))
            for p in images]


def orphan_labels(spec: DatasetSpec, split: str, images: list[Path]) -> list[Problem]:
    """Label files under the split's label folders that no image of the split points to."""
    expected = {label_path_for(p) for p in images}
    folders = {label_path_for(s / "x.jpg").parent for s in spec.splits[split] if s.is_dir()}
    problems = []
    for folder in sorted(folders):
        if not folder.is_dir():
            continue
        for label in sorted(folder.rglob("*.txt")):
            if label not in expected:
                problems.append(Problem("label_without_image", str(label),
                                        "label file has no image with the same name; add the image or "
                                        "remove the label", None, skips_image=False))
    return problems


def scan_split(spec: DatasetSpec, split: str, decode: bool = False) -> tuple[list[ImageEntry], list[Problem]]:
    """Every image of ``split`` with its label (no cache), plus the split-level problems (orphan labels)."""
    images = list_images(spec, split)
    return scan_entries(spec, split, images, decode), orphan_labels(spec, split, images)
