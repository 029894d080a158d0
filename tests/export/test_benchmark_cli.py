"""``harvest benchmark`` (issue 24): the verdict, the interleaving, and the command on a tiny model.

Timings are never asserted (tests are not benchmarks); what is asserted is what the code decides
from them: which candidate is named, that every candidate ran every round, the skip reasons."""

import pytest

from harvest.export.benchmark import Row, interleaved, report_lines, verdict

from harvest_cli import run_harvest


def _row(name, median, score=None):
    return Row(name, ms=[median] * 3, score=None if score is None else {"box_mAP50_95": score})


def test_verdict_is_the_fastest_within_the_tolerance_of_eager():
    rows = [_row("eager", 30.0, 0.500), _row("onnx", 10.0, 0.495), _row("onnx-int8", 6.0, 0.480),
            Row("eager-bf16", note="skipped")]
    assert verdict(rows, "box_mAP50_95").name == "onnx"          # int8 is faster but loses 0.02
    rows[2].score["box_mAP50_95"] = 0.4905                          # now within 0.01
    assert verdict(rows, "box_mAP50_95").name == "onnx-int8"
    assert verdict(rows, None).name == "onnx-int8"                  # unscored: the fastest timed
    assert verdict([Row("eager", note="skipped")], None) is None


def test_interleaved_runs_every_call_once_per_round_in_turn():
    order = []
    times = interleaved({"a": lambda: order.append("a"), "b": lambda: order.append("b")}, rounds=3, warmup=1)
    assert order == ["a", "b"] * 4 and [len(v) for v in times.values()] == [3, 3]


def test_report_names_the_verdict_and_the_floor():
    rows = [_row("eager", 30.0, 0.5), _row("onnx", 10.0, 0.5)]
    report = {"cpu": "cpu: test", "task": "srrnet", "imgsz": 64, "rows": rows, "metric": "box_mAP50_95",
              "best": verdict(rows, "box_mAP50_95"), "load_before": [0.1, 0.1, 0.1], "load_after": [0.2, 0.1, 0.1],
              "gemm_gflops": 100.0, "model_gflops": 0.5}
    lines = report_lines(report)
    onnx = next(line for line in lines if line.startswith("onnx"))
    assert onnx.split()[1:5] == ["10.0", "10.0", "0.33", "2.0"]      # median, p10, / eager, / floor (5 ms)
    assert lines[-1] == "fastest within 0.01 box_mAP50_95 of eager fp32: onnx (10.0 ms)"


def test_benchmark_slip_command(checkpoints):
    proc = run_harvest("benchmark", "slip", "--weights", checkpoints["slip"], "--formats", "eager,eager-bf16,onnx",
                       "--rounds", "2", "--warmup", "0")
    lines = proc.stdout.splitlines()
    assert lines[0].startswith("cpu: ") and "avx2" in lines[0]
    names = [line.split()[0] for line in lines[2:5]]
    assert names == ["eager", "eager-bf16", "onnx"]
    onnx = lines[4].split()
    assert float(onnx[1]) > 0 and float(onnx[3]) > 0                # timed, with its ratio to eager
    assert lines[-1].startswith("fastest (not scored; pass --data to check accuracy): ")


@pytest.mark.parametrize("args, message", [
    (["--formats", "eager,tensorrt"], "unknown --formats tensorrt"),
    (["--rounds", "0"], "--rounds 0 must be >= 1"),
])
def test_benchmark_bad_options_are_one_error_line(checkpoints, args, message):
    proc = run_harvest("benchmark", "slip", "--weights", checkpoints["slip"], *args, check=False)
    assert proc.returncode == 2 and proc.stderr.strip().splitlines() == [proc.stderr.strip()]
    assert message in proc.stderr and "Traceback" not in proc.stderr
