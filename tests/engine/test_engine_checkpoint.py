"""The one checkpoint loader trusts nothing: unsafe pickles, truncation, wrong model, not-a-checkpoint."""

import os
import pickle
import random
import zipfile

import pytest
import torch

from harvest.engine.checkpoint import (FORMAT, FORMAT_VERSION, load_checkpoint, load_state_dict_file,
                                       save_checkpoint)
from harvest.errors import HarvestError


def _ckpt(**over):
    ckpt = {"format": FORMAT, "format_version": FORMAT_VERSION, "task": "grasp",
            "model": "grasp_mobilenet_v3_small", "model_kwargs": {"num_classes": 3},
            "names": ["ripe", "empty", "unripe"], "state_dict": {"w": torch.arange(4.0)},
            "rng": {"python": [3, [1, 2, 3], None]}, "epoch": 1, "epochs": 2}
    ckpt.update(over)
    return ckpt


class _Evil:
    def __init__(self, marker):
        self.marker = marker

    def __reduce__(self):
        return (os.system, (f"touch {self.marker}",))


@pytest.mark.parametrize("container", ["raw_pickle", "torch_save"])
def test_malicious_pickle_is_refused_and_never_runs(tmp_path, container):
    marker = tmp_path / "pwned"
    path = tmp_path / "evil.pt"
    payload = {"format": FORMAT, "state_dict": {}, "x": _Evil(marker)}
    if container == "raw_pickle":
        path.write_bytes(pickle.dumps(payload, protocol=2))
    else:
        torch.save(payload, path)
    with pytest.raises(HarvestError, match="unsafe unpickling") as info:
        load_checkpoint(path)
    assert str(path) in str(info.value)
    with pytest.raises(HarvestError, match="unsafe unpickling"):
        load_state_dict_file(path)
    assert not marker.exists(), "the payload's command ran"


def test_truncated_checkpoint(tmp_path):
    good = tmp_path / "good.pt"
    save_checkpoint(_ckpt(), good)
    data = good.read_bytes()
    bad = tmp_path / "cut.pt"
    bad.write_bytes(data[: len(data) // 2])
    with pytest.raises(HarvestError, match="truncated") as info:
        load_checkpoint(bad)
    assert str(bad) in str(info.value)


def test_empty_missing_and_text_files(tmp_path):
    empty = tmp_path / "empty.pt"
    empty.write_bytes(b"")
    with pytest.raises(HarvestError, match="empty file"):
        load_checkpoint(empty)
    with pytest.raises(HarvestError, match="not found"):
        load_checkpoint(tmp_path / "nope.pt")
    text = tmp_path / "notes.pt"
    text.write_text("hello, not a checkpoint\n")
    with pytest.raises(HarvestError, match="not a PyTorch checkpoint"):
        load_checkpoint(text)
    zipped = tmp_path / "other.pt"
    with zipfile.ZipFile(zipped, "w") as zf:
        zf.writestr("readme.txt", "a zip, but no torch archive")
    with pytest.raises(HarvestError):
        load_checkpoint(zipped)


def test_plain_state_dict_is_not_a_harvest_checkpoint_but_loads_as_weights(tmp_path):
    path = tmp_path / "sd.pt"
    torch.save({"a": torch.ones(2)}, path)
    with pytest.raises(HarvestError, match="not a harvest checkpoint"):
        load_checkpoint(path)
    assert torch.equal(load_state_dict_file(path)["a"], torch.ones(2))


def test_expect_mismatch_names_both(tmp_path):
    path = tmp_path / "c.pt"
    save_checkpoint(_ckpt(), path)
    assert load_checkpoint(path, expect={"task": "grasp", "num_classes": 3})["epoch"] == 1
    with pytest.raises(HarvestError, match="task 'grasp', expected 'slip'"):
        load_checkpoint(path, expect={"task": "slip"})
    with pytest.raises(HarvestError, match="num_classes '3', expected '2'"):
        load_checkpoint(path, expect={"num_classes": 2})
    with pytest.raises(HarvestError, match="model 'grasp_mobilenet_v3_small', expected 'slip_lstm'"):
        load_checkpoint(path, expect={"model": "slip_lstm"})


def test_atomic_write_keeps_old_file_when_write_fails(tmp_path, monkeypatch):
    path = tmp_path / "last.pt"
    save_checkpoint(_ckpt(epoch=1), path)

    def broken_save(obj, fh):
        fh.write(b"PK partial")
        raise OSError("disk full")

    monkeypatch.setattr(torch, "save", broken_save)
    with pytest.raises(OSError):
        save_checkpoint(_ckpt(epoch=2), path)
    monkeypatch.undo()
    assert load_checkpoint(path)["epoch"] == 1
    assert [p.name for p in tmp_path.iterdir()] == ["last.pt"], "temporary file left behind"


def test_save_refuses_objects_and_nan_weights(tmp_path):
    with pytest.raises(TypeError, match="tensors and primitives"):
        save_checkpoint(_ckpt(extra={"obj": object()}), tmp_path / "x.pt")
    with pytest.raises(ValueError, match="non-finite"):
        save_checkpoint(_ckpt(state_dict={"w": torch.tensor([1.0, float("nan")])}), tmp_path / "y.pt")
    assert not (tmp_path / "x.pt").exists() and not (tmp_path / "y.pt").exists()


def test_random_bytes_are_not_a_checkpoint_rather_than_unsafe(tmp_path):
    # issue 23: the weights_only unpickler calls random bytes "Weights only load failed"; they are no
    # checkpoint at all, and must not be told to "need unsafe unpickling"
    for seed in range(4):
        path = tmp_path / f"random{seed}.pt"
        path.write_bytes(random.Random(seed).randbytes(4096))
        with pytest.raises(HarvestError, match="not a PyTorch checkpoint") as info:
            load_checkpoint(path)
        assert "unsafe" not in str(info.value) and str(path) in str(info.value)
        with pytest.raises(HarvestError, match="not a PyTorch checkpoint"):
            load_state_dict_file(path)
