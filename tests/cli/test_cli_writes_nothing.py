"""The command modules parse, call and print: the files of an output folder are written by io."""

from __future__ import annotations

import ast
from pathlib import Path

import aerospline.cli

_WRITERS = {"write_text", "write_bytes", "mkdir", "dump", "savez", "save", "to_csv"}
#: Writes still made by a command module, each with its reason.
_LEFT = {
    ("ground.py", "write_text"): "the ground station's summary.json (app.fleet owns that run)",
    ("view.py", "mkdir"): "the page's own folder when -o names a new one",
    ("view.py", "write_text"): "the viewer page itself (io.viewer builds it)",
}


def _writes(path: Path) -> set[tuple[str, str]]:
    found = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Call):
            f = node.func
            if isinstance(f, ast.Attribute) and f.attr in _WRITERS:
                found.add((path.name, f.attr))
            elif isinstance(f, ast.Name) and f.id == "open":
                found.add((path.name, "open"))
    return found


def test_command_modules_leave_the_writing_to_io():
    """No module of aerospline.cli writes a file itself beyond the listed exceptions (the
    plan's separation.json, the simulate and fly index files and logs are written by
    io.plan_dir and io.run_dir)."""
    root = Path(aerospline.cli.__file__).parent
    found = set().union(*(_writes(p) for p in sorted(root.glob("*.py"))))
    assert found <= set(_LEFT), sorted(found - set(_LEFT))
