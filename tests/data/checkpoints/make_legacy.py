"""Writes the committed pre-refactor checkpoints (issue 20) — kept to show how they were made.

Run once with the code of commit 933060d (before the family refactor):

    .venv/bin/python tests/data/checkpoints/make_legacy.py

Each ``srrnet{,26}_n_srr.pt.xz`` is a ``best.pt``-layout checkpoint (engine.loop's own writer) of a
freshly initialised SRR-Net n srr (2 classes, seed 0) whose weights are rounded to 16 levels per
tensor so the file compresses to about a megabyte; ``*.expected.pt`` holds the forward outputs of
the fused model on a fixed 64 px input, as that code computed them, and ``*.predict.pt`` the Predictor's detections (conf 0) on a fixed
48×64 image.
"""

import lzma
import sys
from pathlib import Path

import numpy as np
import torch

from harvest.engine.checkpoint import _check_plain, build_from_checkpoint
from harvest.engine.config import load_config
from harvest.engine.loop import RunSpec, _checkpoint, best_checkpoint
from harvest.engine.registry import build_model
from harvest.srrnet.model import model_spec
from harvest.srrnet.predict import Predictor

HERE = Path(__file__).parent


def quantise(t: torch.Tensor) -> torch.Tensor:
    if not t.is_floating_point() or t.numel() < 16:
        return t
    top = float(t.abs().max())
    if top == 0:
        return t
    step = top / 7.0
    return (torch.round(t / step) * step).to(t.dtype)


def main() -> None:
    for arch in ("yolo11", "yolo26"):
        cfg = load_config("srrnet", [f"model.arch={arch}"])
        name, kwargs = model_spec(cfg["model"], 2)
        torch.manual_seed(0)
        net = build_model(name, **kwargs)
        net.load_state_dict({k: quantise(v) for k, v in net.state_dict().items()})
        spec = RunSpec(task="srrnet", model_name=name, model_kwargs=kwargs, names=["strawberry", "hand"],
                       config=cfg, data_fingerprint="0" * 16, extra={"data": "data.yaml", "imgsz": 64})
        opt = torch.optim.SGD(net.parameters(), lr=0.01)
        ckpt = best_checkpoint(_checkpoint(spec, net, opt, None, None, None, epoch=1, epochs=1, step=1,
                                           best_fitness=0.5, generator=torch.Generator().manual_seed(0),
                                           bad_steps_total=0))
        ckpt["rng"] = None  # the RNG states are large and irrelevant to loading
        _check_plain(ckpt)
        raw = HERE / f"{name}_srr.pt"
        torch.save(ckpt, raw)
        model = build_from_checkpoint(torch.load(raw, weights_only=True), raw).fuse()
        image = torch.linspace(0, 1, 3 * 64 * 64).reshape(1, 3, 64, 64)
        with torch.no_grad():
            out = model(image)
        torch.save({k: v.contiguous() for k, v in out.items()}, HERE / f"{name}_srr.expected.pt")
        predictor = Predictor.from_checkpoint(raw, imgsz=64, conf=0.0)
        det = predictor((np.arange(48 * 64 * 3) % 251).astype(np.uint8).reshape(48, 64, 3))
        torch.save({"boxes": torch.from_numpy(det.boxes), "scores": torch.from_numpy(det.scores),
                    "classes": torch.from_numpy(det.classes)}, HERE / f"{name}_srr.predict.pt")
        (HERE / f"{name}_srr.pt.xz").write_bytes(lzma.compress(raw.read_bytes(), preset=9))
        raw.unlink()
        print(name, (HERE / f"{name}_srr.pt.xz").stat().st_size, file=sys.stderr)


if __name__ == "__main__":
    main()
