"""A first run compiles the team and spline kernels side by side (warmup.compile_ahead)."""

from __future__ import annotations

import pytest

from aerospline import warmup


class _Child:
    """Stands for the second process: records its command line and whether it was waited for."""

    made: list[_Child] = []

    def __init__(self, args, **kwargs):
        self.args, self.kwargs, self.waited = args, kwargs, False
        _Child.made.append(self)

    def wait(self):
        self.waited = True
        return 0


@pytest.fixture
def cold(tmp_path, monkeypatch):
    """No stamps, nothing warm or ahead in this process; the second process, the spline
    program and the warm-ups are recorded instead of run (the list returned: what ran here)."""
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path))
    monkeypatch.delenv("AEROSPLINE_COMPILE_AHEAD", raising=False)
    monkeypatch.setattr(warmup, "_warm", {})
    monkeypatch.setattr(warmup, "_ahead", {})
    monkeypatch.setattr(warmup.subprocess, "Popen", _Child)
    _Child.made = []
    calls = []
    monkeypatch.setattr(warmup, "_call", lambda target: lambda: calls.append(target))
    monkeypatch.setattr(warmup, "mark", lambda names: None)
    return calls


@pytest.mark.parametrize("command", ["run", "plan"])
def test_a_cold_first_run_hands_the_team_group_to_a_second_process(cold, command):
    assert warmup.compile_ahead(command, cpus=2) == ["team"]
    (child,) = _Child.made
    assert "warmup.warm('team')" in child.args[-1]
    assert cold == [warmup.SPLINE_PROGRAM]  # this process compiles the spline kernels meanwhile


def test_the_team_warm_up_waits_for_the_second_process_then_loads(cold):
    warmup.compile_ahead("run", cpus=2)
    (child,) = _Child.made
    assert not child.waited
    warmup.warm("team")
    assert child.waited and cold == [warmup.SPLINE_PROGRAM, warmup.GROUPS["team"].warm_up]
    assert warmup._ahead == {}
    assert warmup.compile_ahead("run", cpus=2) == []  # once per process


@pytest.mark.parametrize("command", ["fit", "route", "top", "simulate", "schema", "campaign"])
def test_other_commands_compile_as_they_go(cold, command):
    """Without both groups, or (campaign) with its missions in Dask workers."""
    assert warmup.compile_ahead(command, cpus=2) == []
    assert not _Child.made and not cold


def test_one_cpu_the_switch_or_a_warm_group_turn_it_off(cold, monkeypatch):
    assert warmup.compile_ahead("run", cpus=1) == []
    monkeypatch.setenv("AEROSPLINE_COMPILE_AHEAD", "0")
    assert warmup.compile_ahead("run", cpus=2) == []
    monkeypatch.delenv("AEROSPLINE_COMPILE_AHEAD")
    for warm_group in ("team", "spline"):  # stamped by an earlier process for these sources
        monkeypatch.setattr(warmup, "is_cold", lambda name, w=warm_group: name != w)
        assert warmup.compile_ahead("run", cpus=2) == []
    assert not _Child.made and not cold


def test_the_stamps_decide_what_is_cold(cold, tmp_path):
    """A group stamped compiled (here in the fixture's empty stamp directory) is not cold."""
    assert warmup.is_cold("team") and warmup.is_cold("spline")
    path = warmup._stamp(warmup.GROUPS["team"])
    path.parent.mkdir(parents=True, exist_ok=True)
    path.touch()
    assert warmup.compile_ahead("run", cpus=2) == []
    assert not _Child.made and not cold


def test_a_failing_spline_program_does_not_fail_the_command(cold, monkeypatch):
    def boom():
        raise ValueError("no")

    monkeypatch.setattr(warmup, "_call", lambda target: boom)
    assert warmup.compile_ahead("run", cpus=2) == ["team"]
