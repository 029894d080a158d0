"""``harvest data export-yolo``: a plain ultralytics YOLO-seg copy of a dataset, ripeness in a sidecar.

Layout written (``--out DIR``, a new folder)::

    DIR/data.yaml                 train: images/train  val: images/val  [test: ...]  names: {...}  (no 'path':
                                  ultralytics reads a relative one against the working folder, not the YAML's)
    DIR/images/<split>/<stem>.jpg hard links to the source images (copies across file systems, or --copy)
    DIR/labels/<split>/<stem>.txt '<cls> x1 y1 x2 y2 ...' : ultralytics' segment rows, no ripeness column
    DIR/ripeness/<split>/<stem>.txt  line k = the ripeness of label line k ('nan' unknown, '2' hand rows)

ultralytics trains on ``DIR/data.yaml`` as it is (it never looks into ``ripeness/``); harvest reads
the sidecar back (``harvest.datasets.yolo.read_ripeness_sidecar``), so ``harvest data check DIR``
and ``harvest train srrnet --data DIR`` see the original ripeness. ``--ripeness inline`` writes the
paper's rows ``<cls> <ripeness> x1 y1 ...`` instead (no column where the ripeness is unknown) and no
sidecar: the reverse path, from an
exported (or relabelled) copy back to the paper's single-file format.

Every image of a split is named by its stem (two images of one split with the same stem are
refused), vertices are written with 6 decimals, and the source must pass ``harvest data check``
(images or rows that training would skip are refused before anything is written).
"""

from __future__ import annotations

import math
import os
import shutil
from dataclasses import dataclass, field
from pathlib import Path

from harvest.errors import HarvestError

RIPENESS_MODES = ("sidecar", "inline")
PLACEHOLDER = 2  # the paper's ripeness value of classes without ripeness (hand)


@dataclass
class YoloExportReport:
    """What ``data export-yolo`` wrote."""

    out: Path
    images: dict[str, int] = field(default_factory=dict)
    instances: int = 0
    with_ripeness: int = 0
    linked: int = 0
    copied: int = 0
    mode: str = "sidecar"

    def to_text(self) -> str:
        per_split = ", ".join(f"{k} {v}" for k, v in self.images.items())
        where = ("ripeness/<split>/<stem>.txt (one value per label row)" if self.mode == "sidecar"
                 else "the label rows ('<cls> <ripeness> x1 y1 ...')")
        return "\n".join([
            f"export-yolo: {sum(self.images.values())} images ({per_split}), {self.instances} instances",
            f"  images: {self.linked} hard-linked, {self.copied} copied",
            f"  ripeness of {self.with_ripeness} instance(s) in {where}",
            f"  wrote {self.out / 'data.yaml'}"])


def _place(src: Path, dst: Path, copy: bool) -> bool:
    """Hard-link ``src`` to ``dst`` (True) or copy it (False: asked, or linking is impossible here)."""
    if not copy:
        try:
            os.link(src, dst)
            return True
        except OSError:  # another file system, or one without hard links
            pass
    shutil.copy2(src, dst)
    return False


def _row(cls: int, ripeness: float, polygon, inline: bool) -> str:
    values = [str(int(cls))]
    if inline and not math.isnan(ripeness):  # unknown: no column (an even row, read as unknown)
        values.append(f"{ripeness:.6g}")
    values += [f"{v:.6f}" for v in polygon.reshape(-1)]
    return " ".join(values)


def export_yolo(data: str | Path, out: str | Path, splits: list[str] | None = None, copy: bool = False,
                ripeness: str = "sidecar") -> YoloExportReport:
    """Write the ultralytics YOLO-seg copy of ``data`` into the new folder ``out`` (module docstring).

    Args:
        data: dataset YAML or a folder holding one (any layout :mod:`harvest.datasets.yolo` reads).
        out: new, empty folder.
        splits: splits to export (default: all of the YAML's).
        copy: copy the images instead of hard-linking them.
        ripeness: ``sidecar`` (plain ultralytics rows + ``ripeness/``) or ``inline`` (the paper's rows).

    Raises:
        HarvestError: ``out`` not new, an unknown split or mode, a split with problems training would
            skip, or two images of a split with the same stem. Nothing is written then.
    """
    from harvest.datasets.writer import require_new_folder
    from harvest.datasets.yolo import NO_RIPENESS_CLASSES, load_data_yaml, scan_split
    from harvest.engine.durable import durable_write_text as atomic_write_text

    if ripeness not in RIPENESS_MODES:
        raise HarvestError(f"--ripeness must be {' or '.join(RIPENESS_MODES)}, got '{ripeness}'")
    out = Path(out)
    require_new_folder(out)
    spec = load_data_yaml(data)
    splits = splits or list(spec.splits)
    placeholder = {i for i, n in enumerate(spec.names) if n.lower() in NO_RIPENESS_CLASSES}
    scans = {}
    for split in splits:
        if split not in spec.splits:
            raise HarvestError(f"split '{split}' is not in the dataset YAML (has: {', '.join(spec.splits)})",
                               spec.yaml_path)
        entries, _ = scan_split(spec, split)
        bad = [p for e in entries for p in e.problems if p.skips_image]
        if bad:
            raise HarvestError(f"{len(bad)} problem(s) in split '{split}', first {bad[0]}; run 'harvest data "
                               "check' and fix them before exporting", spec.yaml_path)
        seen: dict[str, Path] = {}
        for entry in entries:
            if entry.image.stem in seen:
                raise HarvestError(f"split '{split}' has two images with the stem '{entry.image.stem}' "
                                   f"({seen[entry.image.stem]} and {entry.image}); rename one", spec.yaml_path)
            seen[entry.image.stem] = entry.image
        scans[split] = entries
    report = YoloExportReport(out, mode=ripeness)
    inline = ripeness == "inline"
    for split, entries in scans.items():
        for kind in ("images", "labels") + (() if inline else ("ripeness",)):
            (out / kind / split).mkdir(parents=True, exist_ok=True)
        for entry in entries:
            linked = _place(entry.image, out / "images" / split / f"{entry.image.stem}{entry.image.suffix.lower()}",
                            copy)
            report.linked += linked
            report.copied += not linked
            rows, values = [], []
            for cls, rip, poly in zip(entry.rows.classes, entry.rows.ripeness, entry.rows.polygons):
                value = float(PLACEHOLDER) if int(cls) in placeholder else float(rip)
                rows.append(_row(int(cls), value, poly, inline))
                values.append("nan" if math.isnan(value) else f"{value:.6g}")
                report.with_ripeness += int(cls) not in placeholder and not math.isnan(float(rip))
            atomic_write_text(out / "labels" / split / f"{entry.image.stem}.txt", "".join(r + "\n" for r in rows))
            if rows and not inline:
                atomic_write_text(out / "ripeness" / split / f"{entry.image.stem}.txt",
                                  "".join(v + "\n" for v in values))
            report.instances += len(rows)
        report.images[split] = len(entries)
    names = "".join(f"  {i}: {n}\n" for i, n in enumerate(spec.names))
    listing = "".join(f"{split}: images/{split}\n" for split in scans)
    note = ("# ripeness: ripeness/<split>/<stem>.txt, line k = label line k (harvest reads it; ultralytics "
            "ignores it)\n" if not inline else "# rows: <cls> <ripeness> x1 y1 ... (the paper's format)\n")
    atomic_write_text(out / "data.yaml", f"# harvest data export-yolo of {spec.yaml_path}\n{note}"
                                         f"{listing}names:\n{names}")
    return report
