"""SlipData from images: ``harvest extract slip-features`` (SPEC §5, §6).

    extract_slip_features("snap/best.pt", "SNAP_DIR", "slip.csv")

Per micro-camera frame of the snap-off stage the SnapData-fine-tuned SRR-Net segments strawberry
and background; :class:`harvest.export.adapters.SnapFeatures` turns its masks into the 7
SlipData features. The frames come from ``SEQUENCES_DIR`` in one of three layouts:

1. ``states.csv`` (what ``harvest data synth snap`` writes): ``sequence,frame,image[,state]``
   plus any other columns; ``image`` is relative to the folder; ``state`` (0 normal, 1
   slipping, 2 slipped) becomes the ``label`` column.
2. image files named ``<sequence>_f<frame>.jpg`` anywhere below the folder;
3. one sub-folder per sequence, frames in file-name order.

Without per-frame states the ``label`` column is left empty: fill it in before
``harvest train slip``. When ground-truth features of the same frames exist (``slip.csv`` beside
``states.csv``, as the synthetic generator writes, or ``--truth``), the table reports the mean
absolute difference per feature.
"""

from __future__ import annotations

import re
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Optional

import numpy as np

from harvest.datasets.images import is_image_file, read_image
from harvest.datasets.slip import COLUMNS, FEATURES
from harvest.engine.csvrows import CsvLayoutError, CsvRow, csv_text, read_csv
from harvest.errors import HarvestError

FRAME_NAME = re.compile(r"^(?P<sequence>.+)_f(?P<frame>\d+)$")
STATES_FILE = "states.csv"
TRUTH_FILE = "slip.csv"


@dataclass(frozen=True)
class FrameRef:
    """One frame to extract: its sequence name, frame number, image file and state (None: unknown)."""

    sequence: str
    frame: int
    image: Path
    state: Optional[int]


def _states_frames(root: Path) -> list[FrameRef]:
    path = root / STATES_FILE
    text = path.read_text(encoding="utf-8-sig", errors="replace")
    try:
        table = read_csv(text, "sequence,frame,image[,state]", "a states.csv")
        missing = [c for c in ("sequence", "frame", "image") if c not in table.header]
        if missing:
            raise HarvestError(f"missing column(s) {', '.join(missing)}; states.csv needs sequence,frame,image[,state]",
                               path, table.header_line)
        col = table.index()
        frames = [_states_row(row, col, root, path) for row in table.rows]
    except CsvLayoutError as exc:
        raise HarvestError(exc.message, path, exc.line) from None
    return frames


def _states_row(row: CsvRow, col: dict[str, int], root: Path, path: Path) -> FrameRef:
    """One row of ``states.csv`` as a :class:`FrameRef`; HarvestError naming the line if it is malformed."""
    line = row.line
    if row.problem:
        raise HarvestError(row.problem, path, line)
    try:
        frame = int(row.get(col, "frame"))
    except ValueError:
        raise HarvestError(f"frame '{row.get(col, 'frame')}' is not a whole number", path, line) from None
    state = None
    if "state" in col and row.get(col, "state") != "":
        raw = row.get(col, "state")
        if raw not in ("0", "1", "2"):
            raise HarvestError(f"state '{raw}' is not 0 (normal), 1 (slipping) or 2 (slipped)", path, line)
        state = int(raw)
    image = root / row.get(col, "image")
    if not image.is_file():
        raise HarvestError(f"image '{row.get(col, 'image')}' not found below {root}; fix the path "
                           "(relative to the folder holding states.csv)", path, line)
    return FrameRef(row.get(col, "sequence"), frame, image, state)


def _named_frames(root: Path) -> list[FrameRef]:
    images = sorted(p for p in root.rglob("*") if p.is_file() and is_image_file(p) and not p.name.startswith("."))
    named = [(p, FRAME_NAME.match(p.stem)) for p in images]
    if images and all(m is not None for _, m in named):
        return [FrameRef(m["sequence"], int(m["frame"]), p, None) for p, m in named]
    frames = []
    for folder in sorted({p.parent for p in images}):
        if folder == root:
            raise HarvestError("images directly in the folder are not named <sequence>_f<frame>.jpg; name them "
                               "so, put one sequence per sub-folder, or add a states.csv", root)
        members = [p for p in images if p.parent == folder]
        frames += [FrameRef(folder.relative_to(root).as_posix(), i, p, None) for i, p in enumerate(members)]
    return frames


def find_frames(source: str | Path) -> list[FrameRef]:
    """Every frame of ``source`` (see the module docstring for the layouts), by sequence then frame.

    Raises:
        HarvestError: the folder is missing or holds no image, or ``states.csv`` is malformed.
    """
    root = Path(source)
    if not root.is_dir():
        raise HarvestError("sequences folder not found; pass the folder with states.csv or the frame images", root)
    frames = _states_frames(root) if (root / STATES_FILE).is_file() else _named_frames(root)
    if not frames:
        raise HarvestError("no frame images found; expected states.csv, <sequence>_f<frame>.jpg files or one "
                           "sub-folder per sequence", root)
    order = {}
    for f in frames:
        order.setdefault(f.sequence, len(order))  # sequences in the order they first appear
    frames.sort(key=lambda f: (order[f.sequence], f.frame))
    for a, b in zip(frames, frames[1:]):
        if a.sequence == b.sequence and a.frame == b.frame:
            raise HarvestError(f"sequence '{a.sequence}' has frame {a.frame} twice ({a.image.name}, {b.image.name}); "
                               "each frame once", root)
    return frames


def slip_csv_text(frames: list[FrameRef], features: np.ndarray) -> str:
    """The SlipData CSV (``COLUMNS``) of ``frames`` with their (N, 7) ``features``; unknown labels empty."""
    return csv_text(COLUMNS, ([ref.sequence, ref.frame, *(f"{v:.6f}" for v in row), ref.state]
                              for ref, row in zip(frames, features)))


def _truth(path: Path) -> dict:
    """(sequence, frame) → (7,) features of a SlipData CSV."""
    from harvest.datasets.slip import read_slip_csv

    table = {}
    for seq in read_slip_csv(path):
        for frame, row in zip(seq.frames, seq.features):
            table[(seq.name, int(frame))] = row
    return table


def feature_errors(frames: list[FrameRef], features: np.ndarray, truth: dict) -> Optional[dict]:
    """Mean absolute difference per feature against ``truth`` over the frames it has; None if none match.

    Returns:
        {"frames": matched, "mae": {feature: float}, "mean_extracted", "mean_truth": {feature: float},
        "no_fruit": {"truth", "extracted", "agree"} frame counts (strawberry area exactly 0)}.
    """
    pairs = [(i, truth[(f.sequence, f.frame)]) for i, f in enumerate(frames) if (f.sequence, f.frame) in truth]
    if not pairs:
        return None
    idx = np.array([i for i, _ in pairs])
    extracted = features[idx]
    reference = np.stack([t for _, t in pairs]).astype(np.float64)
    mae = np.abs(extracted - reference).mean(0)
    gone_true, gone_found = reference[:, 0] == 0, extracted[:, 0] == 0
    return {"frames": int(len(idx)),
            "mae": dict(zip(FEATURES, map(float, mae))),
            "mean_extracted": dict(zip(FEATURES, map(float, extracted.mean(0)))),
            "mean_truth": dict(zip(FEATURES, map(float, reference.mean(0)))),
            "no_fruit": {"truth": int(gone_true.sum()), "extracted": int(gone_found.sum()),
                         "agree": int((gone_true == gone_found).sum())}}


def _progress(frames: list[FrameRef]):
    from harvest.engine.progress import interactive

    if not interactive():
        return frames
    import sys

    from tqdm import tqdm

    return tqdm(frames, desc="extract slip features", leave=False, dynamic_ncols=True, file=sys.stderr)


def extract_slip_features(weights: str | Path, source: str | Path, out: str | Path, imgsz: Optional[int] = None,
                          conf: Optional[float] = None, truth: str | Path | None = None, dtype: Optional[str] = None,
                          half: bool = False, trust_code: bool = False):
    """Run the snap SRR-Net over every frame of ``source``, write SlipData to ``out``, return a Table.

    Args:
        weights: SnapData SRR-Net (harvest checkpoint or any exported file).
        source: the sequences folder. out: the SlipData CSV to write (atomically).
        imgsz, conf: network input side (default: training size) and detection threshold (0.25).
        truth: SlipData CSV of ground-truth features of the same frames (default: ``slip.csv`` in
            ``source`` when it exists and is not ``out``).
        dtype, half: the SRR-Net forward pass's precision (bf16 on the CPU; a checkpoint only).
        trust_code: allow an exported TorchScript / .pt2 / .aoti.pt2 SRR-Net (they run code when loaded).
    """
    from harvest.export.adapters import load_snap_features
    from harvest.engine.durable import durable_write_text as atomic_write_text
    from harvest.engine.tables import Table

    from harvest.engine.trust import check_trust

    out = Path(out)
    if out.suffix.lower() != ".csv":
        raise HarvestError("--out is the SlipData file; use a name ending in .csv", out)
    if Path(weights).is_file():
        check_trust(weights, trust_code)  # a file that runs code is refused before anything else happens
    frames = find_frames(source)
    if truth is None:
        default = Path(source) / TRUTH_FILE
        truth = default if default.is_file() and default.resolve() != out.resolve() else None
    elif not Path(truth).is_file():
        raise HarvestError("ground-truth SlipData CSV not found; check --truth", truth)
    extractor = load_snap_features(weights, conf=conf, imgsz=imgsz, dtype=dtype, half=half, trust_code=trust_code)
    features = np.zeros((len(frames), len(FEATURES)), np.float64)
    detections = 0
    start = time.perf_counter()
    for i, ref in enumerate(_progress(frames)):
        features[i] = extractor(read_image(ref.image))
        detections += extractor.detections
    seconds = time.perf_counter() - start
    atomic_write_text(out, slip_csv_text(frames, features))

    labelled = sum(f.state is not None for f in frames)
    sequences = len({f.sequence for f in frames})
    errors = feature_errors(frames, features, _truth(Path(truth))) if truth is not None else None
    rows = []
    for k, name in enumerate(FEATURES):
        if errors is not None:
            rows.append([name, features[:, k].mean(), errors["mean_truth"][name], errors["mae"][name]])
        else:
            rows.append([name, features[:, k].mean(), None, None])
    notes = [f"wrote {out}: {len(frames)} frames of {sequences} sequences, {labelled} with a state label",
             f"{seconds / len(frames) * 1000:.1f} ms per frame (SRR-Net imgsz {extractor.imgsz}, conf "
             f"{extractor.conf:g}, {extractor.precision.name}), {detections / len(frames):.2f} detections per frame",
             f"{int((features[:, 0] == 0).sum())} frames without a detected strawberry (box features 0)"]
    if labelled < len(frames):
        notes.append(f"{len(frames) - labelled} frames have no state: their label cell is empty; fill it "
                     "(0 normal, 1 slipping, 2 slipped) before 'harvest train slip'")
    if errors is not None:
        gone = errors["no_fruit"]
        notes.append(f"ground truth: {truth} ({errors['frames']} frames matched); no-fruit frames: truth "
                     f"{gone['truth']}, extracted {gone['extracted']}, agreeing on {gone['agree']}")
    else:
        notes.append("no ground-truth features to compare with (pass --truth SLIP.csv)")
    data = {"frames": len(frames), "sequences": sequences, "labelled": labelled, "out": str(out),
            "seconds_per_frame": seconds / len(frames), "imgsz": extractor.imgsz, "conf": extractor.conf,
            "mean_extracted": dict(zip(FEATURES, map(float, features.mean(0)))),
            "truth": None if errors is None else {**errors, "path": str(truth)}}
    return Table(title="SlipData features extracted by SRR-Net (mean absolute difference to ground truth)",
                 columns=["feature", "mean extracted", "mean truth", "MAE"], rows=rows, notes=notes, data=data)
