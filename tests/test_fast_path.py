"""The compiled path (numba, ``quadmanip[fast]``) and the plain-Python path of the kernels give
the same trajectories of ``paper`` and every built-in fault scenario, to 1e-10.

This process runs the compiled path (numba is part of the test extras); a subprocess runs the
same scenarios with ``QUADMANIP_KERNELS=pure``.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import quadmanip as qm
from quadmanip import kernels

REFERENCE = Path(__file__).resolve().parent / "reference"
TOLERANCE = 1e-10
"""Largest accepted difference, relative to max(1, |value|)."""

_RUN = """
import sys, importlib.util
import numpy as np
spec = importlib.util.spec_from_file_location("mr", sys.argv[1])
maker = importlib.util.module_from_spec(spec)
spec.loader.exec_module(maker)
from quadmanip import kernels
assert kernels.ACTIVE == "pure", kernels.ACTIVE
out = {}
for name in sys.argv[3:]:
    for key, value in maker.reference_run(name).items():
        out[f"{name}/{key}"] = value
np.savez(sys.argv[2], **out)
"""


def _maker():
    import importlib.util

    spec = importlib.util.spec_from_file_location("make_reference", REFERENCE / "make_reference.py")
    maker = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(maker)
    return maker


@pytest.fixture(scope="module")
def pure_runs(tmp_path_factory):
    if kernels.ACTIVE != "fast":
        pytest.fail(
            "the compiled path is not active (numba missing or QUADMANIP_KERNELS set): install "
            'the test extras, pip install -e ".[dev]" (numba is in them)'
        )
    path = tmp_path_factory.mktemp("pure") / "runs.npz"
    env = dict(os.environ, QUADMANIP_KERNELS="pure")
    subprocess.run(
        [sys.executable, "-c", _RUN, str(REFERENCE / "make_reference.py"), str(path)]
        + qm.builtin_scenarios(),
        check=True,
        env=env,
        timeout=1800,
    )
    with np.load(path) as data:
        return {k: data[k] for k in data.files}


@pytest.mark.parametrize("name", qm.builtin_scenarios())
def test_compiled_and_pure_paths_agree(pure_runs, name):
    fast = _maker().reference_run(name)
    for key, value in fast.items():
        pure = pure_runs[f"{name}/{key}"]
        assert pure.shape == value.shape, f"{name}: {key} has another length on the pure path"
        both_nan = np.isnan(pure) & np.isnan(value)
        diff = np.where(both_nan, 0.0, np.abs(value - pure) / np.maximum(1.0, np.abs(pure)))
        worst = float(np.max(diff, initial=0.0))
        assert worst <= TOLERANCE, f"{name}: {key} differs between the paths by {worst:.3g}"
