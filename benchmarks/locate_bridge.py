"""Per-frame cost of the RGB-D bridge of ``harvest locate``, the model excluded (issue 22).

    python benchmarks/locate_bridge.py [--size 640x480] [--frames 12] [--rounds 15]

What one frame costs between the detector's output and the decision (harvest/runtime/locate.py):
ripe-fruit + gripper tracking (ByteTrack-style), the 3-D point of every instance (centroid, erosion,
median depth, deprojection, hand–eye) and the compensation decision. The detections are the label
polygons of synthetic RGB-D frames (``harvest data synth fault --depth --approach``), rasterised
once beforehand, so no model and no file reading is timed. Also timed alone: the tracker step and the
points. Timings interleaved, median over rounds (benchmarks/common.py). Baseline for the ratio: the
30 fps camera's frame period (33.3 ms): ``share of a frame`` = bridge time / 33.3 ms.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from common import machine_lines, markdown_table, measure_interleaved, write_result  # noqa: E402

FRAME_PERIOD_MS = 1000.0 / 30


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--size", default="640x480")
    parser.add_argument("--frames", type=int, default=12, help="frames of the sequence cycled over (2 sequences)")
    parser.add_argument("--rounds", type=int, default=15)
    parser.add_argument("--out", default=str(Path(__file__).resolve().parent.parent / "docs" / "results"))
    args = parser.parse_args(argv)

    import cv2
    import numpy as np

    from harvest.datasets.synth import generate
    from harvest.datasets.yolo import list_images, load_data_yaml
    from harvest.locate import label_detections
    from harvest.runtime.camera import load_camera
    from harvest.runtime.locate import Locator
    from harvest.runtime.points import instance_point
    from harvest.runtime.tracker import ByteTracker

    with tempfile.TemporaryDirectory() as tmp:
        data = Path(tmp) / "rgbd"
        generate("fault", data, train=0, val=1, size=args.size, seed=0, depth=True, approach=max(1, args.frames // 6))
        spec = load_data_yaml(data)
        images = list_images(spec, "test")[: args.frames]
        camera = load_camera(data / "camera.yaml")
        frames = []
        for path in images:
            depth = cv2.imread(str(data / "depth" / "test" / f"{path.stem}.png"), cv2.IMREAD_UNCHANGED)
            frames.append((label_detections(path, spec.names, depth.shape), depth))
    state = {"i": 0, "locator": Locator(camera), "tracker": ByteTracker()}

    def next_frame():
        det, depth = frames[state["i"] % len(frames)]
        state["i"] += 1
        return det, depth

    def bridge():
        det, depth = next_frame()
        state["locator"].step(det, depth)

    def tracker_only():
        det, _ = next_frame()
        state["tracker"].update(det.boxes, det.scores)

    def points_only():
        det, depth = next_frame()
        for i in range(len(det)):
            instance_point(camera, depth, det.masks[i], det.boxes[i])

    timings = measure_interleaved({"bridge (tracker + points + decision)": bridge, "tracker step alone": tracker_only,
                                   "points alone": points_only}, rounds=args.rounds)
    instances = float(np.mean([len(d) for d, _ in frames]))
    rows = [[name, round(t.median_ms, 3), t.spread(), round(t.median_ms / FRAME_PERIOD_MS, 4)] for name, t in timings.items()]
    md = "\n".join([
        f"Synthetic RGB-D frames {args.size}, {len(frames)} frames cycled, {instances:.1f} instances per frame "
        "(label polygons as detections; model and file reading excluded).", "",
        markdown_table(["part", "median ms / frame", "p10-p90 ms", "share of a 30 fps frame"], rows), "",
        *machine_lines(), "", f"command: python benchmarks/locate_bridge.py --size {args.size} --frames {args.frames} "
        f"--rounds {args.rounds}"])
    data_out = {"size": args.size, "frames": len(frames), "instances_per_frame": instances,
                "frame_period_ms": FRAME_PERIOD_MS,
                "timings_ms": {name: {"median": t.median_ms, "p10": t.p10_ms, "p90": t.p90_ms, "rounds": t.rounds}
                               for name, t in timings.items()}}
    paths = write_result(args.out, "locate_bridge", data_out, md)
    print(md)
    print("wrote", *paths)
    return 0


if __name__ == "__main__":
    sys.exit(main())
