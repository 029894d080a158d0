"""``harvest data show`` and ``harvest data stats``: look at a dataset before training on it.

- ``show``: a grid of the first ``n`` images of a split (sorted by path) with every label drawn:
  the filled mask and outline of each instance, and its class name and ripeness value as text
  (OpenCV's built-in Hershey font: nothing is downloaded). Classes with ripeness are coloured by
  it, green (0) → red (1); an unknown ripeness is drawn white and tagged ``r=?``; other classes get
  a fixed colour. An image whose label has a problem is shown with the problem instead of its labels.
- ``stats``: instances per class and split, the ripeness histogram, the box-size histogram
  (sqrt(w·h) in pixels of the image as stored) and the number of instances per image, printed as
  tables and drawn as one 2×2 figure.

Both read the dataset only (no label cache is written).
"""

from __future__ import annotations

import math
from pathlib import Path

import cv2
import numpy as np

from harvest.engine.tables import Table
from harvest.errors import HarvestError

FONT = cv2.FONT_HERSHEY_SIMPLEX
CLASS_COLOURS = [(60, 160, 255), (255, 200, 40), (200, 80, 255), (40, 220, 200), (255, 120, 120)]  # RGB
RIPENESS_BINS = np.round(np.arange(0.0, 1.2 + 1e-9, 0.1), 1)  # [0, 0.1), ..., [1.0, 1.1], the paper's range
BOX_BINS = (0, 8, 16, 32, 64, 96, 128, 256, 512, 100_000)  # pixels of sqrt(w·h); COCO's small < 32 < medium < 96


def _entries(data, split: str | None):
    from harvest.datasets.yolo import load_data_yaml, scan_split

    spec = load_data_yaml(data)
    splits = [split] if split else list(spec.splits)
    for s in splits:
        if s not in spec.splits:
            raise HarvestError(f"split '{s}' is not in the dataset YAML (has: {', '.join(spec.splits)})",
                               spec.yaml_path)
    return spec, {s: scan_split(spec, s)[0] for s in splits}


def ripeness_colour(value: float) -> tuple[int, int, int]:
    """RGB from green (ripeness 0) through yellow to red (1 and above)."""
    t = min(max(float(value), 0.0), 1.0)
    return (int(255 * min(2 * t, 1.0)), int(255 * min(2 * (1 - t), 1.0)), 40)


def draw_labels(image: np.ndarray, entry, names: list[str], has_ripeness: np.ndarray) -> np.ndarray:
    """Draw one entry's instances on its (H, W, 3) uint8 RGB image (a copy is returned).

    Each instance: its mask filled at 35 % opacity, its outline, and a tag ``<class> <ripeness>``
    on a dark box at its top-left corner, moved down past tags already placed so none overlap.
    """
    h, w = image.shape[:2]
    out = image.copy()
    overlay = image.copy()
    tags = []
    for cls, rip, poly in zip(entry.rows.classes, entry.rows.ripeness, entry.rows.polygons):
        pts = np.round(poly * np.array([w, h])).astype(np.int32).reshape(-1, 1, 2)
        if has_ripeness[cls]:
            colour = ripeness_colour(rip) if math.isfinite(rip) else (255, 255, 255)
            text = f"{names[cls]} {rip:.2f}" if math.isfinite(rip) else f"{names[cls]} r=?"
        else:
            colour = CLASS_COLOURS[int(cls) % len(CLASS_COLOURS)]
            text = names[cls]
        cv2.fillPoly(overlay, [pts], colour)
        cv2.polylines(out, [pts], True, colour, 1, cv2.LINE_AA)
        x0, y0 = pts.reshape(-1, 2).min(0)
        tags.append((text, int(x0), int(y0), colour))
    out = cv2.addWeighted(overlay, 0.35, out, 0.65, 0)
    placed: list[tuple[int, int, int, int]] = []
    for text, x0, y0, colour in tags:
        placed.append(_tag(out, text, x0, y0, colour, placed))
    return out


def _tag(image: np.ndarray, text: str, x: int, y: int, colour, placed: list, scale: float = 0.33):
    """A text tag on a dark box with its top-left near (x, y), below any overlapping box in
    ``placed`` (x0, y0, x1, y1); returns its own box."""
    (tw, th), base = cv2.getTextSize(text, FONT, scale, 1)
    bw, bh = tw + 4, th + base + 3
    h, w = image.shape[:2]
    x = min(max(x, 0), max(w - bw, 0))
    y = min(max(y - bh, 0), max(h - bh, 0))
    for _ in range(len(placed) + 1):
        hit = next((b for b in placed if x < b[2] and b[0] < x + bw and y < b[3] and b[1] < y + bh), None)
        if hit is None:
            break
        y = hit[3] + 1
    y = min(y, max(h - bh, 0))
    cv2.rectangle(image, (x, y), (x + bw, y + bh), (20, 20, 20), -1)
    cv2.putText(image, text, (x + 2, y + th + 1), FONT, scale, colour, 1, cv2.LINE_AA)
    return (x, y, x + bw, y + bh)


def _text(image: np.ndarray, text: str, x: int, y: int, colour, scale: float = 0.38) -> None:
    """Text with a dark outline so it reads on any background (captions and messages)."""
    cv2.putText(image, text, (x, y), FONT, scale, (0, 0, 0), 2, cv2.LINE_AA)
    cv2.putText(image, text, (x, y), FONT, scale, colour, 1, cv2.LINE_AA)


def _tile(image: np.ndarray, size: int) -> tuple[np.ndarray, tuple[slice, slice]]:
    """Fit an (H, W, 3) image into a size × size tile (aspect kept, dark border).

    Returns:
        (tile, (rows, cols)): the tile and where the scaled image sits in it.
    """
    h, w = image.shape[:2]
    scale = size / max(h, w)
    resized = cv2.resize(image, (max(int(round(w * scale)), 1), max(int(round(h * scale)), 1)),
                         interpolation=cv2.INTER_AREA if scale < 1 else cv2.INTER_LINEAR)
    tile = np.full((size, size, 3), 24, np.uint8)
    y, x = (size - resized.shape[0]) // 2, (size - resized.shape[1]) // 2
    where = (slice(y, y + resized.shape[0]), slice(x, x + resized.shape[1]))
    tile[where] = resized
    return tile, where


def show_dataset(data, out: str | Path, split: str = "val", n: int = 16, tile: int = 256) -> tuple[Path, str]:
    """Write a grid PNG of the first ``n`` images of ``split`` with their labels drawn.

    Labels are drawn at ``tile`` resolution (images scaled first) so text stays legible on large
    and tiny images alike.

    Returns:
        (the PNG written, a one-line summary).
    """
    from harvest.datasets.images import read_image

    out = Path(out)
    if out.suffix.lower() != ".png":
        raise HarvestError("--out must be a .png file", out)
    if n < 1:
        raise HarvestError(f"-n must be at least 1, got {n}")
    spec, by_split = _entries(data, split)
    entries = by_split[split][:n]
    if not entries:
        raise HarvestError(f"split '{split}' has no images", spec.yaml_path)
    has_rip = spec.has_ripeness()
    tiles = []
    for entry in entries:
        try:
            image = read_image(entry.image)
        except HarvestError as exc:
            t = np.full((tile, tile, 3), 24, np.uint8)
            _text(t, "unreadable image", 6, tile // 2, (255, 80, 80))
            _text(t, str(exc.message)[:40], 6, tile // 2 + 16, (255, 80, 80), 0.3)
            tiles.append(t)
            continue
        t, where = _tile(image, tile)
        if entry.usable:
            t[where] = draw_labels(t[where], entry, spec.names, has_rip)
        else:
            problem = next(p for p in entry.problems if p.skips_image)
            _text(t, f"label problem: {problem.kind}", 4, 14, (255, 80, 80), 0.35)
        _text(t, f"{entry.image.name}  ({len(entry.rows)})", 4, tile - 6, (230, 230, 230), 0.35)
        tiles.append(t)
    cols = math.ceil(math.sqrt(len(tiles)))
    rows = math.ceil(len(tiles) / cols)
    grid = np.full((rows * (tile + 2) + 2, cols * (tile + 2) + 2, 3), 0, np.uint8)
    for k, t in enumerate(tiles):
        r, c = divmod(k, cols)
        grid[2 + r * (tile + 2):2 + r * (tile + 2) + tile, 2 + c * (tile + 2):2 + c * (tile + 2) + tile] = t
    out.parent.mkdir(parents=True, exist_ok=True)
    ok, buf = cv2.imencode(".png", cv2.cvtColor(grid, cv2.COLOR_RGB2BGR))
    if not ok:
        raise HarvestError("cannot encode the grid as PNG", out)
    out.write_bytes(buf.tobytes())
    instances = sum(len(e.rows) for e in entries)
    return out, f"wrote {out}: {len(entries)} images of split '{split}' ({instances} instances) from {spec.root}"


def dataset_stats(data, split: str | None = None) -> tuple[list[Table], dict]:
    """Counts over the dataset (or one split): tables for the terminal and the arrays for the figure.

    Returns:
        (tables, facts): facts holds ``per_class`` {split: {name: n}}, ``ripeness`` (R,) known values,
        ``unknown_ripeness`` n, ``box_px`` (N,) sqrt(w·h) pixels, ``per_image`` (I,) instance counts.
    """
    spec, by_split = _entries(data, split)
    has_rip = spec.has_ripeness()
    per_class = {s: {n: 0 for n in spec.names} for s in by_split}
    ripeness, box_px, per_image, unknown, unusable = [], [], [], 0, 0
    for s, entries in by_split.items():
        for entry in entries:
            if not entry.usable:
                unusable += 1
                continue
            per_image.append(len(entry.rows))
            scale = np.array([entry.width, entry.height], np.float64)
            for cls, rip, poly in zip(entry.rows.classes, entry.rows.ripeness, entry.rows.polygons):
                per_class[s][spec.names[cls]] += 1
                if has_rip[cls]:
                    if math.isfinite(rip):
                        ripeness.append(round(float(rip), 6))  # float32 0.9 would fall in [0.8, 0.9)
                    else:
                        unknown += 1
                wh = (poly.max(0) - poly.min(0)) * scale
                box_px.append(float(math.sqrt(max(wh[0] * wh[1], 0.0))))
    ripeness, box_px, per_image = np.array(ripeness), np.array(box_px), np.array(per_image, np.int64)
    splits = list(by_split)
    class_rows = [[name] + [per_class[s][name] for s in splits] + [sum(per_class[s][name] for s in splits)]
                  for name in spec.names]
    notes = [f"dataset root: {spec.root}", f"images: {len(per_image)} usable, {unusable} with label problems "
             "(left out; see 'harvest data check')"]
    tables = [Table("instances per class", ["class", *splits, "total"], class_rows, notes=notes)]
    counts, _ = np.histogram(ripeness, bins=RIPENESS_BINS)
    rip_rows = [[f"[{lo:.1f}, {hi:.1f})", int(c)] for lo, hi, c in zip(RIPENESS_BINS[:-1], RIPENESS_BINS[1:], counts)]
    rip_notes = [f"unknown ripeness: {unknown}"]
    if ripeness.size:
        rip_notes.append(f"mean {ripeness.mean():.3f}, median {np.median(ripeness):.3f}, min {ripeness.min():.3f}, "
                         f"max {ripeness.max():.3f}")
    tables.append(Table("ripeness histogram (classes with ripeness)", ["ripeness", "instances"], rip_rows,
                        notes=rip_notes))
    counts, _ = np.histogram(box_px, bins=BOX_BINS)
    box_rows = [[f"[{lo}, {hi})" if hi < BOX_BINS[-1] else f">= {lo}", int(c)]
                for lo, hi, c in zip(BOX_BINS[:-1], BOX_BINS[1:], counts)]
    box_notes = [f"median {np.median(box_px):.1f} px" if box_px.size else "no instances"]
    tables.append(Table("box size, sqrt(w*h) in pixels", ["pixels", "instances"], box_rows, notes=box_notes))
    top = int(per_image.max()) if per_image.size else 0
    img_rows = [[k, int((per_image == k).sum())] for k in range(top + 1)]
    img_notes = [f"mean {per_image.mean():.2f} instances per image" if per_image.size else "no usable images"]
    tables.append(Table("instances per image", ["instances", "images"], img_rows, notes=img_notes))
    facts = {"per_class": per_class, "ripeness": ripeness, "unknown_ripeness": unknown, "box_px": box_px,
             "per_image": per_image, "names": list(spec.names), "root": str(spec.root)}
    for t in tables:
        t.data = {"columns": list(t.columns), "rows": t.rows, "notes": t.notes}
    return tables, facts


def plot_stats(facts: dict, out: str | Path) -> Path:
    """The four panels of :func:`dataset_stats` as one PNG figure."""
    from harvest.engine.plots import _pyplot

    out = Path(out)
    plt = _pyplot()
    fig, axes = plt.subplots(2, 2, figsize=(9.0, 6.4))
    ax = axes[0, 0]
    names, splits = facts["names"], list(facts["per_class"])
    width = 0.8 / max(len(splits), 1)
    for k, s in enumerate(splits):
        xs = np.arange(len(names)) + (k - (len(splits) - 1) / 2) * width
        values = [facts["per_class"][s][n] for n in names]
        bars = ax.bar(xs, values, width, label=s)
        ax.bar_label(bars, fontsize=7)
    ax.set_xticks(np.arange(len(names)), names, fontsize=8)
    ax.set_title("instances per class", fontsize=9)
    ax.legend(fontsize=7)
    ax = axes[0, 1]
    ax.hist(facts["ripeness"], bins=RIPENESS_BINS, color="#d9534f", edgecolor="white")
    ax.set_title(f"ripeness (unknown: {facts['unknown_ripeness']})", fontsize=9)
    ax.set_xlabel("ripeness score", fontsize=8)
    ax = axes[1, 0]
    box = facts["box_px"]
    if box.size:
        ax.hist(box, bins=20, color="#5bc0de", edgecolor="white")
    ax.set_title("box size sqrt(w*h), pixels", fontsize=9)
    ax = axes[1, 1]
    per_image = facts["per_image"]
    top = int(per_image.max()) if per_image.size else 0
    ax.bar(np.arange(top + 1), [int((per_image == k).sum()) for k in range(top + 1)], color="#5cb85c")
    ax.set_title("instances per image", fontsize=9)
    ax.set_xlabel("instances", fontsize=8)
    for a in axes.ravel():
        a.tick_params(labelsize=7)
        a.grid(alpha=0.3)
    fig.suptitle(Path(facts["root"]).name, fontsize=8)  # the folder name: no machine-specific path in a figure
    fig.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=100)
    plt.close(fig)
    return out
