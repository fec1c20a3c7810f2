"""The first-use note: printed on a terminal when a command's numba kernels are not cached."""

from __future__ import annotations

import importlib
import io
from types import SimpleNamespace

import pytest

from aerospline.cli import COMMANDS, _first_use


class _Tty(io.StringIO):
    def isatty(self):
        return True


def _dispatcher(index, overloads=None):
    """A stand-in with the attributes the check reads: compiled overloads and the index."""
    cache_file = SimpleNamespace(_load_index=lambda: index)
    return SimpleNamespace(overloads=overloads or {},
                           _cache=SimpleNamespace(_cache_file=cache_file))


def test_is_cached_reads_the_overloads_then_the_index():
    assert _first_use.is_cached(_dispatcher({}, overloads={"sig": object()}))
    assert _first_use.is_cached(_dispatcher({"sig": "file"}))
    assert not _first_use.is_cached(_dispatcher({}))  # no index, or a stale one (numba: {})
    assert _first_use.is_cached(object())  # no cache API to read: no note


def test_every_named_kernel_exists_and_is_a_cached_numba_dispatcher():
    """The names are real entry kernels with cache=True (a renamed kernel fails here)."""
    from numba.core.dispatcher import Dispatcher

    for command, names in _first_use.KERNELS.items():
        assert command in COMMANDS
        for name in names:
            module, func = name.split(":")
            d = getattr(importlib.import_module(module), func)
            assert isinstance(d, Dispatcher) and d._cache._cache_file is not None, name


def test_note_on_a_terminal_only_when_a_kernel_is_cold(monkeypatch):
    module = SimpleNamespace(k=_dispatcher({}))
    monkeypatch.setitem(_first_use.KERNELS, "fit", ("fake_kernels:k",))
    monkeypatch.setattr(_first_use.importlib, "import_module", lambda name: module)
    tty = _Tty()
    assert _first_use.note_first_use("fit", tty)
    assert tty.getvalue().startswith("aerospline fit: first use on this machine: compiling")
    assert tty.getvalue().count("\n") == 1
    piped = io.StringIO()  # captured or redirected stderr: nothing
    assert not _first_use.note_first_use("fit", piped) and piped.getvalue() == ""
    module.k = _dispatcher({"sig": "file"})  # cached: nothing
    quiet = _Tty()
    assert not _first_use.note_first_use("fit", quiet) and quiet.getvalue() == ""


@pytest.mark.parametrize("command", ["schema", "no-such-command"])
def test_commands_without_kernels_never_note(command):
    tty = _Tty()
    assert not _first_use.note_first_use(command, tty) and tty.getvalue() == ""
