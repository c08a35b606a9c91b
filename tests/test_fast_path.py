"""The compiled path (numba, ``quadmanip[fast]``) and the plain-Python path of the kernels give
the same trajectories of ``paper`` and every built-in fault scenario, to 1e-10.

This process runs the active path and a subprocess the other one (``QUADMANIP_KERNELS``), so
the suite checks the pair whichever path it runs on; numba is part of the test extras.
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
VARIANT_RUNS = (
    "paper_rotor_fault@disturbance_observer",
    "paper_load_drop@stiff_observer",
    "paper_rotor_fault@yaw_last",
    "paper_rotor_fault@dynamic_coupling",
    "paper_load_drop@geometric",
    "paper_rotor_fault@fault_aware",
)
"""Compiled variants beyond the paper's settings, flown on both paths (``SCENARIO@VARIANT``):
each once, on a scenario where its observer, reaction wrench, own laws, fault awareness and
allocation act (``tests/test_engine.py`` flies each on three or four scenarios against the
per-component loop)."""
TOLERANCE = 1e-10
"""Largest accepted difference, relative to max(1, |value|)."""

_RUN = """
import sys, importlib.util
import numpy as np
spec = importlib.util.spec_from_file_location("mr", sys.argv[1])
maker = importlib.util.module_from_spec(spec)
spec.loader.exec_module(maker)
from quadmanip import kernels
assert kernels.ACTIVE == sys.argv[3], kernels.ACTIVE
out = {}
for name in sys.argv[4:]:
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
def other_runs(tmp_path_factory):
    import importlib.util

    if importlib.util.find_spec("numba") is None:
        pytest.fail(
            'numba is not installed: install the test extras, pip install -e ".[dev]" '
            "(the compiled path is part of what the suite checks)"
        )
    other = "pure" if kernels.ACTIVE == "fast" else "fast"
    path = tmp_path_factory.mktemp("other") / "runs.npz"
    env = dict(os.environ, QUADMANIP_KERNELS=other)
    subprocess.run(
        [sys.executable, "-c", _RUN, str(REFERENCE / "make_reference.py"), str(path), other]
        + qm.builtin_scenarios() + list(VARIANT_RUNS),
        check=True,
        env=env,
        timeout=1800,
    )
    with np.load(path) as data:
        return {k: data[k] for k in data.files}


@pytest.mark.parametrize("name", qm.builtin_scenarios() + list(VARIANT_RUNS))
def test_compiled_and_pure_paths_agree(other_runs, name):
    here = _maker().reference_run(name)
    for key, value in here.items():
        other = other_runs[f"{name}/{key}"]
        assert other.shape == value.shape, f"{name}: {key} has another length on the other path"
        both_nan = np.isnan(other) & np.isnan(value)
        diff = np.where(both_nan, 0.0, np.abs(value - other) / np.maximum(1.0, np.abs(other)))
        worst = float(np.max(diff, initial=0.0))
        assert worst <= TOLERANCE, f"{name}: {key} differs between the paths by {worst:.3g}"
