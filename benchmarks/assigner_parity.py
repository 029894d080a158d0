"""harvest's task-aligned assigner against ultralytics' on random cases (runs in the ultralytics venv).

    /work/ulvenv/bin/python benchmarks/assigner_parity.py --cases 200 --out docs/results

Each case: 2 images × 4 GTs (one padding slot, sides 6–66 px, some below the 16 px floor) on a
16×16 anchor grid (stride 8); every anchor predicts a jittered copy of a random GT and scores in
[0.05, 0.95], so (nearly) every candidate has a positive alignment metric — the regime where both
assigners are defined the same way (harvest never makes a zero-metric anchor positive, ultralytics
may, depending on ``torch.topk``'s tie order; see ``harvest/srrnet/assign.py``). Settings compared:
YOLO's one-to-many (top-k 10) and YOLO26's one-to-one (top-k 7 then 1), ultralytics' 16 px floor on
both sides; the same two with YOLO26-seg's mask-aware overlap (random prototypes and coefficients,
GT masks = the box minus a corner; ultralytics' ``SegTaskAlignedAssigner``), once with free boxes and
once with every box on the 4 px prototype grid; and, as a check that the comparison can fail,
harvest with plain IoU. With free boxes the mask-aware rows differ by construction: to crop a
predicted mask to its box, harvest keeps the prototype pixels whose *centre* lies in the box (as
its mask loss and inference do), ultralytics those whose index ``r`` satisfies ``x1 <= r < x2`` — a
half-pixel shift that moves a boundary row of thin boxes (half a prototype pixel is 2 input px).
On the grid the two conventions coincide, and so do the assigners. Inputs: the seed
and the number of cases; the counts are computed. The toolkit never imports ultralytics; this
script does, in its own venv.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import common  # noqa: E402  (puts this checkout on sys.path)

import torch  # noqa: E402

from harvest.srrnet.assign import MaskInputs, task_aligned_assign  # noqa: E402

# (name, topk, topk2, overlap, mask-aware)
SETTINGS = (("one-to-many (top-k 10)", 10, None, "ciou", False),
            ("one-to-one (top-k 7, then 1)", 7, 1, "ciou", False),
            ("YOLO26-seg mask-aware, one-to-many (top-k 10)", 10, None, "ciou", True),
            ("YOLO26-seg mask-aware, one-to-one (top-k 7, then 1)", 7, 1, "ciou", True),
            ("YOLO26-seg mask-aware, top-k 10, boxes on the prototype grid", 10, None, "ciou", "snap"),
            ("YOLO26-seg mask-aware, top-k 7 then 1, boxes on the prototype grid", 7, 1, "ciou", "snap"),
            ("harvest with plain IoU (must differ)", 10, None, "iou", False))
PROTO = 32  # prototype side for the 128 px input (stride 4)


def random_case(generator: torch.Generator, snap: bool = False):
    """One case; ``snap`` rounds every box to the 4 px prototype grid (see the module docstring)."""
    b, m, c, n = 2, 4, 3, 16
    ys, xs = torch.meshgrid(torch.arange(n) + 0.5, torch.arange(n) + 0.5, indexing="ij")
    points = torch.stack((xs, ys), -1).reshape(-1, 2) * 8.0
    a = points.shape[0]
    centre = torch.rand(b, m, 2, generator=generator) * 90 + 19
    wh = torch.rand(b, m, 2, generator=generator) * 60 + 6
    gt = torch.cat((centre - wh / 2, centre + wh / 2), -1)
    labels = torch.randint(0, c, (b, m), generator=generator)
    valid = torch.ones(b, m, dtype=torch.bool)
    valid[1, 3] = False
    gt = gt * valid[..., None]
    pick = torch.randint(0, m, (b, a), generator=generator)
    pred = gt.gather(1, pick[..., None].expand(b, a, 4)) + torch.randn(b, a, 4, generator=generator) * 3
    pred[..., 2:] = torch.maximum(pred[..., 2:], pred[..., :2] + 1)
    if snap:
        gt = (gt / 4).round() * 4
        gt[..., 2:] = torch.maximum(gt[..., 2:], gt[..., :2] + 4) * valid[..., None]
        pred = (pred / 4).round() * 4
        pred[..., 2:] = torch.maximum(pred[..., 2:], pred[..., :2] + 4)
    scores = torch.rand(b, a, c, generator=generator) * 0.9 + 0.05
    # masks: 4 random prototypes, coefficients, and GT masks = the GT box at prototype resolution
    # minus a random corner, so predicted-mask IoUs spread over (0, 1)
    protos = torch.randn(b, 4, PROTO, PROTO, generator=generator)
    coeffs = torch.randn(b, a, 4, generator=generator)
    cols = torch.arange(PROTO)[None, None, None, :] + 0.5
    rows = torch.arange(PROTO)[None, None, :, None] + 0.5
    box = (gt / 4)[..., None, None]
    gt_masks = (cols >= box[:, :, 0]) & (cols < box[:, :, 2]) & (rows >= box[:, :, 1]) & (rows < box[:, :, 3])
    cut = (gt[..., :2] + gt[..., 2:]) / 8  # the box centre in prototype pixels
    gt_masks &= ~((cols < cut[..., 0, None, None]) & (rows < cut[..., 1, None, None]))
    gt_masks &= valid[..., None, None]
    return scores, pred, points, labels, gt, valid, (coeffs, protos, gt_masks)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--cases", type=int, default=200)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", default=None, help="folder for assigner_parity.json/.md (default: print only)")
    args = parser.parse_args()
    try:
        import ultralytics
        from ultralytics.utils.tal import SegTaskAlignedAssigner, TaskAlignedAssigner
    except ImportError:
        raise SystemExit("error: ultralytics is not installed in this interpreter; run it with /work/ulvenv/bin/python")
    generator = torch.Generator().manual_seed(args.seed)
    cases = [random_case(generator) for _ in range(args.cases)]
    snapped = [random_case(generator, snap=True) for _ in range(args.cases)]
    rows = []
    for name, topk, topk2, overlap, mask_aware in SETTINGS:
        same_fg = same_gt = zero_target = 0
        worst = 0.0
        kind = SegTaskAlignedAssigner if mask_aware else TaskAlignedAssigner
        ul = kind(topk=topk, num_classes=3, alpha=0.5, beta=6.0, stride=[8, 16, 32], topk2=topk2)
        for scores, pred, points, labels, gt, valid, (coeffs, protos, gt_masks) in \
                (snapped if mask_aware == "snap" else cases):
            extra = {"pd_coef": coeffs, "mask_scale": torch.full((2, 1), PROTO / 128.0), "proto": protos,
                     "gt_masks": gt_masks} if mask_aware else {}
            _, _, ul_scores, ul_fg, ul_gt = ul(scores, pred, points, labels[..., None].float(), gt,
                                               valid[..., None].float(), **extra)
            masks = MaskInputs(coeffs, protos, gt_masks, PROTO / 128.0) if mask_aware else None
            ours = task_aligned_assign(scores, pred, points, labels, gt, valid, topk=topk, topk2=topk2,
                                       min_box_side=16.0, overlap=overlap, masks=masks)
            # ultralytics also marks some zero-metric candidates positive (zero soft target): set apart
            ul_weighted = ul_fg & (ul_scores.sum(-1) > 0)
            zero_target += int((ul_fg & ~ul_weighted).sum())
            same_fg += bool((ours.fg_mask == ul_weighted).all())
            same_gt += bool(((ours.gt_index == ul_gt) | ~ul_weighted).all())
            worst = max(worst, float((ours.scores - ul_scores).abs().max()))
        rows.append({"setting": name, "cases": args.cases, "same_positives": same_fg, "same_gt": same_gt,
                     "ultralytics_zero_target_positives": zero_target, "max_score_diff": worst})
    lines = [f"Inputs: {args.cases} random cases (seed {args.seed}), ultralytics {ultralytics.__version__}; "
             "counts computed.", "",
             "| setting | cases | identical positives (ultralytics': those with a soft target > 0) "
             "| identical GT per positive | ultralytics' extra zero-target positives (all cases) "
             "| max abs. soft-target difference |",
             "|---|---|---|---|---|---|"]
    lines += [f"| {r['setting']} | {r['cases']} | {r['same_positives']} | {r['same_gt']} "
              f"| {r['ultralytics_zero_target_positives']} | {r['max_score_diff']:.1e} |" for r in rows]
    markdown = "\n".join(lines)
    print(markdown)
    if args.out:
        print("wrote", *common.write_result(args.out, "assigner_parity", rows, markdown, threads=torch.get_num_threads()))


if __name__ == "__main__":
    main()
