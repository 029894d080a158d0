"""Config defaults live only in harvest/configs/*.yaml (issue 20): code reads keys without restating
a default, and a run's saved config is completed from the YAML (``engine.config.run_config``)."""

import ast
from pathlib import Path

import pytest
import yaml

import harvest
from harvest.engine.config import default_config, run_config, with_defaults

PACKAGE = Path(harvest.__file__).parent
# .get("<a YAML key>", <literal>) calls that are not on a config dict: file → receiver, and why
NOT_CONFIG = {
    ("demo.py", "tables"): "the demo's result tables, keyed by table name",
    ("engine/loop.py", "ckpt"): "checkpoint fields (epochs planned), not the run's config",
    ("export/quantize.py", "meta"): "an exported file's meta.json",
}


def _yaml_keys() -> set[str]:
    keys: set[str] = set()

    def walk(node: dict) -> None:
        for key, value in node.items():
            keys.add(str(key))
            if isinstance(value, dict):
                walk(value)

    for path in (PACKAGE / "configs").glob("*.yaml"):
        walk(yaml.safe_load(path.read_text(encoding="utf-8")) or {})
    return keys


def _literal(node: ast.AST) -> bool:
    """A default written out in code: a constant other than None, or a literal container/negation."""
    if isinstance(node, ast.Constant):
        return node.value is not None
    return isinstance(node, (ast.Dict, ast.List, ast.Tuple, ast.Set, ast.UnaryOp))


def restated_defaults() -> list[str]:
    keys, found = _yaml_keys(), []
    for path in sorted(PACKAGE.rglob("*.py")):
        rel = path.relative_to(PACKAGE).as_posix()
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if not (isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute) and node.func.attr == "get"
                    and len(node.args) == 2):
                continue
            key, default = node.args
            if isinstance(key, ast.Constant) and key.value in keys and _literal(default):
                receiver = ast.unparse(node.func.value)
                if (rel, receiver) not in NOT_CONFIG:
                    found.append(f"{rel}:{node.lineno}: {ast.unparse(node)}")
    return found


def test_no_yaml_default_is_restated_in_code():
    assert restated_defaults() == [], "read the key (cfg['a']['b']) and let configs/*.yaml hold the default"


def test_the_scan_sees_a_restated_default(tmp_path, monkeypatch):
    fake = tmp_path / "harvest"
    (fake / "configs").mkdir(parents=True)
    (fake / "configs" / "x.yaml").write_text("loss:\n  ripeness_weighting: constant\n")
    (fake / "bad.py").write_text("w = cfg['loss'].get('ripeness_weighting', 'progloss')\n")
    monkeypatch.setattr(__import__(__name__), "PACKAGE", fake)
    assert restated_defaults() == ["bad.py:1: cfg['loss'].get('ripeness_weighting', 'progloss')"]


def test_ripeness_weighting_has_one_default():
    """The YAML says constant; the trainer's check and the end-to-end loss both read that value (the
    trainer's check once assumed progloss, the loss constant)."""
    from harvest.errors import HarvestError
    from harvest.srrnet.loss_e2e import E2ELoss
    from harvest.srrnet.train import validate_config

    cfg = default_config("srrnet")
    assert cfg["loss"]["ripeness_weighting"] == "constant"
    cfg["model"]["arch"] = "yolo26"
    assert E2ELoss.from_config(cfg, 2, "srr").ripeness_weighting == "constant"
    validate_config(cfg)
    cfg["loss"]["ripeness_weighting"] = "other"
    with pytest.raises(HarvestError, match="ripeness_weighting"):
        validate_config(cfg)
    old = {"task": "srrnet", "config": {"loss": {"box": 1.0}, "model": {"arch": "yolo26"}}}  # an older run's config
    completed = run_config(old)
    assert completed["loss"]["ripeness_weighting"] == "constant" and completed["loss"]["box"] == 1.0
    assert E2ELoss.from_config(completed, 2, "srr").ripeness_weighting == "constant"


def test_with_defaults_keeps_saved_values_and_fills_the_rest():
    merged = with_defaults("srrnet", {"postprocess": {"conf": 0.5}, "train": {"imgsz": 64}})
    assert merged["postprocess"] == {**default_config("srrnet")["postprocess"], "conf": 0.5}
    assert merged["train"]["imgsz"] == 64 and merged["val"] == default_config("srrnet")["val"]
    assert run_config({"task": "toy", "config": {"a": 1}}) == {"a": 1}
