"""Fleet benchmark: ``aerospline fleet`` with 2, 4 and 8 aircraft at rising time scales.

Prints figures, asserts nothing. For each team size (the aircraft of
tests/data/missions/small_search.yaml, repeated with starts 300 m apart) and each time scale K,
one ``aerospline fleet --json`` run on loopback; per run: the companions' ticks run more than
one tick late (all companions) and the worst lateness, the children's CPU seconds per aircraft
and per mission second, the wall time, and whether the mission's targets were confirmed. The
largest K with no late tick is the time scale the machine sustains for that team. With
``--kill`` each run also kills the first companion with SIGKILL at mission time 60 and prints
the restart gap (mission and wall seconds to the new companion's pieces request and to its
aircraft's return to guided flight).

Usage: ``python bench/fleet_bench.py [--sizes 2,4,8] [--scales 5,10,20] [--kill] [--out DIR]``
(the whole grid takes several minutes per team size on a 2-core machine).
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
from pathlib import Path

import yaml

ROOT = Path(__file__).resolve().parents[1]
MISSION = ROOT / "tests" / "data" / "missions" / "small_search.yaml"


def team_mission(n: int, folder: Path) -> Path:
    """The small search mission with ``n`` aircraft (copies of its first, 300 m apart)."""
    m = yaml.safe_load(MISSION.read_text())
    proto = m["vehicles"][0]
    vehicles = []
    for i in range(n):
        v = json.loads(json.dumps(proto))
        v["id"] = f"uav{i + 1}"
        v["start"]["east_m"] = proto["start"]["east_m"] + 300.0 * i
        v["goal"] = {"north_m": v["start"]["north_m"], "east_m": v["start"]["east_m"]}
        vehicles.append(v)
    m["vehicles"] = vehicles
    m["name"] = f"small-{n}-uav"
    path = folder / f"team{n}.yaml"
    path.write_text(yaml.safe_dump(m, sort_keys=False))
    return path


def run_once(mission: Path, n: int, k: float, out: Path, base: int, kill: bool) -> dict:
    cmd = [sys.executable, "-c",
           "import sys; from aerospline.cli import main; sys.exit(main(sys.argv[1:]))",
           "fleet", str(mission), "-o", str(out), "--time-scale", str(k), "--base-port",
           str(base), "--no-gcs", "--json"]
    if kill:
        cmd += ["--kill", "uav1@60"]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=1800)
    if proc.returncode not in (0, 1):
        return {"n": n, "K": k, "error": proc.stderr.strip().splitlines()[-1:]}
    s = json.loads(proc.stdout)
    f = s["fleet"]
    comps = [c for c in f["companions"].values() if c]
    row = {"n": n, "K": k, "success": s["success"],
           "late_ticks": sum(c["late_ticks"] for c in comps),
           "ticks": sum(c["ticks"] for c in comps),
           "late_max_s": max((c["late_max_s"] for c in comps), default=None),
           "cpu_per_aircraft_s": round(f["children_cpu_s"] / n, 2),
           "cpu_per_aircraft_per_mission_s": round(f["children_cpu_s"] / n
                                                   / max(f["mission_end_s"], 1.0), 4),
           "wall_s": f["wall_s"], "cross_track_rms_m": s["cross_track_rms_m"]}
    if kill and f["restarts"]:
        g = f["restarts"][0]
        row.update(restart_request_wall_s=g["request_wall_s"],
                   restart_guided_mission_s=g["gap_mission_s"],
                   restart_guided_wall_s=g["gap_wall_s"])
    return row


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", default="2,4,8")
    ap.add_argument("--scales", default="5,10,20")
    ap.add_argument("--kill", action="store_true")
    ap.add_argument("--base-port", type=int, default=41000)
    ap.add_argument("--out", default=None)
    args = ap.parse_args()
    work = Path(args.out or tempfile.mkdtemp(prefix="fleet_bench_"))
    work.mkdir(parents=True, exist_ok=True)
    for n in (int(x) for x in args.sizes.split(",")):
        mission = team_mission(n, work)
        best = None
        for k in (float(x) for x in args.scales.split(",")):
            row = run_once(mission, n, k, work / f"n{n}_k{k:g}", args.base_port, args.kill)
            print(json.dumps(row), flush=True)
            if row.get("late_ticks") == 0:
                best = k
        print(f"{n} aircraft: largest time scale with no late companion tick: "
              f"{best if best is not None else 'none of ' + args.scales}", flush=True)


if __name__ == "__main__":
    main()
