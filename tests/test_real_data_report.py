"""benchmarks/real_data.py's YOLO26 comparison by head: the same head on both sides, each tool's default
marked, a head's curve drop only where that head was logged (issue 26)."""

import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO / "benchmarks"))

import real_data  # noqa: E402


def _result(config, seed, o2o, o2m, default):
    payload = {h: {"strawberry": {"box": {"mAP50_95": v[0]}, "mask": {"mAP50_95": v[1]}},
                   "all": {"box": {"mAP50_95": v[0], "mAP50": v[0] + 0.3},
                           "mask": {"mAP50_95": v[1], "mAP50": v[1] + 0.2}}}
               for h, v in (("one2one", o2o), ("one2many", o2m))}
    return {"config": config, "seed": seed, "measured": payload[default], "heads": payload,
            "train_seconds": 1.0, "optimizer_steps": 10}


def test_yolo26_gaps_compare_the_same_head_of_both_tools():
    ours, theirs = real_data.PAIRS["yolo26"]
    results = []
    for seed, shift in ((0, 0.0), (1, 0.02), (2, 0.04)):
        results.append(_result(ours, seed, (0.60 + shift, 0.76), (0.70 + shift, 0.82), "one2one"))
        results.append(_result(theirs, seed, (0.62 + shift, 0.72), (0.66 + shift, 0.77), "one2many"))
    rising = [0.1, 0.2, 0.3, 0.4, 0.5]
    falling = [0.1, 0.2, 0.3, 0.4, 0.2]  # a 50 % drop in the last epoch
    curves = {ours: {s: {"fitness": rising, "box mAP50-95": rising, real_data.ONE2MANY + "fitness": falling,
                         real_data.ONE2MANY + "box mAP50-95": rising} for s in range(3)},
              theirs: {s: {"fitness": rising, "box mAP50-95": rising} for s in range(3)}}
    setup = {"epochs": 5}
    summary = real_data.summarise(results, curves, setup)
    by_head = summary["gaps"]["yolo26"]["by head"]
    assert by_head["one2one"]["strawberry box mAP50-95"] == pytest.approx(-0.02)
    assert by_head["one2many"]["strawberry box mAP50-95"] == pytest.approx(0.04)
    assert by_head["one2many"]["strawberry mask mAP50-95"] == pytest.approx(0.05)
    # the default-vs-default gap mixes the heads: harvest's one-to-one against ultralytics' one-to-many
    assert summary["gaps"]["yolo26"]["strawberry box mAP50-95"] == pytest.approx(0.62 - 0.68)
    heads = summary["configs"][ours]["heads"]
    assert heads["one2many"]["largest post-warm-up drop, fitness"]["max"] == pytest.approx(0.5)
    assert heads["one2one"]["largest post-warm-up drop, fitness"]["max"] == 0.0
    ul = summary["configs"][theirs]["heads"]
    assert "largest post-warm-up drop, fitness" not in ul["one2one"]  # ultralytics logs its default head only
    assert "largest post-warm-up drop, fitness" in ul["one2many"]
    text = real_data.report_markdown(summary | {"setup": _setup()})
    assert "| yolo26n-seg nbs=batch | one-to-one head, top-k | no | 0.640 ± 0.020 |" in text
    assert "| srrnet26-n seg | one-to-one head, top-k | yes | 0.620 ± 0.020 |" in text
    assert "not logged" in text


def _setup():
    return {"versions": 1, "val_fraction": 0.2, "split_seed": 0, "images": {"train": 8, "val": 2},
            "source_photos": {"train": 8, "val": 2}, "imgsz": 64, "batch": 2, "epochs": 5, "threads": 1,
            "jobs": 1, "seeds": [0, 1, 2], "training_commits": ["0" * 40], "ultralytics_version": "x"}


def test_compare_ultralytics_pairs_yolo26_runs_head_against_head():
    import compare_ultralytics as cmp

    results = []
    for seed in (0, 1):
        results.append(_result("srrnet26-n seg", seed, (0.50, 0.60), (0.55, 0.65 + seed / 100), "one2one"))
        results.append(_result("yolo26n-seg nbs=batch", seed, (0.45, 0.50), (0.60, 0.70), "one2many"))
    summary = cmp.build_summary(results, {})
    (item,) = [c for c in summary["comparisons"] if c["a"] == "srrnet26-n seg"]
    assert item["difference"]["box mAP50-95"]["mean"] == pytest.approx(-0.10)  # defaults: o2o − o2m
    assert item["by head"]["one2one"]["box mAP50-95"]["mean"] == pytest.approx(0.05)
    assert item["by head"]["one2many"]["box mAP50-95"]["mean"] == pytest.approx(-0.05)
    assert item["by head"]["one2many"]["mask mAP50-95"]["values"] == pytest.approx([-0.05, -0.04])
    without = [{k: v for k, v in r.items() if k != "heads"} for r in results]
    assert cmp.paired_by_head(without, "srrnet26-n seg", "yolo26n-seg nbs=batch") is None
    assert "| srrnet26-n seg − yolo26n-seg nbs=batch | one-to-one, top-k | 0.050 ± 0.000 |" in \
        cmp.report_markdown(summary, _cmp_setup())


def _cmp_setup():
    return {"train": 8, "val": 2, "size": "64", "data_seed": 0, "imgsz": 64, "epochs": 1, "batch": 2,
            "threads": 1, "jobs": 1, "seeds": [0, 1]}
