"""Benchmark of the run viewer: page size, build time and first paint in headless Chromium.

Runs ``aerospline run`` on the embedded default mission (unless a run folder is given), builds
its ``viewer.html`` again to time the build, then loads the page from disk ``--loads`` times in
a fresh tab of the system Chromium (every non-``file:`` request aborted) and prints the medians
of: first contentful paint (the browser's paint timing), the end of the page's script (map,
charts and event list drawn, ``window.aerospline.readyMs``) and the first animation frame
after it (``firstFrameMs``), all from the start of the navigation.
Target (the issue): under 5 MB and first paint under 2 s.

``--screenshot PNG`` also saves a screenshot of the page at ``--at`` seconds, quantized to 256
colours (the README's image).

Usage: ``python bench/viewer_bench.py [RUN_DIR] [--loads 7] [--screenshot docs/images/viewer.png]``.
"""

from __future__ import annotations

import argparse
import io
import statistics
import sys
import tempfile
import time
from pathlib import Path

CHROMIUM = "/usr/bin/chromium"
ARGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
        "--disable-background-networking", "--disable-component-update", "--disable-sync"]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("run_dir", nargs="?", default=None)
    ap.add_argument("--loads", type=int, default=7)
    ap.add_argument("--screenshot", default=None, metavar="PNG")
    ap.add_argument("--at", type=float, default=520.0, metavar="S")
    args = ap.parse_args()

    from playwright.sync_api import sync_playwright

    from aerospline.cli import main as cli
    from aerospline.io.viewer import VIEWER_FILE, build_viewer

    tmp = tempfile.TemporaryDirectory()
    run_dir = Path(args.run_dir) if args.run_dir else Path(tmp.name) / "run"
    if args.run_dir is None:
        print("running the default mission ...", file=sys.stderr)
        if cli(["run", "-o", str(run_dir), "--no-plot"]) not in (0, 1):
            return 2
    page_path = run_dir / VIEWER_FILE
    builds = []
    for _ in range(3):
        t0 = time.perf_counter()
        text = build_viewer(run_dir)
        builds.append(time.perf_counter() - t0)
    page_path.write_text(text, encoding="utf-8")
    size = page_path.stat().st_size
    fcp, ready, frame = [], [], []
    with sync_playwright() as pw:
        ctx = pw.chromium.launch_persistent_context(
            str(Path(tmp.name) / "profile"), executable_path=CHROMIUM, headless=True,
            args=ARGS, viewport={"width": 1280, "height": 900})
        aborted = []
        for k in range(args.loads + 1):
            page = ctx.new_page()
            page.route("**/*", lambda r: r.continue_() if r.request.url.startswith("file:")
                       else (aborted.append(r.request.url), r.abort()))
            page.goto(page_path.as_uri())
            page.wait_for_function("window.aerospline !== undefined")
            page.wait_for_function("window.aerospline.firstFrameMs !== null")
            t_frame = page.evaluate("window.aerospline.firstFrameMs")
            paint = page.evaluate("(performance.getEntriesByName('first-contentful-paint')[0]"
                                  " || {startTime: null}).startTime")
            if k > 0:  # the first load warms the browser's process and disk caches
                fcp.append(paint)
                ready.append(page.evaluate("window.aerospline.readyMs"))
                frame.append(t_frame)
            if args.screenshot and k == args.loads:
                page.evaluate(f"window.aerospline.seek({args.at})")
                png = page.screenshot(full_page=True)
                _save_small_png(png, Path(args.screenshot))
            page.close()
        ctx.close()
    print(f"viewer.html of {run_dir}: {size / 1e6:.2f} MB (target < 5 MB); build "
          f"{statistics.median(builds):.2f} s (median of 3)")
    fcp_ok = [x for x in fcp if x is not None]
    print(f"headless Chromium, {args.loads} loads from disk (median / max): first contentful "
          f"paint {statistics.median(fcp_ok):.0f} / {max(fcp_ok):.0f} ms; script done (map, "
          f"charts, events drawn) {statistics.median(ready):.0f} / {max(ready):.0f} ms; first "
          f"frame after it {statistics.median(frame):.0f} / {max(frame):.0f} ms (target < "
          f"2000 ms)")
    print(f"requests aborted (not file:): {len(aborted)}")
    if args.screenshot:
        print(f"screenshot {args.screenshot}: {Path(args.screenshot).stat().st_size / 1e3:.0f} kB")
    return 0


def _save_small_png(png: bytes, path: Path) -> None:
    from PIL import Image

    img = Image.open(io.BytesIO(png)).convert("RGB")
    img = img.quantize(colors=256, method=Image.Quantize.MEDIANCUT, dither=Image.Dither.NONE)
    path.parent.mkdir(parents=True, exist_ok=True)
    img.save(path, optimize=True)


if __name__ == "__main__":
    sys.exit(main())
