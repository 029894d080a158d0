"""SlipData: the per-frame slip features as a CSV, cut into LSTM windows (SPEC §5, §6).

One row per micro-camera frame of the snap-off stage::

    sequence,frame,strawberry_area,gripper_area,background_area,w,h,x,y,label

``sequence`` names an episode (any text), ``frame`` is an integer that increases within a
sequence, the seven features are finite numbers (areas are pixel shares of the image; w, h, x, y
the strawberry's box normalised to the image size, zeros when it is not seen) and ``label`` is the
frame's state: 0 normal, 1 slipping, 2 slipped. Extra columns are ignored.

Data flow: :func:`read_slip_csv` → :class:`SlipSequence` per episode → :func:`make_windows` (the
last ``window`` frames → label of the next ``horizon`` frames, never across sequences) →
:func:`split_windows` (by sequence 7:3, random oversampling of the training split only; or the
paper's protocol, oversample then split per class) → :class:`SlipSplit` with the standardisation
fitted on the training split.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from harvest.datasets.problems import Problem
from harvest.engine.csvrows import CsvLayoutError, read_csv
from harvest.errors import HarvestError

FEATURES = ("strawberry_area", "gripper_area", "background_area", "w", "h", "x", "y")
COLUMNS = ("sequence", "frame", *FEATURES, "label")
CLASS_NAMES = ("normal", "slipping", "slipped")
NUM_CLASSES = len(CLASS_NAMES)
LABEL_RULES = ("max", "last", "majority")


@dataclass
class SlipSequence:
    """One episode of SlipData.

    Attributes:
        name: the ``sequence`` cell.
        frames: (T,) int64 frame numbers, strictly increasing.
        features: (T, 7) float32, columns in the order of ``FEATURES``.
        labels: (T,) int64 per-frame state in {0, 1, 2}.
        line: the CSV line of the sequence's first row (for messages).
    """

    name: str
    frames: np.ndarray
    features: np.ndarray
    labels: np.ndarray
    line: int = 0

    def __len__(self) -> int:
        return int(self.frames.shape[0])


# ------------------------------------------------------------------------------------------
# reading and checking the CSV
# ------------------------------------------------------------------------------------------


def _parse(path: Path) -> tuple[list[SlipSequence], list[Problem]]:
    """Parse the whole file, collecting every problem instead of stopping at the first."""
    problems: list[Problem] = []
    src = str(path)
    if not path.is_file():
        return [], [Problem("not_found", src, "file not found; check the path to the SlipData CSV")]
    try:
        text = path.read_text(encoding="utf-8-sig")
    except (OSError, UnicodeDecodeError) as exc:
        return [], [Problem("unreadable", src, f"cannot read the file as UTF-8 text ({exc}); save it as a UTF-8 CSV")]
    try:
        table = read_csv(text, ",".join(COLUMNS), "the SlipData CSV (a SlipData row has about 60 characters)")
    except CsvLayoutError as exc:
        return [], [Problem(exc.kind, src, exc.message, exc.line)]
    header_line, names = table.header_line, table.header
    missing = [c for c in COLUMNS if c not in names]
    if missing:
        listed = ", ".join(f"'{c}'" for c in missing)
        return [], [Problem("missing_columns", src, f"missing column(s) {listed}; the header must name "
                            + ",".join(COLUMNS), header_line)]
    index = {c: names.index(c) for c in COLUMNS}

    rows: dict[str, dict] = {}  # sequence name -> {"frames": [...], "features": [...], "labels": [...]}
    last_frame: dict[str, tuple[int, int]] = {}  # sequence -> (frame, line)
    seen: dict[tuple[str, int], int] = {}  # (sequence, frame) -> line
    for row in table.rows:
        line, cells = row.line, row.cells
        if row.problem:
            problems.append(Problem("wrong_cell_count", src, row.problem, line))
            continue
        bad = False
        seq = cells[index["sequence"]].strip()
        if seq == "":
            problems.append(Problem("missing_sequence", src, "the 'sequence' cell is empty; name the episode "
                                    "this frame belongs to", line))
            bad = True
        frame = _integer(cells[index["frame"]])
        if frame is None:
            problems.append(Problem("non_numeric", src, f"frame '{cells[index['frame']].strip()}' is not an "
                                    "integer; number the frames 0, 1, 2, ...", line))
            bad = True
        values = []
        for name in FEATURES:
            raw = cells[index[name]].strip()
            try:
                value = float(raw)
            except ValueError:
                problems.append(Problem("non_numeric", src, f"column '{name}' value '{raw}' is not a number; "
                                        "write a decimal number such as 0.25", line))
                bad = True
                continue
            if not math.isfinite(value):
                problems.append(Problem("not_finite", src, f"column '{name}' is {raw}; features must be finite "
                                        "numbers (write 0 when the strawberry is not seen)", line))
                bad = True
            values.append(value)
        raw_label = cells[index["label"]].strip()
        label = _integer(raw_label)
        if label is None or not 0 <= label < NUM_CLASSES:
            problems.append(Problem("bad_label", src, f"label '{raw_label}' is not one of 0 (normal), "
                                    "1 (slipping), 2 (slipped); fix the label", line))
            bad = True
        if seq != "" and frame is not None:
            key = (seq, frame)
            if key in seen:
                problems.append(Problem("duplicate_frame", src, f"frame {frame} of sequence '{seq}' appears "
                                        f"again (first on line {seen[key]}); remove the duplicate row", line))
                continue
            seen[key] = line
            if seq in last_frame and frame < last_frame[seq][0]:
                prev, prev_line = last_frame[seq]
                problems.append(Problem("frame_order", src, f"frame {frame} of sequence '{seq}' comes after "
                                        f"frame {prev} (line {prev_line}); sort the rows by sequence and frame",
                                        line))
                continue
            if seq in last_frame and frame > last_frame[seq][0] + 1 and not bad:
                prev, prev_line = last_frame[seq]
                problems.append(Problem("frame_gap", src, f"sequence '{seq}' jumps from frame {prev} (line "
                                        f"{prev_line}) to {frame}; windows treat the rows as consecutive frames",
                                        line, skips_image=False))
            last_frame[seq] = (frame, line)
        if bad:
            continue
        entry = rows.setdefault(seq, {"frames": [], "features": [], "labels": [], "line": line})
        entry["frames"].append(frame)
        entry["features"].append(values)
        entry["labels"].append(label)
    if not rows and not problems:
        problems.append(Problem("empty_file", src, "the file has a header but no rows; add one row per frame",
                                header_line))
    sequences = [
        SlipSequence(name, np.asarray(e["frames"], np.int64), np.asarray(e["features"], np.float32).reshape(-1, 7),
                     np.asarray(e["labels"], np.int64), e["line"])
        for name, e in rows.items()
    ]
    return sequences, problems


def _integer(raw: str) -> int | None:
    raw = raw.strip()
    try:
        return int(raw)
    except ValueError:
        pass
    try:  # "3.0" from a spreadsheet export is still frame 3
        value = float(raw)
    except ValueError:
        return None
    return int(value) if math.isfinite(value) and value.is_integer() else None


def resolve_slip_csv(path: str | Path) -> Path:
    """The SlipData CSV behind ``path``: the file itself, or ``slip.csv`` / the only ``.csv`` of a folder
    (``harvest data synth slip --out DIR`` writes ``DIR/slip.csv``).

    Raises:
        HarvestError: when the path does not exist or a folder holds no (or several) CSV files.
    """
    path = Path(path)
    if path.is_dir():
        if (path / "slip.csv").is_file():
            return path / "slip.csv"
        found = sorted(path.glob("*.csv"))
        if len(found) == 1:
            return found[0]
        raise HarvestError(f"folder holds {len(found)} CSV files and no slip.csv; pass the SlipData CSV itself",
                           path)
    if not path.is_file():
        raise HarvestError("SlipData CSV not found; check --data", path)
    return path


def check_slip(csv_path: str | Path) -> list[Problem]:
    """Every problem in a SlipData CSV (``harvest data check --kind slip``), in file order.

    Problems with ``skips_image=False`` (``frame_gap``) are warnings; all others make the file
    unusable for training until fixed.
    """
    return _parse(Path(csv_path))[1]


def read_slip_csv(csv_path: str | Path) -> list[SlipSequence]:
    """Read a SlipData CSV into sequences, in order of first appearance.

    Raises:
        HarvestError: at the first blocking problem, naming ``file:line`` and the fix. Warnings
            (frame gaps) are reported through :mod:`warnings`.
    """
    sequences, problems = _parse(Path(csv_path))
    for p in problems:
        if p.skips_image:
            raise HarvestError(p.message, p.path, p.line)
    for p in problems:
        warnings.warn(str(p), stacklevel=2)
    return sequences


# ------------------------------------------------------------------------------------------
# windows
# ------------------------------------------------------------------------------------------


@dataclass
class SlipWindows:
    """Fixed-length windows cut from sequences.

    Attributes:
        features: (N, window, 7) float32, raw (unstandardised) features.
        labels: (N,) int64, state over the next ``horizon`` frames.
        sequence: (N,) int64 index of the source sequence.
        end: (N,) int64 row (within the sequence) of the window's last frame.
    """

    features: np.ndarray
    labels: np.ndarray
    sequence: np.ndarray
    end: np.ndarray

    def __len__(self) -> int:
        return int(self.labels.shape[0])

    def take(self, idx: np.ndarray) -> "SlipWindows":
        return SlipWindows(self.features[idx], self.labels[idx], self.sequence[idx], self.end[idx])

    def counts(self) -> dict[int, int]:
        """Windows per class, ``{0: n0, 1: n1, 2: n2}``."""
        return {c: int(n) for c, n in enumerate(np.bincount(self.labels, minlength=NUM_CLASSES))}


def future_label(future: np.ndarray, rule: str = "max") -> int:
    """Label of a window from the per-frame labels of the next ``horizon`` frames.

    ``max`` takes the most severe state (SPEC §5 default), ``last`` the state of the last frame,
    ``majority`` the most frequent state; a tie goes to the more severe state, because missing a
    slip costs a dropped fruit while a false alarm costs one secondary snap-off.
    """
    if rule == "max":
        return int(future.max())
    if rule == "last":
        return int(future[-1])
    if rule == "majority":
        counts = np.bincount(future, minlength=NUM_CLASSES)
        return int(np.flatnonzero(counts == counts.max())[-1])
    raise HarvestError(f"unknown label rule '{rule}'; use one of {', '.join(LABEL_RULES)}")


def make_windows(sequences: list[SlipSequence], window: int = 5, horizon: int = 3,
                 rule: str = "max") -> SlipWindows:
    """Cut every sequence into windows of ``window`` frames labelled from the next ``horizon``.

    A sequence of T frames gives ``max(T - window - horizon + 1, 0)`` windows; a window never
    spans two sequences.
    """
    if window < 1 or horizon < 1:
        raise HarvestError(f"window ({window}) and horizon ({horizon}) must be at least 1 frame")
    if rule not in LABEL_RULES:
        raise HarvestError(f"unknown label rule '{rule}'; use one of {', '.join(LABEL_RULES)}")
    feats, labels, seq_ids, ends = [], [], [], []
    for s_id, seq in enumerate(sequences):
        for start in range(len(seq) - window - horizon + 1):
            stop = start + window
            feats.append(seq.features[start:stop])
            labels.append(future_label(seq.labels[stop:stop + horizon], rule))
            seq_ids.append(s_id)
            ends.append(stop - 1)
    if not feats:
        return SlipWindows(np.zeros((0, window, len(FEATURES)), np.float32), np.zeros(0, np.int64),
                           np.zeros(0, np.int64), np.zeros(0, np.int64))
    return SlipWindows(np.stack(feats).astype(np.float32), np.asarray(labels, np.int64),
                       np.asarray(seq_ids, np.int64), np.asarray(ends, np.int64))


# ------------------------------------------------------------------------------------------
# split, oversampling, standardisation
# ------------------------------------------------------------------------------------------


@dataclass
class SlipSplit:
    """Training and validation windows, ready for the LSTM.

    Attributes:
        train: training windows, oversampled (raw features).
        val: validation windows (raw features), never oversampled in the default protocol.
        mean, std: (7,) float32 standardisation fitted on the training windows before oversampling.
        counts: windows per class: ``all``, ``train_before``, ``train_after``, ``val``.
        train_sequences, val_sequences: sequence names per split (all names under the paper protocol).
        notes: what was done, for the run log.
    """

    train: SlipWindows
    val: SlipWindows
    mean: np.ndarray
    std: np.ndarray
    counts: dict[str, dict[int, int]]
    train_sequences: list[str] = field(default_factory=list)
    val_sequences: list[str] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)


def split_sequences(sequences: list[SlipSequence], val_fraction: float, rng: np.random.Generator,
                    window: int = 5, horizon: int = 3) -> tuple[list[int], list[int]]:
    """Sequence indices for train and validation, stratified by the worst state a sequence reaches.

    Sequences too short to give a window are left out. Each stratum (reaches only normal, reaches
    slipping, reaches slipped) is shuffled and ``round(val_fraction * n)`` of it goes to
    validation, so both splits see every kind of episode.
    """
    usable = [i for i, s in enumerate(sequences) if len(s) >= window + horizon]
    if len(usable) < 2:
        raise HarvestError(f"need at least 2 sequences of {window + horizon}+ frames to split by sequence, "
                           f"found {len(usable)}; add episodes or use --paper-protocol")
    train, val = [], []
    for worst in range(NUM_CLASSES):
        stratum = [i for i in usable if int(sequences[i].labels.max()) == worst]
        stratum = [stratum[j] for j in rng.permutation(len(stratum))]
        n_val = int(round(val_fraction * len(stratum)))
        val += stratum[:n_val]
        train += stratum[n_val:]
    if not val:  # tiny datasets: every stratum rounded to zero
        val.append(train.pop(int(rng.integers(len(train)))))
    if not train:
        train.append(val.pop(int(rng.integers(len(val)))))
    return sorted(train), sorted(val)


def oversample(windows: SlipWindows, rng: np.random.Generator,
               target_fraction: float = 1.0) -> tuple[SlipWindows, np.ndarray]:
    """Random oversampling: copy windows of each minority class until it has
    ``target_fraction`` × the majority class's count (1.0: full balance, as the paper).

    Returns the oversampled windows (originals first) and, per output window, the index of the
    original it copies. Classes with no window stay absent; none is ever undersampled.
    """
    if not 0.0 < target_fraction <= 1.0:
        raise HarvestError(f"data.oversample_target must be in (0, 1], got {target_fraction}")
    counts = np.bincount(windows.labels, minlength=NUM_CLASSES)
    target = int(round(target_fraction * counts.max())) if len(windows) else 0
    source = [np.arange(len(windows))]
    for c in range(NUM_CLASSES):
        if 0 < counts[c] < target:
            members = np.flatnonzero(windows.labels == c)
            source.append(members[rng.integers(len(members), size=target - counts[c])])
    source = np.concatenate(source)
    return windows.take(source), source


def fit_standardisation(windows: SlipWindows) -> tuple[np.ndarray, np.ndarray]:
    """Per-feature mean and std, (7,) float32 each, over every frame of ``windows``.

    A constant feature gets std 1 so standardising it cannot divide by zero.
    """
    frames = windows.features.reshape(-1, windows.features.shape[-1]).astype(np.float64)
    mean = frames.mean(axis=0)
    std = frames.std(axis=0)
    std[std < 1e-6] = 1.0
    return mean.astype(np.float32), std.astype(np.float32)


def split_windows(sequences: list[SlipSequence], window: int = 5, horizon: int = 3, rule: str = "max",
                  val_fraction: float = 0.3, seed: int = 0, oversample_train: bool = True,
                  paper_protocol: bool = False, oversample_target: float = 1.0) -> SlipSplit:
    """Windows for training and validation, by sequence (default) or by the paper's protocol.

    Default: split the sequences 7:3, cut windows, oversample the training windows only.
    ``paper_protocol``: cut windows from every sequence, oversample all of them, then split each
    class 7:3 at random, as the paper did; copies of one window then land on both sides, which
    inflates validation scores, so a warning says so. ``oversample_target``: see :func:`oversample`.
    """
    if not 0.0 < val_fraction < 1.0:
        raise HarvestError(f"val_fraction must be between 0 and 1, got {val_fraction}")
    rng = np.random.default_rng(seed)
    names = [s.name for s in sequences]
    notes: list[str] = []
    if paper_protocol:
        everything = make_windows(sequences, window, horizon, rule)
        if len(everything) < 2:
            raise HarvestError(f"only {len(everything)} windows of {window}+{horizon} frames; add longer sequences")
        pool, source = oversample(everything, rng, oversample_target)
        train_idx, val_idx = [], []
        for c in range(NUM_CLASSES):
            members = np.flatnonzero(pool.labels == c)
            members = members[rng.permutation(len(members))]
            n_val = int(round(val_fraction * len(members)))
            val_idx.append(members[:n_val])
            train_idx.append(members[n_val:])
        train_idx, val_idx = np.sort(np.concatenate(train_idx)), np.sort(np.concatenate(val_idx))
        train, val = pool.take(train_idx), pool.take(val_idx)
        leaked = int(np.isin(source[val_idx], source[train_idx]).sum())
        message = (f"paper protocol: windows were oversampled before the 7:3 split, so {leaked} of {len(val)} "
                   "validation windows have an identical copy in training; validation scores are inflated "
                   "(drop --paper-protocol for the sequence-level split)")
        warnings.warn(message, stacklevel=2)
        notes.append(message)
        unique_train = everything.take(np.unique(source[train_idx]))
        mean, std = fit_standardisation(unique_train)
        counts = {"all": everything.counts(), "train_before": unique_train.counts(),
                  "train_after": train.counts(), "val": val.counts()}
        return SlipSplit(train, val, mean, std, counts, names, names, notes)

    train_ids, val_ids = split_sequences(sequences, val_fraction, rng, window, horizon)
    everything = make_windows(sequences, window, horizon, rule)
    in_train = np.isin(everything.sequence, train_ids)
    before = everything.take(np.flatnonzero(in_train))
    val = everything.take(np.flatnonzero(~in_train & np.isin(everything.sequence, val_ids)))
    mean, std = fit_standardisation(before)
    train = oversample(before, rng, oversample_target)[0] if oversample_train else before
    missing = [CLASS_NAMES[c] for c, n in before.counts().items() if n == 0]
    if missing:
        notes.append(f"no training window of class {', '.join(missing)}; the model cannot learn it")
    counts = {"all": everything.counts(), "train_before": before.counts(), "train_after": train.counts(),
              "val": val.counts()}
    return SlipSplit(train, val, mean, std, counts, [names[i] for i in train_ids], [names[i] for i in val_ids],
                     notes)
