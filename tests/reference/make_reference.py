"""Write the reference trajectories that tests/test_reference_trajectories.py compares with.

Run ``python tests/reference/make_reference.py`` only when a deliberate change of behaviour
alters the trajectories (say why in the commit message); a refactoring or a faster path must
reproduce these files to 1e-12.

Each file ``<scenario>.npz`` holds, every :data:`RECORD_EVERY` steps of the built-in scenario
run by :func:`quadmanip.simulate` with default vehicle and gains: ``t_s``, ``q``, ``v``, the
commanded thrust [N] and torque [N·m], the arm torques [N·m], rotor speeds [rad/s], the load
estimate [kg], and the final state, plus the divergence time [s] (NaN if it was not stopped).

The references cover the first :data:`SPAN_S` of each scenario (the fault scenarios' 40 s when
they were written; they now run 50 s so that the survival rule can judge their last 5 s): each
run is cut there, so the stored arrays and a new run cover the same span.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

import quadmanip as qm

RECORD_EVERY = 10
SPAN_S = 40.0
"""Span [s] the stored references cover: the first 40 s of each scenario (all of it if shorter)."""
FOLDER = Path(__file__).resolve().parent
SIGNALS = (
    "thrust_cmd_N",
    "torque_cmd_Nm",
    "arm_torque_Nm",
    "rotor_speed_rad_s",
    "load_mass_estimate_kg",
)


def reference_run(name: str) -> dict[str, np.ndarray]:
    """The arrays stored for built-in scenario ``name`` (``"SCENARIO@VARIANT"``: that scenario
    flown by another controller variant; not stored, for the path tests)."""
    name, _, variant = name.partition("@")
    scenario = qm.load_scenario(name)
    if variant:
        scenario = scenario.replace(controller=variant)
    scenario = scenario.replace(record_every=RECORD_EVERY,
                                duration_s=min(SPAN_S, scenario.duration_s))  # fmt: skip
    result = qm.simulate(scenario)
    out = {"t_s": result.t_s, "q": result.q, "v": result.v}
    out.update({s: getattr(result, s) for s in SIGNALS})
    out["final_q"] = result.final_q
    out["final_v"] = result.final_v
    diag = result.diagnostic
    out["divergence_time_s"] = np.array(np.nan if diag is None else diag.time_s)
    return out


def main(names: list[str]) -> None:
    for name in names or qm.builtin_scenarios():
        arrays = reference_run(name)
        np.savez_compressed(FOLDER / f"{name}.npz", **arrays)
        print(f"{name}: {arrays['t_s'].size} samples, divergence {arrays['divergence_time_s']}")


if __name__ == "__main__":
    main(sys.argv[1:])
