"""Monte Carlo campaigns: what varies from run to run, sampled from the run's seed.

A campaign runs one mission many times. Run ``k`` of a campaign seeded ``S`` has the seed
``S + k``; everything that differs between runs is a pure function of that seed:

* ``--vary KEY=LO:HI`` sets the mission-file key ``KEY`` to a value drawn uniformly from
  ``[LO, HI]``. Keys are paths into the mission *document* (the parsed YAML/JSON mapping of
  ``aerospline.mission/1``), e.g. ``wind.speed_mps``, ``network.packet_loss``,
  ``vehicles[1].time_budget_s``. ``[*]`` sets every element of a list to the *same* draw
  (``vehicles[*].sensor.detection_probability=0.5:1`` is one campaign dimension, so success can be
  plotted against it).
* ``--vary targets[*].true_location=locations`` puts each target (independently) at one of its
  probable locations, drawn uniformly (a point location itself; a traverse at a uniformly drawn
  fraction of its vertex polyline). ``=locations|none`` adds "not present" as one more equally
  likely choice; ``=none`` removes the targets. The recorded parameter is the location index,
  -1 for "not present".
* ``--lose-vehicle P`` adds, with probability P, one ``faults`` entry: a vehicle drawn uniformly
  (among those without a fault in the file) lost at a time drawn uniformly from the loss window
  (default ``[0, T_MAX / 2]`` of that vehicle).

Each dimension draws from its own stream, ``SeedSequence(seed, spawn_key=(crc32(KEY),))``, so
adding a dimension never changes the draws of another. The document is changed on a deep copy
and must then be checked again by the mission file loader, which names the key of any value it
rejects; this module knows the document only as plain data and imports no I/O.

The campaign summary (:func:`summarize`) is pure statistics over the result rows.
"""

from __future__ import annotations

import copy
import math
import re
import zlib
from collections import Counter
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from enum import Enum
from typing import Any

import numpy as np

from aerospline.errors import InputError
from aerospline.mission.results import run_succeeded

__all__ = [
    "ALL",
    "Campaign",
    "LossSpec",
    "SampledRun",
    "Variation",
    "VariationKind",
    "DEFAULT_METRICS",
    "apply_parameters",
    "error_kind",
    "parse_key",
    "parse_vary",
    "percentiles",
    "probe_documents",
    "rate_by_bins",
    "run_succeeded",
    "sample_run",
    "separation_by_bins",
    "summarize",
    "wilson_interval",
]

#: The ``[*]`` element of a key path: every element of the list.
ALL = "*"

_KEY_PART = re.compile(r"([A-Za-z_][A-Za-z0-9_]*)((?:\[(?:\d+|\*)\])*)")
_INDEX = re.compile(r"\[(\d+|\*)\]")
_LOSS_STREAM = "--lose-vehicle"
_POSITION_KEYS = (("lat_deg", "lon_deg"), ("north_m", "east_m"))


class VariationKind(Enum):
    """How a varied key gets its value."""

    UNIFORM = "uniform"  # a float drawn uniformly from [lo, hi]
    LOCATION = "location"  # a target's true location among its probable locations


@dataclass(frozen=True)
class Variation:
    """One ``--vary`` dimension.

    Parameters
    ----------
    key : str
        The key path as written (``vehicles[*].sensor.detection_probability``).
    path : tuple
        The parsed path: names (str), list indices (int) and :data:`ALL`.
    kind : VariationKind
        UNIFORM (``lo``, ``hi``) or LOCATION (``choices``).
    lo, hi : float
        The range of a UNIFORM dimension, lo <= hi (in the file's units, e.g. degrees).
    choices : tuple of str
        For LOCATION: ``"locations"`` and/or ``"none"``.
    """

    key: str
    path: tuple
    kind: VariationKind
    lo: float = 0.0
    hi: float = 0.0
    choices: tuple[str, ...] = ()

    @property
    def spec(self) -> str:
        """The ``KEY=VALUE`` text this variation is parsed from (canonical form)."""
        if self.kind is VariationKind.UNIFORM:
            return f"{self.key}={self.lo!r}:{self.hi!r}"
        return f"{self.key}={'|'.join(self.choices)}"


@dataclass(frozen=True)
class LossSpec:
    """The ``--lose-vehicle P`` dimension: probability and loss window.

    Parameters
    ----------
    probability : float
        Probability in [0, 1] that a run loses one vehicle.
    window_s : (float, float) or None
        Mission-time window [lo, hi] (s, 0 <= lo <= hi) of the loss; None: [0, T_MAX / 2] of the
        chosen vehicle.
    """

    probability: float
    window_s: tuple[float, float] | None = None

    def __post_init__(self) -> None:
        p = self.probability
        if not (isinstance(p, (int, float)) and 0.0 <= p <= 1.0):
            raise InputError(f"--lose-vehicle: must be a probability in [0, 1], got {p!r}")
        if self.window_s is not None:
            lo, hi = self.window_s
            if not (math.isfinite(lo) and math.isfinite(hi) and 0.0 <= lo <= hi):
                raise InputError(f"--lose-window: must be LO:HI seconds with 0 <= LO <= HI, "
                                 f"got {lo!r}:{hi!r}")


@dataclass(frozen=True)
class Campaign:
    """What a campaign varies: the ``--vary`` dimensions and the vehicle-loss dimension."""

    variations: tuple[Variation, ...] = ()
    loss: LossSpec | None = None

    def __post_init__(self) -> None:
        keys = [v.key for v in self.variations]
        dup = sorted({k for k in keys if keys.count(k) > 1})
        if dup:
            raise InputError(f"--vary {dup[0]}: must be given once, got it {keys.count(dup[0])} "
                             "times")

    def describe(self) -> dict:
        """A JSON-able description (to recognise the same campaign when resuming)."""
        return {
            "vary": [v.spec for v in self.variations],
            "lose_vehicle": None if self.loss is None else {
                "probability": self.loss.probability,
                "window_s": None if self.loss.window_s is None else list(self.loss.window_s)},
        }


@dataclass(frozen=True)
class SampledRun:
    """One run's draws: ``params`` (flat, recorded in the row) and the changed document."""

    seed: int
    params: dict[str, Any]
    document: dict


# --------------------------------------------------------------------------------------------
# Parsing
# --------------------------------------------------------------------------------------------

def parse_key(key: str) -> tuple:
    """Parse a key path ``a.b[2].c[*]`` into ``("a", "b", 2, "c", ALL)``.

    >>> parse_key("vehicles[*].sensor.detection_probability")
    ('vehicles', '*', 'sensor', 'detection_probability')
    >>> parse_key("wind.speed_mps")
    ('wind', 'speed_mps')
    """
    parts: list = []
    for piece in key.split("."):
        m = _KEY_PART.fullmatch(piece)
        if m is None:
            raise InputError(f"--vary {key}: must be a key path like wind.speed_mps or "
                             f"vehicles[*].sensor.detection_probability, got {key!r}")
        parts.append(m.group(1))
        for idx in _INDEX.findall(m.group(2)):
            parts.append(ALL if idx == ALL else int(idx))
    return tuple(parts)


def parse_vary(text: str) -> Variation:
    """Parse one ``--vary`` argument: ``KEY=LO:HI`` or ``targets[*].true_location=locations``.

    >>> parse_vary("wind.speed_mps=0:12").hi
    12.0
    >>> parse_vary("targets[*].true_location=locations|none").choices
    ('locations', 'none')
    """
    if "=" not in text:
        raise InputError(f"--vary: must be KEY=LO:HI (or targets[*].true_location=locations), "
                         f"got {text!r}")
    key, _, value = text.partition("=")
    key, value = key.strip(), value.strip()
    path = parse_key(key)
    if path[-1] == "true_location":
        if not (len(path) == 3 and path[0] == "targets"):
            raise InputError(f"--vary {key}: true_location is varied per target, as "
                             f"targets[*].true_location or targets[i].true_location, got {key!r}")
        choices = tuple(c.strip() for c in value.split("|"))
        if not choices or any(c not in ("locations", "none") for c in choices) \
                or len(set(choices)) != len(choices):
            raise InputError(f"--vary {key}: must be 'locations', 'none' or 'locations|none', "
                             f"got {value!r}")
        return Variation(key, path, VariationKind.LOCATION, choices=choices)
    lo_text, sep, hi_text = value.partition(":")
    try:
        if not sep:
            raise ValueError
        lo, hi = float(lo_text), float(hi_text)
    except ValueError:
        raise InputError(f"--vary {key}: range must be LO:HI with two numbers, "
                         f"got {value!r}") from None
    if not (math.isfinite(lo) and math.isfinite(hi)):
        raise InputError(f"--vary {key}: range must be finite, got {value!r}")
    if not lo <= hi:
        raise InputError(f"--vary {key}: range must have LO <= HI, got {value!r}")
    return Variation(key, path, VariationKind.UNIFORM, lo=lo, hi=hi)


# --------------------------------------------------------------------------------------------
# Sampling and applying
# --------------------------------------------------------------------------------------------

def _stream(seed: int, name: str) -> np.random.Generator:
    return np.random.default_rng(np.random.SeedSequence(
        int(seed), spawn_key=(zlib.crc32(name.encode("utf-8")),)))


def _text(path: Sequence) -> str:
    out = ""
    for part in path:
        out += f"[{part}]" if isinstance(part, int) or part == ALL else ("." if out else "") + part
    return out


def _set(node: Any, path: tuple, value: Any, done: tuple = ()) -> None:
    """Set ``value`` at ``path`` below ``node`` (a document), creating missing mappings."""
    part, rest = path[0], path[1:]
    here = done + (part,)
    if isinstance(part, str) and part != ALL:
        if not isinstance(node, dict):
            raise InputError(f"{_text(done) or 'mission'}: must be a mapping to set "
                             f"{_text(here)}, got {type(node).__name__}")
        if not rest:
            node[part] = value
            return
        if node.get(part) is None:
            if not isinstance(rest[0], str) or rest[0] == ALL:
                raise InputError(f"{_text(here)}: must be a list in the mission to index it, "
                                 "got nothing")
            node[part] = {}
        _set(node[part], rest, value, here)
        return
    if not isinstance(node, list):
        raise InputError(f"{_text(done)}: must be a list to index it with [{part}], "
                         f"got {type(node).__name__}")
    indices = range(len(node)) if part == ALL else [part]
    for i in indices:
        if not 0 <= i < len(node):
            raise InputError(f"{_text(here)}: index must be in [0, {len(node) - 1}], got {i}")
        if rest:
            _set(node[i], rest, value, done + (i,))
        else:
            node[i] = value


def _targets(doc: Mapping, variation: Variation) -> list[int]:
    targets = doc.get("targets")
    if not isinstance(targets, list):
        raise InputError(f"--vary {variation.key}: the mission has no targets list")
    part = variation.path[1]
    if part == ALL:
        return list(range(len(targets)))
    if not 0 <= part < len(targets):
        raise InputError(f"--vary {variation.key}: targets index must be in "
                         f"[0, {len(targets) - 1}], got {part}")
    return [part]


def _position_like(p: Mapping) -> dict:
    for keys in _POSITION_KEYS:
        if all(k in p for k in keys):
            return {k: p[k] for k in keys}
    raise InputError(f"location: must be a position or {{path: [...]}}, got {p!r}")


def _along(path: list, u: float) -> dict:
    """The point at fraction ``u`` of a traverse's vertex polyline (in the file's coordinates)."""
    pts = [_position_like(p) for p in path]
    keys = next((ks for ks in _POSITION_KEYS if all(k in p for p in pts for k in ks)), None)
    if keys is None:  # mixed coordinate styles: fall back to the nearest vertex
        return pts[min(int(u * len(pts)), len(pts) - 1)]
    xy = np.array([[p[keys[0]], p[keys[1]]] for p in pts], dtype=float)
    seg = np.linalg.norm(np.diff(xy, axis=0), axis=1)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    q = np.array([np.interp(u * s[-1], s, xy[:, 0]), np.interp(u * s[-1], s, xy[:, 1])])
    return {keys[0]: float(q[0]), keys[1]: float(q[1])}


def sample_run(document: Mapping, campaign: Campaign, seed: int) -> SampledRun:
    """Draw run ``seed``'s parameters and apply them to a deep copy of ``document``.

    Parameters
    ----------
    document : mapping
        A parsed ``aerospline.mission/1`` document (not modified).
    campaign : Campaign
        The varied dimensions.
    seed : int
        The run's seed (>= 0).

    Returns
    -------
    SampledRun
        ``params`` maps each UNIFORM key to its float; each varied target ``targets[i]`` to
        ``targets[i].true_location`` = the location index (-1: not present); and, with a loss
        dimension, ``lost_vehicle`` (id or None) and ``lost_at_s`` (float or None).
        ``document`` is the changed copy, still to be checked by the mission file loader.
    """
    doc = copy.deepcopy(dict(document))
    params: dict[str, Any] = {}
    for var in campaign.variations:
        rng = _stream(seed, var.key)
        if var.kind is VariationKind.UNIFORM:
            value = float(rng.uniform(var.lo, var.hi)) if var.hi > var.lo else float(var.lo)
            _set(doc, var.path, value)
            params[var.key] = value
            continue
        for i in _targets(doc, var):
            target = doc["targets"][i]
            locations = target.get("locations") or []
            options = (list(range(len(locations))) if "locations" in var.choices else []) + \
                ([-1] if "none" in var.choices else [])
            pick = int(options[int(rng.integers(len(options)))])
            u = float(rng.random())  # drawn always, so the stream does not depend on the pick
            if pick < 0:
                target.pop("true_location", None)
            else:
                loc = locations[pick]
                target["true_location"] = (_along(loc["path"], u) if "path" in loc
                                           else _position_like(loc))
            params[f"targets[{i}].true_location"] = pick
    if campaign.loss is not None:
        params.update(_sample_loss(doc, campaign.loss, seed))
    return SampledRun(int(seed), params, doc)


def _sample_loss(doc: dict, loss: LossSpec, seed: int) -> dict:
    rng = _stream(seed, _LOSS_STREAM)
    draws = rng.random(3)  # happens?, which vehicle, when: always three draws
    vehicles = [v for v in doc.get("vehicles") or [] if isinstance(v, Mapping)]
    taken = {f.get("vehicle") for f in doc.get("faults") or [] if isinstance(f, Mapping)}
    eligible = [v for v in vehicles if v.get("id") not in taken]
    if not eligible or not draws[0] < loss.probability:
        return {"lost_vehicle": None, "lost_at_s": None}
    vehicle = eligible[min(int(draws[1] * len(eligible)), len(eligible) - 1)]
    if loss.window_s is None:
        budget = vehicle.get("time_budget_s")
        budget = float(budget) if isinstance(budget, (int, float)) else 0.0
        lo, hi = 0.0, max(budget, 0.0) / 2.0
    else:
        lo, hi = loss.window_s
    at = float(lo + draws[2] * (hi - lo))
    doc["faults"] = list(doc.get("faults") or []) + [{"vehicle": vehicle["id"], "lost_at_s": at}]
    return {"lost_vehicle": vehicle["id"], "lost_at_s": at}


def apply_parameters(document: Mapping, campaign: Campaign, seed: int) -> dict:
    """The changed copy of ``document`` for run ``seed`` (``sample_run(...).document``)."""
    return sample_run(document, campaign, seed).document


def probe_documents(document: Mapping, campaign: Campaign) -> list[tuple[str, dict]]:
    """Documents with each UNIFORM key at LO and at HI, for the loader to check up front.

    Returns ``(key, document)`` pairs; the loader's error on one of them names the file key, the
    ``key`` names the ``--vary`` argument it came from.
    """
    out = []
    for var in campaign.variations:
        if var.kind is VariationKind.UNIFORM:
            for value in (var.lo, var.hi):
                doc = copy.deepcopy(dict(document))
                try:
                    _set(doc, var.path, float(value))
                except InputError as exc:
                    raise InputError(f"--vary {var.key}: {exc}") from None
                out.append((var.key, doc))
        else:
            _targets(document, var)
    return out


# --------------------------------------------------------------------------------------------
# Summary
# --------------------------------------------------------------------------------------------

def _finite(values: Iterable) -> np.ndarray:
    arr = np.array([float(v) for v in values
                    if isinstance(v, (int, float)) and not isinstance(v, bool)], dtype=float)
    return arr[np.isfinite(arr)]


def percentiles(values: Iterable, qs: Sequence[float] = (5, 50, 95)) -> dict:
    """``{"n", "p5", "p50", "p95", "max"}`` of the finite numbers in ``values`` (None when empty).

    >>> percentiles([1.0, 2.0, 3.0])["p50"]
    2.0
    >>> percentiles([None, float("nan")])["p50"] is None
    True
    """
    arr = _finite(values)
    out: dict[str, Any] = {"n": int(arr.size)}
    for q in qs:
        out[f"p{q:g}"] = float(np.percentile(arr, q)) if arr.size else None
    out["max"] = float(arr.max()) if arr.size else None
    return out


def wilson_interval(successes: int, n: int, z: float = 1.959964) -> tuple[float, float] | None:
    """Wilson score interval (95 % by default) of a binomial rate; None when n = 0.

    >>> lo, hi = wilson_interval(10, 10)
    >>> round(lo, 3), round(hi, 12)
    (0.722, 1.0)
    """
    if n <= 0:
        return None
    p = successes / n
    den = 1 + z * z / n
    centre = (p + z * z / (2 * n)) / den
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / den
    return (max(0.0, centre - half), min(1.0, centre + half))


def error_kind(error: str | None) -> str | None:
    """The kind of a row's ``error`` text ``"Kind: message"`` (None when the run did not fail).

    >>> error_kind("InfeasibleError: vehicles[0]: no route")
    'InfeasibleError'
    """
    if not error:
        return None
    head = str(error).split(":", 1)[0].strip()
    return head if head.isidentifier() else "error"


def summarize(rows: Sequence[Mapping], *, metrics: Mapping[str, str] | None = None) -> dict:
    """The campaign summary: success rate, percentiles of the main metrics, failures by kind.

    Parameters
    ----------
    rows : sequence of mapping
        One row per run (see the module docstring of ``aerospline.cli.campaign``).
    metrics : mapping, optional
        Summary name -> row column of the metrics whose percentiles are reported; by default
        time to confirmation, coordination error and cross-track error.

    Returns
    -------
    dict
        ``runs``, ``failed``, ``succeeded``, ``success_rate`` (None without runs) with its 95 %
        Wilson ``success_interval``, ``failures`` (kind -> count), ``vehicle_losses``,
        ``success_rate_with_loss`` / ``_without_loss``, and ``metrics`` (name -> percentiles).
    """
    metrics = dict(metrics or DEFAULT_METRICS)
    n = len(rows)
    ok = [run_succeeded(r) for r in rows]
    failures = Counter(error_kind(r.get("error")) for r in rows if r.get("error"))
    lost = [r for r in rows if r.get("lost_vehicle")]
    kept = [r for r in rows if not r.get("lost_vehicle")]
    out: dict[str, Any] = {
        "runs": n,
        "failed": int(sum(failures.values())),
        "succeeded": int(sum(ok)),
        "success_rate": (sum(ok) / n) if n else None,
        "success_interval": wilson_interval(sum(ok), n),
        "failures": dict(sorted(failures.items())),
        "vehicle_losses": len(lost),
        "success_rate_with_loss": (sum(map(run_succeeded, lost)) / len(lost)) if lost else None,
        "success_rate_without_loss": (sum(map(run_succeeded, kept)) / len(kept)) if kept
        else None,
        "metrics": {},
    }
    for name, column in metrics.items():
        values: list = []
        for r in rows:
            v = r.get(column)
            if isinstance(v, (list, tuple)):
                values.extend(v)
            else:
                values.append(v)
        out["metrics"][name] = percentiles(values)
    return out


#: Summary name -> row column of the metrics :func:`summarize` reports by default.
DEFAULT_METRICS = {
    "time_to_confirmation_s": "time_to_confirmation_s",
    "coordination_error_max_s": "coordination_error_max_s",
    "cross_track_rms_m": "cross_track_rms_m",
    "cross_track_max_m": "cross_track_max_m",
}


def rate_by_bins(rows: Sequence[Mapping], column: str, edges: Sequence[float]) -> list[dict]:
    """Success rate of the runs binned by ``column`` (e.g. the wind speed) on ``edges``.

    Returns one ``{"lo", "hi", "runs", "succeeded", "success_rate"}`` per bin (rate None for an
    empty bin); the last bin includes its upper edge.
    """
    edges = [float(e) for e in edges]
    out = []
    for k in range(len(edges) - 1):
        lo, hi = edges[k], edges[k + 1]
        last = k == len(edges) - 2
        sel = [r for r in rows if isinstance(r.get(column), (int, float))
               and (lo <= r[column] < hi or (last and r[column] == hi))]
        ok = sum(map(run_succeeded, sel))
        out.append({"lo": lo, "hi": hi, "runs": len(sel), "succeeded": ok,
                    "success_rate": ok / len(sel) if sel else None})
    return out


def separation_by_bins(rows: Sequence[Mapping], column: str,
                       edges: Sequence[float] | None = None) -> dict:
    """Separation over the runs (docs/separation.md): the least distance per pair and overall,
    losses and plan-time resolutions, in total and per bin of ``column`` (e.g. the wind speed).

    Returns ``{"pairs": {"<a>_<b>": least m}, "min_separation_m", "losses", "runs_with_losses",
    "resolutions", "unresolved", "cost_s_max", "by_bin": [{"lo", "hi", "runs",
    "min_separation_m", "losses", "runs_with_losses", "resolutions", "unresolved"}]}``
    (None where no run has the figure); a row's ``min_separation_<a>_<b>_m`` columns give the
    pairs, failed runs (``error``) count only in ``runs``.
    """
    def num(r, key):
        v = r.get(key)
        return v if isinstance(v, (int, float)) and math.isfinite(v) else None

    def block(sel):
        least = [x for x in (num(r, "min_separation_m") for r in sel) if x is not None]
        losses = [int(x) for x in (num(r, "separation_losses") for r in sel) if x is not None]
        res = [int(x) for x in (num(r, "separation_resolutions") for r in sel) if x is not None]
        unres = [int(x) for x in (num(r, "separation_unresolved") for r in sel) if x is not None]
        cost = [x for x in (num(r, "separation_cost_s") for r in sel) if x is not None]
        return {"runs": len(sel), "min_separation_m": min(least) if least else None,
                "losses": sum(losses) if losses else None,
                "runs_with_losses": sum(x > 0 for x in losses) if losses else None,
                "resolutions": sum(res) if res else None,
                "unresolved": sum(unres) if unres else None,
                "cost_s_max": max(cost) if cost else None}

    out: dict[str, Any] = {"pairs": {}}
    for r in rows:
        for k in r:
            if k.startswith("min_separation_") and k.endswith("_m") and k != "min_separation_m":
                v = num(r, k)
                pair = k[len("min_separation_"):-2]
                if v is not None:
                    old = out["pairs"].get(pair)
                    out["pairs"][pair] = v if old is None else min(old, v)
    out.update(block(list(rows)))
    del out["runs"]
    bins = []
    if edges is not None and len(edges) >= 2:
        edges = [float(e) for e in edges]
        for k in range(len(edges) - 1):
            lo, hi = edges[k], edges[k + 1]
            last = k == len(edges) - 2
            sel = [r for r in rows if isinstance(r.get(column), (int, float))
                   and (lo <= r[column] < hi or (last and r[column] == hi))]
            bins.append({"lo": lo, "hi": hi, **block(sel)})
    out["by_bin"] = bins
    return out


def drop_edge(bins: Sequence[Mapping], key: str, level: float) -> float | None:
    """Lowest ``lo`` edge from which every non-empty bin's ``key`` rate stays below ``level``
    (None if the highest non-empty bin is not below): where a rate drops for good. One low bin
    among higher ones is sampling noise at a few runs a bin, not a drop."""
    drop = None
    for b in reversed(bins):
        rate = b[key]
        if rate is None:
            continue
        if rate >= level:
            break
        drop = b["lo"]
    return drop
