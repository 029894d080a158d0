"""fit(): exact resume in-process, NaN steps skipped and rolled back, no NaN weights written."""

import math
import random

import numpy as np
import pytest
import torch
from torch import nn
from torch.utils.data import DataLoader, TensorDataset

from harvest.engine.checkpoint import load_checkpoint
from harvest.engine.ema import ModelEMA
from harvest.engine.loop import RunSpec, check_resume, fit
from harvest.engine.run import read_results
from harvest.engine.schedule import build_scheduler, lr_factor
from harvest.engine.seed import capture_rng_state, restore_rng_state, seed_everything
from harvest.errors import HarvestError


class _Stop(Exception):
    pass


def _setup(seed=0, n=48):
    gen = seed_everything(seed)
    data = torch.randn(n, 6, generator=torch.Generator().manual_seed(123))
    labels = (data[:, 0] > 0).long()
    model = nn.Sequential(nn.Linear(6, 16), nn.Dropout(0.2), nn.ReLU(), nn.Linear(16, 2))
    loader = DataLoader(TensorDataset(data, labels), batch_size=8, shuffle=True, generator=gen)
    optimizer = torch.optim.AdamW(model.parameters(), lr=0.01)
    scheduler = build_scheduler(optimizer, total_steps=4 * len(loader), warmup_steps=2)
    ema = ModelEMA(model, decay=0.99, tau=5)

    def train_step(m, batch, device):
        x, y = batch
        return {"loss": nn.functional.cross_entropy(m(x), y)}

    def evaluate(m, device):
        m.eval()
        with torch.no_grad():
            acc = (m(data).argmax(1) == labels).float().mean().item()
        return {"fitness": acc, "accuracy": acc}

    spec = RunSpec(task="toy", model_name="toy_mlp", model_kwargs={"hidden": 16}, names=["a", "b"],
                   config={"train": {"epochs": 4, "lr": 0.01}}, data_fingerprint="abc")
    return model, optimizer, scheduler, loader, train_step, evaluate, ema, gen, spec


def _run(tmp, resume=None, stop_after=None, **kw):
    model, opt, sched, loader, step, evaluate, ema, gen, spec = _setup()

    def after(run_dir):
        if stop_after is not None and len(read_results(run_dir)) == stop_after:
            raise _Stop

    return fit(model, opt, sched, loader, step, evaluate, spec=spec, run_dir=tmp, device=torch.device("cpu"),
               generator=gen, epochs=4, ema=ema, resume=resume, after_epoch=after, **kw), model, ema


def test_resume_is_bit_identical(tmp_path):
    _, full_model, full_ema = _run(tmp_path / "full")
    with pytest.raises(_Stop):
        _run(tmp_path / "cut", stop_after=2)
    ckpt = load_checkpoint(tmp_path / "cut" / "weights" / "last.pt")
    assert ckpt["epoch"] == 2
    check_resume(ckpt, "last.pt", _setup()[-1])
    _, resumed, resumed_ema = _run(tmp_path / "cut", resume=ckpt)
    for a, b in zip(full_model.state_dict().values(), resumed.state_dict().values()):
        assert torch.equal(a, b)
    for a, b in zip(full_ema.module.state_dict().values(), resumed_ema.module.state_dict().values()):
        assert torch.equal(a, b)
    assert [r["epoch"] for r in read_results(tmp_path / "cut")] == [1, 2, 3, 4]
    full_rows, cut_rows = read_results(tmp_path / "full"), read_results(tmp_path / "cut")
    assert [r["train_loss"] for r in full_rows] == [r["train_loss"] for r in cut_rows]


def test_resume_refusals(tmp_path):
    _run(tmp_path / "r")
    done = load_checkpoint(tmp_path / "r" / "weights" / "last.pt")
    spec = _setup()[-1]
    with pytest.raises(HarvestError, match="already finished"):
        check_resume(done, "last.pt", spec)
    unfinished = dict(done, epoch=1)
    spec.data_fingerprint = "zzz"
    spec.config = {"train": {"epochs": 4, "lr": 0.1}}
    with pytest.raises(HarvestError) as info:
        check_resume(unfinished, "last.pt", spec)
    assert "data_fingerprint" in str(info.value) and "config.train.lr" in str(info.value)
    assert "config.train.epochs" not in str(info.value)


def test_nan_loss_skipped_then_rolled_back_and_never_saved(tmp_path, capsys):
    model, opt, sched, loader, _, evaluate, ema, gen, spec = _setup()
    calls = {"n": 0}

    def nan_step(m, batch, device):
        calls["n"] += 1
        x, y = batch
        loss = nn.functional.cross_entropy(m(x), y)
        return {"loss": loss * math.nan if calls["n"] in (2, 3, 4) else loss}

    fit(model, opt, sched, loader, nan_step, evaluate, spec=spec, run_dir=tmp_path, device=torch.device("cpu"),
        generator=gen, epochs=1, max_bad_steps=3)
    err = capsys.readouterr().err
    assert "batch skipped" in err and "rolling back" in err
    rows = read_results(tmp_path)
    assert rows[0]["bad_steps"] == 3
    for name in ("last.pt", "best.pt"):
        ckpt = load_checkpoint(tmp_path / "weights" / name)
        assert all(torch.isfinite(v).all() for v in ckpt["state_dict"].values() if v.is_floating_point())


def test_rng_capture_restore_roundtrip():
    gen = seed_everything(7)
    state = capture_rng_state(gen)
    first = (random.random(), np.random.rand(), torch.rand(1).item(), torch.rand(1, generator=gen).item())
    restore_rng_state(state, gen)
    again = (random.random(), np.random.rand(), torch.rand(1).item(), torch.rand(1, generator=gen).item())
    assert first == again


def test_schedule_shape():
    # the decay runs from step 0; the warm-up ramps toward the decayed factor and meets it at its end
    assert lr_factor(0, 100, warmup_steps=4, kind="linear", final_fraction=0.0) == pytest.approx(1 / 5)
    assert lr_factor(3, 100, warmup_steps=4, kind="linear", final_fraction=0.0) == pytest.approx(0.97 * 4 / 5)
    assert lr_factor(4, 100, warmup_steps=4, kind="linear", final_fraction=0.0) == pytest.approx(0.96)
    assert lr_factor(100, 100, warmup_steps=4, final_fraction=0.01) == pytest.approx(0.01)
    assert lr_factor(50, 100, warmup_steps=4, kind="linear", final_fraction=0.0) == pytest.approx(0.5)
    assert lr_factor(50, 100, warmup_steps=4, kind="cosine", final_fraction=0.0) == pytest.approx(0.5)
    assert lr_factor(10, 100, warmup_steps=4, kind="constant") == pytest.approx(1.0)


def test_warm_up_never_overshoots_the_decay():
    """Issue 26: a 100-step warm-up on a 170-step run used to climb to the full rate at step 100 (2x the
    decayed rate there); the factor must stay at or below the plain decay at every step."""
    for step in range(170):
        decay = lr_factor(step, 170, warmup_steps=0, kind="linear")
        assert lr_factor(step, 170, warmup_steps=100, kind="linear") <= decay + 1e-12
    assert lr_factor(100, 170, warmup_steps=100, kind="linear") == pytest.approx(1 - 0.99 * 100 / 170)


def test_ema_ramp_and_average():
    model = nn.Linear(1, 1, bias=False)
    nn.init.constant_(model.weight, 0.0)
    ema = ModelEMA(model, decay=0.5, tau=1e-9)  # ramp done at once: plain 0.5 averaging
    with torch.no_grad():
        model.weight.fill_(1.0)
    ema.update(model)
    assert ema.module.weight.item() == pytest.approx(0.5)
    slow = ModelEMA(model, decay=0.9999, tau=2000)
    slow.updates = 1
    assert slow.current_decay() < 0.001  # early updates follow the model closely


def test_amp_path_scales_steps_checkpoints_and_resumes_exactly(tmp_path, monkeypatch):
    """The mixed-precision control flow (autocast, scale → backward → unscale → clip → scaler step
    and update, scaler state in last.pt, restored on resume), run on the CPU with bfloat16
    autocast and torch's CPU GradScaler, since no GPU is available to the tests. It learns, and a
    resumed run ends bit-identical to an uninterrupted one."""
    import harvest.engine.loop as loop

    monkeypatch.setattr(loop, "AMP_DEVICES", ("cuda", "cpu"))
    result, full_model, _ = _run(tmp_path / "full", amp=True)
    assert result["metrics"]["accuracy"] > 0.8
    ckpt = load_checkpoint(tmp_path / "full" / "weights" / "last.pt")
    assert ckpt["scaler"]["scale"] > 0 and "_growth_tracker" in ckpt["scaler"]
    with pytest.raises(_Stop):
        _run(tmp_path / "cut", stop_after=2, amp=True)
    cut = load_checkpoint(tmp_path / "cut" / "weights" / "last.pt")
    assert cut["scaler"]
    _, resumed, _ = _run(tmp_path / "cut", resume=cut, amp=True)
    for a, b in zip(full_model.state_dict().values(), resumed.state_dict().values()):
        assert torch.equal(a, b)


def test_accumulation_equals_the_larger_batch(tmp_path):
    """Two batches of 4 accumulated = one batch of 8: same weights (no dropout/BN, SGD, fixed order)."""
    data = torch.randn(32, 6, generator=torch.Generator().manual_seed(1))
    target = data @ torch.arange(6.0)

    def run(batch, accumulate, folder):
        torch.manual_seed(0)
        model = nn.Linear(6, 1)
        loader = DataLoader(TensorDataset(data, target), batch_size=batch, shuffle=False)
        opt = torch.optim.SGD(model.parameters(), lr=0.01)
        spec = RunSpec(task="toy", model_name="lin", model_kwargs={}, names=["a"], config={}, data_fingerprint="x")

        def step(m, b, device):
            return {"loss": nn.functional.mse_loss(m(b[0])[:, 0], b[1])}

        result = fit(model, opt, None, loader, step, lambda m, d: {"fitness": 0.0}, spec=spec,
                     run_dir=tmp_path / folder, device=torch.device("cpu"), generator=torch.Generator(), epochs=3,
                     accumulate=accumulate)
        return model, load_checkpoint(result["last"])["step"]

    big, big_steps = run(8, 1, "big")
    acc, acc_steps = run(4, 2, "acc")
    one, one_steps = run(4, 1, "one")
    assert big_steps == acc_steps == 12 and one_steps == 24
    for a, b in zip(big.parameters(), acc.parameters()):
        assert torch.allclose(a, b, atol=1e-6)
    assert not torch.allclose(big.weight, one.weight, atol=1e-4)  # stepping every batch of 4 differs


def test_resume_is_exact_with_a_window_across_epochs(tmp_path):
    """6 batches/epoch, 4 per step: epoch 1 ends with 2 batches in the gradients; resume keeps them."""
    _, full_model, _ = _run(tmp_path / "full", accumulate=4)
    with pytest.raises(_Stop):
        _run(tmp_path / "cut", stop_after=1, accumulate=4)
    ckpt = load_checkpoint(tmp_path / "cut" / "weights" / "last.pt")
    assert ckpt["pending_grads"]["batches"] == 2 and ckpt["step"] == 1
    _, resumed, _ = _run(tmp_path / "cut", resume=ckpt, accumulate=4)
    for a, b in zip(full_model.state_dict().values(), resumed.state_dict().values()):
        assert torch.equal(a, b)
    assert load_checkpoint(tmp_path / "full" / "weights" / "last.pt")["step"] == 6  # 24 batches / 4
