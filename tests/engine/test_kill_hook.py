"""The resume tests' fault-injection hook (HARVEST_KILL_AFTER_EPOCH) can never crash a user's run."""

from __future__ import annotations

import pytest

from harvest.engine.loop import KILL_HOOK, kill_hook_epoch


@pytest.mark.parametrize("value, epoch", [(None, 0), ("", 0), ("0", 0), ("3", 3), (" 2 ", 2)])
def test_whole_numbers_set_the_epoch(monkeypatch, capsys, value, epoch):
    if value is None:
        monkeypatch.delenv(KILL_HOOK, raising=False)
    else:
        monkeypatch.setenv(KILL_HOOK, value)
    assert kill_hook_epoch() == epoch
    assert capsys.readouterr().err == ""


@pytest.mark.parametrize("value", ["abc", "1.5", "-1", "2 epochs"])
def test_anything_else_is_ignored_with_a_warning(monkeypatch, capsys, value):
    monkeypatch.setenv(KILL_HOOK, value)
    assert kill_hook_epoch() == 0
    err = capsys.readouterr().err
    assert err.startswith("warning: ") and KILL_HOOK in err and "ignored" in err
