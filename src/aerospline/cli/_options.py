"""Command-line option types under the input policy (:mod:`aerospline.io.limits`).

Each factory returns an argparse ``type=`` callable that parses one option value and refuses it
with ``must be in [a, b] unit, got v`` when it lies outside the policy's range, so an option
and the file field of the same quantity share one range. :class:`OneLineParser` prints every
usage error as the single line ``aerospline <command>: error: <option>: <message>``.
"""

from __future__ import annotations

import argparse
import math
import re
import sys

from aerospline.errors import InputError
from aerospline.io import limits

__all__ = ["OneLineParser", "count", "interval", "number", "port_block", "seed",
           "wind"]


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
