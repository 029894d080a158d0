"""Smoke runs of the latency benchmarks and run_all on tiny settings (they measure, never assert speed)."""

import json
import os
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
ENV = dict(os.environ, OMP_NUM_THREADS="1", PYTHONPATH=str(REPO))


def _run(*args, timeout=600):
    proc = subprocess.run([sys.executable, *args], capture_output=True, text=True, cwd=REPO, env=ENV,
                          timeout=timeout)
    assert proc.returncode == 0, proc.stderr[-3000:]
    return proc.stdout


def test_latency_prints_table_and_end_to_end_stages(tmp_path):
    out = _run("benchmarks/latency.py", "--sizes", "64", "--imgsz", "64", "--models", "n", "--rounds", "1",
               "--warmup", "1", "--threads", "1", "--frame", "96x64", "--candidates", "10",
               "--results", str(tmp_path))
    assert "| srrnet-n | 64 |" in out and "| srrnet-n + decode | 64 |" in out
    # the YOLO26 family beside it: the seg variant has YOLO26n-seg's parameter count
    assert "| srrnet26-n seg | 64 | 3,053,510 |" in out and "| srrnet26-n + top-k | 64 |" in out
    assert "| srrnet26-n seg + top-k | 64 | 3,053,510 |" in out  # the like-for-like row for yolo26n-seg
    assert "| postprocess (top-k, masks) |" in out and "ratio srrnet26-n / srrnet-n: " in out
    md = (tmp_path / "latency.md").read_text()
    assert "ratio srrnet26-n / srrnet-n" in md and "| srrnet26-n |" in md
    assert json.loads((tmp_path / "latency.json").read_text())["provenance"]
    assert "| srrnet-n seg | 64 | 2,842,998 |" in out  # the seg variant has YOLO11n-seg's parameter count
    assert "| srrnet-n NCHW | 64 |" in out  # the inference rewrites without the channels_last layout
    assert "| postprocess (NMS, masks) |" in out and "| total |" in out
    last = out.strip().splitlines()[-1]
    try:
        import ultralytics  # noqa: F401
        assert last.startswith("ratio srrnet-n / yolo11n-seg: ")
        assert "ratio srrnet26-n / yolo26n-seg: " in out
    except ImportError:
        assert "no yolo11n-seg baseline" in last


def test_params26_prints_counts_and_writes_the_artifact(tmp_path):
    out = _run("benchmarks/params26.py", "--scales", "n", "--results", str(tmp_path))
    assert "| srrnet26_n | seg | 3,053,510 | 2,689,274 |" in out
    assert "| srrnet26_n | srr |" in out and (tmp_path / "params26.md").exists()
    rows = json.loads((tmp_path / "params26.json").read_text())["results"]
    assert [r["variant"] for r in rows] == ["det", "seg", "srr"]


def test_export_latency_reports_ratios_to_eager():
    out = _run("benchmarks/export_latency.py", "--models", "slip", "--rounds", "2", "--warmup", "1", "--threads", "1")
    rows = [line for line in out.splitlines() if line.startswith("| slip lstm 5x7 |")]
    assert [r.split("|")[2].strip() for r in rows] == ["eager", "torchscript", "onnxruntime"]
    assert rows[0].rstrip(" |").endswith("1.00")


def test_run_all_writes_a_markdown_report(tmp_path):
    report = tmp_path / "REPORT.md"
    out = _run("benchmarks/run_all.py", "--only", "export_latency", "--quick", "--out", str(report),
               "--args", "export_latency=--models slip --rounds 1 --threads 1")
    assert f"wrote {report}" in out
    text = report.read_text()
    assert text.startswith("# harvest benchmark report")
    assert "| [export_latency](#export-latency) | 0 |" in text
    assert "benchmarks/export_latency.py --models slip --rounds 1 --threads 1 --quick" in text
    assert "| slip lstm 5x7 | onnxruntime |" in text


def test_run_all_rejects_an_unknown_benchmark(tmp_path):
    proc = subprocess.run([sys.executable, "benchmarks/run_all.py", "--only", "nope", "--out", str(tmp_path / "r.md")],
                          capture_output=True, text=True, cwd=REPO, env=ENV, timeout=120)
    assert proc.returncode != 0 and "no benchmark 'nope'" in proc.stderr


def test_repeats_pool_the_rounds_and_report_ratio_mean_and_sd():
    sys.path.insert(0, str(REPO / "benchmarks"))
    from common import mean_sd_text, pool_timings, timing_of

    first, second = {"a": timing_of([1.0, 2.0, 3.0])}, {"a": timing_of([10.0, 20.0])}
    pooled = pool_timings([first, second])["a"]
    assert pooled.rounds == 5 and pooled.median_ms == 3.0 and pooled.samples == (1.0, 2.0, 3.0, 10.0, 20.0)
    assert mean_sd_text([1.0]) == "1.00"
    assert mean_sd_text([0.99, 1.01, 1.03]) == "1.01 ± 0.02 (3 repeats: 0.99, 1.01, 1.03)"


def test_export_latency_repeats_write_every_repeat_ratio(tmp_path):
    out = _run("benchmarks/export_latency.py", "--models", "srrnet", "--formats", "onnx", "--no-baselines",
               "--imgsz", "64", "--rounds", "2", "--repeats", "2", "--warmup", "1", "--threads", "1",
               "--results", str(tmp_path))
    assert "(2 repeats: " in out.split("ratio ort srrnet-n / eager srrnet-n: ")[1].splitlines()[0]
    record = json.loads((tmp_path / "export_latency.json").read_text())["results"]
    values = record["ratio_repeats"]["ort srrnet-n / eager srrnet-n"]
    assert len(values) == 2 and all(v > 0 for v in values)
    assert abs(record["ratios"]["ort srrnet-n / eager srrnet-n"] - sum(values) / 2) < 1e-9


def test_bf16_accuracy_target_holds_a_seg_model_to_its_map_drops_only():
    """A checkpoint without the ripeness branch reports no MAE in either precision: the accuracy target
    is then the two mAP drops alone (it read as 'NOT met' for a seg checkpoint with drops of 0.002)."""
    sys.path.insert(0, str(REPO / "benchmarks"))
    from bf16_cpu import accuracy_met

    seg = {"fp32": {"ripeness_MAE": None}, "bf16": {"ripeness_MAE": None}}
    srr = {"fp32": {"ripeness_MAE": 0.10}, "bf16": {"ripeness_MAE": 0.11}}
    small = {"box_mAP50_95": 0.002, "mask_mAP50_95": -0.001, "ripeness_MAE": None}
    assert accuracy_met(seg, small)
    assert not accuracy_met(seg, small | {"mask_mAP50_95": 0.02})  # an mAP drop beyond 0.01 still fails
    assert not accuracy_met(srr, small)  # a model with ripeness but no MAE drop measured: not met
    assert accuracy_met(srr, small | {"ripeness_MAE": 0.004})
    assert not accuracy_met(srr, small | {"ripeness_MAE": 0.01})


def test_predict_e2e_times_forward_and_predict_per_runtime(tmp_path, checkpoints):
    """Smoke run on a tiny checkpoint and two tiny photos: one row per runtime, the ratio lines, the
    artifact with the detections per frame."""
    import cv2
    import numpy as np

    images = tmp_path / "images"
    images.mkdir()
    for i in range(2):
        cv2.imwrite(str(images / f"{i}.png"), np.random.default_rng(i).integers(0, 255, (48, 64, 3), dtype=np.uint8))
    out = _run("benchmarks/predict_e2e.py", "--weights", str(checkpoints["srrnet"]), "--images", str(images),
               "--imgsz", "64", "--rounds", "2", "--warmup", "1", "--repeats", "1", "--threads", "1",
               "--formats", "eager,onnx", "--results", str(tmp_path / "res"))
    assert "ratio predict / forward" in out and out.count("ratio predict / forward") == 2
    data = json.loads((tmp_path / "res" / "predict_e2e.json").read_text())["results"]
    assert [row["runtime"] for row in data["rows"]] == ["eager", "onnx"]
    assert len(data["models"][0]["detections"]) == 2
    # predict is the whole call: detections in the photo's pixels (48×64), in every runtime
    assert data["models"][0]["predict_image_size"] == {"eager": [48, 64], "onnx": [48, 64]}
