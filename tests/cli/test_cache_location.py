"""numba always gets a cache directory it can write (aerospline.warmup.ensure_cache_location).

The tests run as any user (root writes everywhere), so "read-only" is what the writability test
(:func:`aerospline.warmup._writable`, numba's own: create a temporary file there) says.
"""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from aerospline import warmup


@pytest.fixture
def world(tmp_path, monkeypatch):
    """A user cache and a temporary directory under tmp_path; ``read_only`` lists what the
    writability test refuses."""
    read_only: set[Path] = set()
    real = warmup._writable

    def writable(path: Path) -> bool:
        if any(path == p or p in path.parents for p in read_only):
            return False
        return real(path)

    monkeypatch.setattr(warmup, "_writable", writable)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "home-cache"))
    monkeypatch.setattr(warmup.tempfile, "gettempdir", lambda: str(tmp_path / "tmp"))
    monkeypatch.delenv("NUMBA_CACHE_DIR", raising=False)
    monkeypatch.setattr("numba.core.config.CACHE_DIR", "", raising=False)
    return tmp_path, read_only


def test_numbas_own_choice_is_kept_when_it_can_write(world):
    tmp_path, read_only = world
    assert warmup.ensure_cache_location() is None
    assert "NUMBA_CACHE_DIR" not in os.environ
    read_only.add(Path(warmup.__file__).resolve().parent)  # a read-only install ...
    assert warmup.ensure_cache_location() is None  # ... and the user's cache: numba's (3)
    assert "NUMBA_CACHE_DIR" not in os.environ


def test_a_writable_numba_cache_dir_is_kept(world, monkeypatch):
    tmp_path, _ = world
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path / "mine"))
    assert warmup.ensure_cache_location() is None
    assert os.environ["NUMBA_CACHE_DIR"] == str(tmp_path / "mine")


def test_a_read_only_baked_cache_is_copied_to_a_writable_one(world, monkeypatch):
    import numba.core.config

    tmp_path, read_only = world
    baked = tmp_path / "image" / "numba-cache"
    (baked / "spline_abc").mkdir(parents=True)
    (baked / "spline_abc" / "k.nbi").write_bytes(b"index")
    (baked / "spline_abc" / "k.0.nbc").write_bytes(b"object")
    read_only.add(tmp_path / "image")
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(baked))
    got = warmup.ensure_cache_location()
    assert got == tmp_path / "home-cache" / "aerospline" / "numba"
    assert (got / "spline_abc" / "k.0.nbc").read_bytes() == b"object"
    assert (got / "spline_abc" / "k.nbi").read_bytes() == b"index"
    assert os.environ["NUMBA_CACHE_DIR"] == str(got)
    assert numba.core.config.CACHE_DIR == str(got)  # numba, already imported, uses it too
    # a newer baked file replaces the copy; the rest is left alone
    (baked / "spline_abc" / "k.nbi").write_bytes(b"index v2")
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(baked))
    assert warmup.ensure_cache_location() == got
    assert (got / "spline_abc" / "k.nbi").read_bytes() == b"index v2"


def test_nothing_writable_but_the_temporary_directory(world):
    tmp_path, read_only = world
    read_only.update({Path(warmup.__file__).resolve().parent, tmp_path / "home-cache"})
    got = warmup.ensure_cache_location()
    assert got == tmp_path / "tmp" / "aerospline" / "numba" and got.is_dir()
    assert os.environ["NUMBA_CACHE_DIR"] == str(got)
