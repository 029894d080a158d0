"""benchmarks/export_latency.py: SRR-Net in ONNX Runtime against the ultralytics ONNX baselines
(issue 16), with and without ultralytics; results written with the machine line."""

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
ENV = dict(os.environ, OMP_NUM_THREADS="1", PYTHONPATH=str(REPO))
ULTRALYTICS_PYTHON = os.environ.get("HARVEST_ULTRALYTICS_PYTHON", "/work/ulvenv/bin/python")


def _ultralytics_exports() -> bool:
    """The ultralytics venv exists and can export ONNX (it needs onnx; `make ulvenv` installs both)."""
    if not Path(ULTRALYTICS_PYTHON).exists():
        return False
    return subprocess.run([ULTRALYTICS_PYTHON, "-c", "import ultralytics, onnx"], capture_output=True).returncode == 0
TINY = ["benchmarks/export_latency.py", "--models", "srrnet", "--imgsz", "64", "--rounds", "1", "--warmup", "1",
        "--threads", "1"]


def _run(*args, timeout=900):
    proc = subprocess.run([sys.executable, *args], capture_output=True, text=True, cwd=REPO, env=ENV,
                          timeout=timeout)
    assert proc.returncode == 0, proc.stderr[-3000:]
    return proc.stdout


def _runtimes(out: str, label: str = "srrnet-n srr 64") -> list[str]:
    return [line.split("|")[2].strip() for line in out.splitlines() if line.startswith(f"| {label} |")]


def test_srrnet26_end_to_end_file_is_timed_beside_srrnet_n(tmp_path):
    """--models srrnet26: the YOLO26 family's end-to-end ONNX file against SRR-Net-n's (YOLO11)
    file in the same run; without ultralytics the yolo26n-seg baseline is skipped with a note."""
    out = _run("benchmarks/export_latency.py", "--models", "srrnet26", "--formats", "onnx", "--imgsz", "64",
               "--rounds", "1", "--warmup", "1", "--threads", "1", "--ultralytics-python", sys.executable,
               "--results", str(tmp_path))
    runtimes = _runtimes(out, "srrnet26-n srr 64")
    assert runtimes[:3] == ["eager", "onnxruntime", "srrnet-n onnxruntime"]
    assert "no ONNX Runtime baselines: ultralytics is not importable" in out
    ratios = json.loads((tmp_path / "export_latency.json").read_text())["results"]["ratios"]
    assert ratios["ort srrnet26-n / srrnet-n"] > 0 and ratios["ort srrnet26-n / eager srrnet26-n"] > 0
    assert not any("yolo" in key for key in ratios)


def test_without_ultralytics_the_baselines_are_skipped_with_a_note(tmp_path):
    # this interpreter (the toolkit's venv) has no ultralytics: the export subprocess says so
    out = _run(*TINY, "--ultralytics-python", sys.executable, "--results", str(tmp_path))
    from harvest.engine.precision import cpu_has_native_bf16

    bf16 = ["eager bf16"] if cpu_has_native_bf16() else []
    assert _runtimes(out) == ["eager", "torchscript", "onnxruntime", "onnxruntime (legacy exporter)", *bf16]
    if bf16:
        assert "ratio ort srrnet-n / eager bf16 srrnet-n: " in out
    else:
        assert "no eager bf16 row: this CPU has no bf16 arithmetic" in out
    assert "no ONNX Runtime baselines: ultralytics is not importable" in out
    assert "ratio ort srrnet-n / eager srrnet-n: " in out
    assert "ratio of 10th percentiles ort srrnet-n / eager srrnet-n: " in out
    assert "ratio of CPU time ort srrnet-n / eager srrnet-n: " in out
    record = json.loads((tmp_path / "export_latency.json").read_text())
    assert record["provenance"]["cpu"] and record["provenance"]["load_average"] is not None
    ratios = set(record["results"]["ratios"])
    assert {"ort srrnet-n / eager srrnet-n", "p10 ort srrnet-n / eager srrnet-n",
            "cpu ort srrnet-n / eager srrnet-n"} <= ratios and not any("yolo" in key for key in ratios)
    assert "| srrnet-n srr 64 | onnxruntime |" in (tmp_path / "export_latency.md").read_text()


@pytest.mark.slow
@pytest.mark.skipif(not _ultralytics_exports(), reason="no ultralytics venv that exports ONNX: run `make ulvenv`")
def test_ultralytics_onnx_baselines_are_timed_beside_ours(tmp_path):
    out = _run(*TINY, "--ultralytics-python", ULTRALYTICS_PYTHON, "--results", str(tmp_path))
    assert {"yolo11n-seg onnxruntime", "yolo26n-seg onnxruntime"} <= set(_runtimes(out))
    assert "ratio ort srrnet-n / yolo11n-seg: " in out and "ratio ort srrnet-n / yolo26n-seg: " in out
    ratios = json.loads((tmp_path / "export_latency.json").read_text())["results"]["ratios"]
    assert ratios["ort srrnet-n / yolo11n-seg"] > 0


@pytest.mark.slow
@pytest.mark.skipif(not _ultralytics_exports(), reason="no ultralytics venv that exports ONNX: run `make ulvenv`")
def test_srrnet26_is_timed_against_yolo26n_seg_exported_nms_free(tmp_path):
    out = _run("benchmarks/export_latency.py", "--models", "srrnet26", "--formats", "onnx", "--imgsz", "64",
               "--rounds", "1", "--warmup", "1", "--threads", "1", "--ultralytics-python", ULTRALYTICS_PYTHON,
               "--results", str(tmp_path))
    assert "yolo26n-seg e2e onnxruntime" in _runtimes(out, "srrnet26-n srr 64")
    # ultralytics' NMS-free file: the top-k rows (k = all 84 anchors at 64 px) x (4 box, score, class, 32 coeffs)
    assert "yolo26n-seg e2e ONNX outputs: output0 (1, 84, 38)" in out
    assert "ratio ort srrnet26-n / yolo26n-seg e2e: " in out


def test_latency_half_on_the_cpu_times_bf16_against_fp32(tmp_path):
    out = _run("benchmarks/latency.py", "--sizes", "64", "--imgsz", "64", "--models", "n", "--rounds", "1",
               "--warmup", "1", "--threads", "1", "--no-e2e", "--half", "--results", str(tmp_path))
    assert "cpu bf16: avx512_bf16 " in out and "native bf16: " in out
    record = json.loads((tmp_path / "latency_bf16.json").read_text())["results"]
    if record["cpu_bf16"]["native_bf16"]:
        assert "| srrnet-n | bf16 |" in out and "ratio bf16 / fp32 srrnet-n: " in out
        assert record["ratios"]["bf16 / fp32 srrnet-n"] > 0
    else:
        assert "(no bf16 timing: this CPU has no bf16 arithmetic" in out
    # the forward table stays fp32 and the CLI contract's last line is unchanged
    assert "(fp16)" not in out
    last = out.strip().splitlines()[-1]
    assert last.startswith("ratio srrnet-n / yolo11n-seg: ") or "no yolo11n-seg baseline" in last


def test_bf16_cpu_reports_accuracy_drops_and_the_latency_ratio(tmp_path):
    """benchmarks/bf16_cpu.py on a tiny checkpoint and data set (imgsz 64): both precisions scored,
    the drops and the ratio written with the CPU's flags (or the fallback note without bf16)."""
    import torch

    from harvest.datasets.synth import generate
    from harvest.engine.checkpoint import FORMAT, FORMAT_VERSION, save_checkpoint
    from harvest.engine.config import load_config
    from harvest.engine.registry import build_model

    data = tmp_path / "fault"
    generate("fault", data, train=2, val=2, size="96x64", seed=1)
    torch.manual_seed(0)
    model = build_model("srrnet_n", num_classes=2, variant="srr")
    weights = save_checkpoint({"format": FORMAT, "format_version": FORMAT_VERSION, "task": "srrnet",
                               "model": "srrnet_n", "model_kwargs": {"num_classes": 2, "variant": "srr"},
                               "names": ["strawberry", "hand"], "state_dict": model.state_dict(), "ema": None,
                               "epoch": 0, "config": load_config("srrnet", ["train.imgsz=64"]), "extra": {}},
                              tmp_path / "w.pt")
    out = _run("benchmarks/bf16_cpu.py", "--weights", str(weights), "--data", str(data), "--latency-imgsz", "64",
               "--rounds", "1", "--warmup", "1", "--threads", "1", "--note", "untrained", "--results", str(tmp_path))
    assert "cpu bf16: avx512_bf16 " in out
    record = json.loads((tmp_path / "bf16_cpu.json").read_text())["results"]
    if record["cpu_bf16"]["native_bf16"]:
        assert "| fp32 |" in out and "| bf16 |" in out and "ratio bf16 / fp32: " in out
        assert set(record["drops"]) == {"box_mAP50_95", "mask_mAP50_95", "ripeness_MAE"}
        assert "imgsz 64" in record["budget"] and "(untrained)" in out
    else:
        assert "no bf16 measurement" in out


def test_onnx_profile_shares_by_operator(tmp_path):
    out = _run("benchmarks/onnx_profile.py", "--imgsz", "64", "--threads", "1", "--runs", "1", "--warmup", "1",
               "--ultralytics-python", sys.executable, "--results", str(tmp_path))
    assert "## srrnet-n (dynamo exporter)" in out and "## srrnet-n (legacy exporter)" in out
    models = json.loads((tmp_path / "onnx_profile.json").read_text())["results"]["models"]
    for name in ("srrnet-n (dynamo exporter)", "srrnet-n (legacy exporter)"):
        ops = models[name]["ops_ms"]
        assert ops["Conv"] > 0 and "ScatterND" not in ops and "DepthToSpace" in ops
