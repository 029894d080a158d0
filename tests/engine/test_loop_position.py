"""fit() hands the epoch (and the optimizer step) to its plug-ins, also after a resume (issue 20)."""

import pytest
import torch
from torch import nn
from torch.utils.data import DataLoader, TensorDataset

from harvest.engine.checkpoint import load_checkpoint
from harvest.engine.loop import RunSpec, fit
from harvest.engine.seed import seed_everything


class _Stop(Exception):
    pass


def _run(run_dir, seen, resume=None, stop_after=None, accumulate=1):
    gen = seed_everything(0)
    data = torch.randn(24, 4, generator=torch.Generator().manual_seed(1))
    labels = (data[:, 0] > 0).long()
    model = nn.Linear(4, 2)
    loader = DataLoader(TensorDataset(data, labels), batch_size=8, shuffle=True, generator=gen)
    optimizer = torch.optim.SGD(model.parameters(), lr=0.1)

    def train_step(m, batch, device, *, epoch, step):
        seen["train"].append((epoch, step))
        return {"loss": nn.functional.cross_entropy(m(batch[0]), batch[1])}

    def evaluate(m, device, *, epoch):
        seen["eval"].append(epoch)
        if stop_after is not None and epoch + 1 == stop_after:
            raise _Stop
        return {"fitness": float(epoch)}

    spec = RunSpec(task="toy", model_name="toy", model_kwargs={}, names=["a", "b"], config={}, data_fingerprint="x")
    return fit(model, optimizer, None, loader, train_step, evaluate, spec=spec, run_dir=run_dir,
               device=torch.device("cpu"), generator=gen, epochs=3, resume=resume, accumulate=accumulate)


def test_plugins_get_epoch_and_step(tmp_path):
    seen = {"train": [], "eval": []}
    _run(tmp_path / "a", seen)
    assert seen["eval"] == [0, 1, 2]
    assert seen["train"] == [(e, 3 * e + i) for e in range(3) for i in range(3)]  # 3 batches an epoch


def test_step_counts_optimizer_steps_with_accumulation(tmp_path):
    seen = {"train": [], "eval": []}
    _run(tmp_path / "a", seen, accumulate=3)
    assert seen["train"] == [(e, e) for e in range(3) for _ in range(3)]  # one optimizer step per epoch


def test_resumed_run_continues_the_count(tmp_path):
    seen = {"train": [], "eval": []}
    with pytest.raises(_Stop):
        _run(tmp_path / "a", seen, stop_after=2)  # killed in epoch 2's evaluation: last.pt is epoch 1
    ckpt = load_checkpoint(tmp_path / "a" / "weights" / "last.pt")
    again = {"train": [], "eval": []}
    _run(tmp_path / "a", again, resume=ckpt)
    assert again["eval"] == [1, 2]
    assert again["train"][0] == (1, 3)
