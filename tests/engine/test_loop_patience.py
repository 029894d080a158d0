"""train.patience early stopping and a best.pt without optimizer state (issue 23), on a toy model."""

from __future__ import annotations

import pytest
import torch
from torch import nn
from torch.utils.data import DataLoader, TensorDataset

from harvest.engine.checkpoint import load_checkpoint
from harvest.engine.loop import RunSpec, check_resume, fit
from harvest.engine.run import read_results
from harvest.engine.schedule import build_scheduler
from harvest.engine.seed import seed_everything
from harvest.errors import HarvestError

EPOCHS = 7
FITNESS = [0.5, 0.7, 0.6, 0.65, 0.7, 0.9, 0.95]  # best at epoch 2; epoch 5 only ties it


class _Stop(Exception):
    pass


def _run(run_dir, patience, resume=None, stop_after=None, fitness=FITNESS):
    gen = seed_everything(0)
    data = torch.randn(32, 6, generator=torch.Generator().manual_seed(1))
    labels = (data[:, 0] > 0).long()
    model = nn.Sequential(nn.Linear(6, 8), nn.ReLU(), nn.Linear(8, 2))
    loader = DataLoader(TensorDataset(data, labels), batch_size=8, shuffle=True, generator=gen)
    optimizer = torch.optim.SGD(model.parameters(), lr=0.05, momentum=0.9)
    scheduler = build_scheduler(optimizer, total_steps=EPOCHS * len(loader), warmup_steps=2)
    spec = RunSpec(task="toy", model_name="toy_mlp", model_kwargs={}, names=["a", "b"],
                   config={"train": {"patience": patience}}, data_fingerprint="abc")

    def step(m, batch, device):
        return {"loss": nn.functional.cross_entropy(m(batch[0]), batch[1])}

    def evaluate(m, device):  # scripted by epoch: rows of finished epochs = the epoch being evaluated
        return {"fitness": fitness[len(read_results(run_dir))]}

    def after(folder):
        if stop_after is not None and len(read_results(folder)) == stop_after:
            raise _Stop

    result = fit(model, optimizer, scheduler, loader, step, evaluate, spec=spec, run_dir=run_dir,
                 device=torch.device("cpu"), generator=gen, epochs=EPOCHS, resume=resume, after_epoch=after,
                 patience=patience)
    return result, model


def test_patience_stops_after_n_epochs_without_improvement(tmp_path, capsys):
    result, _ = _run(tmp_path / "p", patience=3)
    assert [r["epoch"] for r in read_results(tmp_path / "p")] == [1, 2, 3, 4, 5]  # 3, 4, 5 did not beat 0.7
    assert result["stopped_early"] == 5 and result["best_fitness"] == 0.7
    assert "stopping early after epoch 5" in capsys.readouterr().err
    last = load_checkpoint(tmp_path / "p" / "weights" / "last.pt")
    assert last["stopped_early"] == 5 and last["best_epoch"] == 2
    assert load_checkpoint(tmp_path / "p" / "weights" / "best.pt")["epoch"] == 2
    with pytest.raises(HarvestError, match="stopped early after epoch 5"):
        check_resume(last, "last.pt", RunSpec("toy", "toy_mlp", {}, ["a", "b"], {"train": {"patience": 3}}, "abc"))


def test_patience_off_by_default_runs_every_epoch(tmp_path):
    from harvest.engine.config import load_config

    assert load_config("srrnet")["train"]["patience"] == 0
    result, _ = _run(tmp_path / "p", patience=0)
    assert len(read_results(tmp_path / "p")) == EPOCHS and result["stopped_early"] is None


def test_patience_resume_is_exact(tmp_path):
    _, full = _run(tmp_path / "full", patience=3)
    with pytest.raises(_Stop):
        _run(tmp_path / "cut", patience=3, stop_after=3)  # killed after epoch 3, 1 epoch without improvement
    last = load_checkpoint(tmp_path / "cut" / "weights" / "last.pt")
    assert last["best_epoch"] == 2 and last["stopped_early"] is None
    result, resumed = _run(tmp_path / "cut", patience=3, resume=last)
    assert result["stopped_early"] == 5
    assert [r["epoch"] for r in read_results(tmp_path / "cut")] == [1, 2, 3, 4, 5]
    for a, b in zip(full.state_dict().values(), resumed.state_dict().values()):
        assert torch.equal(a, b)


def test_best_pt_has_no_optimizer_state_and_last_pt_resumes(tmp_path):
    with pytest.raises(_Stop):
        _run(tmp_path / "r", patience=0, stop_after=3)
    best = load_checkpoint(tmp_path / "r" / "weights" / "best.pt")
    last = load_checkpoint(tmp_path / "r" / "weights" / "last.pt")
    assert best["optimizer"] is None and best["pending_grads"] is None and best["state_dict"]
    assert last["optimizer"]["state"], "last.pt keeps the optimizer state for resume"
    assert (tmp_path / "r" / "weights" / "best.pt").stat().st_size < (tmp_path / "r" / "weights" / "last.pt").stat().st_size
    spec = RunSpec("toy", "toy_mlp", {}, ["a", "b"], {"train": {"patience": 0}}, "abc")
    with pytest.raises(HarvestError, match="no optimizer state"):
        check_resume(best, "best.pt", spec)
    check_resume(last, "last.pt", spec)
    result, _ = _run(tmp_path / "r", patience=0, resume=last)
    assert len(read_results(tmp_path / "r")) == EPOCHS
