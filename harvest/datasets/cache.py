"""Label cache: a split's images and labels are inspected and parsed once, then loaded from one file.

The cache of split ``train`` of a dataset whose labels are in ``labels/train/`` is the file
``labels/train.harvest-cache.npz`` (beside the label folder). If that folder is not writable (or
the split is a .txt image list), it goes to the user cache dir
(``$XDG_CACHE_HOME/harvest/labels`` or ``~/.cache/harvest/labels``). The cache file is the only
file the toolkit ever writes in a dataset; images and labels are never modified.

Key: the loader version (``yolo.LOADER_VERSION``), the class names, and for every image and every
label file (and ripeness sidecar) of the split its relative path, size and ``mtime_ns``. Anything different → the whole
split is re-scanned and the cache rewritten. Stored as .npz of plain arrays (no pickle; read with
``np.load(allow_pickle=False)``), problems as a JSON string; written atomically (temp + rename).
"""

from __future__ import annotations

import hashlib
import json
import os
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from harvest.datasets.problems import Problem
from harvest.datasets.yolo import (LOADER_VERSION, DatasetSpec, ImageEntry, LabelRows, label_path_for,
                                   list_images, orphan_labels, ripeness_path_for, scan_entries)
from harvest.engine.durable import durable_file

CACHE_SUFFIX = ".harvest-cache.npz"


@dataclass
class SplitScan:
    """A split's images with their labels and problems.

    Attributes:
        entries: one per image, sorted by path.
        split_problems: problems not tied to one image (labels without an image).
        cache_path: where the cache was read or written (None without caching).
        from_cache: True when nothing was re-parsed.
    """

    entries: list[ImageEntry]
    split_problems: list[Problem]
    cache_path: Path | None = None
    from_cache: bool = False

    def problems(self) -> list[Problem]:
        return [p for e in self.entries for p in e.problems] + list(self.split_problems)


def _stat(path: Path) -> tuple[int, int]:
    try:
        st = path.stat()
    except OSError:
        return -1, -1
    return st.st_size, st.st_mtime_ns


def _label_folders(spec: DatasetSpec, split: str) -> list[Path]:
    return sorted({label_path_for(s / "x.jpg").parent for s in spec.splits[split] if s.is_dir()})


def _rel(path: Path, root: Path) -> str:
    try:
        return path.relative_to(root).as_posix()
    except ValueError:
        return path.as_posix()


def _abs(text: str, root: Path) -> Path:
    p = Path(text)
    return p if p.is_absolute() else root / p


def fingerprint(spec: DatasetSpec, split: str, images: list[Path]) -> str:
    """sha256 over loader version, names, and (path, size, mtime_ns) of every image and label file."""
    h = hashlib.sha256()
    h.update(json.dumps({"version": LOADER_VERSION, "names": spec.names}).encode())
    labels = set(label_path_for(p) for p in images)
    for folder in _label_folders(spec, split):
        if folder.is_dir():
            labels.update(folder.rglob("*.txt"))
    sidecars = [r for r in (ripeness_path_for(p) for p in labels) if r is not None]
    for path in list(images) + sorted(labels) + sorted(sidecars):
        size, mtime = _stat(path)
        h.update(f"{_rel(path, spec.root)}|{size}|{mtime}\n".encode())
    return h.hexdigest()


def user_cache_dir() -> Path:
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "harvest" / "labels"


def cache_candidates(spec: DatasetSpec, split: str) -> list[Path]:
    """Where the split's cache may live, preferred first: beside the label folder, then the user cache."""
    folders = _label_folders(spec, split)
    key = hashlib.sha1(f"{spec.root}|{split}".encode()).hexdigest()[:16]
    out = []
    if len(folders) == 1 and len(spec.splits[split]) == 1:
        out.append(folders[0].parent / f"{folders[0].name}{CACHE_SUFFIX}")
    out.append(user_cache_dir() / f"{spec.root.name}-{split}-{key}{CACHE_SUFFIX}")
    return out


def _encode(spec: DatasetSpec, scan: SplitScan, stamp: str) -> dict[str, np.ndarray]:
    entries = scan.entries
    row_counts = [len(e.rows) for e in entries]
    polygons = [p for e in entries for p in e.rows.polygons]
    problems = [[p.kind, _rel(Path(p.path), spec.root), p.message, p.line, p.skips_image, i]
                for i, e in enumerate(entries) for p in e.problems]
    problems += [[p.kind, _rel(Path(p.path), spec.root), p.message, p.line, p.skips_image, -1]
                 for p in scan.split_problems]
    return {
        "meta": np.array(json.dumps({"version": LOADER_VERSION, "fingerprint": stamp, "names": spec.names})),
        "images": np.array([_rel(e.image, spec.root) for e in entries], dtype=str),
        "sizes": np.array([[e.width, e.height] for e in entries], np.int64).reshape(-1, 2),
        "row_offsets": np.concatenate([[0], np.cumsum(row_counts)]).astype(np.int64),
        "classes": np.concatenate([e.rows.classes for e in entries] or [np.zeros(0)]).astype(np.int64),
        "ripeness": np.concatenate([e.rows.ripeness for e in entries] or [np.zeros(0)]).astype(np.float32),
        "lines": np.concatenate([e.rows.lines for e in entries] or [np.zeros(0)]).astype(np.int64),
        "vert_offsets": np.concatenate([[0], np.cumsum([len(p) for p in polygons])]).astype(np.int64),
        "verts": (np.concatenate(polygons) if polygons else np.zeros((0, 2))).astype(np.float32),
        "problems": np.array(json.dumps(problems)),
    }


def _decode(spec: DatasetSpec, z) -> SplitScan:
    images = [_abs(t, spec.root) for t in z["images"].tolist()]
    sizes, ro = z["sizes"], z["row_offsets"]
    classes, ripeness, lines = z["classes"], z["ripeness"], z["lines"]
    vo, verts = z["vert_offsets"], z["verts"]
    per_image: list[list[Problem]] = [[] for _ in images]
    split_problems: list[Problem] = []
    for kind, path, message, line, skips, index in json.loads(str(z["problems"])):
        problem = Problem(kind, str(_abs(path, spec.root)), message, line, bool(skips))
        (per_image[index] if index >= 0 else split_problems).append(problem)
    entries = []
    for i, image in enumerate(images):
        a, b = int(ro[i]), int(ro[i + 1])
        rows = LabelRows(classes[a:b].copy(), ripeness[a:b].copy(),
                         [verts[vo[j]:vo[j + 1]].copy() for j in range(a, b)], lines[a:b].copy())
        entries.append(ImageEntry(image, label_path_for(image), int(sizes[i, 0]), int(sizes[i, 1]), rows,
                                  per_image[i]))
    return SplitScan(entries, split_problems)


def _read(path: Path, stamp: str) -> dict[str, np.ndarray] | None:
    """The cache's arrays when ``path`` holds a cache with this version and fingerprint, else None."""
    if not path.is_file():
        return None
    try:
        with np.load(path, allow_pickle=False) as z:
            meta = json.loads(str(z["meta"]))
            if meta.get("version") != LOADER_VERSION or meta.get("fingerprint") != stamp:
                return None
            return {k: z[k] for k in z.files}
    except Exception:  # noqa: BLE001 - a corrupt or foreign cache file is simply rebuilt
        return None


def _write(path: Path, arrays: dict[str, np.ndarray]) -> bool:
    """Write the cache durably; False (cache skipped, data still loads) when the folder is not writable."""
    try:
        with durable_file(path, "wb") as f:
            np.savez(f, **arrays)
        return True
    except OSError:
        return False


def load_split(spec: DatasetSpec, split: str, cache: bool = True, decode: bool = False) -> SplitScan:
    """Scan ``split`` (images inspected, labels parsed), through the label cache when ``cache``.

    Args:
        decode: also decode every image while scanning (slow; catches corrupt pixel data).
            Decoded scans are never cached, so a cache only ever holds header-level image checks.
    """
    images = list_images(spec, split)
    if not cache or decode:
        entries = scan_entries(spec, split, images, decode)
        return SplitScan(entries, orphan_labels(spec, split, images))
    stamp = fingerprint(spec, split, images)
    candidates = cache_candidates(spec, split)
    for path in candidates:
        arrays = _read(path, stamp)
        if arrays is not None:
            scan = _decode(spec, arrays)
            scan.cache_path, scan.from_cache = path, True
            return scan
    entries = scan_entries(spec, split, images)
    scan = SplitScan(entries, orphan_labels(spec, split, images))
    arrays = _encode(spec, scan, stamp)
    for path in candidates:
        if _write(path, arrays):
            scan.cache_path = path
            break
    else:
        print(f"warning: could not write a label cache for {split} (tried {', '.join(map(str, candidates))}); "
              "labels will be parsed again next time", file=sys.stderr)
    return scan
