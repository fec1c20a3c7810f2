"""``aerospline warmup``: the kernel groups warmed in processes of their own, then stamped."""

from __future__ import annotations

import json
import os

import pytest

from aerospline import warmup
from aerospline.cli import main


@pytest.fixture
def own_stamps(tmp_path, monkeypatch):
    """Stamps in a new directory; numba's kernel cache where it was (no compile from scratch)."""
    if os.environ.get("NUMBA_CACHE_DIR"):
        pytest.skip("NUMBA_CACHE_DIR holds the stamps: a new one would compile every kernel")
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    monkeypatch.setattr(warmup, "_warm", {})
    return tmp_path / "aerospline" / "warm"


def test_warmup_runs_the_groups_in_processes_and_stamps_them(own_stamps, capsys):
    assert warmup.is_cold("route") and warmup.is_cold("flight")
    assert main(["warmup", "route", "flight", "--json"]) == 0
    out, err = capsys.readouterr()
    heads = [ln.split(":")[0] for ln in err.splitlines()]
    assert sorted(heads[:2]) == ["warmup flight", "warmup route"] and heads[2:] == ["warmup"]
    rows = json.loads(out)["groups"]
    assert list(rows) == ["route", "flight"]
    assert all(r["was_cold"] and r["seconds"] >= 0.0 for r in rows.values())
    # the next process knows both groups are compiled; the others were not touched
    assert not warmup.is_cold("route") and not warmup.is_cold("flight")
    assert warmup.is_cold("team")
    assert sorted(p.name.split("-")[0] for p in own_stamps.iterdir()) == ["flight", "route"]


def test_a_failed_warm_up_process_is_one_line_and_exit_2(own_stamps, monkeypatch, capsys):
    monkeypatch.setattr(warmup.sys, "executable", "/bin/false")  # every child exits 1
    assert main(["warmup", "route"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == ["aerospline warmup: error: kernel groups route (exit 1): warm-up process "
                   "failed"]
    assert warmup.is_cold("route")


@pytest.mark.parametrize(("argv", "field"), [(["warmup", "nosuch"], "GROUP"),
                                            (["warmup", "--jobs", "0"], "--jobs")])
def test_bad_input_is_one_line_and_exit_2(argv, field, capsys):
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and f"error: {field}: must be" in err[0]


def test_jobs_bound_the_processes_at_once(own_stamps, monkeypatch):
    """With one job the processes run one after the other, in PROCESS_GROUPS order."""
    started, alive = [], []

    class Child:
        def __init__(self, args, **kwargs):
            assert not alive, "a second process started before the first ended"
            alive.append(self)
            self.batch = args[3:]
            started.append(self.batch)
            self.stdout = self
            self.returncode = 0

        def read(self):
            return "".join(json.dumps({"group": g, "seconds": 1.0, "cpu_s": 1.0,
                                       "was_cold": True}) + "\n" for g in self.batch)

        def poll(self):
            return self.wait()

        def wait(self):
            if self in alive:
                alive.remove(self)
            return 0

    monkeypatch.setattr(warmup.subprocess, "Popen", Child)
    got = warmup.warm_processes(None, jobs=1)
    assert started == [list(b) for b in warmup.PROCESS_GROUPS]
    assert list(got) == list(warmup.GROUPS)
