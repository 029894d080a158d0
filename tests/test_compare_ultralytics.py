"""benchmarks/compare_ultralytics.py and its ultralytics-venv half: the RLE it writes, and a tiny
matrix end to end (slow, needs the ultralytics venv)."""

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

REPO = Path(__file__).resolve().parents[1]
ULTRALYTICS_VENV = Path(os.environ.get("HARVEST_ULTRALYTICS_VENV", "/work/ulvenv"))
sys.path.insert(0, str(REPO / "benchmarks"))


def test_mask_to_rle_decodes_to_the_mask_with_pycocotools():
    mask_utils = pytest.importorskip("pycocotools.mask")
    from _ultralytics_side import mask_to_rle

    rng = np.random.default_rng(0)
    for mask in (rng.random((7, 5)) > 0.5, np.ones((4, 6), bool), np.zeros((3, 3), bool)):
        rle = mask_to_rle(mask)
        assert rle["size"] == list(mask.shape)
        coded = mask_utils.frPyObjects(rle, *rle["size"])
        assert np.array_equal(mask_utils.decode(coded).astype(bool), mask)


@pytest.mark.slow
@pytest.mark.skipif(not (ULTRALYTICS_VENV / "bin" / "python").exists(), reason="no ultralytics venv")
def test_tiny_matrix_counts_matched_steps_and_pairs_the_runs(tmp_path):
    """8 images, batch 4, 1 epoch: both tools take 2 optimizer steps (counted, not derived), both
    runs are scored by the toolkit's evaluator and the paired row is reported."""
    env = dict(os.environ, OMP_NUM_THREADS="1")
    cmd = [sys.executable, "benchmarks/compare_ultralytics.py", "--work", str(tmp_path / "work"),
           "--configs", "srrnet26-n seg,yolo26n-seg nbs=batch", "--seeds", "0", "--train", "8", "--val", "4",
           "--size", "64", "--imgsz", "64", "--epochs", "1", "--batch", "4", "--jobs", "2",
           "--ulvenv", str(ULTRALYTICS_VENV), "--results", str(tmp_path), "--name", "tiny"]
    proc = subprocess.run(cmd, capture_output=True, text=True, cwd=REPO, env=env, timeout=900)
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-2000:]
    summary = json.loads((tmp_path / "tiny.json").read_text())["results"]
    steps = {name: entry["optimizer steps"]["values"] for name, entry in summary["configs"].items()}
    assert steps == {"srrnet26-n seg": [2], "yolo26n-seg nbs=batch": [2]}
    (pair,) = summary["comparisons"]
    assert (pair["a"], pair["b"], pair["difference"]["seeds"]) == ("srrnet26-n seg", "yolo26n-seg nbs=batch", [0])
    assert "ultralytics own val" in summary["configs"]["yolo26n-seg nbs=batch"]
