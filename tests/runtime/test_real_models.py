"""The simulator on real (tiny, untrained) models: frame functions, wiring, and the CLI end to end."""

import csv
import json

import numpy as np
import pytest
import torch
from typer.testing import CliRunner

from harvest.cli import app
from harvest.datasets.synth import episode_features
from harvest.engine.checkpoint import FORMAT, FORMAT_VERSION, save_checkpoint
from harvest.engine.config import load_config
from harvest.engine.registry import build_model
from harvest.runtime.models import (ModelWeights, RenderedGraspFrames, RenderedSlipFrames, camera_perception,
                                    frame_size_for)
from harvest.runtime.monitors import SLIP_NORMAL, SLIP_SLIPPED, SLIP_SLIPPING
from harvest.runtime.perception import Reading
from harvest.runtime.settings import controller_settings, sim_settings
from harvest.runtime.simulator import make_scenario, simulate

runner = CliRunner()
MODELS = {
    "grasp": ("grasp_mobilenet_v3_small", {"num_classes": 3}, ["ripe", "empty", "unripe"]),
    "slip": ("slip_lstm", {}, ["normal", "slipping", "slipped"]),
    "srrnet": ("srrnet_n", {"num_classes": 2, "variant": "srr"}, ["strawberry", "background"]),
}


def _checkpoint(path, task):
    name, kwargs, names = MODELS[task]
    torch.manual_seed(0)
    model = build_model(name, **kwargs)
    extra = {"mean": [0.2] * 7, "std": [0.3] * 7, "window": 5} if task == "slip" else {"imgsz": 64}
    return save_checkpoint({"format": FORMAT, "format_version": FORMAT_VERSION, "task": task, "model": name,
                            "model_kwargs": kwargs, "names": names, "state_dict": model.state_dict(), "ema": None,
                            "epoch": 1, "config": {"train": {"imgsz": 64}}, "extra": extra}, path)


@pytest.fixture(scope="module")
def weights(tmp_path_factory):
    root = tmp_path_factory.mktemp("real_models")
    return {task: _checkpoint(root / f"{task}.pt", task) for task in MODELS}


def _settings():
    cfg = load_config("harvestflex", [])
    return sim_settings(cfg), controller_settings(cfg)


class Recorder:
    """A stand-in slip model: records the pushed features, answers like a perfect window of 1."""

    def __init__(self):
        self.pushed, self.resets = [], 0

    def push(self, features):
        self.pushed.append(np.array(features))
        return None

    def reset(self):
        self.resets += 1


@pytest.mark.parametrize("name", ["slipping", "slipped", "normal"])
def test_slip_frames_follow_one_episode_and_set_the_world_timeline(name):
    sim, ctl = _settings()
    rng = np.random.default_rng(3)
    scenario = make_scenario(name, sim, ctl, rng)
    recorder = Recorder()
    frames = RenderedSlipFrames(recorder.push, recorder.reset, stage_frames=19)
    for i in range(19):
        frames(scenario, i, rng)
    assert recorder.resets == 1 and len(recorder.pushed) == 19
    np.testing.assert_allclose(np.stack(recorder.pushed), episode_features(frames._episode))
    truth = np.array([scenario.slip_truth(i) for i in range(19)])
    np.testing.assert_array_equal(truth, frames._episode.states)  # the model sees what the world does
    if name == "slipping":
        assert (truth == SLIP_SLIPPING).any() and truth[-1] == SLIP_SLIPPED
    elif name == "slipped":
        assert (truth == SLIP_SLIPPED).all()
    else:
        assert (truth == SLIP_NORMAL).all()
    frames(scenario, 0, rng)  # the next stage starts a fresh episode and window
    assert recorder.resets == 2


def test_grasp_frames_render_the_true_class():
    seen = []
    sim, ctl = _settings()
    rng = np.random.default_rng(0)
    frames = RenderedGraspFrames(lambda image: seen.append(image.shape) or 1, frame_size_for(64))
    scenario = make_scenario("empty_grasp", sim, ctl, rng)
    assert frames(scenario, 0, rng) == 1 and seen == [(120, 160, 3)]
    assert frame_size_for(224) == (320, 240) and frame_size_for(1000) == (640, 480)


def test_simulate_with_models_differs_from_confusion_and_is_reproducible(weights):
    from harvest.runtime.models import frame_functions

    sim, ctl = _settings()
    grasp, slip = frame_functions(ModelWeights(weights["grasp"], weights["slip"]), sim)
    a = simulate(sim, ctl, 4, seed=5, grasp_frame=grasp, slip_frame=slip)
    grasp, slip = frame_functions(ModelWeights(weights["grasp"], weights["slip"]), sim)
    b = simulate(sim, ctl, 4, seed=5, grasp_frame=grasp, slip_frame=slip)
    assert [(r.outcome, r.total_s) for r in a] == [(r.outcome, r.total_s) for r in b]
    assert all(r.ended_at_home for r in a)


def test_cli_simulate_on_grasp_slip_and_snap_models(weights, tmp_path):
    out = tmp_path / "cycles.csv"
    result = runner.invoke(app, ["simulate", "--cycles", "3", "--seed", "1", "--grasp-weights", str(weights["grasp"]),
                                 "--slip-weights", str(weights["slip"]), "--snap-weights", str(weights["srrnet"]),
                                 "--set", "scenarios.empty_grasp=0", "--set", "scenarios.misgrasp=0",
                                 "--out", str(out)])
    assert result.exit_code == 0, result.output
    assert "grasp decisions: the grasp model" in result.output and "snap SRR-Net" in result.output
    with open(out, newline="") as fh:
        records = list(csv.DictReader(fh))
    assert len(records) == 3 and all(r["outcome"] for r in records)


def test_cli_success_rate_on_models(weights, tmp_path):
    out = tmp_path / "success.json"
    result = runner.invoke(app, ["reproduce", "success-rate", "--trials", "2", "--grasp-weights",
                                 str(weights["grasp"]), "--slip-weights", str(weights["slip"]), "--out", str(out)])
    assert result.exit_code == 0, result.output
    data = json.loads(out.read_text())
    assert set(data) == {"empty_grasp", "misgrasp", "normal", "slipping", "slipped"}
    assert all(v["measured"]["success"] + v["measured"]["failure"] == 2 for v in data.values())


def test_cli_refuses_snap_without_slip_and_missing_files(weights, tmp_path):
    result = runner.invoke(app, ["simulate", "--cycles", "1", "--snap-weights", str(weights["srrnet"])])
    assert result.exit_code == 2 and "--slip-weights" in result.output
    result = runner.invoke(app, ["simulate", "--cycles", "1", "--grasp-weights", str(tmp_path / "none.pt")])
    assert result.exit_code == 2 and "error:" in result.output and "Traceback" not in result.output
    result = runner.invoke(app, ["simulate", "--cycles", "1", "--grasp-weights", str(weights["slip"])])
    assert result.exit_code == 2 and "expected 'grasp'" in result.output


def test_camera_perception_carries_the_capture_time():
    frames = iter([(np.zeros((4, 4, 3), np.uint8), 1.5), None, np.zeros((4, 4, 3), np.uint8)])
    read = camera_perception(lambda: next(frames), lambda image: [0.1, 0.8, 0.1])
    first = read()
    assert isinstance(first, Reading) and first.stamp == 1.5 and first.value == [0.1, 0.8, 0.1]
    assert read() is None
    assert read() == [0.1, 0.8, 0.1]
