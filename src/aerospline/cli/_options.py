"""Command-line option types under the input policy (:mod:`aerospline.io.limits`).

Each factory returns an argparse ``type=`` callable that parses one option value and refuses it
with ``must be in [a, b] unit, got v`` when it lies outside the policy's range, so an option
and the file field of the same quantity share one range. :class:`OneLineParser` prints every
usage error as the single line ``aerospline <command>: error: <option>: <message>``.

The ``add_*`` builders add an option that several commands share (the mission argument, the
output folder, the seed, the clock and the links of the flying-system programs) with one spelling
of its flag, type and metavar; each command passes its own default and help where they differ.
"""

from __future__ import annotations

import argparse
import math
import re
import sys

from aerospline.errors import InputError
from aerospline.io import limits

__all__ = ["DEFAULT_BASE_PORT", "OneLineParser", "add_aircraft_kind", "add_base_port",
           "add_clock", "add_duration", "add_gcs", "add_link_faults", "add_mission", "add_output",
           "add_results", "add_seed", "count", "interval", "number", "port_block", "seed", "wind"]


class OneLineParser(argparse.ArgumentParser):
    """An ArgumentParser whose errors are one line on stderr (exit 2), not usage plus error."""

    def error(self, message: str):  # noqa: D102 (argparse hook)
        message = " ".join(message.split())
        m = re.match(r"argument ([^:]+): (.*)", message)
        if m:
            opt = m.group(1).split("/")[-1]
            message = f"{opt}: {m.group(2)}"
        print(f"{self.prog}: error: {message}", file=sys.stderr)
        raise SystemExit(2)


def _float(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a number, got {limits.got(text)}") from None
    return v


def number(range_name: str, *, lo_open: bool | None = None):
    """A float option in ``limits.RANGES[range_name]`` (``lo_open`` overrides the low end)."""
    rng = limits.RANGES[range_name]
    if lo_open is not None:
        rng = limits.Range(rng.lo, rng.hi, rng.unit, rng.reason, lo_open, rng.hi_open)

    def parse(text: str) -> float:
        v = _float(text)
        if not (math.isfinite(v) and rng.contains(v)):
            raise argparse.ArgumentTypeError(f"{rng.must()}, got {limits.got(text)}")
        return v

    parse.__name__ = range_name  # argparse names the type in some messages
    return parse


def count(lo: int, hi: int):
    """An integer option in [lo, hi]."""
    def parse(text: str) -> int:
        try:
            v = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(
                f"must be an integer in [{lo}, {hi}], got {limits.got(text)}") from None
        if not lo <= v <= hi:
            raise argparse.ArgumentTypeError(
                f"must be an integer in [{lo}, {hi}], got {limits.got(text)}")
        return v

    parse.__name__ = "integer"
    return parse


#: Seeds: any 32-bit unsigned integer.
SEED_MAX = 2**32 - 1


def seed(text: str) -> int:
    """A random seed in [0, 2**32 - 1]."""
    return count(0, SEED_MAX)(text)


_WIND_RE = re.compile(r"^\s*([^@\s]+)\s*@\s*([^@\s]+)\s*$")


def wind(text: str) -> str:
    """``SPEED@FROM_DEG`` with the wind speed and the direction in the policy's ranges."""
    m = _WIND_RE.match(text or "")
    if not m:
        raise argparse.ArgumentTypeError(f"must be SPEED@FROM_DEG (e.g. 5@270), got "
                                         f"{limits.got(text)}")
    try:
        limits.check_number(_float(m.group(1)), "SPEED", "wind_mps")
        limits.check_number(_float(m.group(2)), "FROM_DEG", "heading_deg")
    except argparse.ArgumentTypeError:
        raise argparse.ArgumentTypeError(f"must be SPEED@FROM_DEG with two numbers (e.g. 5@270), "
                                         f"got {limits.got(text)}") from None
    except InputError as exc:
        raise argparse.ArgumentTypeError(f"must be SPEED@FROM_DEG with {exc}") from None
    return text


def below_airspeed(wind_mps: float, airspeed_mps: float, field: str = "--wind") -> None:
    """A wind at or above the airspeed leaves no ground speed upwind: refused as such."""
    if not wind_mps < airspeed_mps:
        raise InputError(f"{field}: must be below the airspeed ({airspeed_mps:g} m/s): a wind "
                         f"at or above it leaves no ground speed upwind, got {wind_mps:g} m/s")


def gust_flyable(wind, airframes, *, gust_option: float | None) -> None:
    """The simulator wind's gust must leave every vehicle flyable (limits.check_gust).

    ``wind`` is a :class:`~aerospline.sim.simulate.WindModel`; ``airframes`` maps vehicle names
    to airframes. The refusal names ``--gust`` when the option set the gust, else the mission
    file's ``wind.gust_mps``.
    """
    limits.check_gust(math.hypot(*wind.mean_ne_mps), float(wind.gust_std_mps),
                      {n: a.min_speed_mps for n, a in airframes.items()},
                      "--gust" if gust_option is not None else "wind.gust_mps")


#: Most runs of one campaign (its rows fit a Parquet file of a few hundred MB).
MAX_RUNS = 1_000_000
#: Most local worker processes.
MAX_WORKERS = 64
#: Ports of the flying system: unprivileged, below 65536.
PORT_MIN, PORT_MAX = 1024, 65535


def interval(sep: str, *, strict: bool = True, names: tuple[str, str] = ("LO", "HI")):
    """``LO<sep>HI`` mission seconds, both in the policy's ``time_s`` range and ``LO < HI``
    (``LO <= HI`` when not ``strict``): outage and loss windows."""
    rng = limits.RANGES["time_s"]
    lo_name, hi_name = names
    rel = "<" if strict else "<="

    def parse(text: str) -> tuple[float, float]:
        lo_text, found, hi_text = (text or "").partition(sep)
        must = (f"must be {lo_name}{sep}{hi_name} mission seconds with {lo_name} and {hi_name} "
                f"{rng.must()[len('must be '):]} and {lo_name} {rel} {hi_name}, got "
                f"{limits.got(text)}")
        try:
            if not found:
                raise ValueError
            lo, hi = float(lo_text), float(hi_text)
        except ValueError:
            raise argparse.ArgumentTypeError(must) from None
        ok = rng.contains(lo) and rng.contains(hi) and (lo < hi if strict else lo <= hi)
        if not ok:
            raise argparse.ArgumentTypeError(must)
        return lo, hi

    parse.__name__ = "interval"
    return parse


def port_block(base: int, span: int, field: str = "--base-port") -> int:
    """A first port ``base`` whose ports ``base .. base + span`` all lie below 65536."""
    hi = PORT_MAX - span
    if not PORT_MIN <= base <= hi:
        raise InputError(f"{field}: must be an integer in [{PORT_MIN}, {hi}] (the ports up to "
                         f"{span} above it), got {base}")
    return base


#: Default first port of the flying system's layout: vehicle i's autopilot listens on
#: BASE + 10 i, its companion's ground and team links on BASE + 10 i + 1 and + 2.
DEFAULT_BASE_PORT = 14600
#: The mission argument's usual help.
MISSION_HELP = "mission file (default: the embedded default mission)"


def add_mission(p: argparse.ArgumentParser, *, help: str = MISSION_HELP,
                metavar: str | None = "MISSION") -> None:
    """The optional positional ``MISSION`` (None: the embedded default mission)."""
    p.add_argument("mission", nargs="?", default=None, metavar=metavar, help=help)


def add_output(p: argparse.ArgumentParser, default: str | None, *, help: str | None = None,
               metavar: str | None = "DIR") -> None:
    """``-o/--output`` (help by default ``output folder (default <default>)``)."""
    p.add_argument("-o", "--output", default=default, metavar=metavar,
                   help=f"output folder (default {default})" if help is None else help)


def add_seed(p: argparse.ArgumentParser, *, help: str = "seed (default 0)",
             metavar: str | None = "N") -> None:
    """``--seed N``, a 32-bit unsigned integer, default 0."""
    p.add_argument("--seed", type=seed, default=0, metavar=metavar, help=help)


def add_results(p: argparse.ArgumentParser, *, json_help: str,
                plot_help: str | None = None) -> None:
    """``--no-plot`` (when ``plot_help`` is given) and ``--json``: how a command gives its
    results."""
    if plot_help is not None:
        p.add_argument("--no-plot", action="store_true", help=plot_help)
    p.add_argument("--json", action="store_true", help=json_help)


def add_clock(p: argparse.ArgumentParser, *, epoch_help: str | None,
              time_scale: float = 1.0, epoch_first: bool = False) -> None:
    """The mission clock of the flying-system programs: ``--time-scale K`` (mission seconds
    per wall second) and, unless ``epoch_help`` is None, ``--epoch UNIX_S`` (the wall-clock
    time of mission time 0); ``epoch_first`` lists ``--epoch`` first."""
    def add_epoch():
        if epoch_help is not None:
            p.add_argument("--epoch", type=number("epoch_s"), default=None, metavar="UNIX_S",
                           help=epoch_help)

    if epoch_first:
        add_epoch()
    p.add_argument("--time-scale", type=number("time_scale"), default=time_scale, metavar="K",
                   help=f"mission seconds per wall second (default {time_scale:g})")
    if not epoch_first:
        add_epoch()


def add_base_port(p: argparse.ArgumentParser, *, help: str) -> None:
    """``--base-port P``: the first port of the flying system's layout
    (default :data:`DEFAULT_BASE_PORT`); ``help`` is completed with the default."""
    p.add_argument("--base-port", type=count(PORT_MIN, PORT_MAX), default=DEFAULT_BASE_PORT,
                   metavar="P", help=f"{help} (default {DEFAULT_BASE_PORT})")


def add_gcs(p: argparse.ArgumentParser, *, help: str) -> None:
    """``--gcs udp:HOST:PORT`` (plain telemetry for a ground-control program, default
    QGroundControl's udp:127.0.0.1:14550) and ``--no-gcs``."""
    p.add_argument("--gcs", default="udp:127.0.0.1:14550", metavar="udp:HOST:PORT", help=help)
    p.add_argument("--no-gcs", action="store_true", help="send no ground-control telemetry")


def add_aircraft_kind(p: argparse.ArgumentParser, *, help: str) -> None:
    """``--aircraft model|jsbsim``: the flight model of a simulated autopilot."""
    p.add_argument("--aircraft", default="model", choices=["model", "jsbsim"], help=help)


def add_link_faults(p: argparse.ArgumentParser, *, loss_range: str, loss_help: str,
                    outage_sep: str | None = None, outage_help: str | None = None) -> None:
    """Artificial faults of a program's links: ``--loss P`` (a probability in the policy's
    ``loss_range``) and, when ``outage_sep`` is given, the repeatable
    ``--outage START<sep>END`` (mission seconds, START < END)."""
    p.add_argument("--loss", type=number(loss_range), default=0.0, metavar="P", help=loss_help)
    if outage_sep is not None:
        p.add_argument("--outage", type=interval(outage_sep, names=("START", "END")),
                       action="append", default=[], metavar=f"START{outage_sep}END",
                       help=outage_help)


def add_duration(p: argparse.ArgumentParser, *, help: str) -> None:
    """``--duration S``: where a run stops, mission or simulated seconds (default None)."""
    p.add_argument("--duration", type=number("time_s", lo_open=True), default=None,
                   metavar="S", help=help)
