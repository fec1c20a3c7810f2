"""``aerospline view DIR [-o FILE]``: (re)build a run folder's offline viewer page.

Reads only the folder's files (what ``aerospline run``, ``simulate`` or ``fly`` wrote: the
mission copy, the summary, ``events.jsonl``, the flown logs and ``trajectories/``), so it works
on a folder written earlier or copied from another machine, and writes ``DIR/viewer.html`` (or
``FILE``): one self-contained HTML page that makes no network request
(:mod:`aerospline.io.viewer`). The same folder always gives the same bytes. Exit 0, or 2 on
bad input (no such folder, no flown log in it, a malformed file).
"""

from __future__ import annotations

from pathlib import Path

from aerospline.cli import _options


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "view", help="(re)build a run folder's offline HTML viewer (viewer.html)",
        description="Build the mission debrief page of a run folder from its files alone: "
                    "map, time slider, events and strip charts in one offline HTML file.")
    p.add_argument("directory", metavar="DIR", help="run folder (aerospline run/simulate/fly)")
    _options.add_output(p, None, metavar="FILE", help="page to write (default DIR/viewer.html)")
    p.set_defaults(func=run)


def run(args) -> int:
    from aerospline.io.viewer import VIEWER_FILE, build_viewer

    page = build_viewer(args.directory)
    out = Path(args.output) if args.output else Path(args.directory) / VIEWER_FILE
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(page, encoding="utf-8")
    print(f"wrote {out} ({len(page.encode('utf-8')) / 1e6:.2f} MB)")
    return 0
