"""Per-frame decision latency of the runtime's two perception paths, eager vs TorchScript (SPEC §4, §5).

    python benchmarks/decision_latency.py --threads 2
    python benchmarks/decision_latency.py --grasp-weights G.pt --snap-weights N.pt --slip-weights S.pt

What one frame costs, from a 640×480 uint8 RGB micro-camera frame to the monitor's decision:

- grasp path: frame → resize + normalise into the preallocated input → MobileNetV3-Small →
  softmax → ``GraspMonitor.update`` (the two-consecutive rule);
- slip path: frame → letterbox into the preallocated input → SRR-Net (fused, box decoding
  inside) → NMS → masks → the 7 features → LSTM window of 5 → softmax → ``SlipMonitor.update``;
  the SRR-Net-features and the LSTM steps are also timed alone.

Both as the runtime runs them (``harvest.export.adapters``), once with the eager modules and
once with TorchScript (``torch.jit.trace`` of the very modules ``harvest export`` traces),
interleaved (benchmarks/common.py). The baseline is eager: ratios below 1 mean TorchScript is
faster. Without weights, freshly initialised models are timed (latency does not depend on weight
values, except through the number of SRR-Net detections: an untrained model detects nothing at
conf 0.25, so its slip path skips mask assembly; pass trained --snap-weights or --conf 0 to
include it — the detections per frame are printed).
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import warnings
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from common import write_result, add_omp_wait_option, apply_omp_wait, machine_lines, markdown_table, measure_interleaved, set_threads  # noqa: E402


def _random_checkpoint(path: Path, task: str, imgsz: int | None) -> Path:
    """Fresh-weight checkpoint; the SRR-Net one has SnapData's classes (strawberry, background)."""
    import torch

    from harvest.engine.checkpoint import FORMAT, FORMAT_VERSION, save_checkpoint
    from harvest.engine.registry import build_model

    name, kwargs, names = {
        "srrnet": ("srrnet_n", {"num_classes": 2, "variant": "srr"}, ["strawberry", "background"]),
        "grasp": ("grasp_mobilenet_v3_small", {"num_classes": 3}, ["ripe", "empty", "unripe"]),
        "slip": ("slip_lstm", {}, ["normal", "slipping", "slipped"]),
    }[task]
    torch.manual_seed(0)
    model = build_model(name, **kwargs)
    extra = {"mean": [0.0] * 7, "std": [1.0] * 7, "window": 5} if task == "slip" else {}
    if imgsz:
        extra["imgsz"] = int(imgsz)
    config = {"train": {"imgsz": int(imgsz)}} if imgsz else {}
    return save_checkpoint({"format": FORMAT, "format_version": FORMAT_VERSION, "task": task, "model": name,
                            "model_kwargs": kwargs, "names": names, "state_dict": model.state_dict(), "ema": None,
                            "epoch": 0, "config": config, "extra": extra}, path)


def _trace(module, example):
    import torch

    with warnings.catch_warnings(), torch.no_grad():
        warnings.simplefilter("ignore")
        return torch.jit.trace(module, (example,), check_trace=False).eval()


def _frames(count: int, seed: int = 0):
    """(grasp frames, snap-off frames): synthetic 640×480 micro-camera frames."""
    import numpy as np

    from harvest.datasets.synth import render_grasp_frame, render_snap_episode, simulate_episode

    rng = np.random.default_rng(seed)
    grasp = [render_grasp_frame(i % 3, rng, (640, 480)) for i in range(count)]
    episode = simulate_episode(rng, "slip", max(count, 8))
    snap = [image for image, _, _ in render_snap_episode(episode, (640, 480), rng)]
    return grasp, snap


def build_paths(grasp_ckpt: Path, snap_ckpt: Path, slip_ckpt: Path, conf: float | None) -> dict:
    """{"eager" | "torchscript": (GraspClassifier, SnapFeatures, SlipPredictor)} on the same weights."""
    import torch

    from harvest.export.adapters import GraspClassifier, SnapFeatures, _Logits, load_model
    from harvest.classifiers.slip import SlipPredictor
    from harvest.export.wrappers import LogitsExport

    grasp, snap, slip = load_model(grasp_ckpt, "grasp"), load_model(snap_ckpt, "srrnet"), load_model(slip_ckpt, "slip")
    for loaded in (grasp, snap, slip):
        if loaded.kind != "eager":
            raise SystemExit(f"{loaded.path}: pass harvest checkpoints (the eager baseline is built from them)")
    conf = snap.info["conf"] if conf is None else conf
    traced = {
        "grasp": _trace(LogitsExport(grasp.module).eval(), torch.zeros(1, 3, grasp.imgsz, grasp.imgsz)),
        "snap": _trace(snap.module, torch.zeros(1, 3, snap.imgsz, snap.imgsz)),
        "slip": _trace(LogitsExport(slip.module).eval(), torch.zeros(1, slip.info["window"], 7)),
    }
    out = {}
    for kind, g, s, l in (("eager", grasp.module, snap.module, slip.module),
                          ("torchscript", traced["grasp"], traced["snap"], traced["slip"])):
        out[kind] = (GraspClassifier(g, grasp.imgsz),
                     SnapFeatures(s, snap.imgsz, snap.names, conf=conf, iou=snap.info["iou"]),
                     SlipPredictor(_Logits(l), slip.info["mean"], slip.info["std"], slip.info["window"]))
    return out


def candidates(paths: dict, grasp_frames: list, snap_frames: list) -> tuple[dict, dict]:
    """name → zero-argument callable processing the next frame; and the SnapFeatures per kind."""
    import numpy as np

    from harvest.runtime.monitors import GraspMonitor, SlipMonitor

    out, extractors = {}, {}
    for kind, (grasp, snap, slip) in paths.items():
        state = {"g": 0, "s": 0, "grasp_monitor": GraspMonitor(2), "slip_monitor": SlipMonitor(2)}
        slip.reset()
        for image in snap_frames[:slip.window]:  # a full window, so every timed push runs the LSTM
            slip.push(snap(image))
        features = np.array(snap(snap_frames[0]))

        def grasp_step(grasp=grasp, state=state):
            image = grasp_frames[state["g"] % len(grasp_frames)]
            state["g"] += 1
            monitor = state["grasp_monitor"]
            monitor.update(grasp(image))
            if monitor.aborted:  # a latched decision would make the rule free: start a new cycle
                state["grasp_monitor"] = GraspMonitor(2)

        def slip_step(snap=snap, slip=slip, state=state):
            image = snap_frames[state["s"] % len(snap_frames)]
            state["s"] += 1
            monitor = state["slip_monitor"]
            monitor.update(slip.push(snap(image)))
            if monitor.decision != "watching":
                state["slip_monitor"] = SlipMonitor(2)

        def features_step(snap=snap, state=state):
            snap(snap_frames[state["s"] % len(snap_frames)])
            state["s"] += 1

        out[f"grasp path/{kind}"] = grasp_step
        out[f"slip path/{kind}"] = slip_step
        out[f"  SRR-Net features/{kind}"] = features_step
        out[f"  LSTM window/{kind}"] = (lambda slip=slip, f=features: slip.push(f))
        extractors[kind] = snap
    return out, extractors


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--threads", type=int, default=2, help="torch intra-op threads (the robot PC: 2)")
    parser.add_argument("--grasp-weights", type=Path, help="grasp checkpoint (default: fresh weights)")
    parser.add_argument("--snap-weights", type=Path, help="SnapData SRR-Net checkpoint (default: fresh weights)")
    parser.add_argument("--slip-weights", type=Path, help="slip LSTM checkpoint (default: fresh weights)")
    parser.add_argument("--grasp-imgsz", type=int, default=224, help="grasp input side without --grasp-weights")
    parser.add_argument("--snap-imgsz", type=int, default=640, help="SRR-Net input side without --snap-weights")
    parser.add_argument("--conf", type=float, help="SRR-Net detection threshold (default: the model's, 0.25)")
    parser.add_argument("--rounds", type=int, default=15, help="timed rounds per candidate (median reported)")
    parser.add_argument("--warmup", type=int, default=3, help="untimed calls per candidate first")
    parser.add_argument("--frames", type=int, default=8, help="distinct frames cycled through per path")
    parser.add_argument("--quick", action="store_true", help="SRR-Net at 320, grasp at 128, 5 rounds")
    parser.add_argument("--results", type=Path, default=None, help="write decision_latency.json/.md to this folder")
    add_omp_wait_option(parser)
    args = parser.parse_args(argv)
    if args.quick:
        args.snap_imgsz, args.grasp_imgsz, args.rounds = 320, 128, 5
    apply_omp_wait(args.omp_wait)
    set_threads(args.threads)

    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        grasp = args.grasp_weights or _random_checkpoint(folder / "grasp.pt", "grasp", args.grasp_imgsz)
        snap = args.snap_weights or _random_checkpoint(folder / "snap.pt", "srrnet", args.snap_imgsz)
        slip = args.slip_weights or _random_checkpoint(folder / "slip.pt", "slip", None)
        paths = build_paths(grasp, snap, slip, args.conf)
    grasp_frames, snap_frames = _frames(args.frames)
    fns, extractors = candidates(paths, grasp_frames, snap_frames)
    timings = measure_interleaved(fns, rounds=args.rounds, warmup=args.warmup)

    rows = []
    for name in dict.fromkeys(n.rsplit("/", 1)[0] for n in fns):
        eager, script = timings[f"{name}/eager"], timings[f"{name}/torchscript"]
        rows.append([name, f"{eager.median_ms:.2f} ({eager.spread()})", f"{script.median_ms:.2f} ({script.spread()})",
                     f"{script.median_ms / eager.median_ms:.2f}"])
    grasp_c, snap_c, _ = paths["eager"]
    print("Per-frame decision latency, ms (median, 10th-90th percentile), batch 1, 640x480 frames")
    for line in machine_lines(args.threads):
        print(line)
    print(f"grasp {'weights ' + str(args.grasp_weights) if args.grasp_weights else 'fresh weights'}, imgsz "
          f"{grasp_c.imgsz}; SRR-Net {'weights ' + str(args.snap_weights) if args.snap_weights else 'fresh weights'}, "
          f"imgsz {snap_c.imgsz}, conf {snap_c.conf:g}, detections on the last frame: "
          + ", ".join(f"{k} {e.detections}" for k, e in extractors.items()))
    print()
    print(markdown_table(["path", "eager ms", "TorchScript ms", "ratio TorchScript / eager"], rows))
    ratios = {}
    for name in ("grasp path", "slip path"):
        ratios[name] = timings[f"{name}/torchscript"].median_ms / timings[f"{name}/eager"].median_ms
        print(f"ratio {name} torchscript / eager: {ratios[name]:.2f}")
    if args.results is not None:
        table = markdown_table(["path", "eager ms", "TorchScript ms", "ratio TorchScript / eager"], rows)
        write_result(args.results, "decision_latency",
                     {"grasp_imgsz": grasp_c.imgsz, "snap_imgsz": snap_c.imgsz, "ratios": ratios,
                      "timings_ms": {k: vars(v) for k, v in timings.items()}},
                     "Per-frame decision latency, ms (median, 10th-90th percentile), batch 1, 640x480 frames; "
                     f"grasp imgsz {grasp_c.imgsz}, SRR-Net imgsz {snap_c.imgsz}. All columns measured.\n\n" + table,
                     threads=args.threads)


if __name__ == "__main__":
    main()
