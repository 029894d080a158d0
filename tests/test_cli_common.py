"""CLI checks written once (issue 20): the table --out check and --resume's run folder live in
cli/common.py; every trainer resolves --resume and refuses --weights beside it the same way."""

from pathlib import Path

import pytest

import harvest
from harvest.cli.common import check_table_out, resume_folder
from harvest.errors import HarvestError

PACKAGE = Path(harvest.__file__).parent


def test_resume_folder():
    assert resume_folder(False, None) is None and resume_folder(False, Path("run")) is None
    assert resume_folder(True, Path("run")) == Path("run")
    with pytest.raises(HarvestError, match="--resume needs the run folder: pass --out"):
        resume_folder(True, None)


def test_check_table_out():
    check_table_out(None)
    check_table_out(Path("t.json"))
    with pytest.raises(HarvestError, match="unknown output format"):
        check_table_out(Path("t.txt"))


def test_cli_checks_are_written_once():
    for needle in ("check_out_path(", "--resume needs"):
        where = [p.relative_to(PACKAGE).as_posix() for p in PACKAGE.rglob("*.py")
                 if needle in p.read_text(encoding="utf-8") and p.name != "tables.py"]
        assert where == ["cli/common.py"], (needle, where)


@pytest.mark.parametrize("trainer", ["srrnet", "grasp", "slip"])
def test_every_trainer_refuses_weights_with_resume(trainer, tmp_path):
    from harvest.classifiers.train_grasp import train_grasp
    from harvest.classifiers.train_slip import train_slip
    from harvest.srrnet.train import train_srrnet

    train = {"srrnet": train_srrnet, "grasp": train_grasp, "slip": train_slip}[trainer]
    with pytest.raises(HarvestError, match="pass one of --resume or --weights"):
        train(tmp_path, resume=tmp_path, weights=tmp_path / "w.pt")


@pytest.mark.parametrize("task", ["srrnet", "grasp", "slip"])
def test_every_trainer_resolves_resume_the_same_way(task, tmp_path):
    from harvest.engine.run import resume_checkpoint

    with pytest.raises(HarvestError, match="nothing to resume"):
        resume_checkpoint(task, tmp_path)
