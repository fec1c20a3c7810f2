"""The ``aerospline`` command line: ``main(argv) -> int``.

Each subcommand lives in its own module of this package with ``register(subparsers)``, which
adds its parser and sets ``func(args) -> int``. Only the module of the command given is imported
(every command's module for ``--help``, no command or an unknown one), so a command does not pay
for the imports of the others. Exit codes: 0 success, 1 a negative verdict
(e.g. infeasible), 2 bad input (one line on stderr, never a traceback); a closed output pipe
(``| head``) ends a command quietly with 1.
"""

from __future__ import annotations

import importlib
import os
import sys

from aerospline import __version__
from aerospline.cli._first_use import mark_used, note_first_use
from aerospline.cli._options import OneLineParser
from aerospline.errors import AerosplineError, InfeasibleError

#: Subcommand modules, in the order ``--help`` lists them.
COMMANDS = ("run", "plan", "fit", "check", "simulate", "fly", "route", "top", "schema",
            "campaign", "view", "autopilot", "onboard", "ground", "fleet", "warmup")


def build_parser(argv: list[str] | None = None) -> OneLineParser:
    """The parser of the command line ``argv``: with the parser of its command only, or of
    every command when ``argv`` names none of them (or is None)."""
    parser = OneLineParser(
        prog="aerospline",
        description="Trajectory management for coordinated fixed-wing UAV teams.",
    )
    parser.add_argument("--version", action="version", version=f"aerospline {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in COMMANDS if argv is None else _commands_to_register(argv):
        importlib.import_module(f"aerospline.cli.{name}").register(sub)
    return parser


def _commands_to_register(argv: list[str]) -> tuple[str, ...]:
    """The command ``argv`` runs (its first word that is not an option), else all of them."""
    first = next((a for a in argv if not a.startswith("-")), None)
    return (first,) if first in COMMANDS else COMMANDS


def main(argv: list[str] | None = None) -> int:
    """Run the command line; returns the exit code."""
    parser = build_parser(sys.argv[1:] if argv is None else argv)
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:  # argparse: 2 on bad usage, 0 on --help
        return int(exc.code or 0)
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    try:
        note_first_use(args.command)
        code = int(args.func(args))
        mark_used(args.command)
        return code
    except BrokenPipeError:  # the reader went away (``| head``): stop quietly
        _silence_stdout()
        return 1
    except InfeasibleError as exc:
        print(f"aerospline {args.command}: infeasible: {exc}", file=sys.stderr)
        return 1
    except (AerosplineError, OSError, ValueError) as exc:
        print(f"aerospline {args.command}: error: {' '.join(str(exc).split())}", file=sys.stderr)
        return 2


def _silence_stdout() -> None:
    """Point stdout at /dev/null, so the interpreter's final flush of the broken pipe does not
    print a second error (the recipe of the Python docs on SIGPIPE)."""
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
    except (OSError, ValueError, AttributeError):  # stdout is not a file (captured, closed)
        pass


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
