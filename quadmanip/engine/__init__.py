"""The engine: N ≥ 1 vehicles with the built-in components, one step over all of them.

* :mod:`.paper_step`: the paper's controller and its variants (observer, reaction wrench,
  geometric laws, fault-aware allocation), estimator, mixer and motors in one compiled call
  per vehicle and step, composed from the law kernels of :mod:`quadmanip.kernels`;
* :mod:`.build`: scenario + vehicle + gains → packed per-vehicle rows and plant pools by true
  load (every scenario: each controller variant, noise, both integrators, both plants);
* :mod:`.runner`: the step loop (:func:`fly`, :class:`Session`), the one runner;
* :mod:`.outside`: Python controllers in the compiled step (a batch controller, or your
  loops' controllers through :class:`~quadmanip.interfaces.PerVehicle`), with sensors,
  estimators and plants of yours read from Python;
* :mod:`.native` and :mod:`.native_step`: Pinocchio's ABA, CRBA and forward kinematics called
  from the compiled step (a C++ library built at install), and the run between the steps that
  need Python in one compiled call; :mod:`.shards`: a large batch in threads, a session each.

:func:`run` is the entry point for built-in vehicles: one result per scenario.
:func:`quadmanip.simulate` and :func:`quadmanip.simulate_batch` fly everything through
:func:`fly`.
"""

from __future__ import annotations

from .build import VehicleBuilder, build_vehicles
from .runner import Session, fly

__all__ = ["Session", "VehicleBuilder", "build_vehicles", "fly", "run"]


def run(scenarios, configs, params, *, n_threads: int = 1, progress_bar=None, on_sample=None,
        sample_period_s: float = 1.0 / 30.0):
    """Fly ``scenarios`` (each with its configuration in ``configs``) with vehicle ``params``;
    returns one :class:`~quadmanip.results.SimulationResult` per scenario (wall time shared
    out)."""
    vehicles = build_vehicles(scenarios, configs, params)
    wall = fly(vehicles, n_threads=n_threads, progress_bar=progress_bar, on_sample=on_sample,
               sample_period_s=sample_period_s)
    return [veh.result(wall / len(vehicles)) for veh in vehicles]
