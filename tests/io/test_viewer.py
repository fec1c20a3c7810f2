"""The run viewer (``viewer.html``) in a real headless Chromium, and its rebuild by ``view``.

The page of the default run is loaded from disk with every non-``file:`` request aborted; the
scripting contract ``window.aerospline.seek/state`` is checked against the CSV logs.
"""

from __future__ import annotations

import csv
import io
import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from aerospline.cli import main
from aerospline.io.viewer import VIEWER_FILE, build_viewer
from tests._viewer import page_data

CHROMIUM = Path("/usr/bin/chromium")
CHROMIUM_ARGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic",
                 "--no-first-run", "--disable-background-networking",
                 "--disable-component-update", "--disable-sync"]


def read_log(path: Path) -> dict[str, np.ndarray]:
    with open(path, newline="") as fh:
        rows = list(csv.DictReader(fh))
    return {k: np.array([float(r[k]) for r in rows]) for k in ("time_s", "north_m", "east_m",
                                                                "heading_deg", "bank_deg")}


# -- without a browser ---------------------------------------------------------------------------
def test_run_writes_the_page_with_what_it_needs(default_run_dir):
    """run writes viewer.html (under 5 MB) and the mission copy; the page holds every vehicle's
    log, the sent legs with segment boundaries, the events and the limits."""
    page = default_run_dir / VIEWER_FILE
    assert page.stat().st_size < 5_000_000
    assert (default_run_dir / "mission.yaml").is_file()
    d = page_data(page)
    assert d["vehicles"] == ["uav1", "uav2"]
    events = (default_run_dir / "events.jsonl").read_text().splitlines()
    assert len(d["events"]) == len(events) > 0
    assert {g["vehicle"] for g in d["legs"]} == {"uav1", "uav2"}
    assert sum(len(g["segments"]["t"]) for g in d["legs"]) > 0
    assert d["mission"]["vehicles"]["uav1"]["max_bank_deg"] > 0
    assert len(d["mission"]["zones"]) == 1 and len(d["mission"]["targets"]) == 3
    assert d["team"]["least_separation"]["value_m"] > 0
    assert d["geo"]["fit_error_deg"] < 1e-7  # the hover's lat/lon fit: well under 1 cm


def test_sent_legs_start_where_the_vehicle_was(default_run_dir):
    """A sent trajectory, sampled for the map, starts at the logged position at its start."""
    d = page_data(default_run_dir / VIEWER_FILE)
    logs = {v: read_log(default_run_dir / f"{v}.csv") for v in d["vehicles"]}
    for g in d["legs"]:
        log = logs[g["vehicle"]]
        n = np.interp(g["start_s"], log["time_s"], log["north_m"])
        e = np.interp(g["start_s"], log["time_s"], log["east_m"])
        assert np.hypot(g["n"][0] - n, g["e"][0] - e) < 60.0, g["phase"]


def test_segment_boundaries_are_where_segments_started(default_run_dir):
    """Each leg's segment boundaries (one per piece) carry the trajectory file's segment start
    times, and lie where the vehicle was when its segment_started event was logged: within the
    run's largest cross-track error plus one 20 Hz log step."""
    d = page_data(default_run_dir / VIEWER_FILE)
    summary = json.loads((default_run_dir / "summary.json").read_text())
    legs = {(g["vehicle"], g["phase"]): g for g in d["legs"]}
    for (vid, phase), g in legs.items():
        raw = json.loads((default_run_dir / "trajectories" / f"{vid}_p{phase:02d}.json")
                         .read_text())
        assert len(g["segments"]["n"]) == len(raw["pieces"])
        assert g["segments"]["t"] == pytest.approx(raw["segment_start_s"], abs=1e-3)
    bound = summary["cross_track_max_m"] + 0.05 * 28.0
    started = [e for e in d["events"] if e["kind"] == "segment_started"]
    assert len(started) > 10
    logs = {v: read_log(default_run_dir / f"{v}.csv") for v in d["vehicles"]}
    for e in started:
        g, k = legs[(e["vehicle"], e["data"]["phase"])], e["data"]["segment"]
        log = logs[e["vehicle"]]
        n = np.interp(e["time_s"], log["time_s"], log["north_m"])
        east = np.interp(e["time_s"], log["time_s"], log["east_m"])
        assert np.hypot(g["segments"]["n"][k] - n, g["segments"]["e"][k] - east) < bound, e


def test_view_rebuilds_the_same_bytes_from_a_copied_folder(default_run_dir, tmp_path, capsys):
    """aerospline view on a copy of the run folder writes the page run wrote, byte for byte."""
    copy = tmp_path / "elsewhere"
    shutil.copytree(default_run_dir, copy, ignore=shutil.ignore_patterns(VIEWER_FILE))
    assert main(["view", str(copy)]) == 0
    assert (copy / VIEWER_FILE).read_bytes() == (default_run_dir / VIEWER_FILE).read_bytes()
    assert main(["view", str(copy), "-o", str(tmp_path / "other.html")]) == 0
    assert (tmp_path / "other.html").read_bytes() == (copy / VIEWER_FILE).read_bytes()
    assert "wrote" in capsys.readouterr().out


def test_view_bad_input_exits_2(tmp_path, capsys):
    """No such folder, or a folder without a flown log: one line naming DIR, exit 2."""
    assert main(["view", str(tmp_path / "nope")]) == 2
    assert main(["view", str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 2 and all("DIR: must" in e for e in err)
    assert "Traceback" not in "".join(err)


def test_malformed_log_names_file_line_and_column(tmp_path, capsys):
    """A cell that is not a number: exit 2, one line with the file, line and column."""
    (tmp_path / "uav1.csv").write_text("time_s,north_m,east_m\n0,0,0\n1,ten,0\n")
    assert main(["view", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert "uav1.csv: line 3.north_m: must be a number, got 'ten'" in err
    assert len(err.strip().splitlines()) == 1


def test_page_escapes_script_breaking_text(tmp_path):
    """A '</script>' inside the data (an event's text) cannot end the data block early."""
    (tmp_path / "a.csv").write_text("time_s,north_m,east_m\n0,0,0\n1,10,0\n")
    (tmp_path / "events.jsonl").write_text(json.dumps(
        {"time_s": 0.5, "vehicle": "a", "kind": "note", "data": {"x": "</script><b>"}}) + "\n")
    page = build_viewer(tmp_path)
    assert "</script><b>" not in page
    (tmp_path / VIEWER_FILE).write_text(page)
    assert page_data(tmp_path / VIEWER_FILE)["events"][0]["data"]["x"] == "</script><b>"


def test_fly_folder_draws_no_mission_airframe_limits(tmp_path):
    """fly flies JSBSim's aircraft: its page keeps the mission's map but not its airframe's
    limits; one tracks.csv with a vehicle column gives one log per vehicle."""
    from aerospline.io.mission_file import default_mission_text

    (tmp_path / "mission.yaml").write_text(default_mission_text())
    (tmp_path / "fly.json").write_text(json.dumps({"aircraft": "j3cub"}))
    (tmp_path / "tracks.csv").write_text("vehicle,time_s,north_m,east_m,heading_deg,bank_deg\n"
                                         "uav2,0,5,5,90,0\nuav1,0,0,0,0,0\nuav1,1,20,0,0,1\n")
    d = page_data_of(build_viewer(tmp_path), tmp_path)
    assert d["vehicles"] == ["uav1", "uav2"] and d["logs"]["uav1"]["n"] == [0.0, 20.0]
    assert "max_bank_deg" not in d["mission"]["vehicles"]["uav1"]
    assert d["mission"]["vehicles"]["uav1"]["airframe"] == "JSBSim j3cub"
    (tmp_path / "fly.json").unlink()
    d = page_data_of(build_viewer(tmp_path), tmp_path)
    assert d["mission"]["vehicles"]["uav1"]["max_bank_deg"] > 0


def page_data_of(page: str, where: Path) -> dict:
    (where / "page.html").write_text(page)
    return page_data(where / "page.html")


# -- in Chromium ---------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def browser_context(playwright, tmp_path_factory):
    if not CHROMIUM.is_file():
        pytest.skip("needs the system Chromium at /usr/bin/chromium (tools/test.sh installs it)")
    ctx = playwright.chromium.launch_persistent_context(
        str(tmp_path_factory.mktemp("chromium-profile")), executable_path=str(CHROMIUM),
        headless=True, args=CHROMIUM_ARGS, viewport={"width": 1280, "height": 900})
    yield ctx
    ctx.close()


@pytest.fixture
def viewer(browser_context, default_run_dir):
    """The default run's page, loaded from file:// with every other request aborted."""
    page = browser_context.new_page()
    seen = {"requests": [], "aborted": [], "errors": []}

    def route(r):
        if r.request.url.startswith("file:"):
            r.continue_()
        else:
            seen["aborted"].append(r.request.url)
            r.abort()

    page.route("**/*", route)
    page.on("request", lambda req: seen["requests"].append(req.url))
    page.on("console", lambda m: seen["errors"].append(m.text) if m.type == "error" else None)
    page.on("pageerror", lambda exc: seen["errors"].append(str(exc)))
    page.goto((default_run_dir / VIEWER_FILE).as_uri())
    page.wait_for_function("window.aerospline !== undefined")
    yield page, seen
    page.close()


def test_page_makes_no_request_and_logs_no_error(viewer):
    """Only the page itself is requested; nothing is aborted; no console error."""
    page, seen = viewer
    page.evaluate("window.aerospline.seek(500)")
    page.locator("#play").click()
    page.wait_for_timeout(300)
    page.locator("#play").click()
    page.set_viewport_size({"width": 900, "height": 700})  # a resize redraws everything
    page.screenshot(full_page=True)
    page.locator("#layers input").first.uncheck()
    page.locator("#segstarts").check()
    assert seen["aborted"] == []
    assert all(u.startswith("file:") for u in seen["requests"]) and len(seen["requests"]) == 1
    assert seen["errors"] == []


def test_state_after_seek_matches_the_logs(viewer, default_run_dir):
    """state() after seek(t) is the CSV log interpolated at t, within 1 m, for every vehicle."""
    page, _ = viewer
    logs = {v: read_log(default_run_dir / f"{v}.csv") for v in ("uav1", "uav2")}
    end = min(lg["time_s"][-1] for lg in logs.values())
    for t in (0.0, 37.33, 251.5625, 0.5 * end + 0.013, 0.77 * end + 0.021, end - 0.01):
        st = page.evaluate(f"window.aerospline.seek({t}), window.aerospline.state()")
        assert st["time_s"] == pytest.approx(t, abs=1e-9)
        assert set(st["vehicles"]) == set(logs)
        for vid, lg in logs.items():
            v = st["vehicles"][vid]
            n = np.interp(t, lg["time_s"], lg["north_m"])
            e = np.interp(t, lg["time_s"], lg["east_m"])
            err = np.hypot(v["north_m"] - n, v["east_m"] - e)
            assert err < 1.0, (vid, t)
            assert err < 0.02, (vid, t)  # interpolated, not the nearest row (cm kept)
            k = int(np.argmin(np.abs(lg["time_s"] - t)))
            dh = (v["heading_deg"] - lg["heading_deg"][k] + 180.0) % 360.0 - 180.0
            assert abs(dh) < 3.0 and abs(v["bank_deg"] - lg["bank_deg"][k]) < 3.0, (vid, t)


def _pixels(png: bytes) -> np.ndarray:
    from matplotlib.image import imread

    return imread(io.BytesIO(png), format="png")


def test_map_pixels_follow_the_cursor(viewer):
    """Two cursor times give different map pixels; the first time again gives the same."""
    page, _ = viewer
    m = page.locator("#map")
    page.evaluate("window.aerospline.seek(200)")
    a = _pixels(m.screenshot())
    page.evaluate("window.aerospline.seek(600)")
    b = _pixels(m.screenshot())
    page.evaluate("window.aerospline.seek(200)")
    c = _pixels(m.screenshot())
    changed = np.any(np.abs(a - b) > 1e-6, axis=-1).sum()
    assert changed > 200
    assert np.array_equal(a, c)


def test_clicking_an_event_moves_the_cursor(viewer, default_run_dir):
    """A click on an event of the list puts the cursor (and the slider) at its time."""
    page, _ = viewer
    events = [json.loads(x) for x in (default_run_dir / "events.jsonl").read_text().splitlines()]
    k = next(i for i, e in enumerate(events) if e["kind"] == "detected")
    page.evaluate("window.aerospline.seek(0)")
    item = page.locator("#events li").nth(k)
    item.scroll_into_view_if_needed()
    item.click()
    assert page.evaluate("window.aerospline.time()") == pytest.approx(events[k]["time_s"])
    assert float(page.locator("#slider").input_value()) == pytest.approx(
        events[k]["time_s"], abs=0.11)
    current = page.locator("#events li.current")  # the latest event shown at the cursor
    assert float(current.get_attribute("data-t")) == pytest.approx(events[k]["time_s"])


def test_hover_shows_latitude_and_longitude(viewer):
    """Hovering the map shows north/east and the WGS-84 position pymap3d gives for it (within
    the display's rounding: 1 m in north/east is about 1e-5 degree)."""
    import re

    from aerospline.io.geodesy import ne_to_geodetic
    from aerospline.io.mission_file import default_mission

    page, _ = viewer
    box = page.locator("#map").bounding_box()
    mission = default_mission()
    for fx, fy in ((0.3, 0.3), (0.5, 0.6), (0.2, 0.8)):
        page.mouse.move(box["x"] + fx * box["width"], box["y"] + fy * box["height"])
        text = page.locator("#hover").text_content()
        m = re.fullmatch(r"N (-?\d+) m, E (-?\d+) m \u00b7 (-?[\d.]+)\u00b0, (-?[\d.]+)\u00b0",
                         text)
        assert m, text
        n, e, lat, lon = (float(x) for x in m.groups())
        want_lat, want_lon = ne_to_geodetic(np.array([n, e]), mission.origin,
                                            altitude_m=mission.altitude_m)
        assert abs(lat - float(want_lat)) < 1e-5 and abs(lon - float(want_lon)) < 1.2e-5, text
