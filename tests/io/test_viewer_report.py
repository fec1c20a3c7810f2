"""The campaign report (``report.html``) built from a campaign folder's files."""

from __future__ import annotations

import re

import pytest

from aerospline.errors import InputError
from aerospline.io.campaign_store import CampaignStore
from aerospline.io.viewer import REPORT_FILE, build_campaign_report, write_campaign_report


def _rows():
    rows = []
    for seed in range(12):
        wind = float(seed)
        ok = wind < 6.0
        rows.append({"seed": seed, "wind.speed_mps": wind, "wind_speed_mps": wind,
                     "packet_loss": 0.1, "targets_present": 2,
                     "targets_confirmed": 2 if ok else 1,
                     "last_confirmation_s": 800.0 + 10.0 * wind,
                     "cross_track_rms_m": 1.0 + 0.1 * seed, "cross_track_max_m": 5.0 + seed,
                     "coordination_error_max_s": 0.2 + 0.01 * seed,
                     "arrival_spread_max_s": 0.3, "error": None})
    rows.append({"seed": 12, "wind.speed_mps": 3.0, "error": "InfeasibleError: no <route>"})
    return rows


@pytest.fixture
def campaign_dir(tmp_path):
    manifest = {"format": "aerospline.campaign/1", "mission_name": "toy", "vary":
                ["wind.speed_mps=0:12"], "lose_vehicle": None}
    with CampaignStore(tmp_path, manifest) as store:
        store.add_many(_rows())
    return tmp_path


def test_report_has_each_section(campaign_dir):
    """Success and confirmation time against the varied key, four distributions, the failed
    run with its (escaped) error; no script, no external reference."""
    page = write_campaign_report(campaign_dir).read_text()
    assert (campaign_dir / REPORT_FILE).is_file()
    assert "13 runs, 6 succeeded" in page and "1 failed" in page
    assert "success against wind.speed_mps" in page
    assert "against wind_speed_mps" not in page  # the flown wind is the drawn one here
    assert "confirmation time against wind.speed_mps" in page
    assert page.count("distribution of") == 4
    assert "InfeasibleError: no &lt;route&gt;" in page and "<td>12</td>" in page
    assert "<script" not in page and not re.search(r"(src|href)=\"(https?:)?//", page)
    # one point per run with the varied key: 13 successes/failures, 12 confirmation times
    svgs = page.split("<svg")
    assert svgs[1].count("<circle") == 13 and svgs[2].count("<circle") == 12


def test_report_is_deterministic(campaign_dir):
    assert build_campaign_report(campaign_dir) == build_campaign_report(campaign_dir)


def test_report_needs_runs(tmp_path):
    with pytest.raises(InputError, match="DIR: must be a campaign folder"):
        build_campaign_report(tmp_path)
