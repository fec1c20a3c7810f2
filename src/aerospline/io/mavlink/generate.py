"""Regenerate ``generated.py`` from ``aerospline.xml`` with pymavlink's generator (mavgen).

``python -m aerospline.io.mavlink.generate`` rewrites the committed module; ``--check`` only
compares and exits 1 when the committed module differs from what the installed pymavlink
generates (the test ``tests/io/test_mavlink_dialect.py`` runs the same comparison).

The dialect includes ``common.xml``; the generator resolves includes beside the including file,
so the XML is copied into a scratch folder next to the ``common.xml``, ``standard.xml`` and
``minimal.xml`` that pymavlink ships.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import os
import shutil
import sys
import tempfile
from pathlib import Path

HERE = Path(__file__).resolve().parent
#: The dialect definition.
XML_PATH = HERE / "aerospline.xml"
#: The committed generated module.
MODULE_PATH = HERE / "generated.py"
_INCLUDES = ("common.xml", "standard.xml", "minimal.xml")


def shipped_dialect_dir() -> Path:
    """pymavlink's folder of MAVLink 2 dialect XMLs."""
    import pymavlink

    return Path(pymavlink.__file__).resolve().parent / "dialects" / "v20"


def generate_text() -> str:
    """The Python module mavgen produces for :data:`XML_PATH` (MAVLink 2, Python 3)."""
    from pymavlink.generator import mavgen

    with tempfile.TemporaryDirectory() as tmp:
        tmpd = Path(tmp)
        for name in _INCLUDES:
            shutil.copy(shipped_dialect_dir() / name, tmpd / name)
        xml = tmpd / XML_PATH.name
        shutil.copy(XML_PATH, xml)
        out = tmpd / "generated"
        opts = mavgen.Opts(str(out), wire_protocol="2.0", language="Python3", validate=True)
        cwd = os.getcwd()
        try:
            os.chdir(tmpd)  # the generator names the XML in the header: keep the name relative
            with contextlib.redirect_stdout(io.StringIO()), \
                    contextlib.redirect_stderr(io.StringIO()):
                ok = mavgen.mavgen(opts, [xml.name])
        finally:
            os.chdir(cwd)
        if ok is False:
            raise RuntimeError("mavgen failed on aerospline.xml")
        return (tmpd / "generated.py").read_text(encoding="utf-8")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--check", action="store_true",
                    help="compare only; exit 1 when generated.py is out of date")
    args = ap.parse_args(argv)
    text = generate_text()
    if args.check:
        same = MODULE_PATH.read_text(encoding="utf-8") == text
        print("generated.py is up to date" if same else "generated.py differs from mavgen's "
              "output: run python -m aerospline.io.mavlink.generate")
        return 0 if same else 1
    MODULE_PATH.write_text(text, encoding="utf-8")
    print(f"wrote {MODULE_PATH} ({len(text)} characters)")
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
