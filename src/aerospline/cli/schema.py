"""``aerospline schema``: print the JSON Schema of the mission file (aerospline.mission/1).

Point an editor's YAML/JSON language server at the output to get completion and checks while
writing a mission file by hand, e.g. ``aerospline schema > mission.schema.json``.
"""

from __future__ import annotations

import json

from aerospline.io.mission_file import mission_json_schema


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "schema",
        help="print the JSON Schema of the mission file format",
        description=__doc__.splitlines()[0],
    )
    p.set_defaults(func=run)


def run(args) -> int:
    print(json.dumps(mission_json_schema(), indent=2))
    return 0
