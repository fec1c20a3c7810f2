"""Compiled guidance and roll laws, and the simulator's inner loop (Eqs. 1-5 between ticks).

The guidance and roll laws are written once, here, as compiled scalar functions (plain floats
in and out: angles in rad, lengths in m, speeds in m/s): the inner loop calls them, the numpy
reference engine through the vectorized wrappers of :mod:`aerospline.sim.follower` (whose notes
derive them), and the JSBSim guidance of :mod:`aerospline.sim.autopilot` directly. They live in
this module and not in one of their own because numba's disk cache of ``fly_chunk`` is keyed on
this file only: a law edited in another module would leave a stale compiled loop. Path lookup
and Eqs. 1-5 are the scalar twins of :mod:`aerospline.sim.path` and
:func:`aerospline.model.dynamics.rk4_step` (which numba cannot compile as written). Airframe
parameters are per vehicle. ``tests/sim/test_simulate.py`` checks that the compiled engine and
the numpy reference engine (which calls ``rk4_step``) produce the same trajectories.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from aerospline.units import G_MPS2

G = G_MPS2

# -- the guidance and roll laws ---------------------------------------------------------------

#: ``approach`` codes of :func:`vt_law` (follower.ApproachKind).
APPROACH_TANH = 0.0
APPROACH_LOOK_AHEAD = 1.0


@njit(cache=True)
def wrap(a):
    """Angle wrapped to [-pi, pi), rad."""
    return (a + math.pi) % (2.0 * math.pi) - math.pi


@njit(cache=True)
def approach(y_f, theta_a, k_delta, approach_kind, look_ahead):
    """Approach angle delta(y_F) (rad) and its slope d delta / d y_F (rad/m)."""
    if approach_kind == APPROACH_TANH:
        th = math.tanh(k_delta * y_f)
        return -theta_a * th, -theta_a * k_delta * (1.0 - th * th)
    return -math.atan(y_f / look_ahead), -look_ahead / (y_f * y_f + look_ahead * look_ahead)


@njit(cache=True)
def vt_law(x_f, y_f, psi_e, kappa, vg, k_l, theta_a, k_delta, k_psi, gamma, approach_kind,
           look_ahead):
    """Virtual-target law: (l_dot m/s, r_c rad/s) (follower module notes).

    l_dot = V_g cos psi_e + K_l x_F;
    r_c = kappa l_dot + delta' y_F_dot - k_psi e - gamma V_g y_F (sin psi_e - sin delta) / e,
    e = psi_e - delta; the ratio falls back to cos psi_e as e -> 0.
    """
    l_dot = vg * math.cos(psi_e) + k_l * x_f
    delta, slope = approach(y_f, theta_a, k_delta, approach_kind, look_ahead)
    y_dot = vg * math.sin(psi_e) - kappa * l_dot * x_f
    e = psi_e - delta
    if abs(e) < 1e-6:
        ratio = math.cos(psi_e)
    else:
        ratio = (math.sin(psi_e) - math.sin(delta)) / e
    r_c = kappa * l_dot + slope * y_dot - k_psi * e - gamma * vg * y_f * ratio
    return l_dot, r_c


@njit(cache=True)
def l1_length(vg, period, damping):
    """L1 = zeta T V_g / pi, m (AP_L1_Control), V_g floored at 1 m/s."""
    return damping * period * max(vg, 1.0) / math.pi


@njit(cache=True)
def l1_far(y_f, l1):
    """Whether the vehicle is beyond the capture distance L1 / sqrt(2) of the path."""
    return abs(y_f) > l1 * math.sqrt(0.5)


@njit(cache=True)
def l1_accel(vg, chi, y_f, psi_e, line_of_sight, l1, damping):
    """ArduPlane L1 lateral acceleration a = 4 zeta^2 V_g^2 / L1 sin(eta), m/s^2 (> 0 right).

    ``line_of_sight`` is the bearing (rad) from the vehicle to the path point L1 ahead; it is
    not used beyond the capture distance (:func:`l1_far`), where the vehicle approaches at
    45 deg to the local tangent. eta is limited to +-90 deg as in the original.
    """
    if l1_far(y_f, l1):
        eta = wrap(-math.copysign(math.pi / 4, y_f) - psi_e)
    else:
        eta = wrap(line_of_sight - chi)
    eta = min(max(eta, -math.pi / 2), math.pi / 2)
    return 4.0 * damping * damping * vg * vg / l1 * math.sin(eta)


@njit(cache=True)
def bank_from_course_rate(r_c, vg, chi, psi, max_bank):
    """phi_c = atan(V_g r_c / (g cos(chi - psi))), clipped to +-max_bank, rad."""
    crab = max(math.cos(chi - psi), 0.2)
    phi_c = math.atan(vg * r_c / (G * crab))
    return min(max(phi_c, -max_bank), max_bank)


def envelope_rates(roll_time_constant_s: float, max_roll_rate_radps: float,
                   omega_radps: float) -> tuple[float, float]:
    """Braking D (rad/s^2) and rate mu (1/s) of the bank envelope of :func:`roll_aileron`.

    Full opposite aileron (the authority that holds p_max against the damping) decelerates the
    roll by (p + p_max) / tau >= p_max / tau in Eq. 1; the envelope brakes at
    D = 0.7 p_max / tau, keeping the rest in reserve for the discrete step, and mu = 2 omega
    lets the loop approach the envelope's edge quickly.
    """
    return 0.7 * max_roll_rate_radps / roll_time_constant_s, 2.0 * omega_radps


@njit(cache=True)
def _brake_cap(gap, q, brake, mu):
    """Largest acceleration towards a limit ``gap`` rad away at rate q (> 0 towards it) that
    keeps h = 2 D gap - q^2 >= 0 with h_dot >= -mu h; +inf when not moving towards it."""
    if q <= 1e-9:
        return math.inf
    return mu * (2.0 * brake * gap - q * q) / (2.0 * q) - brake


@njit(cache=True)
def roll_aileron(phi_c, phi, p, omega, zeta, l_p, l_da, aileron_limit, max_bank, brake, mu):
    """Aileron delta_a (Eq. 1 units) that makes the bank track phi_c without passing +-max_bank.

    The loop asks for the roll acceleration p_dot = w^2 (phi_c - phi) - 2 zeta w p (a second
    order loop, 1.5 % overshoot at zeta = 0.8). A bank envelope then caps it: moving towards
    +phi_max at p > 0, h = 2 D (phi_max - phi) - p^2 (the roll rate from which braking at D
    stops the bank exactly at the limit) must stay >= 0, and a control barrier h_dot >= -mu h
    gives p_dot <= mu h / (2 p) - D; the mirror image holds at -phi_max. On the envelope's edge
    that asks for a braking of D, which the aileron authority always has
    (:func:`envelope_rates`), so the bank never passes its limit. The aileron
    delta_a = (p_dot - L_p p) / L_delta_a is clipped to the authority (which holds the roll rate
    within p_max).
    """
    acc = omega * omega * (phi_c - phi) - 2.0 * zeta * omega * p
    acc = min(acc, _brake_cap(max_bank - phi, p, brake, mu))
    acc = max(acc, -_brake_cap(max_bank + phi, -p, brake, mu))
    da = (acc - l_p * p) / l_da
    return min(max(da, -aileron_limit), aileron_limit)


# -- the inner loop ----------------------------------------------------------------------------


@njit(cache=True)
def path_eval(i, ell, spacing, length, offset, count, tpos, tpsi, tkap):
    """P, psi_T, kappa of path i at arc length ell (see PathTable.evaluate)."""
    e = min(max(ell, 0.0), length[i])
    j = min(int(e / spacing), count[i] - 1)
    s0 = j * spacing
    dl = min((j + 1) * spacing, length[i]) - s0
    t = (e - s0) / dl
    i0 = offset[i] + j
    i1 = i0 + 1
    psi0, psi1 = tpsi[i0], tpsi[i1]
    psi = psi0 + t * (psi1 - psi0)
    kap = tkap[i0] + t * (tkap[i1] - tkap[i0])
    t2 = t * t
    t3 = t2 * t
    h00 = 2 * t3 - 3 * t2 + 1
    h10 = t3 - 2 * t2 + t
    h01 = -2 * t3 + 3 * t2
    h11 = t3 - t2
    pn = (h00 * tpos[i0, 0] + h10 * math.cos(psi0) * dl + h01 * tpos[i1, 0]
          + h11 * math.cos(psi1) * dl)
    pe = (h00 * tpos[i0, 1] + h10 * math.sin(psi0) * dl + h01 * tpos[i1, 1]
          + h11 * math.sin(psi1) * dl)
    return pn, pe, psi, kap


@njit(cache=True)
def guide(i, state, speed, ell, wn, we, follower, vt, l1p, roll, air, spacing, length,
          offset, count, tpos, tpsi, tkap):
    """Guidance of vehicle i: returns x_F, y_F, psi_e, course, l_dot, ell, phi_c, aileron.

    vt = (K_l, theta_a, k_delta, k_psi, gamma, approach 0 tanh / 1 look-ahead, d);
    l1p = (period, damping); roll = (omega, zeta); air[i] = (L_p, L_da, aileron limit,
    phi_max, envelope braking D, envelope mu) of vehicle i.
    """
    p, phi, psi, xn, xe = state[i, 0], state[i, 1], state[i, 2], state[i, 3], state[i, 4]
    vn = speed[i] * math.cos(psi) + wn
    ve = speed[i] * math.sin(psi) + we
    vg = math.hypot(vn, ve)
    chi = math.atan2(ve, vn)
    e_ell = ell
    if follower == 1:
        rn, re_, pt, kap = path_eval(i, e_ell, spacing, length, offset, count, tpos, tpsi, tkap)
        xf = math.cos(pt) * (xn - rn) + math.sin(pt) * (xe - re_)
        e_ell = min(max(e_ell + xf, 0.0), length[i])
    rn, re_, pt, kap = path_eval(i, e_ell, spacing, length, offset, count, tpos, tpsi, tkap)
    c, s = math.cos(pt), math.sin(pt)
    xf = c * (xn - rn) + s * (xe - re_)
    yf = -s * (xn - rn) + c * (xe - re_)
    pe = wrap(chi - pt)
    if follower == 0:
        l_dot, r_c = vt_law(xf, yf, pe, kap, vg, vt[0], vt[1], vt[2], vt[3], vt[4], vt[5],
                                 vt[6])
    else:
        l_dot = 0.0
        l1 = l1_length(vg, l1p[0], l1p[1])
        los = 0.0
        if not l1_far(yf, l1):
            s_ref = e_ell + math.sqrt(max(l1 * l1 - yf * yf, 0.0))
            for _ in range(2):
                qn, qe, qp, _k = path_eval(i, s_ref, spacing, length, offset, count, tpos,
                                           tpsi, tkap)
                dn, de = qn - xn, qe - xe
                f = dn * dn + de * de - l1 * l1
                fp = 2 * (dn * math.cos(qp) + de * math.sin(qp))
                if abs(fp) < 1e-3:
                    fp = 1e-3
                s_ref = min(max(s_ref - f / fp, e_ell), length[i])
            qn, qe, qp, _k = path_eval(i, s_ref, spacing, length, offset, count, tpos, tpsi,
                                       tkap)
            los = math.atan2(qe - xe, qn - xn)
        acc = l1_accel(vg, chi, yf, pe, los, l1, l1p[1])
        r_c = acc / max(vg, 1.0)
    phi_c = bank_from_course_rate(r_c, vg, chi, psi, air[i, 3])
    da = roll_aileron(phi_c, phi, p, roll[0], roll[1], air[i, 0], air[i, 1], air[i, 2],
                           air[i, 3], air[i, 4], air[i, 5])
    return xf, yf, pe, chi, l_dot, e_ell, phi_c, da


@njit(cache=True)
def _deriv(p, phi, psi, da, v, lp, lda, wn, we):
    # Eqs. 1-5, the scalar twin of model.dynamics.dynamics.
    return (lp * p + lda * da, p, G * math.tan(phi) / v,
            v * math.cos(psi) + wn, v * math.sin(psi) + we)


@njit(cache=True)
def rk4(state, i, da, v, lp, lda, wn, we, dt):
    """Classical RK4 of Eqs. 1-5 for vehicle i in place, aileron held (as model.rk4_step)."""
    x0 = state[i, 0]
    x1 = state[i, 1]
    x2 = state[i, 2]
    x3 = state[i, 3]
    x4 = state[i, 4]
    a = _deriv(x0, x1, x2, da, v, lp, lda, wn, we)
    b = _deriv(x0 + 0.5 * dt * a[0], x1 + 0.5 * dt * a[1], x2 + 0.5 * dt * a[2], da, v, lp,
               lda, wn, we)
    c = _deriv(x0 + 0.5 * dt * b[0], x1 + 0.5 * dt * b[1], x2 + 0.5 * dt * b[2], da, v, lp,
               lda, wn, we)
    d = _deriv(x0 + dt * c[0], x1 + dt * c[1], x2 + dt * c[2], da, v, lp, lda, wn, we)
    state[i, 0] = x0 + dt / 6.0 * (a[0] + 2 * b[0] + 2 * c[0] + d[0])
    state[i, 1] = x1 + dt / 6.0 * (a[1] + 2 * b[1] + 2 * c[1] + d[1])
    state[i, 2] = x2 + dt / 6.0 * (a[2] + 2 * b[2] + 2 * c[2] + d[2])
    state[i, 3] = x3 + dt / 6.0 * (a[3] + 2 * b[3] + 2 * c[3] + d[3])
    state[i, 4] = x4 + dt / 6.0 * (a[4] + 2 * b[4] + 2 * c[4] + d[4])


@njit(cache=True)
def fly_chunk(k0, k1, dt, state, speed, v_cmd, ell, active, gust, noise, decay, kick,
              wind_mean, follower, vt, l1p, roll, air, speed_loop,
              spacing, length, offset, count, tpos, tpsi, tkap,
              cum, n_seg, next_b, arrival, finish_t, finish_p, sat_time,
              log_f, log_pos, log_act, meas):
    """Fly steps k0..k1-1 (log rows k0..k1-1), then measure the state at k1 into ``meas``.

    log_f[k, i, :] = heading, bank, roll rate, speed, speed command, y_F, x_F, l.
    meas[i, :] = x_F, y_F, psi_e, course. Returns the step at which no vehicle is active
    (logged as its last row), or -1.
    """
    n = state.shape[0]
    tau_v, amax = speed_loop[0], speed_loop[1]
    for k in range(k0, k1):
        t = k * dt
        n_active = 0
        for i in range(n):
            wn = wind_mean[0] + gust[i, 0]
            we = wind_mean[1] + gust[i, 1]
            xf, yf, pe, chi, l_dot, e_ell, phi_c, da = guide(
                i, state, speed, ell[i], wn, we, follower, vt, l1p, roll, air, spacing,
                length, offset, count, tpos, tpsi, tkap)
            ell_prev = ell[i]
            if active[i]:
                ell[i] = e_ell
            log_f[k, i, 0] = state[i, 2]
            log_f[k, i, 1] = state[i, 1]
            log_f[k, i, 2] = state[i, 0]
            log_f[k, i, 3] = speed[i]
            log_f[k, i, 4] = v_cmd[i]
            log_f[k, i, 5] = yf
            log_f[k, i, 6] = xf
            log_f[k, i, 7] = ell[i]
            log_pos[k, i, 0] = state[i, 3]
            log_pos[k, i, 1] = state[i, 4]
            log_act[k, i] = active[i]
            if not active[i]:
                continue
            n_active += 1
            if follower == 1 and k > 0:
                _crossings(i, cum, n_seg, next_b, arrival, ell_prev, ell[i], t - dt, dt)
            if abs(phi_c) >= air[i, 3] * (1 - 1e-9) or abs(da) >= air[i, 2]:
                sat_time[i] += dt
            dv = min(max((v_cmd[i] - speed[i]) / tau_v, -amax), amax)
            rk4(state, i, da, speed[i], air[i, 0], air[i, 1], wn, we, dt)
            speed[i] += dv * dt
            if follower == 0:
                # Interpolate crossings on the unclipped step so the end time is exact.
                raw = ell[i] + l_dot * dt
                _crossings(i, cum, n_seg, next_b, arrival, ell[i], raw, t, dt)
                ell[i] = min(max(raw, 0.0), length[i])
            gust[i, 0] = decay * gust[i, 0] + kick * noise[k - k0, i, 0]
            gust[i, 1] = decay * gust[i, 1] + kick * noise[k - k0, i, 1]
            if ell[i] >= length[i] - 1e-6:
                active[i] = False
                finish_t[i] = t + dt
                finish_p[i, 0] = state[i, 3]
                finish_p[i, 1] = state[i, 4]
        if n_active == 0:
            return k
    for i in range(n):
        wn = wind_mean[0] + gust[i, 0]
        we = wind_mean[1] + gust[i, 1]
        xf, yf, pe, chi, l_dot, e_ell, phi_c, da = guide(
            i, state, speed, ell[i], wn, we, follower, vt, l1p, roll, air, spacing, length,
            offset, count, tpos, tpsi, tkap)
        meas[i, 0] = xf
        meas[i, 1] = yf
        meas[i, 2] = pe
        meas[i, 3] = chi
    return -1


@njit(cache=True)
def _crossings(i, cum, n_seg, next_b, arrival, ell0, ell1, t0, dt):
    # The end of segment j of vehicle i lies at cum[i, j + 1].
    while next_b[i] < n_seg[i]:
        b = cum[i, next_b[i] + 1]
        if ell1 < b - 1e-6:
            return
        span = ell1 - ell0 if ell1 > ell0 else 1.0
        frac = min(max((b - ell0) / span, 0.0), 1.0)
        arrival[i, next_b[i]] = t0 + frac * dt
        next_b[i] += 1


def as_table_args(table):
    """The PathTable fields in the order the kernels take them."""
    return (float(table.spacing_m), np.ascontiguousarray(table.length_m, dtype=np.float64),
            np.ascontiguousarray(table.offset, dtype=np.int64),
            np.ascontiguousarray(table.count, dtype=np.int64),
            np.ascontiguousarray(table.pos_ne_m), np.ascontiguousarray(table.psi_rad),
            np.ascontiguousarray(table.kappa_per_m))
