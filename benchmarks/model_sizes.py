"""Model sizes: parameters (as built and in the inference form) and GFLOPs of every registered model.

Counts, not timings: they depend on the code only. Written with the provenance of the run so the
README's size rows have an artifact:

    python benchmarks/model_sizes.py --results docs/results

SRR-Net rows: both families (``yolo11`` = the paper's, ``yolo26``), scales n/s/m, variants
det/seg/srr, 2 classes; GFLOPs at 640 px with 80 classes as well (the convention of ultralytics'
published tables; ``gflops_thop`` counts the transposed conv the way thop does). The grasp and slip
classifiers at their paper sizes.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import markdown_table, write_result  # noqa: E402


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--results", type=Path, default=None, help="write model_sizes.json/.md to this folder")
    args = parser.parse_args(argv)

    from harvest.classifiers.grasp import grasp_info
    from harvest.classifiers.slip import slip_info
    from harvest.srrnet.info import srrnet_info

    rows, data = [], {"srrnet": [], "classifiers": {}}
    for arch in ("yolo11", "yolo26"):
        for scale in ("n", "s", "m"):
            for variant in ("det", "seg", "srr"):
                two = srrnet_info(scale, variant, 2, 640, arch=arch).data
                eighty = srrnet_info(scale, variant, 80, 640, arch=arch).data
                entry = {"arch": arch, "scale": scale, "variant": variant, "params_2cls": two["params"],
                         "params_fused_2cls": two["params_fused"], "gflops_640_80cls": eighty["gflops"],
                         "gflops_thop_640_80cls": eighty["gflops_thop"]}
                data["srrnet"].append(entry)
                rows.append([arch, scale, variant, f"{two['params']:,}", f"{two['params_fused']:,}",
                             f"{eighty['gflops']:.1f}", f"{eighty['gflops_thop']:.1f}"])
                print(" ".join(str(c) for c in rows[-1]), flush=True)
    grasp, slip = grasp_info(224).data, slip_info().data
    data["classifiers"] = {"grasp": {"params": grasp["params"], "gflops_224": grasp["gflops"]},
                           "slip": {"params": slip["params"]}}
    table = markdown_table(["family", "scale", "variant", "params (2 classes)", "params fused", "GFLOPs 640 (80 cls)",
                            "GFLOPs thop-style"], rows)
    md = (table + f"\n\ngrasp (MobileNetV3-Small, 3 classes): {grasp['params']:,} parameters, "
          f"{grasp['gflops']:.3f} GFLOPs at 224; slip LSTM: {slip['params']:,} parameters. All computed.")
    print(md)
    if args.results:
        write_result(args.results, "model_sizes", data, md)


if __name__ == "__main__":
    main()
