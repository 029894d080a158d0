"""harvest.engine.config: packaged defaults, typed --set overrides, user files, errors."""

import pytest

from harvest.engine.config import CONFIG_NAMES, apply_overrides, default_config, flatten, load_config, merge_file
from harvest.errors import HarvestError

BASE = {"a": {"b": 1, "c": 0.5, "flag": False, "name": "x", "pair": [1.0, 2.0]}, "top": None}


def test_every_packaged_config_loads_and_every_key_is_commented():
    from importlib import resources

    for name in CONFIG_NAMES:
        path = resources.files("harvest").joinpath("configs", f"{name}.yaml")
        if not path.is_file():
            continue  # a task's config arrives with its issue
        cfg = default_config(name)
        assert isinstance(cfg, dict) and cfg
        for line in path.read_text(encoding="utf-8").splitlines():
            stripped = line.strip()
            is_leaf = ":" in stripped and stripped.split(":", 1)[1].split("#", 1)[0].strip() != ""
            if stripped and not stripped.startswith("#") and is_leaf:  # every value says its unit and reason
                assert "#" in stripped, f"{name}.yaml: key without a comment: {stripped}"


def test_flatten():
    assert flatten({"a": {"b": 1}, "c": 2}) == {"a.b": 1, "c": 2}


@pytest.mark.parametrize("item,key,value", [("a.b=3", "b", 3), ("a.c=2", "c", 2.0), ("a.flag=true", "flag", True),
                                            ("a.name=12", "name", "12"), ("a.pair=[3, 4]", "pair", [3, 4])])
def test_overrides_convert_to_the_default_type(item, key, value):
    out = apply_overrides(BASE, [item])
    assert out["a"][key] == value and type(out["a"][key]) is type(value)
    assert BASE["a"]["b"] == 1  # the input is not modified


def test_none_default_accepts_any_scalar():
    assert apply_overrides(BASE, ["top=0.25"])["top"] == 0.25


@pytest.mark.parametrize("item,needle", [("a.zz=1", "unknown config key 'a.zz'"), ("a.b", "key=value"),
                                         ("a.b=1.5", "expects an integer"), ("a.c=abc", "expects a number"),
                                         ("a.flag=3", "true or false"), ("a.pair=5", "expects a list")])
def test_bad_overrides(item, needle):
    with pytest.raises(HarvestError, match=needle):
        apply_overrides(BASE, [item])


def test_unknown_key_lists_valid_keys():
    with pytest.raises(HarvestError) as info:
        apply_overrides(BASE, ["nope=1"])
    assert "a.b" in str(info.value) and "a.pair" in str(info.value)


def test_merge_file_names_file_and_line(tmp_path):
    path = tmp_path / "user.yaml"
    path.write_text("a:\n  b: 4\n  bogus: 1\n")
    with pytest.raises(HarvestError) as info:
        merge_file(BASE, path)
    assert str(info.value).startswith(f"{path}:3:")
    path.write_text("a:\n  b: 4\n")
    assert merge_file(BASE, path)["a"]["b"] == 4
    path.write_text("a: [unclosed\n")
    with pytest.raises(HarvestError, match="not valid YAML"):
        merge_file(BASE, path)
    with pytest.raises(HarvestError, match="not found"):
        merge_file(BASE, tmp_path / "missing.yaml")


def test_load_config_runtime_defaults_and_override():
    cfg = load_config("harvestflex", ["compensation.tolerance_mm=12"])
    assert cfg["compensation"]["tolerance_mm"] == 12.0 and cfg["compensation"]["trigger"] == "any"
    assert cfg["monitors"]["ripeness_threshold"] == 0.8
    with pytest.raises(HarvestError, match="unknown config"):
        load_config("nope")
