"""Reproducible training: ``--set train.deterministic=true`` runs every trainer under torch's
deterministic-algorithms mode, and two CPU runs with the same seed give bit-identical weights
while another seed does not.

The mode is a process-wide switch, so the runs happen in fresh processes: two driver processes
(different ``PYTHONHASHSEED``, so nothing may depend on set or dict-of-str iteration order) each
train srrnet (imgsz 96, 1 epoch on 6 synthetic images), grasp and slip through the CLI in-process
(one torch import per process keeps the test short). The second process also runs with a
malformed ``HARVEST_KILL_AFTER_EPOCH``, which must only warn.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys

import pytest
import torch
import yaml

from harvest_cli import run_harvest

TASKS = {
    # imgsz 96, the images' own size: at 64 the first steps assign no positive anchor, so the box
    # and DFL losses (and their gradients) would be 0 and left out of the comparison
    "srrnet": ["--data", "fault", "--epochs", "1", "--imgsz", "96", "--batch", "3"],
    "grasp": ["--data", "grasp", "--epochs", "1", "--imgsz", "64", "--batch", "4"],
    "slip": ["--data", "slip/slip.csv", "--epochs", "1"],
}
# The CLI, in-process, once per argv (typer's app with standalone_mode=False raises instead of
# exiting). The figures are not what this test checks and drawing them took half of each run.
DRIVER = """
import json, sys
import harvest.engine.plots as plots
from harvest.cli import app
plots.plot_results = plots.plot_confusion = lambda *args, **kwargs: None
for argv in json.loads(sys.argv[1]):
    app(argv, prog_name="harvest", standalone_mode=False)
"""


def _argv(root, task: str, seed: int, name: str) -> list[str]:
    args = [str(root / a) if i and TASKS[task][i - 1] == "--data" else a for i, a in enumerate(TASKS[task])]
    return ["train", task, *args, "--seed", str(seed), "--out", str(root / name / task),
            "--set", "train.deterministic=true"]


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    """Run folders ``a`` (seed 0), ``b`` (seed 0, other process) and ``c`` (seed 1); and b's stderr."""
    root = tmp_path_factory.mktemp("det")
    run_harvest("data", "synth", "fault", "--out", root / "fault", "--train", "6", "--val", "3", "--size", "96",
                "--seed", "0")
    run_harvest("data", "synth", "grasp", "--out", root / "grasp", "--train", "12", "--val", "6",
                "--size", "64x48", "--seed", "0")
    run_harvest("data", "synth", "slip", "--out", root / "slip", "--train", "12", "--val", "6", "--seed", "0")
    # the other-seed runs are shared out so that both processes take about as long (srrnet is the slow one)
    plans = [([_argv(root, t, 0, "a") for t in TASKS] + [_argv(root, t, 1, "c") for t in ("grasp", "slip")],
              {"PYTHONHASHSEED": "1"}),
             ([_argv(root, t, 0, "b") for t in TASKS] + [_argv(root, "srrnet", 1, "c")],
              {"PYTHONHASHSEED": "2", "HARVEST_KILL_AFTER_EPOCH": "abc"})]
    procs = [subprocess.Popen([sys.executable, "-c", DRIVER, json.dumps(argvs)], text=True,
                              stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                              env={**os.environ, "CI": "true", "OMP_NUM_THREADS": "1", **env})
             for argvs, env in plans]
    outputs = [proc.communicate(timeout=600) for proc in procs]
    for proc, (out, err) in zip(procs, outputs):
        assert proc.returncode == 0, f"training driver failed ({proc.returncode}):\n{out}\n{err}"
    return root, outputs[1][1]


def _weights(run_dir) -> dict[str, torch.Tensor]:
    """Every tensor that defines the trained model: the weights and, where kept, the EMA weights."""
    ckpt = torch.load(run_dir / "weights" / "last.pt", map_location="cpu", weights_only=True)
    tensors = {f"state_dict.{k}": v for k, v in ckpt["state_dict"].items()}
    if ckpt.get("ema"):
        tensors.update({f"ema.{k}": v for k, v in ckpt["ema"]["state_dict"].items()})
    return tensors


@pytest.mark.parametrize("task", TASKS)
def test_trainers_run_with_deterministic_algorithms(runs, task):
    root, _ = runs
    for name in ("a", "b", "c"):
        out = root / name / task
        assert (out / "weights" / "last.pt").is_file()
        assert yaml.safe_load((out / "args.yaml").read_text())["config"]["train"]["deterministic"] is True


def _assert_stepped(ckpt: dict) -> None:
    """The run's optimizer took steps: without this, a trainer that never steps would give bit-identical
    weights for one seed (its initialisation) and other weights for another seed, and pass."""
    state = (ckpt.get("optimizer") or {}).get("state") or {}
    assert state, "the optimizer holds no state: the trainer never stepped"
    steps = [float(s["step"]) for s in state.values() if "step" in s]
    assert all(step >= 1 for step in steps), f"optimizer steps {steps}"
    assert int(ckpt["step"]) >= 1


def _last(run_dir) -> dict:
    return torch.load(run_dir / "weights" / "last.pt", map_location="cpu", weights_only=True)


@pytest.mark.parametrize("task", TASKS)
def test_same_seed_gives_bit_identical_weights(runs, task):
    root, _ = runs
    for name in ("a", "b"):
        _assert_stepped(_last(root / name / task))
    never_stepped = {**_last(root / "a" / task)}
    never_stepped["optimizer"] = {**never_stepped["optimizer"], "state": {}}  # the broken variant
    with pytest.raises(AssertionError, match="never stepped"):
        _assert_stepped(never_stepped)
    first, second = _weights(root / "a" / task), _weights(root / "b" / task)
    assert first.keys() == second.keys()
    differing = [k for k in first if not torch.equal(first[k], second[k])]
    assert not differing, f"{len(differing)} of {len(first)} tensors differ between same-seed runs: {differing[:5]}"


@pytest.mark.parametrize("task", TASKS)
def test_another_seed_gives_other_weights(runs, task):
    root, _ = runs
    first, other = _weights(root / "a" / task), _weights(root / "c" / task)
    assert first.keys() == other.keys()
    trained = [k for k in first if first[k].is_floating_point()]
    assert sum(not torch.equal(first[k], other[k]) for k in trained) > len(trained) // 2


def test_malformed_kill_hook_only_warns(runs):
    _, stderr = runs
    assert "warning: HARVEST_KILL_AFTER_EPOCH='abc' is not a whole number of epochs; ignored" in stderr
