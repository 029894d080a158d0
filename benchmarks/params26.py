"""Parameter counts of the YOLO26 SRR-Net (srrnet26_*) against ultralytics' YOLO26, built the same way.

    /work/ulvenv/bin/python benchmarks/params26.py --results docs/results
    # writes docs/results/params26.json/.md; without ultralytics importable only harvest's side

Per scale (n, s, m) and variant (det, seg, srr), 2 classes: harvest's parameters as built (the
training form, with the one-to-many and semantic branches) and after fusion
(:func:`harvest.srrnet.info.inference_form`: BatchNorm folded, one-to-one head only), and
ultralytics 8.4's ``yolo26{s}.yaml`` / ``yolo26{s}-seg.yaml`` (``DetectionModel`` /
``SegmentationModel``, ``nc=2``) before and after its ``fuse()``. ultralytics has no ripeness
branch, so the srr rows have no reference. The toolkit never imports ultralytics; this script
does, optionally.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from common import markdown_table, write_result  # noqa: E402

COLUMNS = ["model", "variant", "params", "params fused", "ultralytics", "ultralytics fused", "diff", "diff fused"]


def ultralytics_counts(scale: str, variant: str) -> tuple[int, int] | None:
    """(parameters, parameters after fuse()) of ultralytics' YOLO26 at ``scale``, or None."""
    try:
        from ultralytics.nn.tasks import DetectionModel, SegmentationModel
    except ImportError:
        return None
    cls, yaml = (DetectionModel, f"yolo26{scale}.yaml") if variant == "det" else \
        (SegmentationModel, f"yolo26{scale}-seg.yaml")
    model = cls(yaml, nc=2, verbose=False)
    full = sum(p.numel() for p in model.parameters())
    model.eval().fuse(verbose=False)
    return full, sum(p.numel() for p in model.parameters())


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scales", default="n,s,m", help="comma-separated scales")
    parser.add_argument("--results", default=None, help="folder for params26.json/.md (docs/results)")
    args = parser.parse_args(argv)

    from harvest.engine.registry import build_model
    from harvest.srrnet.info import count_parameters, inference_form

    rows = []
    for scale in [s.strip() for s in args.scales.split(",") if s.strip()]:
        for variant in ("det", "seg", "srr"):
            model = build_model(f"srrnet26_{scale}", num_classes=2, variant=variant)
            ours = (count_parameters(model), count_parameters(inference_form(model)))
            ref = ultralytics_counts(scale, variant) if variant != "srr" else None
            diff = [f"{(a - b) / b:+.2%}" for a, b in zip(ours, ref)] if ref else ["", ""]
            rows.append([f"srrnet26_{scale}", variant, f"{ours[0]:,}", f"{ours[1]:,}",
                         f"{ref[0]:,}" if ref else "", f"{ref[1]:,}" if ref else "", *diff])
    table = markdown_table(COLUMNS, rows)
    print(table)
    if args.results:
        note = ("Inputs: scale, variant, 2 classes. Computed: every count (harvest: as built and after "
                "inference_form(); ultralytics 8.4: its YAML model before and after fuse()) and the differences.")
        paths = write_result(args.results, "params26", [dict(zip(COLUMNS, r)) for r in rows], f"{note}\n\n{table}")
        print(f"wrote {paths[0]} and {paths[1]}")


if __name__ == "__main__":
    main()
