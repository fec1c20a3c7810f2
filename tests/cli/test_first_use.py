"""The first-use note and the warm-up registry (aerospline.warmup)."""

from __future__ import annotations

import importlib
import io

import pytest

from aerospline import warmup
from aerospline.cli import COMMANDS, _first_use


class _Tty(io.StringIO):
    def isatty(self):
        return True


@pytest.fixture
def stamps(tmp_path, monkeypatch):
    """An empty stamp directory and a process that has warmed nothing."""
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path))
    monkeypatch.setattr(warmup, "_warm", {})
    return tmp_path / "aerospline"


def test_every_group_names_real_modules_and_warm_ups():
    """Group modules exist and hold numba kernels with cache=True; warm-ups are callables;
    every command's groups exist (a renamed module or function fails here)."""
    from numba.core.dispatcher import Dispatcher

    for group in warmup.GROUPS.values():
        for name in group.modules:
            mod = importlib.import_module(name)
            kernels = [v for v in vars(mod).values() if isinstance(v, Dispatcher)]
            assert kernels and all(k._cache._cache_file is not None for k in kernels), name
        assert callable(warmup._call(group.warm_up))  # every group: aerospline warmup
    for command, groups in warmup.COMMAND_GROUPS.items():
        assert command in COMMANDS and set(groups) <= set(warmup.GROUPS)


def test_a_group_is_cold_until_marked_and_cold_again_when_its_source_changes(stamps,
                                                                           monkeypatch):
    assert warmup.is_cold("route")
    warmup.mark(["route"])
    assert not warmup.is_cold("route")
    assert any(p.name.startswith("route-") for p in stamps.iterdir())
    # another source (as numba's own index: size and modification time) is another key
    real_key = warmup._key
    monkeypatch.setattr(warmup, "_key", lambda g: real_key(g) + "x")
    assert warmup.is_cold("route")


def test_warm_runs_once_per_process_and_stamps(stamps, monkeypatch):
    calls = []
    monkeypatch.setitem(warmup.GROUPS, "team", warmup.KernelGroup(
        "team", warmup.GROUPS["team"].modules, "tests.cli.test_first_use:_count_call"))
    monkeypatch.setattr(importlib.import_module("tests.cli.test_first_use"), "_CALLS", calls)
    assert warmup.is_cold("team")
    warmup.warm("team")
    warmup.warm("team")
    assert calls == [1]
    monkeypatch.setattr(warmup, "_warm", {})  # a new process: the stamp says compiled
    assert not warmup.is_cold("team")
    monkeypatch.setitem(warmup.GROUPS, "route", warmup.KernelGroup(
        "route", warmup.GROUPS["route"].modules))
    with pytest.raises(ValueError, match="route"):
        warmup.warm("route")  # a group compiled on use only


_CALLS: list = []


def _count_call():
    _CALLS.append(1)


def test_note_on_a_terminal_only_when_a_group_is_cold(stamps):
    tty = _Tty()
    assert _first_use.note_first_use("fit", tty)
    assert tty.getvalue().startswith("aerospline fit: first use on this machine: compiling")
    assert tty.getvalue().count("\n") == 1
    piped = io.StringIO()  # captured or redirected stderr: nothing
    assert not _first_use.note_first_use("fit", piped) and piped.getvalue() == ""
    _first_use.mark_used("fit")  # the command ran: its groups are compiled
    quiet = _Tty()
    assert not _first_use.note_first_use("fit", quiet) and quiet.getvalue() == ""
    assert _first_use.note_first_use("route", _Tty())  # another command's group is still cold


def test_a_read_only_stamp_location_costs_only_the_note(tmp_path, monkeypatch):
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path / "file"))
    (tmp_path / "file").write_text("not a directory")
    monkeypatch.setattr(warmup, "_warm", {})
    warmup.mark(["route"])  # no error
    assert warmup.is_cold("route")


@pytest.mark.parametrize("command", ["schema", "no-such-command"])
def test_commands_without_kernels_never_note(command):
    tty = _Tty()
    assert not _first_use.note_first_use(command, tty) and tty.getvalue() == ""
