"""Slip classifier end to end: architecture, predictor, metrics vs sklearn, train → eval CLI, exact resume."""

import json
from pathlib import Path

import numpy as np
import pytest
import torch

from harvest.classifiers.eval_slip import first_alarm
from harvest.classifiers.slip import SlipLSTM, SlipPredictor, count_parameters
from harvest.datasets.slip import COLUMNS
from harvest.engine.registry import build_model, list_models
from harvest_cli import run_harvest



def write_episodes(path: Path, sequences: int = 12, seed: int = 0) -> Path:
    """Small SlipData CSV: a third of the episodes stay normal, the rest slip then fall out.

    Before a slip the fruit drifts down in the gripper for a few frames (the cue the LSTM can use
    to predict the next 3 frames); while slipping the visible area shrinks; once slipped no
    strawberry is seen (box zeros, background large).
    """
    rng = np.random.default_rng(seed)
    lines = [",".join(COLUMNS)]
    for s in range(sequences):
        length = int(rng.integers(18, 26))
        onset = int(rng.integers(8, 12)) if s % 3 else length + 10
        for t in range(length):
            drift = max(0, t - (onset - 3))
            if t < onset:
                label, area, y, h = 0, 0.45 - 0.02 * drift, 0.5 + 0.04 * drift, 0.7
            elif t < onset + 3:
                k = t - onset + 1
                label, area, y, h = 1, 0.4 - 0.1 * k, 0.62 + 0.06 * k, 0.7 - 0.12 * k
            else:
                label, area, y, h = 2, 0.0, 0.0, 0.0
            area = max(area + rng.normal(0, 0.01), 0.0)
            background = 0.2 + (0.45 - area) * 0.9 + rng.normal(0, 0.01)
            w = 0.6 * (area > 0) + rng.normal(0, 0.01) * (area > 0)
            x = 0.5 + rng.normal(0, 0.01) if area > 0 else 0.0
            lines.append(f"ep{s},{t},{area:.4f},{1 - area - background:.4f},{background:.4f},"
                         f"{w:.4f},{h:.4f},{x:.4f},{y:.4f},{label}")
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    return path


# ---------------------------------------------------------------- architecture


def test_architecture_is_the_papers():
    assert "slip_lstm" in list_models()
    model = build_model("slip_lstm")
    assert isinstance(model, SlipLSTM)
    assert count_parameters(model) == 152_003
    lstm = model.lstm
    assert (lstm.input_size, lstm.hidden_size, lstm.num_layers, lstm.dropout, lstm.batch_first) == (7, 64, 5, 0.2, True)
    assert model.dropout.p == 0.3
    assert (model.head.in_features, model.head.out_features) == (64, 3)
    logits = model.eval()(torch.randn(4, 5, 7))
    assert logits.shape == (4, 3)
    assert not torch.allclose(logits.sum(-1), torch.ones(4)), "forward must return logits, not probabilities"


def test_forward_uses_the_last_time_step():
    model = build_model("slip_lstm").eval()
    x = torch.randn(2, 5, 7)
    out, _ = model.lstm(x)
    torch.testing.assert_close(model(x), model.head(out[:, -1]))


def test_predictor_matches_batched_windows_and_does_not_grow():
    torch.manual_seed(0)
    model = build_model("slip_lstm").eval()
    mean, std = np.full(7, 0.3, np.float32), np.full(7, 0.2, np.float32)
    predictor = SlipPredictor(model, mean, std)
    frames = np.random.default_rng(0).random((14, 7)).astype(np.float32)
    buffer = predictor._buffer
    for t, frame in enumerate(frames):
        probs = predictor.push(frame)
        if t < 4:
            assert probs is None and not predictor.ready
            continue
        window = torch.from_numpy((frames[t - 4:t + 1] - mean) / std)[None]
        expected = torch.softmax(model(window), -1)[0].detach().numpy()
        np.testing.assert_allclose(probs, expected, rtol=1e-5, atol=1e-6)
        assert probs.sum() == pytest.approx(1.0, abs=1e-5)
    assert predictor._buffer is buffer and buffer.shape == (10, 7)
    predictor.reset()
    assert predictor.push(frames[0]) is None


def test_first_alarm_rule():
    assert first_alarm(np.array([0, 1, 0, 1, 1, 2])) == (4, 1)
    assert first_alarm(np.array([0, 2, 2])) == (2, 2)
    assert first_alarm(np.array([0, 1, 2, 1, 0, 0])) is None


def test_metrics_equal_sklearn():
    from sklearn.metrics import confusion_matrix, precision_recall_fscore_support

    from harvest.classifiers.eval_slip import per_class_table
    from harvest.engine.metrics import classification_metrics

    rng = np.random.default_rng(1)
    y_true = rng.integers(0, 3, 200)
    y_pred = np.where(rng.random(200) < 0.7, y_true, rng.integers(0, 3, 200))
    metrics = classification_metrics(y_true, y_pred, 3)
    table = per_class_table(metrics, "test windows", 200)
    p, r, f, support = precision_recall_fscore_support(y_true, y_pred, labels=[0, 1, 2], zero_division=0)
    for c in range(3):
        assert table.data["measured"][str(c)]["P"] == pytest.approx(p[c])
        assert table.data["measured"][str(c)]["R"] == pytest.approx(r[c])
        assert table.data["measured"][str(c)]["F1"] == pytest.approx(f[c])
        assert table.data["measured"]["support"][str(c)] == support[c]
    assert table.data["measured"]["macro_F1"] == pytest.approx(f.mean())
    assert table.data["measured"]["confusion"] == confusion_matrix(y_true, y_pred, labels=[0, 1, 2]).tolist()
    assert table.data["paper"]["1"] == {"P": 0.86, "R": 0.94, "F1": 0.90}


# ---------------------------------------------------------------- CLI


def test_train_then_eval_cli(tmp_path):
    csv_path = write_episodes(tmp_path / "slip.csv")
    run = tmp_path / "run"
    proc = run_harvest("train", "slip", "--data", csv_path, "--epochs", 2, "--batch", 32, "--out", run, "--seed", 1)
    assert "train oversampled" in proc.stdout and "best validation macro-F1" in proc.stdout
    for name in ("args.yaml", "results.csv", "weights/last.pt", "weights/best.pt", "results.png", "confusion_matrix.png"):
        assert (run / name).is_file(), name
    assert len((run / "results.csv").read_text().strip().splitlines()) == 3
    ckpt = torch.load(run / "weights" / "best.pt", weights_only=True)
    assert ckpt["task"] == "slip" and ckpt["extra"]["mean"].shape == (7,)
    assert set(ckpt["extra"]["val_sequences"]).isdisjoint(ckpt["extra"]["train_sequences"])

    out = tmp_path / "eval.json"
    proc = run_harvest("eval", "slip", "--weights", run / "weights" / "best.pt", "--data", csv_path, "--out", out)
    assert "paper F1" in proc.stdout and "confusion matrix" in proc.stdout
    payload = json.loads(out.read_text())
    table = payload["slip classifier: per-class P/R/F1 (measured | paper)"]
    assert set(table["measured"]) >= {"0", "1", "2", "accuracy", "confusion"}
    assert sum(map(sum, table["measured"]["confusion"])) == sum(table["measured"]["support"].values())
    plots = sorted((tmp_path / "eval_sequences").glob("seq_*.png"))
    assert plots and len(plots) == len(ckpt["extra"]["val_sequences"])

    # the same checkpoint on another CSV scores every window of it
    other = write_episodes(tmp_path / "other.csv", sequences=4, seed=9)
    proc = run_harvest("eval", "slip", "--weights", run / "weights" / "best.pt", "--data", other, "--max-plots", 0)
    assert "every window of every sequence" in proc.stdout


def invoke(*args):
    """In-process CLI call (no interpreter start-up): (exit code, stdout, stderr)."""
    from typer.testing import CliRunner

    from harvest.cli import app

    result = CliRunner().invoke(app, [str(a) for a in args])
    return result.exit_code, result.stdout, result.stderr


def test_paper_protocol_warns_on_stderr(tmp_path):
    csv_path = write_episodes(tmp_path / "slip.csv", sequences=6)
    code, stdout, stderr = invoke("train", "slip", "--data", csv_path, "--epochs", 1, "--out", tmp_path / "run",
                                  "--paper-protocol")
    assert code == 0, stdout + stderr
    assert "warning: paper protocol: windows were oversampled before the 7:3 split" in stderr
    assert "validation scores are inflated" in stderr


def test_cli_errors_are_one_line(tmp_path):
    bad = tmp_path / "bad.csv"
    bad.write_text(",".join(COLUMNS) + "\na,0,0.4,0.3,0.3,0.3,0.4,0.5,0.5,5\n")
    code, _, stderr = invoke("train", "slip", "--data", bad, "--out", tmp_path / "run")
    assert code == 2
    assert stderr.strip() == f"error: {bad}:2: label '5' is not one of 0 (normal), 1 (slipping), 2 (slipped); fix the label"
    assert not (tmp_path / "run").exists(), "a failed start must not create the run folder"
    code, _, stderr = invoke("train", "slip", "--data", bad, "--epochs", 0)
    assert code == 2 and stderr.strip() == "error: --epochs must be at least 1, got 0"
    code, _, stderr = invoke("eval", "slip", "--weights", tmp_path / "missing.pt", "--data", bad)
    assert code == 2 and "checkpoint not found" in stderr and "Traceback" not in stderr
    code, _, stderr = invoke("train", "slip", "--data", tmp_path / "nope.csv", "--device", "tpu")
    assert code == 2 and "unknown device 'tpu'" in stderr
    code, _, stderr = invoke("train", "slip", "--data", bad, "--set", "train.nope=1")
    assert code == 2 and "unknown config key 'train.nope'" in stderr
    code, _, stderr = invoke("train", "slip", "--data", bad, "--resume")
    assert code == 2 and "--resume needs the run folder" in stderr


def test_sigkill_resume_is_bit_identical(tmp_path):
    csv_path = write_episodes(tmp_path / "slip.csv", sequences=8)
    common = ["train", "slip", "--data", csv_path, "--epochs", 3, "--batch", 16, "--seed", 3]
    run_harvest(*common, "--out", tmp_path / "full")
    killed = run_harvest(*common, "--out", tmp_path / "cut", env={"HARVEST_KILL_AFTER_EPOCH": "2"}, check=False)
    assert killed.returncode == -9
    assert torch.load(tmp_path / "cut" / "weights" / "last.pt", weights_only=True)["epoch"] == 2
    run_harvest("train", "slip", "--data", csv_path, "--out", tmp_path / "cut", "--resume")
    full = torch.load(tmp_path / "full" / "weights" / "last.pt", weights_only=True)
    cut = torch.load(tmp_path / "cut" / "weights" / "last.pt", weights_only=True)
    assert cut["epoch"] == full["epoch"] == 3
    for key, value in full["state_dict"].items():
        assert torch.equal(value, cut["state_dict"][key]), key
    from harvest.engine.run import read_results

    def numbers(rows):
        return [{k: v for k, v in r.items() if k != "time_s"} for r in rows]

    assert numbers(read_results(tmp_path / "cut")) == numbers(read_results(tmp_path / "full"))
    # resuming a finished run, or with other settings, is refused with the reason
    again = run_harvest("train", "slip", "--data", csv_path, "--out", tmp_path / "cut", "--resume", check=False)
    assert again.returncode == 2 and "already finished" in again.stderr


@pytest.mark.slow
def test_lstm_learns_a_predictable_slip(tmp_path):
    """With a cue before the slip (the fruit drifts down first) the LSTM must predict it: macro-F1 >= 0.8."""
    from harvest.classifiers.train_slip import train_slip

    csv_path = write_episodes(tmp_path / "slip.csv", sequences=150, seed=0)
    result = train_slip(csv_path, out=tmp_path / "run", epochs=25, seed=0, log=lambda *_: None)
    assert result["best_fitness"] >= 0.8, result["metrics"]
