"""A campaign's offline report: ``report.html`` beside ``runs.parquet``.

One self-contained page of inline SVG (no script, no network request): the success of each run
and its confirmation time against every varied parameter (with the success rate per bin),
the distributions of the path-following and coordination figures, and the failed runs with
their error. Built from the campaign folder's files alone (``runs.parquet``, ``campaign.json``),
deterministically.
"""

from __future__ import annotations

import html
import json
import math
from collections.abc import Mapping, Sequence
from pathlib import Path

from aerospline.errors import InputError

__all__ = ["REPORT_FILE", "build_campaign_report", "write_campaign_report"]

REPORT_FILE = "report.html"
#: Distributions drawn: row column -> label.
DISTRIBUTIONS = (("cross_track_rms_m", "cross-track RMS, m"),
                 ("cross_track_max_m", "cross-track max, m"),
                 ("coordination_error_max_s", "coordination error max |ξi − ξj|, s"),
                 ("arrival_spread_max_s", "arrival spread max, s"))
_W, _H, _L, _B, _T, _R = 380, 230, 52, 36, 14, 12
_STYLE = """body{font:13px/1.4 system-ui,sans-serif;margin:16px;color:#222;background:#fafafa}
h1{font-size:18px}h2{font-size:15px;margin-top:22px}.grid{display:flex;flex-wrap:wrap;gap:10px}
svg{background:#fff;border:1px solid #cfd8dc}table{border-collapse:collapse;font-size:12px}
td,th{border:1px solid #cfd8dc;padding:2px 6px;text-align:left;vertical-align:top}
.note{color:#555}"""


def _num(v) -> float | None:
    if isinstance(v, bool) or v is None:
        return None
    try:
        x = float(v)
    except (TypeError, ValueError):
        return None
    return x if math.isfinite(x) else None


def _f(x: float) -> str:
    return f"{x:.1f}"


def _ticks(lo: float, hi: float, n: int = 5) -> list[float]:
    span = hi - lo
    step = 10 ** math.floor(math.log10(span / n)) if span > 0 else 1.0
    for m in (1, 2, 5, 10):
        if span / (step * m) <= n:
            step *= m
            break
    start = math.ceil(lo / step) * step
    return [start + k * step for k in range(int((hi - start) / step + 1e-9) + 1)]


def _label(v: float) -> str:
    return f"{v:.6g}"


def _frame(xlo, xhi, ylo, yhi, xlabel, ylabel, title):
    """SVG opening, axes and ticks; returns (parts, x-map, y-map)."""
    if not xhi > xlo:
        xlo, xhi = xlo - 0.5, xhi + 0.5
    if not yhi > ylo:
        ylo, yhi = ylo - 0.5, yhi + 0.5

    def X(x):
        return _L + (x - xlo) / (xhi - xlo) * (_W - _L - _R)

    def Y(y):
        return _H - _B - (y - ylo) / (yhi - ylo) * (_H - _B - _T)

    p = [f'<svg xmlns="http://www.w3.org/2000/svg" width="{_W}" height="{_H}" '
         f'viewBox="0 0 {_W} {_H}" font-size="10">',
         f'<text x="{_L}" y="11" font-weight="600">{html.escape(title)}</text>',
         f'<rect x="{_L}" y="{_T}" width="{_W - _L - _R}" height="{_H - _B - _T}" '
         f'fill="none" stroke="#b0bec5"/>']
    for t in _ticks(xlo, xhi):
        p.append(f'<text x="{_f(X(t))}" y="{_H - _B + 12}" text-anchor="middle">'
                 f'{_label(t)}</text>')
    for t in _ticks(ylo, yhi):
        p.append(f'<text x="{_L - 4}" y="{_f(Y(t) + 3)}" text-anchor="end">{_label(t)}</text>')
        p.append(f'<line x1="{_L}" x2="{_W - _R}" y1="{_f(Y(t))}" y2="{_f(Y(t))}" '
                 f'stroke="#eceff1"/>')
    p.append(f'<text x="{(_L + _W - _R) / 2:.1f}" y="{_H - 6}" text-anchor="middle">'
             f'{html.escape(xlabel)}</text>')
    p.append(f'<text x="10" y="{(_H - _B + _T) / 2:.1f}" text-anchor="middle" '
             f'transform="rotate(-90 10 {(_H - _B + _T) / 2:.1f})">{html.escape(ylabel)}</text>')
    return p, X, Y


def _success_plot(xs, ok, key) -> str:
    lo, hi = min(xs), max(xs)
    p, X, Y = _frame(lo, hi, -0.05, 1.05, key, "success (1) / not (0), rate per bin",
                     f"success against {key}")
    for x, s in zip(xs, ok, strict=True):
        color = "#2e7d32" if s else "#c62828"
        p.append(f'<circle cx="{_f(X(x))}" cy="{_f(Y(1.0 if s else 0.0))}" r="3" '
                 f'fill="{color}" fill-opacity="0.5"/>')
    nb = max(1, min(8, len(xs) // 4))
    if hi > lo and nb > 1:
        pts = []
        for k in range(nb):
            a, b = lo + (hi - lo) * k / nb, lo + (hi - lo) * (k + 1) / nb
            sel = [s for x, s in zip(xs, ok, strict=True)
                   if a <= x < b or (k == nb - 1 and x == b)]
            if sel:
                pts.append(f"{_f(X((a + b) / 2))},{_f(Y(sum(sel) / len(sel)))}")
        p.append(f'<polyline points="{" ".join(pts)}" fill="none" stroke="#1565c0" '
                 f'stroke-width="2"/>')
    p.append("</svg>")
    return "".join(p)


def _scatter(xs, ys, key, ylabel, title) -> str:
    p, X, Y = _frame(min(xs), max(xs), min(ys), max(ys), key, ylabel, title)
    for x, y in zip(xs, ys, strict=True):
        p.append(f'<circle cx="{_f(X(x))}" cy="{_f(Y(y))}" r="3" fill="#1565c0" '
                 f'fill-opacity="0.55"/>')
    p.append("</svg>")
    return "".join(p)


def _histogram(values, label, bins: int = 20) -> str:
    lo, hi = min(values), max(values)
    if not hi > lo:
        lo, hi = lo - 0.5, hi + 0.5
    counts = [0] * bins
    for v in values:
        counts[min(bins - 1, int((v - lo) / (hi - lo) * bins))] += 1
    p, X, Y = _frame(lo, hi, 0, max(counts), label, "runs", f"distribution of {label} "
                     f"({len(values)} runs)")
    w = (hi - lo) / bins
    for k, c in enumerate(counts):
        if c:
            x0, x1 = X(lo + k * w), X(lo + (k + 1) * w)
            p.append(f'<rect x="{_f(x0)}" y="{_f(Y(c))}" width="{_f(max(x1 - x0 - 1, 1))}" '
                     f'height="{_f(Y(0) - Y(c))}" fill="#5c6bc0"/>')
    p.append("</svg>")
    return "".join(p)


def _varied_columns(rows: Sequence[Mapping], manifest: Mapping) -> list[str]:
    cols = []
    for spec in manifest.get("vary") or []:
        key = str(spec).split("=", 1)[0].strip()
        if any(key in r for r in rows):
            cols.append(key)
    names = sorted({k for r in rows for k in r})
    cols += [k for k in names if k.startswith("targets[") and k.endswith(".true_location")
             and k not in cols]
    if manifest.get("lose_vehicle"):
        cols.append("lost_at_s")
    # the flown conditions, when they vary and no --vary key is the same quantity
    for k, drawn in (("wind_speed_mps", "wind.speed_mps"), ("packet_loss", "network.packet_loss")):
        vals = {_num(r.get(k)) for r in rows} - {None}
        if k not in cols and drawn not in cols and len(vals) > 1:
            cols.append(k)
    return cols


def build_campaign_report(campaign_dir) -> str:
    """The report page of a campaign folder (module docstring)."""
    from aerospline.io.campaign_store import MANIFEST, read_runs
    from aerospline.mission.campaign import run_succeeded, summarize

    d = Path(campaign_dir)
    if not (d / "runs.parquet").exists():
        raise InputError(f"DIR: must be a campaign folder with runs.parquet, got {str(d)!r}")
    rows = read_runs(d)
    mp = d / MANIFEST
    manifest = json.loads(mp.read_text(encoding="utf-8")) if mp.is_file() else {}
    s = summarize(rows)
    ok = [run_succeeded(r) for r in rows]
    name = manifest.get("mission_name") or d.name
    rate = s["success_rate"]
    ci = s["success_interval"]
    out = ["<!doctype html><html lang=\"en\"><head><meta charset=\"utf-8\">",
           "<meta http-equiv=\"Content-Security-Policy\" content=\"default-src 'none'; "
           "style-src 'unsafe-inline'; img-src data:\">",
           "<link rel=\"icon\" href=\"data:,\">",
           f"<title>{html.escape(str(name))} - aerospline campaign</title>",
           f"<style>{_STYLE}</style></head><body>",
           f"<h1>Campaign of {html.escape(str(name))}</h1>",
           f"<p>{s['runs']} runs, {s['succeeded']} succeeded (every present target "
           f"confirmed), {s['failed']} failed with an error; success rate "
           + ("-" if rate is None else f"{100 * rate:.1f} %")
           + (f" (95 % interval {100 * ci[0]:.1f}–{100 * ci[1]:.1f} %)" if ci else "")
           + ".</p>",
           f"<p class=\"note\">varied: {html.escape(', '.join(manifest.get('vary') or []) or '-')}"
           + (f"; vehicle loss {html.escape(json.dumps(manifest['lose_vehicle']))}"
              if manifest.get("lose_vehicle") else "") + "</p>"]
    for key in _varied_columns(rows, manifest):
        pairs = [(_num(r.get(key)), s_, _num(r.get("last_confirmation_s")))
                 for r, s_ in zip(rows, ok, strict=True)]
        pairs = [p for p in pairs if p[0] is not None]
        if not pairs:
            continue
        out.append(f"<h2>{html.escape(key)}</h2><div class=\"grid\">")
        out.append(_success_plot([p[0] for p in pairs], [p[1] for p in pairs], key))
        conf = [(p[0], p[2]) for p in pairs if p[2] is not None]
        if conf:
            out.append(_scatter([c[0] for c in conf], [c[1] for c in conf], key,
                                "last confirmation, s", f"confirmation time against {key}"))
        out.append("</div>")
    out.append("<h2>Path following and coordination</h2><div class=\"grid\">")
    for col, label in DISTRIBUTIONS:
        vals = [v for v in (_num(r.get(col)) for r in rows) if v is not None]
        if vals:
            out.append(_histogram(vals, label))
    out.append("</div>")
    failed = [r for r in rows if r.get("error")]
    out.append(f"<h2>Failed runs ({len(failed)})</h2>")
    if failed:
        out.append("<table><tr><th>seed</th><th>error</th></tr>")
        for r in failed:
            out.append(f"<tr><td>{int(r['seed'])}</td><td>{html.escape(str(r['error']))}"
                       f"</td></tr>")
        out.append("</table>")
    else:
        out.append("<p>none</p>")
    out.append("</body></html>\n")
    return "\n".join(out)


def write_campaign_report(campaign_dir) -> Path:
    """Write ``report.html`` in a campaign folder; returns its path."""
    p = Path(campaign_dir) / REPORT_FILE
    p.write_text(build_campaign_report(campaign_dir), encoding="utf-8")
    return p
