"""The DDP path on CPU: torchrun, 2 processes, gloo, 2 iterations; only rank 0 writes; the sampler shards."""

from __future__ import annotations

import os
import subprocess
import sys

import pytest
import torch

from harvest.datasets.synth import generate
from harvest.srrnet.ddp import EpochSampler


def test_sampler_shards_one_permutation_per_epoch():
    shares = []
    for rank in range(3):
        sampler = EpochSampler(10, torch.Generator().manual_seed(4), start_epoch=2, rank=rank, world_size=3)
        first, second = list(sampler), list(sampler)
        assert len(first) == len(sampler) == 4
        assert {e for e, _ in first} == {2} and {e for e, _ in second} == {3}
        shares.append([i for _, i in first])
    # the ranks' shares cover the permutation (padded by wrap-around to 12 items)
    assert sorted({i for share in shares for i in share}) == list(range(10))
    assert sum(len(s) for s in shares) == 12
    # resuming: the same generator state and epoch give the same order
    gen = torch.Generator().manual_seed(4)
    state = gen.get_state()
    a = list(EpochSampler(10, gen, 5))
    gen.set_state(state)
    assert list(EpochSampler(10, gen, 5)) == a


@pytest.mark.parametrize("family", [[], ["--set", "model.arch=yolo26", "--set", "train.optimizer=musgd"]],
                         ids=["yolo11", "yolo26-musgd"])
def test_torchrun_two_processes_gloo(tmp_path, family):
    data = tmp_path / "data"
    generate("fault", data, train=8, val=2, size="96x64", seed=1)
    run = tmp_path / "run"
    env = dict(os.environ, CI="true", OMP_NUM_THREADS="1")
    # 8 images, 4 per process each; batch 4 over 2 processes → 2 per process per step → 2 iterations
    cmd = [sys.executable, "-m", "torch.distributed.run", "--standalone", "--nproc_per_node", "2",
           "-m", "harvest.cli", "train", "srrnet", "--data", str(data), "--out", str(run), "--epochs", "1",
           "--imgsz", "64", "--batch", "4", "--seed", "0", *family]
    proc = subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=300, cwd=tmp_path)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "over 2 processes" in proc.stderr and "2 steps/epoch" in proc.stderr
    ckpt = torch.load(run / "weights" / "last.pt", map_location="cpu", weights_only=True)
    assert ckpt["step"] == 2
    assert not any(k.startswith(("module.", "ddp.")) for k in ckpt["state_dict"])  # loads into a plain model
    from harvest.engine.checkpoint import build_from_checkpoint

    model = build_from_checkpoint(ckpt, run / "weights" / "last.pt")
    assert getattr(model, "end2end", False) == bool(family)
    if family:  # MuSGD's Muon buffers were all-reduced into identical steps and saved
        assert any("muon_buffer" in s for s in ckpt["optimizer"]["state"].values())
    # one row, written once by rank 0; nothing else appeared beside the run
    assert (run / "results.csv").read_text().count("\n") == 2
    assert sorted(p.name for p in tmp_path.iterdir()) == ["data", "run"]
