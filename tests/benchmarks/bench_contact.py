"""What the ground's contact law and the external forces cost per call, and the paper
scenario's wall time (it takes off from the ground and is pushed at 30 s: those steps run
:meth:`quadmanip.plant.Plant.step` with the contact and the push at every stage).

Run: ``python tests/benchmarks/bench_contact.py``. Prints µs per call of
:meth:`~quadmanip.contact.GroundContact.state`, ``forces``, ``crash``,
``Plant._external_forces`` and ``Plant.step`` resting on the ground and under a push (best of
several repeats), then ``quadmanip.simulate('paper')`` (best of the runs after the first;
``--calls-only``: not).
"""

from __future__ import annotations

import sys
import time

import numpy as np

import quadmanip as qm
from quadmanip.plant import ExternalForce, Plant, PlantInput
from quadmanip.scenario import Ground


def _best_us(call, calls: int = 2000, repeats: int = 7) -> float:
    best = float("inf")
    for _ in range(repeats):
        t0 = time.perf_counter()
        for _ in range(calls):
            call()
        best = min(best, (time.perf_counter() - t0) / calls * 1e6)
    return best


def main(paper: bool = True) -> None:
    model = qm.QuadManipModel.from_params()
    plant = Plant(model, ground=Ground())
    contact = plant.contact
    # tilted, the feet and two frame corners a few mm into the take-off ground, moving
    quat = np.array((0.999, 0.03, -0.02, 0.0))
    q = model.configuration((0.0, 0.0, -0.0025), quat / np.linalg.norm(quat), (0.1, -0.2, 0.3))
    rng = np.random.default_rng(0)
    v = 0.05 * rng.standard_normal(model.layout.nv)
    st = contact.state(q, v)
    print(f"{int(np.sum(st.penetration_m > 0))} points touch; "
          f"ground force {st.total_force_world_N.round(3).tolist()} N")
    push = (ExternalForce((0.5, 0.0, 0.0), "load", (0.0, 0.0, 0.0)),)
    inp_rest = PlantInput(np.full(4, 600.0), np.zeros(3))
    inp_push = PlantInput(np.full(4, 600.0), np.zeros(3), push)
    rows = [
        ("GroundContact.state", lambda: contact.state(q, v)),
        ("GroundContact.forces", lambda: contact.forces(q, v)),
        ("GroundContact.crash", lambda: contact.crash(q, v)),
        ("Plant._external_forces", lambda: plant._external_forces(q, push)),
        ("Plant.step on the ground", lambda: plant.step(q, v, inp_rest, 0.001)),
        ("Plant.step, ground + push", lambda: plant.step(q, v, inp_push, 0.001)),
    ]
    for name, call in rows:
        call()
        calls = 300 if "step" in name else 2000
        print(f"{name:28s} {_best_us(call, calls):8.1f} µs/call")
    if not paper:
        return
    qm.simulate("paper")  # compile / load the kernels
    walls = []
    for _ in range(3):
        t0 = time.perf_counter()
        qm.simulate("paper")
        walls.append(time.perf_counter() - t0)
    print(f"simulate('paper'): best {min(walls):.3f} s of {[round(w, 3) for w in walls]}")


if __name__ == "__main__":
    main(paper="--calls-only" not in sys.argv[1:])
