"""The command line imports only the module of the command it runs (a warm start's imports)."""

from __future__ import annotations

import json
import subprocess
import sys

from aerospline.cli import COMMANDS, build_parser


def _modules_after(argv: list[str]) -> set[str]:
    """The modules a fresh interpreter holds after building the parser of ``argv``."""
    code = ("import json, sys\n"
            "from aerospline.cli import build_parser\n"
            f"build_parser({argv!r})\n"
            "print(json.dumps(sorted(sys.modules)))\n")
    out = subprocess.run([sys.executable, "-c", code], check=True, capture_output=True,
                         text=True).stdout
    return set(json.loads(out))


def _choices(parser) -> set[str]:
    sub = next(a for a in parser._actions if a.dest == "command")
    return set(sub.choices)


def test_a_command_registers_only_its_own_parser():
    assert _choices(build_parser(["route", "x.json", "--json"])) == {"route"}
    assert _choices(build_parser(["fit", "--help"])) == {"fit"}


def test_no_command_or_an_unknown_one_registers_every_command():
    assert _choices(build_parser()) == set(COMMANDS)
    assert _choices(build_parser([])) == set(COMMANDS)
    assert _choices(build_parser(["--help"])) == set(COMMANDS)
    assert _choices(build_parser(["rout", "x.json"])) == set(COMMANDS)


def test_route_does_not_import_the_mission_layers_or_their_libraries():
    """``route`` needs the scenario reader and the lattice planner, not the mission, the
    simulator, pydantic, matplotlib, Dask or JSBSim (importing every command module pulls all
    of these in)."""
    mods = _modules_after(["route", "x.json"])
    assert "aerospline.cli.route" in mods
    for heavy in ("aerospline.mission", "aerospline.sim", "aerospline.cli.run", "pydantic",
                  "matplotlib", "dask", "jsbsim"):
        assert heavy not in mods, heavy
