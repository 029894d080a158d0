"""The "COCO files and instance-mask PNGs" commands of docs/data.md (moved from the README, issue 25), run as written on tiny fixtures (issue 14).

import → data check → data show → data stats → train srrnet → eval srrnet for a COCO file and for a
folder of instance-ID PNGs, then export-coco. Only the training size changes (imgsz 64, 1 epoch).
"""

from __future__ import annotations

import re
import shlex
from pathlib import Path

import cv2
import pytest

from harvest_cli import run_harvest
from import_fixtures import write_coco, write_instance_pngs

REPO = Path(__file__).resolve().parents[2]
PAGE = REPO / "docs" / "data.md"
BLOCK = re.compile(r"### COCO files and instance-mask PNGs.*?```bash\n(.*?)```", re.S)


def readme_commands() -> list[list[str]]:
    block = BLOCK.search(PAGE.read_text(encoding="utf-8")).group(1)
    commands = []
    for line in block.splitlines():
        line = line.split("   #", 1)[0].strip()
        if line.startswith("harvest "):
            text = re.sub(r"--epochs \d+", "--epochs 1", line[len("harvest "):])
            commands.append(shlex.split(re.sub(r"--imgsz \d+", "--imgsz 64", text)))
    return commands


@pytest.mark.slow
def test_readme_import_commands_end_to_end(tmp_path, monkeypatch):
    write_coco(tmp_path / "coco")
    write_instance_pngs(tmp_path / "strawdi")
    monkeypatch.chdir(tmp_path)
    commands = readme_commands()
    verbs = [" ".join(c[:2]) for c in commands]
    for needed in ("data coco", "data masks", "data check", "data show", "train srrnet", "eval srrnet",
                   "data export-coco"):
        assert needed in verbs, f"docs/data.md block lost '{needed}'"
    outputs = {}
    for argv in commands:
        proc = run_harvest(*argv, env={"XDG_CACHE_HOME": str(tmp_path / "xdg")}, timeout=900)
        outputs[" ".join(argv)] = proc.stdout + proc.stderr
    for name in ("coco", "strawdi"):
        assert (tmp_path / "runs" / "srrnet" / name / "weights" / "best.pt").is_file()
        evals = [o for k, o in outputs.items() if k.startswith("eval srrnet") and f"data/{name}" in k]
        assert evals and "mAP50" in evals[0] and f"dataset root: {tmp_path / 'data' / name}" in evals[0]
        checks = [o for k, o in outputs.items() if k.startswith(f"data check data/{name}")]
        assert "problems: none" in checks[0]
    assert cv2.imread(str(tmp_path / "coco_grid.png")) is not None
    assert cv2.imread(str(tmp_path / "strawdi_grid.png")) is not None
    assert cv2.imread(str(tmp_path / "coco_stats.png")) is not None
    assert sorted(p.name for p in (tmp_path / "strawdi_coco").iterdir()) == ["train.json", "val.json"]
    # nothing was written into the sources
    assert sorted(p.name for p in (tmp_path / "coco").iterdir()) == ["images", "instances.json"]
    assert sorted(p.name for p in (tmp_path / "strawdi").iterdir()) == ["img", "label"]
