"""Contact sheets of generated data with the labels read back from disk and drawn on top.

Used for the README's pictures and to eyeball a generated folder: polygons are parsed from the
label files (not taken from the renderer), so the sheet also shows that the files say what the
pixels show.
"""

from __future__ import annotations

import csv
from pathlib import Path

import cv2
import numpy as np

from harvest.datasets.synth.episodes import STATE_NAMES

_COLOURS = {0: (40, 230, 255), 1: (255, 60, 230)}  # BGR: strawberry yellow, hand/background magenta


def _tile(path: Path, label_path: Path | None, names: tuple[str, str], caption: str, width: int) -> np.ndarray:
    image = cv2.imread(str(path))
    h, w = image.shape[:2]
    if label_path is not None and label_path.is_file():
        for line in label_path.read_text().splitlines():
            values = line.split()
            cls, ripeness = int(values[0]), float(values[1])
            pts = np.round(np.array(values[2:], float).reshape(-1, 2) * [w, h]).astype(np.int32)
            cv2.polylines(image, [pts.reshape(-1, 1, 2)], True, _COLOURS[cls], max(1, w // 400), cv2.LINE_AA)
            text = f"{ripeness:.2f}" if cls == 0 and names[0] == "strawberry" and ripeness <= 1.1 else names[cls]
            x, y = pts.min(0)
            cv2.putText(image, text, (int(x), int(max(y - 4, 12))), cv2.FONT_HERSHEY_SIMPLEX, 0.5,
                        _COLOURS[cls], 1, cv2.LINE_AA)
    tile = cv2.resize(image, (width, int(round(h * width / w))), interpolation=cv2.INTER_AREA)
    if caption:
        cv2.rectangle(tile, (0, 0), (width, 18), (0, 0, 0), -1)
        cv2.putText(tile, caption, (4, 13), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (255, 255, 255), 1, cv2.LINE_AA)
    return tile


def _grid(tiles: list[np.ndarray], columns: int) -> np.ndarray:
    h, w = tiles[0].shape[:2]
    while len(tiles) % columns:
        tiles.append(np.zeros((h, w, 3), np.uint8))
    rows = [np.concatenate(tiles[i:i + columns], 1) for i in range(0, len(tiles), columns)]
    return np.concatenate(rows, 0)


def contact_sheet(kind: str, data_dir: str | Path, out_png: str | Path, count: int = 4,
                  tile_width: int = 320, columns: int = 2) -> Path:
    """Draw ``count`` items of a generated dataset with their labels into one PNG.

    fault/snap: images with their polygons (fault: ripeness per fruit); grasp: one image per
    class with its folder name; slip: the strawberry/background shares of a few sequences over
    time, coloured by state.
    """
    root, out = Path(data_dir), Path(out_png)
    out.parent.mkdir(parents=True, exist_ok=True)
    if kind == "slip":
        return _slip_plot(root / "slip.csv", out, count)
    tiles = []
    if kind == "fault":
        for path in sorted((root / "images" / "train").glob("*.jpg"))[:count]:
            tiles.append(_tile(path, root / "labels" / "train" / f"{path.stem}.txt", ("strawberry", "hand"), "",
                               tile_width))
    elif kind == "grasp":
        folders = sorted(p for p in (root / "train").iterdir() if p.is_dir())
        for k in range(count):
            files = sorted(folders[k % len(folders)].glob("*.jpg"))
            tiles.append(_tile(files[(k // len(folders)) % len(files)], None, ("", ""), folders[k % len(folders)].name,
                               tile_width))
    elif kind == "snap":
        with open(root / "states.csv", newline="") as fh:
            rows = list(csv.DictReader(fh))
        picks = []  # a normal, slipping and slipped frame each, then more from other sequences
        for state in ("0", "1", "2", "0", "1", "2"):
            done = {p["sequence"] for p in picks}
            pool = [r for r in rows if r["state"] == state and r["sequence"] not in done] or \
                   [r for r in rows if r["state"] == state]
            if pool:
                picks.append(pool[len(pool) // 2])
        for r in picks[:count]:
            image = root / r["image"]
            label = root / "labels" / r["split"] / f"{image.stem}.txt"
            tiles.append(_tile(image, label, ("strawberry", "background"),
                               f"{image.stem}: {STATE_NAMES[int(r['state'])]}", tile_width))
    else:
        raise ValueError(f"unknown kind {kind!r}")
    cv2.imwrite(str(out), _grid(tiles, columns), [cv2.IMWRITE_PNG_COMPRESSION, 9])
    return out


def _slip_plot(csv_path: Path, out: Path, count: int) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    with open(csv_path, newline="") as fh:
        rows = list(csv.DictReader(fh))
    seqs: dict[int, list[dict]] = {}
    for r in rows:
        seqs.setdefault(int(r["sequence"]), []).append(r)
    fig, axes = plt.subplots(1, count, figsize=(2.6 * count, 2.4), sharey=True)
    # show varied episodes: those passing through all three states first (their creep before
    # the slide shows), then those with two states, then the rest
    chosen = sorted(seqs, key=lambda s: (-len({r["label"] for r in seqs[s]}), s))[:count]
    for ax, s in zip(np.atleast_1d(axes), chosen):
        frames = [int(r["frame"]) for r in seqs[s]]
        labels = [int(r["label"]) for r in seqs[s]]
        ax.plot(frames, [float(r["strawberry_area"]) for r in seqs[s]], color="tab:red", label="strawberry")
        ax.plot(frames, [float(r["background_area"]) for r in seqs[s]], color="tab:blue", label="background")
        for f, lab in zip(frames, labels):
            ax.axvspan(f - 0.5, f + 0.5, color=("white", "gold", "lightgrey")[lab], alpha=0.6, lw=0)
        ax.set_title(f"sequence {s}", fontsize=8)
        ax.set_xlabel("frame", fontsize=8)
        ax.tick_params(labelsize=7)
    np.atleast_1d(axes)[0].set_ylabel("pixel share", fontsize=8)
    np.atleast_1d(axes)[0].legend(fontsize=6, loc="upper right")
    fig.suptitle("SlipData features; shading: white normal, gold slipping, grey slipped", fontsize=8)
    fig.tight_layout()
    fig.savefig(out, dpi=100)
    plt.close(fig)
    return out
