"""Campaign sampling: --vary parsing, per-seed draws, true locations, vehicle loss."""

from __future__ import annotations

import copy
import math

import numpy as np
import pytest
import yaml
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.stats import binomtest

from aerospline.errors import InputError
from aerospline.io.mission_file import default_mission_text, load_mission
from aerospline.mission.campaign import (
    ALL,
    Campaign,
    LossSpec,
    VariationKind,
    error_kind,
    parse_key,
    parse_vary,
    percentiles,
    probe_documents,
    rate_by_bins,
    run_succeeded,
    sample_run,
    summarize,
    wilson_interval,
)


@pytest.fixture(scope="module")
def document() -> dict:
    """The embedded default mission as a parsed document."""
    return yaml.safe_load(default_mission_text())


def _campaign(*specs: str, loss: LossSpec | None = None) -> Campaign:
    return Campaign(tuple(parse_vary(s) for s in specs), loss)


def test_parse_key_paths():
    """Key paths split into names, indices and [*]."""
    assert parse_key("wind.speed_mps") == ("wind", "speed_mps")
    assert parse_key("vehicles[1].sensor.detection_probability") == (
        "vehicles", 1, "sensor", "detection_probability")
    assert parse_key("targets[*].true_location") == ("targets", ALL, "true_location")


@pytest.mark.parametrize("text, names", [
    ("wind.speed_mps", "KEY=LO:HI"),
    ("wind.speed_mps=3:1", "LO <= HI"),
    ("wind.speed_mps=a:b", "two numbers"),
    ("wind.speed_mps=1", "two numbers"),
    ("wind.speed_mps=0:inf", "finite"),
    ("wind..speed=0:1", "key path"),
    ("targets[*].true_location=somewhere", "'locations'"),
    ("vehicles[*].true_location=locations", "per target"),
])
def test_parse_vary_rejects_with_the_key(text, names):
    """Malformed --vary arguments are InputErrors that name the key and the rule."""
    with pytest.raises(InputError) as exc:
        parse_vary(text)
    msg = str(exc.value)
    assert msg.startswith("--vary")
    assert names in msg


def test_parse_vary_forms():
    """KEY=LO:HI gives a uniform range; true_location gives choices."""
    v = parse_vary("network.packet_loss=0:0.6")
    assert (v.kind, v.lo, v.hi) == (VariationKind.UNIFORM, 0.0, 0.6)
    t = parse_vary("targets[*].true_location=locations|none")
    assert t.kind is VariationKind.LOCATION and t.choices == ("locations", "none")
    assert parse_vary(v.spec) == v


def test_duplicate_keys_rejected():
    """The same key varied twice is refused, naming it."""
    with pytest.raises(InputError, match="wind.speed_mps"):
        _campaign("wind.speed_mps=0:1", "wind.speed_mps=2:3")


def test_same_seed_same_draws_and_input_untouched(document):
    """A run's draws are a pure function of its seed; the input document is not changed."""
    before = copy.deepcopy(document)
    c = _campaign("wind.speed_mps=0:12", "network.packet_loss=0:0.6",
                  "targets[*].true_location=locations", loss=LossSpec(0.5))
    a, b = sample_run(document, c, 7), sample_run(document, c, 7)
    assert a.params == b.params and a.document == b.document
    assert document == before
    assert sample_run(document, c, 8).params != a.params


def test_dimensions_draw_independently(document):
    """Adding a dimension does not change the draws of another (one stream per key)."""
    one = _campaign("wind.speed_mps=0:12")
    two = _campaign("network.packet_loss=0:0.6", "wind.speed_mps=0:12")
    for seed in range(5):
        assert (sample_run(document, one, seed).params["wind.speed_mps"]
                == sample_run(document, two, seed).params["wind.speed_mps"])


def test_uniform_draws_cover_the_range(document):
    """Uniform draws stay in [LO, HI] and pass a Kolmogorov-Smirnov test against U(LO, HI)."""
    from scipy.stats import kstest

    c = _campaign("wind.speed_mps=2:12")
    x = np.array([sample_run(document, c, s).params["wind.speed_mps"] for s in range(400)])
    assert x.min() >= 2 and x.max() <= 12
    assert kstest(x, "uniform", args=(2, 10)).pvalue > 0.01


def test_star_sets_every_element_to_one_draw(document):
    """vehicles[*].sensor.detection_probability gives every vehicle the same value."""
    c = _campaign("vehicles[*].sensor.detection_probability=0.5:1")
    run = sample_run(document, c, 3)
    p = run.params["vehicles[*].sensor.detection_probability"]
    assert 0.5 <= p <= 1
    assert [v["sensor"]["detection_probability"] for v in run.document["vehicles"]] == [p, p]
    mission = load_mission(run.document)
    assert all(v.sensor.detection_probability == pytest.approx(p) for v in mission.vehicles)


def test_missing_mapping_is_created(document):
    """A key whose parent mapping is absent from the file (defaults) is created."""
    doc = copy.deepcopy(document)
    del doc["wind"]
    run = sample_run(doc, _campaign("wind.speed_mps=4:4"), 0)
    assert run.document["wind"] == {"speed_mps": 4.0}
    assert load_mission(run.document).wind.speed_mps == 4.0


def test_true_location_is_a_probable_location(document):
    """true_location=locations puts each target on one of its probable locations."""
    c = _campaign("targets[*].true_location=locations")
    seen = set()
    for seed in range(40):
        run = sample_run(document, c, seed)
        mission = load_mission(run.document)
        for i, target in enumerate(mission.targets):
            k = run.params[f"targets[{i}].true_location"]
            seen.add((i, k))
            loc = target.locations[k].path_ne_m
            truth = target.true_location_ne_m
            if len(loc) == 1:
                assert np.allclose(truth, loc[0], atol=1e-6)
            else:  # on the traverse polyline: distance to the nearest segment ~ 0
                d = min(_point_segment(truth, loc[j], loc[j + 1]) for j in range(len(loc) - 1))
                assert d < 1.0
    assert seen == {(i, k) for i in range(3) for k in range(3)}


def _point_segment(p, a, b) -> float:
    ab = b - a
    t = np.clip(np.dot(p - a, ab) / np.dot(ab, ab), 0.0, 1.0)
    return float(np.linalg.norm(p - (a + t * ab)))


def test_true_location_none_removes_targets(document):
    """true_location=none leaves every target absent (index -1)."""
    run = sample_run(document, _campaign("targets[*].true_location=none"), 0)
    assert all(run.params[f"targets[{i}].true_location"] == -1 for i in range(3))
    assert all(t.true_location_ne_m is None for t in load_mission(run.document).targets)


def test_lose_vehicle_rate_and_window(document):
    """--lose-vehicle P loses a vehicle in about P of the runs, inside the window."""
    c = Campaign((), LossSpec(0.3, (100.0, 400.0)))
    runs = [sample_run(document, c, s) for s in range(300)]
    lost = [r for r in runs if r.params["lost_vehicle"] is not None]
    assert binomtest(len(lost), 300, 0.3).pvalue > 0.01
    for r in lost:
        assert 100 <= r.params["lost_at_s"] <= 400
        assert r.document["faults"] == [{"vehicle": r.params["lost_vehicle"],
                                         "lost_at_s": r.params["lost_at_s"]}]
        assert load_mission(r.document).faults[0].vehicle == r.params["lost_vehicle"]
    assert {r.params["lost_vehicle"] for r in lost} == {"uav1", "uav2"}
    kept = [r for r in runs if r.params["lost_vehicle"] is None]
    assert all("faults" not in r.document for r in kept)


def test_lose_vehicle_default_window_and_file_faults(document):
    """The default window is [0, T_MAX/2]; vehicles with a fault in the file are not chosen."""
    doc = copy.deepcopy(document)
    doc["faults"] = [{"vehicle": "uav1", "lost_at_s": 50}]
    c = Campaign((), LossSpec(1.0))
    for s in range(20):
        r = sample_run(doc, c, s)
        assert r.params["lost_vehicle"] == "uav2"
        assert 0 <= r.params["lost_at_s"] <= 1700 / 2
        assert len(r.document["faults"]) == 2


@pytest.mark.parametrize("p, window", [(1.5, None), (-0.1, None), (0.5, (5.0, 1.0)),
                                       (0.5, (-1.0, 3.0))])
def test_loss_spec_rejects(p, window):
    """Out-of-range loss probability or window is an InputError naming the option."""
    with pytest.raises(InputError, match="--lose"):
        LossSpec(p, window)


def test_probe_documents_reach_the_loader(document):
    """Probing LO and HI makes the loader reject a range that leaves the schema, naming the key."""
    c = _campaign("network.packet_loss=0:1.5")
    probes = probe_documents(document, c)
    assert [k for k, _ in probes] == ["network.packet_loss"] * 2
    load_mission(probes[0][1])
    with pytest.raises(InputError, match=r"network\.packet_loss: must be in \[0, 1\], got 1.5"):
        load_mission(probes[1][1])


def test_probe_rejects_a_bad_index(document):
    """An index past the end of a list names the --vary key and the list."""
    with pytest.raises(InputError, match=r"--vary vehicles\[4\]\.time_budget_s: vehicles\[4\]"):
        probe_documents(document, _campaign("vehicles[4].time_budget_s=100:200"))


@settings(deadline=None, max_examples=30)
@given(k=st.integers(0, 60), extra=st.integers(0, 60))
def test_wilson_matches_scipy(k, extra):
    """The Wilson interval equals scipy's binomtest(...).proportion_ci(method='wilson')."""
    n = k + extra
    if n == 0:
        assert wilson_interval(0, 0) is None
        return
    ref = binomtest(k, n).proportion_ci(confidence_level=0.95, method="wilson")
    lo, hi = wilson_interval(k, n)
    assert lo == pytest.approx(ref.low, abs=1e-6) and hi == pytest.approx(ref.high, abs=1e-6)


def test_summary_counts_and_percentiles():
    """summarize: success needs every present target confirmed; failures grouped by kind."""
    rows = [
        {"seed": 0, "targets_present": 2, "targets_confirmed": 2,
         "time_to_confirmation_s": [100.0, 300.0], "cross_track_rms_m": 1.0},
        {"seed": 1, "targets_present": 2, "targets_confirmed": 1,
         "time_to_confirmation_s": [200.0], "cross_track_rms_m": 3.0, "lost_vehicle": "uav1"},
        {"seed": 2, "targets_present": 0, "targets_confirmed": 0,
         "time_to_confirmation_s": [], "cross_track_rms_m": 2.0},
        {"seed": 3, "error": "InfeasibleError: no route"},
        {"seed": 4, "error": "KilledWorker: worker died"},
    ]
    s = summarize(rows)
    assert (s["runs"], s["succeeded"], s["failed"]) == (5, 2, 2)
    assert s["success_rate"] == pytest.approx(0.4)
    assert s["failures"] == {"InfeasibleError": 1, "KilledWorker": 1}
    assert s["vehicle_losses"] == 1 and s["success_rate_with_loss"] == 0.0
    assert s["success_rate_without_loss"] == pytest.approx(0.5)
    t = s["metrics"]["time_to_confirmation_s"]
    assert t["n"] == 3 and t["p50"] == 200.0
    assert t["p95"] == pytest.approx(np.percentile([100, 200, 300], 95))
    assert s["metrics"]["cross_track_rms_m"]["max"] == 3.0
    assert s["metrics"]["coordination_error_max_s"]["p50"] is None


def test_helpers_edge_cases():
    """run_succeeded, error_kind, percentiles and rate_by_bins on edge cases."""
    assert not run_succeeded({"targets_present": 1})
    assert run_succeeded({"targets_present": 0, "targets_confirmed": 0})
    assert error_kind(None) is None and error_kind("weird text") == "error"
    assert percentiles([math.nan, None, 2.0])["p50"] == 2.0
    rows = [{"w": w, "targets_present": 1, "targets_confirmed": int(w < 5)}
            for w in (0, 1, 4, 6, 10)]
    bins = rate_by_bins(rows, "w", [0, 5, 10])
    assert [b["runs"] for b in bins] == [3, 2]
    assert [b["success_rate"] for b in bins] == [1.0, 0.0]
