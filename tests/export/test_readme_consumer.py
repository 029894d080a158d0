"""The consumer example printed in docs/export.md (the quick start the README links) runs as written, without harvest importable: with the
torch.export file it loads, and with each commented ``--format`` alternative in its place."""

import re
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest

from harvest.export.export import export_model
from harvest.export.formats import SUFFIX

REPO = Path(__file__).resolve().parents[2]
PAGE = REPO / "docs" / "export.md"  # the README's "Export to a robot" block moved here (issue 25)
BLOCK = re.compile(r"## Quick start \(the README's commands and the tested consumer\).*?```python\n(.*?)```", re.S)
HARNESS = "import runpy, sys; sys.modules['harvest'] = None; runpy.run_path(sys.argv[1], run_name='__main__')"
LOAD_LINE = re.compile(r"^model = torch\.export\.load\(.*$", re.M)


def _block_for(fmt: str) -> str:
    """The page's block, its loading line replaced by the commented one of ``fmt`` (as a user would)."""
    code = BLOCK.search(PAGE.read_text(encoding="utf-8")).group(1)
    assert 'post["conf"]' in code and LOAD_LINE.search(code)
    if fmt != "exported":
        alternative = re.search(rf"^# --format {fmt}: (.*)$", code, re.M)
        assert alternative, f"the docs/export.md block has no '# --format {fmt}:' line"
        code = LOAD_LINE.sub(lambda _: alternative.group(1), code)
    # an untrained model scores below the packaged conf 0.25: keep every anchor so the loop runs
    return code.replace('post["conf"]', "0.0")


@pytest.mark.parametrize("fmt", ["exported", "torchscript", pytest.param("aoti", marks=pytest.mark.slow)])
def test_readme_consumer_block_runs_without_harvest(checkpoints, tmp_path, fmt):
    (tmp_path / "consumer.py").write_text(_block_for(fmt))
    export_model("srrnet", checkpoints["srrnet"], fmt, out=tmp_path / f"best{SUFFIX[fmt]}")
    image = np.random.default_rng(0).integers(0, 256, (48, 64, 3), dtype=np.uint8)
    cv2.imwrite(str(tmp_path / "frame.jpg"), image)
    proc = subprocess.run([sys.executable, "-I", "-c", HARNESS, str(tmp_path / "consumer.py")], cwd=tmp_path,
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-2000:]
    lines = proc.stdout.splitlines()
    assert lines, "the example printed no detection"
    for line in lines:  # every printed detection names a class of the model, a score and a box
        assert line.split()[0] in ("strawberry", "hand") and "ripeness" in line
