"""Each numba kernel a mission calls compiles once: one signature per kernel after a run.

A kernel called with different argument types (an integer literal here and an ``int64`` there,
``True`` and ``1``, a C-contiguous array and a strided view of one) compiles once per type set,
which a first run on a new machine pays for. The run happens in a fresh process (this test
process calls kernels with other types in other tests); numba's disk cache is reused, so it
takes seconds once the kernels are compiled. With a warm cache only the kernels called from
Python show their signatures (their callees come in compiled with them);
``bench/numba_signatures.py`` lists the callees too, from an empty cache.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

SMALL = Path(__file__).resolve().parents[1] / "data" / "missions" / "small_search.yaml"

_PROGRAM = r"""
import json, sys
from aerospline.cli import main
code = main(["run", sys.argv[1], "-o", sys.argv[2], "--no-plot", "--seed", "1"])
from aerospline.warmup import dispatcher_signatures
print(json.dumps({"code": code, "rows": dispatcher_signatures()}))
"""


def test_small_mission_compiles_each_kernel_once(tmp_path):
    env = dict(os.environ, AEROSPLINE_COMPILE_AHEAD="0")
    proc = subprocess.run([sys.executable, "-c", _PROGRAM, str(SMALL), str(tmp_path / "run")],
                          env=env, capture_output=True, text=True, check=False)
    assert proc.returncode == 0, proc.stderr[-2000:]
    res = json.loads(proc.stdout.strip().splitlines()[-1])
    assert res["code"] == 0
    rows = res["rows"]
    names = {r["name"].rsplit(".", 2)[-2] for r in rows}
    # the run reached the team search, the spline fit and the flight simulation
    assert {"pool", "_fit_kernels", "_kernels"} <= names, names
    multi = {r["name"]: r["signatures"] for r in rows if len(r["signatures"]) > 1}
    assert not multi, multi
