"""What the assigner's small-box floor (``loss.min_box_side``) changes on a dataset, without training.

    python benchmarks/assigner_floor.py DATA --imgsz 640 256 --out docs/results
    python benchmarks/assigner_floor.py --synth 120 160 0 --imgsz 160 --out docs/results --name assigner_floor_160

``--synth TRAIN SIZE SEED`` first generates synthetic FaultData (``harvest data synth fault --train
TRAIN --val 1 --size SIZE --seed SEED``) into a temporary folder and measures that.

For every instance of the train split, letterboxed to each ``--imgsz`` as training sees it (no
augmentation), this counts the anchors (strides 8/16/32) whose centres lie strictly inside the box —
the candidates the task-aligned assigner may make positive — with the floor off and with GT sides
below ``--side`` px widened to it (ultralytics 8.4's rule, on for yolo26). A box with no candidate
is never learnt. Inputs: the dataset and the sizes; everything in the table is computed. The
accuracy effect needs a training comparison (the lead's runs), not this count.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import common  # noqa: E402,F401  (puts this checkout on sys.path)

import torch  # noqa: E402

from harvest.datasets.seg_dataset import YoloSegDataset  # noqa: E402
from harvest.srrnet.assign import anchors_in_boxes  # noqa: E402
from harvest.srrnet.ops import make_anchors  # noqa: E402


def count_candidates(boxes: torch.Tensor, imgsz: int, side: float) -> torch.Tensor:
    """(N, 4) xyxy px boxes at input size ``imgsz`` → (N,) candidate anchors per box."""
    points, stride = make_anchors((imgsz, imgsz))
    if boxes.numel() == 0:
        return torch.zeros(0, dtype=torch.long)
    return anchors_in_boxes(points * stride, boxes[None], min_side=side)[0].sum(-1)


def measure(data: str, imgsz: int, side: float) -> dict:
    dataset = YoloSegDataset(data, "train", imgsz, augment=False, verbose=False)
    boxes = torch.cat([torch.as_tensor(dataset[i].boxes, dtype=torch.float32).reshape(-1, 4)
                       for i in range(len(dataset))])
    wh = boxes[:, 2:] - boxes[:, :2]
    small = (wh < side).any(-1)
    off, on = count_candidates(boxes, imgsz, 0.0), count_candidates(boxes, imgsz, side)
    return {"imgsz": imgsz, "images": len(dataset), "instances": int(boxes.shape[0]),
            "small": int(small.sum()), "min_side_px": float(wh.min()) if boxes.numel() else None,
            "no_candidate_off": int((off == 0).sum()), "no_candidate_on": int((on == 0).sum()),
            "below_10_off": int((off < 10).sum()), "below_10_on": int((on < 10).sum()),
            "small_mean_candidates_off": float(off[small].float().mean()) if small.any() else None,
            "small_mean_candidates_on": float(on[small].float().mean()) if small.any() else None,
            "changed": int((on != off).sum())}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("data", nargs="?", help="dataset YAML or folder (FaultData layout)")
    parser.add_argument("--synth", nargs=3, type=int, metavar=("TRAIN", "SIZE", "SEED"),
                        help="measure freshly generated synthetic FaultData instead of DATA")
    parser.add_argument("--name", default="assigner_floor", help="artifact name in --out")
    parser.add_argument("--imgsz", type=int, nargs="+", default=[640, 256])
    parser.add_argument("--side", type=float, default=16.0, help="floor in px (ultralytics 8.4: 16)")
    parser.add_argument("--out", default=None, help="folder for assigner_floor.json/.md (default: print only)")
    args = parser.parse_args()
    if (args.data is None) == (args.synth is None):
        parser.error("give DATA or --synth TRAIN SIZE SEED")
    with tempfile.TemporaryDirectory() as tmp:
        data, label = args.data, f"`{args.data}`"
        if args.synth:
            from harvest.datasets.synth import generate

            train, size, seed = args.synth
            data, label = Path(tmp) / "fault", f"synthetic FaultData (--train {train} --size {size} --seed {seed})"
            generate("fault", data, train=train, val=1, size=str(size), seed=seed)
        rows = [measure(data, s, args.side) for s in args.imgsz]
    lines = [f"Inputs: {label} (train split), sizes {args.imgsz}, floor {args.side:g} px. "
             "All other columns are computed.", "",
             "| imgsz | instances | with a side < floor | no candidate (off / on) | < 10 candidates (off / on) "
             "| mean candidates of the small ones (off / on) | boxes whose candidates change |",
             "|---|---|---|---|---|---|---|"]
    for r in rows:
        mean = (f"{r['small_mean_candidates_off']:.1f} / {r['small_mean_candidates_on']:.1f}"
                if r["small"] else "–")
        lines.append(f"| {r['imgsz']} | {r['instances']} | {r['small']} | {r['no_candidate_off']} / "
                     f"{r['no_candidate_on']} | {r['below_10_off']} / {r['below_10_on']} | {mean} | {r['changed']} |")
    markdown = "\n".join(lines)
    print(markdown)
    if args.out:
        paths = common.write_result(args.out, args.name, {"side_px": args.side, "data": label, "rows": rows},
                                    markdown, threads=torch.get_num_threads())
        print("wrote", *paths)


if __name__ == "__main__":
    main()
