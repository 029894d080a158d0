"""``harvest data check``: validate a dataset before training, without changing anything in it.

FaultData / SnapData (YOLO-seg layout) are checked here: every image is decoded (catches empty,
truncated, oversized and corrupt files) and every label row parsed (see ``yolo.parse_label_text``
for the row problems). GraspData folders and SlipData CSVs are checked by ``grasp.check_grasp`` and
``slip.check_slip``. The check reads files only; it does not even write the label cache.
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path

from harvest.datasets.images import is_image_file
from harvest.datasets.problems import Problem
from harvest.errors import HarvestError

KINDS = ("fault", "grasp", "snap", "slip")


@dataclass
class CheckReport:
    """What ``harvest data check`` found.

    Attributes:
        data: the path checked.  kind: one of ``KINDS``.
        images: image files per split (GraspData: per split too; SlipData: none).
        backgrounds: usable images without instances (FaultData / SnapData).
        instances: instances per class name (GraspData: images per class folder).
        problems: every problem, in file order.
        notes: extra summary lines.
    """

    data: str
    kind: str
    images: dict[str, int] = field(default_factory=dict)
    backgrounds: int = 0
    instances: dict[str, int] = field(default_factory=dict)
    problems: list[Problem] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)

    @property
    def ok(self) -> bool:
        return not self.problems

    def by_kind(self) -> Counter:
        return Counter(p.kind for p in self.problems)

    def summary_lines(self) -> list[str]:
        out = [f"data check: {self.data} ({self.kind})"]
        if self.images:
            per_split = ", ".join(f"{k} {v}" for k, v in self.images.items())
            out.append(f"  images: {sum(self.images.values())} ({per_split})"
                       + (f", backgrounds: {self.backgrounds}" if self.kind in ("fault", "snap") else ""))
        if self.instances:
            label = "images per class" if self.kind == "grasp" else "instances in usable images"
            out.append(f"  {label}: " + ", ".join(f"{k} {v}" for k, v in self.instances.items()))
        out += [f"  {n}" for n in self.notes]
        if self.problems:
            kinds = ", ".join(f"{k} {v}" for k, v in sorted(self.by_kind().items()))
            skipped = len({p.path for p in self.problems if p.skips_image})
            out.append(f"  problems: {len(self.problems)} ({kinds}); files unusable for training: {skipped}")
        else:
            out.append("  problems: none")
        return out

    def to_text(self) -> str:
        """One line per problem (``file:line: message``), then the summary."""
        return "\n".join([str(p) for p in self.problems] + self.summary_lines())


def detect_kind(data: Path) -> str:
    """Guess the dataset kind: a .csv is SlipData, a YAML (or folder with one) FaultData/SnapData
    (snap when its names include ``background``), a folder with train/ and val/ class folders GraspData."""
    if data.is_file():
        if data.suffix.lower() == ".csv":
            return "slip"
        if data.suffix.lower() in (".yaml", ".yml"):
            return _yaml_kind(data)
        raise HarvestError("cannot tell the dataset kind from this file; pass a data YAML, a SlipData .csv "
                           "or a GraspData folder, or name it with --kind", data)
    if not data.exists():
        raise HarvestError("dataset not found; check the path", data)
    if list(data.glob("*.yaml")) + list(data.glob("*.yml")):
        return _yaml_kind(data)
    if (data / "train").is_dir() and not (data / "images").exists():
        return "grasp"
    if len(list(data.glob("*.csv"))) == 1:
        return "slip"
    raise HarvestError("cannot tell the dataset kind: no data YAML and no train/ class folders here; "
                       "name it with --kind fault|grasp|snap|slip", data)


def _yaml_kind(data: Path) -> str:
    from harvest.datasets.yolo import load_data_yaml

    names = [n.lower() for n in load_data_yaml(data).names]
    return "snap" if "background" in names else "fault"


def check_dataset(data: str | Path, kind: str | None = None) -> CheckReport:
    """Check a dataset of any kind; never modifies it.

    Args:
        data: FaultData/SnapData YAML or folder, GraspData folder, or SlipData CSV.
        kind: one of ``KINDS``, or None to detect it.

    Raises:
        HarvestError: DATA missing or not a dataset, or an unknown kind.
    """
    data = Path(data)
    if kind is not None and kind not in KINDS:
        raise HarvestError(f"unknown dataset kind '{kind}'; choose one of {', '.join(KINDS)}")
    if not data.exists():
        raise HarvestError("dataset not found; check the path", data)
    kind = kind or detect_kind(data)
    if kind in ("fault", "snap"):
        return _check_yolo(data, kind)
    if kind == "grasp":
        return _check_grasp(data)
    return _check_slip(data)


def _check_yolo(data: Path, kind: str) -> CheckReport:
    from harvest.datasets.cache import load_split
    from harvest.datasets.yolo import load_data_yaml, ripeness_path_for

    spec = load_data_yaml(data)
    report = CheckReport(str(spec.yaml_path), kind)
    sidecars = 0
    report.notes += spec.root_lines()  # which files were read: a copied set must not check the original
    counts = Counter()
    seen: dict[Path, str] = {}
    for split in spec.splits:
        scan = load_split(spec, split, cache=False, decode=True)
        report.images[split] = len(scan.entries)
        for entry in scan.entries:
            report.problems += entry.problems
            if entry.image in seen:
                report.problems.append(Problem("image_in_several_splits", str(entry.image),
                                               f"image is in both {seen[entry.image]} and {split}; "
                                               "keep it in one split so validation stays unseen", None, False))
            seen.setdefault(entry.image, split)
            sidecar = ripeness_path_for(entry.label)
            sidecars += sidecar is not None and sidecar.is_file()
            if entry.usable:
                counts.update(int(c) for c in entry.rows.classes)
                report.backgrounds += len(entry.rows) == 0
        report.problems += scan.split_problems
    report.instances = {name: counts.get(i, 0) for i, name in enumerate(spec.names)}
    if sidecars:
        report.notes.append(f"ripeness read from {sidecars} sidecar file(s) (ripeness/ beside labels/)")
    return report


def _check_grasp(data: Path) -> CheckReport:
    try:
        from harvest.datasets.grasp import check_grasp
    except ImportError:
        raise HarvestError("GraspData checks need harvest.datasets.grasp, which this install lacks") from None
    if not data.is_dir():
        raise HarvestError("GraspData is a folder with train/ and val/ class folders", data)
    report = CheckReport(str(data), "grasp", problems=list(check_grasp(data)))
    per_class = Counter()
    for split_dir in (data / "train", data / "val"):
        if not split_dir.is_dir():
            continue
        files = [f for f in split_dir.rglob("*") if f.is_file() and is_image_file(f)]
        if files:
            report.images[split_dir.name] = len(files)
        per_class.update(f.relative_to(split_dir).parts[0] for f in files if f.parent != split_dir)
    report.instances = dict(sorted(per_class.items()))
    return report


def _check_slip(data: Path) -> CheckReport:
    try:
        from harvest.datasets.slip import check_slip
    except ImportError:
        raise HarvestError("SlipData checks need harvest.datasets.slip, which this install lacks") from None
    if data.is_dir() and len(list(data.glob("*.csv"))) == 1:
        data = next(data.glob("*.csv"))  # a folder holding one SlipData CSV
    if not data.is_file():
        raise HarvestError("SlipData is one CSV file (sequence,frame,...,label)", data)
    report = CheckReport(str(data), "slip", problems=list(check_slip(data)))
    with open(data, "rb") as f:
        rows = max(sum(1 for line in f if line.strip()) - 1, 0)
    report.notes.append(f"frames (CSV rows): {rows}")
    return report
