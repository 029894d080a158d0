"""The epoch loop shared by every model: plain functions, a task plugs in ``train_step`` and ``evaluate``.

    spec = RunSpec(task="grasp", model_name=..., model_kwargs=..., names=..., config=cfg,
                   data_fingerprint=fp)
    fit(model, optimizer, scheduler, train_loader, train_step, evaluate, spec=spec,
        run_dir=run, device=device, generator=gen, epochs=E)

``train_step(model, batch, device, *, epoch, step) -> {"loss": scalar tensor, other parts...}``; the
loop logs the epoch mean of every part. ``evaluate(model, device, *, epoch) -> {"fitness": float,
metric: float, ...}``; the model passed is the EMA copy when EMA is on. ``epoch`` is the 0-based epoch
being run, ``step`` the optimizer steps taken before this batch: the loop knows them, so a plug-in
never rebuilds them from a sampler or a counter. A plug-in may leave the keywords out of its
signature (``train_step(model, batch, device)``); it is then called without them.

Exact resume: data order comes from ``generator`` (handed to the DataLoader/sampler by the task),
and all RNG states are captured at the end of each epoch, after evaluation, into ``last.pt``. A run
killed at any point and resumed from ``last.pt`` redoes the interrupted epoch with the same
numbers, so on CPU its final weights are bit-identical to an uninterrupted run's.

Order at the end of an epoch (so a kill between any two writes is harmless): ``results.csv`` row,
``best.pt`` (if improved), ``last.pt``, then plots. On resume the rows after the checkpoint's epoch
are dropped and redone.

``last.pt`` holds everything resume needs (optimizer, scheduler, scaler, open gradient window);
``best.pt`` is the same checkpoint without the optimizer state and the gradient window
(:func:`best_checkpoint`): it is what gets deployed, evaluated and exported, at about a third of
the size for SGD and AdamW, and it cannot be resumed (resume from ``last.pt``).

Early stopping (``patience`` > 0, ultralytics' ``patience``): the run stops after ``patience``
validated epochs in a row without a fitness improvement over the best. The epoch of the best
fitness is saved in every checkpoint (``best_epoch``), so a resumed run stops where an
uninterrupted one would; a stopped run's ``last.pt`` records ``stopped_early`` and is not resumed.
"""

from __future__ import annotations

import copy
import inspect
import math
import os
import signal
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import torch
from torch import nn

from harvest.engine import progress
from harvest.engine.checkpoint import FORMAT, FORMAT_VERSION, all_finite, fitness_or_neg_inf, save_checkpoint
from harvest.engine.config import flatten, run_config
from harvest.engine.ema import ModelEMA
from harvest.engine.run import append_results, truncate_results, versions
from harvest.engine.seed import capture_rng_state, restore_rng_state
from harvest.errors import HarvestError

# config keys that may differ on resume without changing the numbers on CPU
RESUME_FREE_KEYS = ("device", "workers", "train.device", "train.workers")
KILL_HOOK = "HARVEST_KILL_AFTER_EPOCH"  # fault injection for the resume tests: SIGKILL after epoch N
# where ``amp=True`` turns on autocast + GradScaler (float16 on CUDA); elsewhere it is ignored. The
# tests add "cpu" (bfloat16 autocast, torch's CPU GradScaler) to run the AMP control flow without a GPU.
AMP_DEVICES = ("cuda",)


@dataclass
class RunSpec:
    """What identifies a run: model, classes, config and data. Saved in every checkpoint."""

    task: str
    model_name: str
    model_kwargs: dict
    names: list[str]
    config: dict
    data_fingerprint: str
    extra: dict = field(default_factory=dict)


def warn(message: str) -> None:
    print(f"warning: {message}", file=sys.stderr, flush=True)


def kill_hook_epoch() -> int:
    """The epoch after which the resume tests' fault injection SIGKILLs the run (``KILL_HOOK``).

    0 (off) when unset; off with a warning when it is not a whole number >= 0, because a test hook
    must never be able to stop a user's run.
    """
    raw = os.environ.get(KILL_HOOK, "").strip()
    try:
        epoch = int(raw) if raw else 0
    except ValueError:
        epoch = -1
    if epoch < 0:
        warn(f"{KILL_HOOK}={raw!r} is not a whole number of epochs; ignored")
        return 0
    return epoch


def check_resume(ckpt: dict, path: str | Path, spec: RunSpec) -> None:
    """Refuse to resume a finished run, or one whose data, model or config differ (keys named).

    Raises:
        HarvestError: naming ``path`` and every differing key as ``key (run: A, now: B)``.
    """
    if int(ckpt.get("epoch", 0)) >= int(ckpt.get("epochs", 0)):
        raise HarvestError(f"run already finished ({ckpt.get('epoch')}/{ckpt.get('epochs')} epochs); "
                           "nothing to resume — start a new run (another --out) to train longer", path)
    if ckpt.get("stopped_early"):
        raise HarvestError(f"run stopped early after epoch {ckpt.get('epoch')} (no fitness improvement for "
                           f"train.patience epochs); nothing to resume — start a new run to train longer", path)
    if ckpt.get("optimizer") is None:
        raise HarvestError("this checkpoint holds no optimizer state (a best.pt is saved without it); resume "
                           "from the run's weights/last.pt", path)
    then = {"task": ckpt.get("task"), "model": ckpt.get("model"), "data_fingerprint": ckpt.get("data_fingerprint")}
    now = {"task": spec.task, "model": spec.model_name, "data_fingerprint": spec.data_fingerprint}
    then.update({f"model_kwargs.{k}": v for k, v in flatten(ckpt.get("model_kwargs") or {}).items()})
    now.update({f"model_kwargs.{k}": v for k, v in flatten(spec.model_kwargs).items()})
    then.update({f"config.{k}": v for k, v in flatten(run_config(ckpt)).items()
                 if k not in RESUME_FREE_KEYS})
    now.update({f"config.{k}": v for k, v in flatten(spec.config).items() if k not in RESUME_FREE_KEYS})
    diffs = [f"{k} (run: {then.get(k)!r}, now: {now.get(k)!r})"
             for k in sorted(set(then) | set(now)) if then.get(k) != now.get(k)]
    if diffs:
        raise HarvestError("cannot resume: the run was started with other data, model or settings: "
                           + "; ".join(diffs) + ". Resume with the original data and options, or start a "
                           "new run", path)


def _snapshot(model, optimizer, scheduler, ema) -> dict:
    """A deep CPU copy of everything a rollback restores."""
    return copy.deepcopy({"model": model.state_dict(), "optimizer": optimizer.state_dict(),
                          "scheduler": scheduler.state_dict() if scheduler is not None else None,
                          "ema": ema.state_dict() if ema is not None else None})


def _rollback(snapshot: dict, model, optimizer, scheduler, ema) -> None:
    model.load_state_dict(snapshot["model"])
    optimizer.load_state_dict(snapshot["optimizer"])
    if scheduler is not None:
        scheduler.load_state_dict(snapshot["scheduler"])
    if ema is not None:
        ema.load_state_dict(snapshot["ema"])


def _checkpoint(spec: RunSpec, model, optimizer, scheduler, scaler, ema, *, epoch, epochs, step,
                best_fitness, generator, bad_steps_total) -> dict:
    return {
        "format": FORMAT, "format_version": FORMAT_VERSION,
        "task": spec.task, "model": spec.model_name, "model_kwargs": dict(spec.model_kwargs),
        "names": list(spec.names),
        "state_dict": model.state_dict(),
        "ema": ema.state_dict() if ema is not None else None,
        "optimizer": optimizer.state_dict(),
        "scheduler": scheduler.state_dict() if scheduler is not None else None,
        "scaler": scaler.state_dict() if scaler is not None and scaler.is_enabled() else {},
        "epoch": epoch, "epochs": epochs, "step": step,
        "best_fitness": float(best_fitness), "bad_steps_total": bad_steps_total,
        "rng": capture_rng_state(generator),
        "config": spec.config, "versions": versions(), "data_fingerprint": spec.data_fingerprint,
        "extra": spec.extra,
    }


def best_checkpoint(ckpt: dict) -> dict:
    """``best.pt``: ``ckpt`` without what only resuming needs (optimizer state, AMP scaler, the open
    gradient-accumulation window)."""
    return {**ckpt, "optimizer": None, "scaler": {}, "pending_grads": None}


def _position_keywords(plugin: Callable, *names: str) -> tuple[str, ...]:
    """Which of ``names`` (``epoch``, ``step``) the plug-in takes as keywords."""
    params = inspect.signature(plugin).parameters
    if any(p.kind is inspect.Parameter.VAR_KEYWORD for p in params.values()):
        return names
    return tuple(n for n in names if n in params)


def train_one_epoch(model: nn.Module, optimizer, scheduler, loader, train_step: Callable, device: torch.device,
                    *, scaler, ema, grad_clip: float, max_bad_steps: int, snapshot: dict,
                    desc: str, accumulate: int = 1, window: int = 0, epoch: int = 0,
                    step: int = 0) -> tuple[dict[str, float], int, int, int]:
    """One pass over ``loader``; returns (mean loss parts, optimizer steps taken, bad steps seen,
    batches of the current accumulation window left in the gradients).

    ``epoch`` (0-based) and ``step`` (optimizer steps before this epoch) are handed to
    ``train_step`` as keywords (``step`` counting the steps taken so far), where it takes them.

    ``accumulate`` > 1: the gradients of that many batches are summed (each loss divided by
    ``accumulate``, so a step sees the mean over the nominal batch) before one optimizer step, as
    ultralytics' nominal batch ``nbs`` does. A window may span the end of an epoch: ``window`` is
    the number of batches already in the gradients from the previous epoch (the checkpoint saves
    them, so resume stays exact).

    A batch whose loss is NaN/inf is skipped with a warning, as is a step whose gradient norm is;
    after ``max_bad_steps`` such events in a row the model, optimizer, scheduler and EMA roll back
    to ``snapshot`` (the state at the start of the epoch) and the window restarts.
    """
    model.train()
    sums: dict[str, float] = {}
    counted = steps = bad_total = bad_run = 0
    amp = scaler is not None and scaler.is_enabled()
    bar = progress.epoch_bar(loader, total=len(loader), desc=desc)
    wanted = _position_keywords(train_step, "epoch", "step")

    def bad_event():
        nonlocal bad_total, bad_run, window
        optimizer.zero_grad(set_to_none=True)
        window = 0
        bad_total += 1
        bad_run += 1
        warn(f"non-finite loss or gradient at {desc}, batch skipped ({bad_run} in a row)")
        if bad_run >= max_bad_steps:
            warn(f"{bad_run} non-finite steps in a row: rolling back to the start of the epoch")
            _rollback(snapshot, model, optimizer, scheduler, ema)
            bad_run = 0

    for batch in bar:
        with torch.autocast(device_type=device.type, enabled=amp):
            position = {"epoch": epoch, "step": step + steps}
            parts = train_step(model, batch, device, **{k: position[k] for k in wanted})
        loss = parts["loss"]
        if not bool(torch.isfinite(loss.detach()).all()):
            bad_event()
            continue
        if window == 0:
            optimizer.zero_grad(set_to_none=True)
        scaled = loss / accumulate if accumulate > 1 else loss
        if amp:
            scaler.scale(scaled).backward()
        else:
            scaled.backward()
        window += 1
        for key, value in parts.items():
            sums[key] = sums.get(key, 0.0) + float(value.detach())
        counted += 1
        progress.set_postfix(bar, {k: v / counted for k, v in sums.items()})
        if window < accumulate:
            continue
        window = 0
        if amp:
            scaler.unscale_(optimizer)
        norm = nn.utils.clip_grad_norm_(model.parameters(), grad_clip if grad_clip > 0 else math.inf)
        # with AMP an inf gradient is the scaler's normal calibration: it skips the step itself
        finite = bool(torch.isfinite(norm)) or amp
        if amp:
            scaler.step(optimizer)
            scaler.update()
        elif finite:
            optimizer.step()
        if not finite:
            bad_event()
            continue
        bad_run = 0
        steps += 1
        if scheduler is not None:
            scheduler.step()
        if ema is not None:
            ema.update(model)
    means = {f"train_{k}": v / max(counted, 1) for k, v in sums.items()}
    return means, steps, bad_total, window


def _pending_grads(model: nn.Module, window: int) -> dict | None:
    """The gradients of an accumulation window still open at the end of an epoch (None if none)."""
    if window == 0:
        return None
    return {"batches": window, "grads": {name: p.grad.detach().clone() for name, p in model.named_parameters()
                                         if p.grad is not None}}


def _restore_grads(model: nn.Module, pending: dict | None) -> int:
    if not pending:
        return 0
    params = dict(model.named_parameters())
    for name, grad in pending["grads"].items():
        params[name].grad = grad.to(params[name].device).clone()
    return int(pending["batches"])


def fit(model: nn.Module, optimizer: torch.optim.Optimizer, scheduler, train_loader, train_step: Callable,
        evaluate: Callable, *, spec: RunSpec, run_dir: str | Path, device: torch.device,
        generator: torch.Generator, epochs: int, ema: ModelEMA | None = None, amp: bool = False,
        grad_clip: float = 10.0, max_bad_steps: int = 5, resume: dict | None = None,
        after_epoch: Callable[[Path], None] | None = None, accumulate: int = 1, patience: int = 0,
        save_period: int = 0) -> dict:
    """Train for ``epochs`` epochs, evaluating, logging and checkpointing after each.

    Args:
        model, optimizer, scheduler: built by the task; ``scheduler`` steps once per optimizer step.
        train_loader: yields batches; its sampler must draw from ``generator``.
        train_step, evaluate: the task's plug-ins (see module docstring).
        spec: identity of the run, stored in checkpoints.
        run_dir: the run folder (``weights/``, ``results.csv`` go there).
        ema: optional weight average; evaluation and ``best.pt`` selection use it.
        amp: mixed precision (autocast + gradient scaling), honoured on ``AMP_DEVICES`` only.
        grad_clip: max gradient L2 norm (<= 0: no clipping).
        max_bad_steps: non-finite steps in a row before rolling back to the epoch's start.
        resume: a ``last.pt`` dict already checked with :func:`check_resume`; training continues
            from its epoch with every state restored.
        after_epoch: called with ``run_dir`` after each epoch's files are written (plots).
        accumulate: batches per optimizer step (gradient accumulation, see :func:`train_one_epoch`).
        patience: stop after this many validated epochs without a fitness improvement (0: off).
        save_period: also keep ``weights/epoch<N>.pt`` (the ``best.pt`` form: weights, EMA, config; no
            optimizer state) after every ``save_period``-th epoch (0: off; ultralytics' ``save_period``).

    Returns:
        ``{"best_fitness", "epochs", "last", "best", "metrics", "stopped_early"}`` (metrics of the
        final epoch; ``stopped_early`` the epoch the run stopped after, or None).
    """
    run_dir = Path(run_dir)
    weights = run_dir / "weights"
    weights.mkdir(parents=True, exist_ok=True)
    last_path, best_path = weights / "last.pt", weights / "best.pt"
    scaler = torch.amp.GradScaler(device.type, enabled=amp and device.type in AMP_DEVICES)
    start_epoch, step, best_fitness, bad_steps_total, window = 0, 0, -math.inf, 0, 0
    best_epoch, stopped_early = 0, None  # 1-based epoch of the best fitness (0: none yet)
    if resume is not None:
        model.load_state_dict(resume["state_dict"])
        optimizer.load_state_dict(resume["optimizer"])
        if scheduler is not None and resume.get("scheduler") is not None:
            scheduler.load_state_dict(resume["scheduler"])
        if scaler.is_enabled() and resume.get("scaler"):
            scaler.load_state_dict(resume["scaler"])
        if ema is not None and resume.get("ema") is not None:
            ema.load_state_dict(resume["ema"])
        start_epoch, step = int(resume["epoch"]), int(resume["step"])
        best_fitness = fitness_or_neg_inf(resume["best_fitness"])
        bad_steps_total = int(resume.get("bad_steps_total", 0))
        best_epoch = int(resume.get("best_epoch", 0))
        restore_rng_state(resume["rng"], generator)
        window = _restore_grads(model, resume.get("pending_grads"))
        truncate_results(run_dir, start_epoch)
    kill_after = kill_hook_epoch()
    metrics: dict = {}
    for epoch in range(start_epoch, epochs):
        t0 = time.perf_counter()
        snapshot = _snapshot(model, optimizer, scheduler, ema)
        lr = optimizer.param_groups[0]["lr"]
        losses, steps, bad, window = train_one_epoch(model, optimizer, scheduler, train_loader, train_step, device,
                                                     scaler=scaler, ema=ema, grad_clip=grad_clip,
                                                     max_bad_steps=max_bad_steps, snapshot=snapshot,
                                                     desc=f"epoch {epoch + 1}/{epochs}", accumulate=accumulate,
                                                     window=window, epoch=epoch, step=step)
        step += steps
        bad_steps_total += bad
        if not all_finite(model.state_dict()) or (ema is not None and not all_finite(ema.module.state_dict())):
            warn(f"epoch {epoch + 1} ended with non-finite weights: rolled back to the start of the epoch")
            _rollback(snapshot, model, optimizer, scheduler, ema)
            optimizer.zero_grad(set_to_none=True)
            window = 0
        metrics = evaluate(ema.module if ema is not None else model, device,
                           **({"epoch": epoch} if _position_keywords(evaluate, "epoch") else {}))
        fitness = fitness_or_neg_inf(metrics.get("fitness"))
        improved = fitness > best_fitness
        best_fitness = max(best_fitness, fitness)
        if improved:
            best_epoch = epoch + 1
        validated = metrics.get("fitness") is not None  # epochs between validations do not count down
        stop = bool(patience) and validated and epoch + 1 < epochs and epoch + 1 - best_epoch >= patience
        seconds = time.perf_counter() - t0
        scalars = {k: float(v) for k, v in metrics.items() if isinstance(v, (int, float))}
        row = {"epoch": epoch + 1, "lr": lr, **losses, **{f"val_{k}": v for k, v in scalars.items()},
               "bad_steps": bad, "time_s": round(seconds, 3)}
        append_results(run_dir, row)
        ckpt = _checkpoint(spec, model, optimizer, scheduler, scaler, ema, epoch=epoch + 1, epochs=epochs,
                           step=step, best_fitness=best_fitness, generator=generator,
                           bad_steps_total=bad_steps_total)
        ckpt["pending_grads"] = _pending_grads(model, window)
        ckpt["best_epoch"] = best_epoch
        ckpt["stopped_early"] = epoch + 1 if stop else None
        if improved or not best_path.exists():
            save_checkpoint(best_checkpoint(ckpt), best_path)
        save_checkpoint(ckpt, last_path)
        if save_period > 0 and (epoch + 1) % save_period == 0:
            save_checkpoint(best_checkpoint(ckpt), weights / f"epoch{epoch + 1}.pt")
        print(progress.epoch_line(epoch, epochs, {**losses, **{f"val_{k}": v for k, v in scalars.items()}},
                                  seconds), flush=True)
        if kill_after and epoch + 1 == kill_after:
            os.kill(os.getpid(), signal.SIGKILL)
        if after_epoch is not None:
            after_epoch(run_dir)
        if stop:
            stopped_early = epoch + 1
            warn(f"stopping early after epoch {epoch + 1}: no fitness improvement in the last {patience} "
                 f"epoch(s) (train.patience); best {best_fitness:.4f} at epoch {best_epoch}, saved as {best_path}")
            break
    return {"best_fitness": best_fitness, "epochs": epochs, "last": last_path, "best": best_path,
            "metrics": metrics, "stopped_early": stopped_early}
