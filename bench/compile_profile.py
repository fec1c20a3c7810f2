"""Compile CPU of each numba kernel of a warm-up, callees apart, on an empty cache.

Runs one kernel group's warm-up (``aerospline.warmup.GROUPS``) in a new process whose
``NUMBA_CACHE_DIR`` is a new empty directory, records numba's ``numba:compile`` events with the
process's CPU time at their start and end, and prints each kernel's own compile CPU (the time
inside its compile less that inside the compiles it triggered), largest first, with the sum per
module and in all:

    python bench/compile_profile.py team [--top 20]
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
from collections import defaultdict

_CHILD = r"""
import json, sys, time
from numba.core import event

stack, own = [], {}

class Listener(event.Listener):
    def on_start(self, ev):
        stack.append([time.process_time(), 0.0])

    def on_end(self, ev):
        t0, inner = stack.pop()
        took = time.process_time() - t0
        disp = ev.data["dispatcher"]
        name = f"{disp.py_func.__module__}.{disp.py_func.__qualname__}"
        own[name] = own.get(name, 0.0) + took - inner
        if stack:
            stack[-1][1] += took

from aerospline import warmup
c0 = time.process_time()
with event.install_listener("numba:compile", Listener()):
    warmup._call(warmup.GROUPS[sys.argv[1]].warm_up)()
print(json.dumps({"total_s": time.process_time() - c0, "own": own}))
"""


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("group")
    ap.add_argument("--top", type=int, default=25)
    args = ap.parse_args(argv)
    with tempfile.TemporaryDirectory(prefix="aerospline-compile-") as cache:
        env = dict(os.environ, NUMBA_CACHE_DIR=cache)
        out = subprocess.run([sys.executable, "-c", _CHILD, args.group], env=env, check=True,
                             capture_output=True, text=True).stdout
    res = json.loads(out.strip().splitlines()[-1])
    own = res["own"]
    per_module = defaultdict(float)
    for name, s in own.items():
        per_module[name.rsplit(".", 1)[0]] += s
    print(f"group {args.group}: {res['total_s']:.1f} s CPU in all, {sum(own.values()):.1f} s "
          f"inside numba's compiles")
    for mod, s in sorted(per_module.items(), key=lambda kv: -kv[1]):
        print(f"  {mod}: {s:.1f} s")
    for name, s in sorted(own.items(), key=lambda kv: -kv[1])[:args.top]:
        print(f"    {s:6.2f} s  {name}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
