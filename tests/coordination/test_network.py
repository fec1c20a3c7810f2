"""Tests of the network model (docs/background.md Sec. 2.3-2.4)."""

import numpy as np
import pytest

from aerospline.coordination.network import (
    FullTopology,
    LossyNetwork,
    NeighbourEstimates,
    PerfectNetwork,
    RangeTopology,
    ScheduleTopology,
)
from aerospline.errors import InputError

ON = np.ones(3, bool)
POS = np.zeros((3, 2))


def run(net, duration_s, dt_s=0.05, active=ON, pos=POS):
    for k in range(int(round(duration_s / dt_s))):
        t = k * dt_s
        net.broadcast(t, np.full(3, t), pos, active)
    return net


def test_both_networks_satisfy_the_protocol():
    """PerfectNetwork and LossyNetwork are NeighbourEstimates."""
    assert isinstance(PerfectNetwork(2), NeighbourEstimates)
    assert isinstance(LossyNetwork(2), NeighbourEstimates)


def test_broadcast_rate_is_respected():
    """Called every 0.05 s for 10 s, a 5 Hz network sends 50 packets per link."""
    net = run(LossyNetwork(3, rate_hz=5.0, rng=0), 10.0)
    off = ~np.eye(3, dtype=bool)
    assert np.all(net.sent[off] == 50) and np.all(np.diag(net.sent) == 0)


def test_drop_rate_matches_probability_and_seed():
    """Delivered fraction is 1 - p within 4 binomial sigmas, and a seed reproduces it."""
    a = run(LossyNetwork(3, drop_probability=0.3, rng=7), 400.0)
    b = run(LossyNetwork(3, drop_probability=0.3, rng=7), 400.0)
    sent, got = a.sent.sum(), a.delivered.sum()
    sigma = np.sqrt(sent * 0.3 * 0.7)
    assert abs(got - 0.7 * sent) < 4 * sigma
    np.testing.assert_array_equal(a.delivered, b.delivered)


def test_estimates_extrapolate_and_go_stale():
    """xi_hat = xi + (t - stamp) while fresh; NaN after the stale limit; NaN on the diagonal."""
    net = LossyNetwork(2, stale_limit_s=2.0, rng=0)
    net.broadcast(10.0, np.array([3.0, 5.0]), np.zeros((2, 2)), np.ones(2, bool))
    est = net.estimates(11.5)
    assert est[0, 1] == pytest.approx(6.5) and est[1, 0] == pytest.approx(4.5)
    assert np.isnan(est[0, 0]) and np.isnan(est[1, 1])
    assert np.all(np.isnan(net.estimates(12.5)))


def test_inactive_vehicles_neither_send_nor_receive():
    """A finished vehicle drops out of every link."""
    net = run(LossyNetwork(3, rng=0), 2.0, active=np.array([True, True, False]))
    assert net.sent[:, 2].sum() == 0 and net.sent[2, :].sum() == 0 and net.sent[0, 1] > 0


def test_range_topology_limits_links():
    """Vehicles farther apart than the range do not hear each other."""
    pos = np.array([[0.0, 0.0], [900.0, 0.0], [2500.0, 0.0]])
    adj = RangeTopology(1000.0).adjacency(0.0, pos)
    assert adj.tolist() == [[False, True, False], [True, False, False], [False, False, False]]
    net = run(LossyNetwork(3, topology=RangeTopology(1000.0), rng=0), 1.0, pos=pos)
    assert net.delivered[0, 2] == 0 and net.delivered[0, 1] > 0


def test_schedule_topology_switches_and_repeats():
    """A periodic schedule returns the graph active at t mod period."""
    a = np.array([[0, 1], [1, 0]], bool)
    z = np.zeros((2, 2), bool)
    topo = ScheduleTopology([0.0, 5.0], [a, z], period_s=10.0)
    got = [bool(topo.adjacency(t, np.zeros((2, 2)))[0, 1]) for t in (0.0, 4.9, 5.0, 9.9, 10.1)]
    assert got == [True, True, False, False, True]
    assert FullTopology().adjacency(0.0, np.zeros((2, 2))).tolist() == [[False, True],
                                                                         [True, False]]


@pytest.mark.parametrize("kwargs, field", [
    ({"rate_hz": 0.0}, "rate_hz"),
    ({"drop_probability": 1.5}, "drop_probability"),
    ({"stale_limit_s": -1.0}, "stale_limit_s"),
])
def test_bad_parameters_name_field(kwargs, field):
    """Bad network parameters raise InputError naming the field."""
    with pytest.raises(InputError, match=field):
        LossyNetwork(2, **kwargs)
