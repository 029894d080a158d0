"""Synthetic data generation speed, against a named baseline in the same run.

Baseline: encoding and writing a blank JPEG of the same size (what any generator must pay).
Measured: `harvest.datasets.synth.generate` end to end (render, trace labels, encode, write).
Prints images/s for both and the ratio measured / baseline (how many blank-image writes one
generated image costs). The issue asks for >= 20 fault images/s at 640x480 on 2 cores.

    python benchmarks/datagen.py --n 60 --size 640x480 --kinds fault,grasp,snap,slip
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import cv2
import numpy as np

from harvest.datasets.synth import generate
from harvest.datasets.synth.common import parse_size, write_jpeg


def blank_images_per_second(n: int, size: tuple[int, int], folder: Path) -> float:
    """Write ``n`` blank JPEGs of ``size``; returns images/s."""
    folder.mkdir(parents=True)
    blank = np.zeros((size[1], size[0], 3), np.uint8)
    start = time.perf_counter()
    for i in range(n):
        write_jpeg(folder / f"{i:06d}.jpg", blank)
    return n / (time.perf_counter() - start)


def generated_per_second(kind: str, n: int, size: tuple[int, int], folder: Path) -> float:
    """Generate ``n`` items of ``kind`` (images; sequences for slip) into ``folder``; returns items/s."""
    start = time.perf_counter()
    generate(kind, folder, n, 0, None if kind == "slip" else size, seed=0)
    return n / (time.perf_counter() - start)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--n", type=int, default=60, help="images (slip: sequences) per measurement")
    parser.add_argument("--size", default="640x480")
    parser.add_argument("--kinds", default="fault,grasp,snap,slip")
    parser.add_argument("--threads", type=int, default=0, help="OpenCV threads (0 = OpenCV's default)")
    parser.add_argument("--results", type=Path, default=None, help="write datagen.json/.md to this folder")
    args = parser.parse_args()
    if args.threads:
        cv2.setNumThreads(args.threads)
    size = parse_size(args.size, (640, 480))
    with tempfile.TemporaryDirectory() as tmp:
        tmp_path = Path(tmp)
        generate("fault", tmp_path / "warmup", 2, 0, size)  # caches (noise bank, vignettes), imports
        baseline = blank_images_per_second(args.n, size, tmp_path / "blank")
        print(f"baseline  blank JPEG write {size[0]}x{size[1]}: {baseline:8.1f} images/s")
        rows, rates = [["blank JPEG write (baseline)", f"{baseline:.1f} images/s", "1.0"]], {"blank": baseline}
        for kind in args.kinds.split(","):
            rate = generated_per_second(kind, args.n, size, tmp_path / kind)
            unit = "sequences/s (~20 frames, 160x120 masks)" if kind == "slip" else "images/s"
            print(f"synth     {kind:5s} {size[0]}x{size[1]}: {rate:8.1f} {unit}   "
                  f"ratio synth/blank cost: {baseline / rate:5.1f}x")
            rows.append([f"synth {kind}", f"{rate:.1f} {unit}", f"{baseline / rate:.1f}"])
            rates[kind] = rate
    if args.results is not None:
        import sys

        sys.path.insert(0, str(Path(__file__).resolve().parent))
        from common import markdown_table, write_result

        write_result(args.results, "datagen", {"size": list(size), "n": args.n, "per_second": rates},
                     f"Synthetic data generation at {size[0]}x{size[1]}, {args.n} items each (measured).\n\n"
                     + markdown_table(["what", "rate", "cost vs blank write"], rows), threads=args.threads or None)


if __name__ == "__main__":
    main()
