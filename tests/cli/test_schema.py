"""``aerospline schema``: the mission file JSON Schema on stdout."""

import argparse
import json

import pytest

from aerospline.cli import schema


def _run(capsys) -> tuple[int, str]:
    parser = argparse.ArgumentParser()
    schema.register(parser.add_subparsers(dest="command"))
    args = parser.parse_args(["schema"])
    code = args.func(args)
    return code, capsys.readouterr().out


def test_schema_prints_indented_json(capsys):
    """The command exits 0 and prints the schema as indented JSON."""
    code, out = _run(capsys)
    assert code == 0
    doc = json.loads(out)
    assert doc["properties"]["format"]["const"] == "aerospline.mission/1"
    assert "vehicles" in doc["required"]
    assert out.startswith("{\n  ")


def test_schema_is_a_registered_command(capsys):
    """``schema`` is in COMMANDS and runs through main()."""
    from aerospline import cli

    assert "schema" in cli.COMMANDS
    try:
        cli.build_parser()
    except ModuleNotFoundError as exc:  # a sibling command not written yet
        pytest.skip(f"another subcommand is missing: {exc}")
    assert cli.main(["schema"]) == 0
    assert json.loads(capsys.readouterr().out)["title"] == "aerospline mission"
