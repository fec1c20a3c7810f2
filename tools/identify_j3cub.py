"""Identify the Eqs. 1-5 parameters of JSBSim's J3Cub for the ``j3cub`` airframe preset.

Runs short JSBSim flights with aerospline's own loops (sim/autopilot.py) and prints what it
measures and the preset it implies:

1. speed band: level flight at commanded airspeeds; a speed belongs to the band when, after a
   25 s settle, the loops hold altitude within 2 m and airspeed within 1 m/s for 20 s with the
   throttle below 95% and the angle of attack below 12 deg (stall margin);
2. roll time constant and steady roll rate: from wings-level trimmed flight at the planning
   speed the aileron is stepped to +-1 (the other loops still run, the bank loop is open);
   p(t) is fitted by p_ss (1 - exp(-(t - t0) / T)) over the first 1.5 s (Eq. 1 with a constant
   aileron: T = -1/L_p);
3. bank limit: level coordinated turns at the planning speed with the bank held by the loop;
   the largest bank whose turn holds altitude within 5 m, airspeed within 1.5 m/s and the
   throttle below 95% (steady state, after 15 s).

Usage: ``python tools/identify_j3cub.py [--speed 30]`` (takes ~1 min of CPU).
"""

from __future__ import annotations

import argparse
import math

import numpy as np

from aerospline.sim.autopilot import Autopilot, Controls
from aerospline.sim.jsbsim_backend import JSBSimAircraft, aircraft_config

ALT_M = 300.0
RATE_HZ = 40.0


def _fly(cfg, speed_mps: float, duration_s: float, *, bank_rad: float = 0.0,
         aileron_step: float | None = None, step_at_s: float = 5.0):
    """Fly level from a wings-level start; returns arrays of t, V, h, phi, p, throttle, alpha."""
    ac = JSBSimAircraft(cfg)  # a fresh model each time: no engine state carried over
    ac.reset(pos_ne_m=(0.0, 0.0), altitude_m=ALT_M, heading_rad=0.0, airspeed_mps=speed_mps,
             pitch_rad=math.radians(2.0))
    ap = Autopilot(ac.config.gains)
    sub = max(1, round(1.0 / (RATE_HZ * ac.dt_s)))
    dt = sub * ac.dt_s
    out = []
    st = ac.state()
    while st.time_s < duration_s:
        c = ap.step(st, airspeed_mps=speed_mps, altitude_m=ALT_M,
                    bank_rad=bank_rad if st.time_s > step_at_s else 0.0, dt_s=dt)
        if aileron_step is not None and st.time_s >= step_at_s:
            c = Controls(c.throttle, c.elevator, aileron_step, c.rudder)
        ac.command(c)
        ac.run(sub)
        st = ac.state()
        out.append((st.time_s, st.airspeed_mps, st.altitude_m, st.phi_rad, st.p_radps,
                    c.throttle, ac.fdm["aero/alpha-rad"]))
        if st.altitude_m < 20:
            break
    ac.close()
    return np.array(out)


def speed_band(ac, speeds):
    ok = []
    for v in speeds:
        r = _fly(ac, v, 45.0, step_at_s=1e9)
        tail = r[r[:, 0] > 25.0]
        good = (np.max(np.abs(tail[:, 2] - ALT_M)) < 2.0 and np.max(np.abs(tail[:, 1] - v)) < 1.0
                and np.max(tail[:, 5]) < 0.95 and np.max(tail[:, 6]) < math.radians(12.0))
        print(f"  V = {v:4.1f} m/s: alt err {np.max(np.abs(tail[:, 2] - ALT_M)):5.2f} m, speed err"
              f" {np.max(np.abs(tail[:, 1] - v)):4.2f} m/s, throttle max {np.max(tail[:, 5]):.2f},"
              f" alpha max {math.degrees(np.max(tail[:, 6])):5.1f} deg -> {'ok' if good else 'no'}")
        if good:
            ok.append(v)
    return min(ok), max(ok)


def roll_step(ac, speed_mps):
    res = []
    for sign in (1.0, -1.0):
        r = _fly(ac, speed_mps, 7.0, aileron_step=sign, step_at_s=5.0)
        t0 = r[np.argmax(r[:, 0] >= 5.0), 0]
        win = (r[:, 0] >= t0) & (r[:, 0] <= t0 + 1.5)
        t = r[win, 0] - t0
        p = sign * r[win, 4]
        best = None
        for tau in np.linspace(0.05, 2.0, 391):  # 1-D search; p_ss by least squares per tau
            basis = 1.0 - np.exp(-t / tau)
            pss = float(basis @ p / (basis @ basis))
            err = float(np.sum((p - pss * basis) ** 2))
            if best is None or err < best[0]:
                best = (err, tau, pss)
        res.append(best[1:])
        print(f"  aileron {sign:+.0f}: T = {best[1]:.2f} s, p_ss = {math.degrees(best[2]):.1f}"
              f" deg/s (rms fit error {math.degrees(math.sqrt(best[0] / t.size)):.2f} deg/s)")
    return float(np.mean([x[0] for x in res])), float(min(x[1] for x in res))


def bank_limit(ac, speed_mps, banks_deg):
    best = 0.0
    for b in banks_deg:
        r = _fly(ac, speed_mps, 35.0, bank_rad=math.radians(b), step_at_s=2.0)
        tail = r[r[:, 0] > 17.0]
        alt_err = np.max(np.abs(tail[:, 2] - ALT_M))
        v_err = np.max(np.abs(tail[:, 1] - speed_mps))
        good = alt_err < 5.0 and v_err < 1.5 and np.max(tail[:, 5]) < 0.95
        print(f"  bank {b:4.1f} deg: alt err {alt_err:6.2f} m, speed err {v_err:4.2f} m/s, "
              f"throttle max {np.max(tail[:, 5]):.2f}, bank held "
              f"{math.degrees(np.mean(tail[:, 3])):5.1f} deg -> {'ok' if good else 'no'}")
        if good:
            best = b
        else:
            break
    return best


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--speed", type=float, default=30.0, help="planning speed, m/s")
    args = ap.parse_args(argv)
    ac = aircraft_config("j3cub")
    print("1. speed band (level flight)")
    lo, hi = speed_band(ac, [20.0, 22.5, 25.0, 30.0, 35.0, 40.0, 45.0, 50.0])
    print(f"   -> [{lo}, {hi}] m/s")
    print(f"2. roll steps at {args.speed} m/s")
    tau, pss = roll_step(ac, args.speed)
    print(f"   -> roll time constant {tau:.2f} s, full-aileron roll rate {math.degrees(pss):.1f}"
          f" deg/s")
    print(f"3. level turns at {args.speed} m/s")
    b = bank_limit(ac, args.speed, [20, 25, 30, 35, 40, 45, 50, 55])
    print(f"   -> bank held up to {b} deg")
    print(f"\nimplied preset: speed band [{lo:.1f}, {hi:.1f}] m/s, max_bank {b - 10:.0f} deg "
          f"(held {b:.0f} less a 10 deg margin), max_roll_rate {0.7 * math.degrees(pss):.0f} "
          f"deg/s (70% of p_ss), roll_time_constant {tau:.2f} s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
