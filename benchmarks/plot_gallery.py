"""One of each evaluation plot of a training run, for docs/plots.md and the README (issue 23).

    python benchmarks/plot_gallery.py RUN_DIR [--out docs/images/plots] [--tile 480]

``RUN_DIR`` is a ``harvest train srrnet`` run folder (or an ``eval srrnet --plots DIR`` folder plus the
run's ``labels.jpg``). Copies each plot, shrunk to at most ``--tile`` px on its longest side, into
``--out`` and draws ``overview.jpg``: the nine kinds in one 3 × 3 sheet (box PR, F1, P and R
curves, the mask PR curve, the confusion matrix, labels.jpg and the validation mosaics of labels and
predictions). Nothing is recomputed: the pictures are the run's own. ``--out`` must be a new or
empty folder unless it holds an earlier gallery (the same file names).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import cv2
import numpy as np

KINDS = ["BoxPR_curve.png", "BoxF1_curve.png", "BoxP_curve.png", "BoxR_curve.png", "MaskPR_curve.png",
         "confusion_matrix.png", "labels.jpg", "val_batch0_labels.jpg", "val_batch0_pred.jpg"]
OVERVIEW = "overview.jpg"


def shrink(image: np.ndarray, side: int) -> np.ndarray:
    scale = side / max(image.shape[:2])
    if scale >= 1:
        return image
    return cv2.resize(image, (round(image.shape[1] * scale), round(image.shape[0] * scale)),
                      interpolation=cv2.INTER_AREA)


def sheet(images: list[np.ndarray], side: int, columns: int = 3) -> np.ndarray:
    """``images`` letterboxed on white ``side`` × ``side`` tiles, ``columns`` per row."""
    tiles = []
    for image in images:
        small = shrink(image, side)
        tile = np.full((side, side, 3), 255, np.uint8)
        y, x = (side - small.shape[0]) // 2, (side - small.shape[1]) // 2
        tile[y:y + small.shape[0], x:x + small.shape[1]] = small
        tiles.append(tile)
    rows = [np.hstack(tiles[i:i + columns]) for i in range(0, len(tiles), columns)]
    return np.vstack(rows)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("run", type=Path)
    parser.add_argument("--out", type=Path, default=Path(__file__).resolve().parent.parent / "docs" / "images" / "plots")
    parser.add_argument("--tile", type=int, default=480)
    args = parser.parse_args(argv)
    missing = [k for k in KINDS if not (args.run / k).is_file()]
    if missing:
        print(f"error: {args.run}: no {', '.join(missing)}; pass a run folder of harvest train srrnet", file=sys.stderr)
        return 2
    if args.out.exists() and any(p.name not in KINDS + [OVERVIEW] for p in args.out.iterdir()):
        print(f"error: {args.out} holds other files; pass a new or empty folder", file=sys.stderr)
        return 2
    args.out.mkdir(parents=True, exist_ok=True)
    images = []
    for kind in KINDS:
        image = cv2.imread(str(args.run / kind), cv2.IMREAD_COLOR)
        images.append(image)
        small = shrink(image, args.tile * 2 if kind.startswith("val_batch") else args.tile)
        params = [cv2.IMWRITE_JPEG_QUALITY, 85] if kind.endswith(".jpg") else [cv2.IMWRITE_PNG_COMPRESSION, 9]
        cv2.imwrite(str(args.out / kind), small, params)
    cv2.imwrite(str(args.out / OVERVIEW), sheet(images, args.tile // 2 + 80), [cv2.IMWRITE_JPEG_QUALITY, 85])
    print("wrote", len(KINDS) + 1, "files to", args.out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
