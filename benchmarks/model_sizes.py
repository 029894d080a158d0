"""Model sizes: parameters (as built and in the inference form) and GFLOPs of every registered model.

Counts, not timings: they depend on the code only. Written with the provenance of the run so the
README's size rows have an artifact:

    python benchmarks/model_sizes.py --results docs/results

SRR-Net rows: both families (``yolo11`` = the paper's, ``yolo26``), scales n/s/m, variants
det/seg/srr, 2 classes; GFLOPs of the seg variants at 640 px with 80 classes (the convention of ultralytics'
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

    import torch

    from harvest.classifiers.grasp import grasp_info
    from harvest.classifiers.slip import slip_info
    from harvest.engine.registry import build_model
    from harvest.srrnet.info import count_parameters, inference_form, srrnet_info
    from harvest.srrnet.model import registry_name

    rows, data = [], {"srrnet": [], "classifiers": {}}
    for arch in ("yolo11", "yolo26"):
        for scale in ("n", "s", "m"):
            for variant in ("det", "seg", "srr"):
                torch.manual_seed(0)
                model = build_model(registry_name(arch, scale), num_classes=2, variant=variant)
                params = count_parameters(model)
                fused = count_parameters(inference_form(model))
                entry = {"arch": arch, "scale": scale, "variant": variant, "params_2cls": params,
                         "params_fused_2cls": fused}
                flops = ["", ""]
                if variant == "seg":  # GFLOPs as published tables give them: 640 px, 80 classes
                    info = srrnet_info(scale, variant, 80, 640, arch=arch).data
                    entry.update(gflops_640_80cls=info["gflops"], gflops_thop_640_80cls=info["gflops_thop"])
                    flops = [f"{info['gflops']:.1f}", f"{info['gflops_thop']:.1f}"]
                data["srrnet"].append(entry)
                rows.append([arch, scale, variant, f"{params:,}", f"{fused:,}", *flops])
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
