"""harvest's task-aligned assigner against ultralytics' on random cases (runs in the ultralytics venv).

    /work/ulvenv/bin/python benchmarks/assigner_parity.py --cases 200 --out docs/results

Each case: 2 images × 4 GTs (one padding slot, sides 6–66 px, some below the 16 px floor) on a
16×16 anchor grid (stride 8); every anchor predicts a jittered copy of a random GT and scores in
[0.05, 0.95], so (nearly) every candidate has a positive alignment metric — the regime where both
assigners are defined the same way (harvest never makes a zero-metric anchor positive, ultralytics
may, depending on ``torch.topk``'s tie order; see ``harvest/srrnet/assign.py``). Settings compared:
YOLO's one-to-many (top-k 10) and YOLO26's one-to-one (top-k 7 then 1), ultralytics' 16 px floor on
both sides; and, as a check that the comparison can fail, harvest with plain IoU. Inputs: the seed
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

from harvest.srrnet.assign import task_aligned_assign  # noqa: E402

SETTINGS = (("one-to-many (top-k 10)", 10, None, "ciou"), ("one-to-one (top-k 7, then 1)", 7, 1, "ciou"),
            ("harvest with plain IoU (must differ)", 10, None, "iou"))


def random_case(generator: torch.Generator):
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
    scores = torch.rand(b, a, c, generator=generator) * 0.9 + 0.05
    return scores, pred, points, labels, gt, valid


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--cases", type=int, default=200)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", default=None, help="folder for assigner_parity.json/.md (default: print only)")
    args = parser.parse_args()
    try:
        import ultralytics
        from ultralytics.utils.tal import TaskAlignedAssigner
    except ImportError:
        raise SystemExit("error: ultralytics is not installed in this interpreter; run it with /work/ulvenv/bin/python")
    generator = torch.Generator().manual_seed(args.seed)
    cases = [random_case(generator) for _ in range(args.cases)]
    rows = []
    for name, topk, topk2, overlap in SETTINGS:
        same_fg = same_gt = zero_target = 0
        worst = 0.0
        ul = TaskAlignedAssigner(topk=topk, num_classes=3, alpha=0.5, beta=6.0, stride=[8, 16, 32], topk2=topk2)
        for scores, pred, points, labels, gt, valid in cases:
            _, _, ul_scores, ul_fg, ul_gt = ul(scores, pred, points, labels[..., None].float(), gt,
                                               valid[..., None].float())
            ours = task_aligned_assign(scores, pred, points, labels, gt, valid, topk=topk, topk2=topk2,
                                       min_box_side=16.0, overlap=overlap)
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
