"""A process of aerospline's kernels does not import SciPy's linear algebra for numba's BLAS
probe (aerospline.warmup.skip_blas_probe); numba's linear algebra still works."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import pytest

_PROGRAM = r"""
import json, sys
import numpy as np
from aerospline.planning.dubins import dubins_length_scalar
dubins_length_scalar(0.0, 0.0, 0.0, 100.0, 50.0, 1.0, 30.0)  # a cached kernel: numba's registry
before = "scipy.linalg" in sys.modules
import numba
@numba.njit
def dot(a, b):
    return np.dot(a, b)
print(json.dumps({"linalg_before_dot": before, "dot": dot(np.ones(3), np.arange(3.0))}))
"""


@pytest.mark.parametrize("keep_probe", [False, True])
def test_blas_probe_skipped_unless_asked(keep_probe):
    pytest.importorskip("scipy.linalg")  # without SciPy there is nothing to skip
    env = dict(os.environ)
    env.pop("AEROSPLINE_BLAS_PROBE", None)
    if keep_probe:
        env["AEROSPLINE_BLAS_PROBE"] = "1"
    done = subprocess.run([sys.executable, "-c", _PROGRAM], env=env, capture_output=True,
                          text=True, timeout=600)
    assert done.returncode == 0, done.stderr
    got = json.loads(done.stdout.strip().splitlines()[-1])
    assert got["linalg_before_dot"] is keep_probe
    assert got["dot"] == 3.0  # np.dot in a kernel: numba imports SciPy's BLAS when it types it
