"""Many flights: a grid or random draws of scenario and gain parameters, one row per flight.

:func:`sweep` takes a :class:`SweepSpec` (built in Python or read from TOML with
:func:`load_sweep`), makes every flight's :class:`~quadmanip.scenario.Scenario` and
:class:`~quadmanip.simulation.ControllerConfig` up front (so a bad value is refused before
anything flies), flies them in chunks (in this process, or on any
``concurrent.futures.Executor``: a ``ProcessPoolExecutor``, or a ``dask.distributed`` cluster
through ``client.get_executor()``) and returns a :class:`SweepTable`: the flight index, the
swept parameters, the metrics and the diagnostic (the survival rule's verdict,
:mod:`quadmanip.survival`, and the divergence time and cause of a stopped run).
The table does not depend on where or in which order the flights ran.

Parameters are named by their path in the scenario's TOML schema (:mod:`quadmanip.scenario`):
``load_mass_true_kg``, ``initial.quat_wxyz``, ``arm_targets[0].angles_deg``,
``disturbances[0].force_world_N[1]``; gains by ``gains.`` and their path in the gains file
(``gains.attitude.lambda``, ``gains.attitude.rho[2]``, ``gains.position.z.a1``). A vector
parameter gives one column per component (``initial.quat_wxyz[0]`` ...).

Random draws (one ``numpy`` generator seeded with ``seed``, so a sweep is reproducible)::

    {distribution = "uniform", low = L, high = H}          # scalar or per component
    {distribution = "normal", mean = M, std = S}
    {distribution = "choice", values = [...]}
    {distribution = "uniform_quaternion", min_tilt_deg = 0, max_tilt_deg = 180,
     max_yaw_deg = 180}
        # uniform on S³ (uniform attitude), optionally restricted to a band of tilt of z_b
        # and a yaw about z_b within ± max_yaw_deg
    {distribution = "uniform_ball", radius = R}            # 3-vector uniform in a ball

TOML file (``quadmanip sweep FILE.toml --out DIR``)::

    name = "domain_of_attraction"  # a plain file name: DIR/<name>.csv, DIR/<name>.png
    base = "paper"                 # built-in scenario or a scenario file (relative path)
    metrics = ["tilt_convergence_time_s", "max_tilt_deg_after_15s"]   # default: all
    metrics_after_s = 15.0         # the settle time of SimulationResult.metrics
    settle_tilt_deg = 5.0          # convergence: tilt below this ...
    settle_position_error_m = 0.5  # ... and distance to the reference below this [m]
    certified_load_range_kg = [0.0, 0.11]  # or false: fly uncertified
    chunk_size = 8                 # flights per batch (batched = true)
    batched = false                # true: each chunk flies as one batch (quadmanip.batch)

    [scenario]                     # keys of the scenario schema, for every flight
    duration_s = 20.0
    [gains]                        # the gains file's tables, for every flight
    [gains.attitude]
    lambda = [0.015, 0.015, 0.025]

    [grid]                         # one list of values per parameter: Cartesian product
    load_mass_true_kg = [0.0, 0.05, 0.11]

    [random]                       # or random draws (not both)
    seed = 1
    [[random.draws]]               # groups of draws, each with its own distributions
    count = 400
    "initial.quat_wxyz" = {distribution = "uniform_quaternion"}

    [figure]                       # the summary figure: y against x
    x = "initial_tilt_deg"
    y = "tilt_convergence_time_s"
    # group = "arm_targets[0].angles_deg"   # optional: one series per value

Metrics: the keys of :meth:`SimulationResult.metrics` (vectors give one column per component;
the wall-clock time and real-time factor are left out by default: they change from run to
run) and the flight metrics of :data:`FLIGHT_METRICS`.

The package, one concern per module: :mod:`~quadmanip.sweep.errors` (:class:`SweepError`),
:mod:`~quadmanip.sweep.paths` (parameter paths into the scenario and gains tables),
:mod:`~quadmanip.sweep.distributions` (the random draws), :mod:`~quadmanip.sweep.flying`
(:func:`fly_chunk`, the task sent to workers, and the row of a flight),
:mod:`~quadmanip.sweep.spec` (:class:`SweepSpec`, :class:`Flight`),
:mod:`~quadmanip.sweep.loading` (:func:`load_sweep`), :mod:`~quadmanip.sweep.table`
(:class:`SweepTable` and its CSV form), :mod:`~quadmanip.sweep.run` (:func:`sweep` on an
executor or Dask, resumed from ``done``) and :mod:`~quadmanip.sweep.figure`
(:func:`summary_figure`, :func:`column_label`).
"""

from __future__ import annotations

from .distributions import DISTRIBUTIONS
from .errors import SweepError
from .figure import column_label
from .figure import summary_figure as summary_figure  # public, not in __all__ (as before)
from .flying import DIAGNOSTIC_COLUMNS, FLIGHT_METRICS, convergence_time_s, fly_chunk
from .loading import load_sweep
from .run import check_chunk_memory, spec_fingerprint, sweep
from .spec import Flight, SweepSpec, check_chunk_size
from .table import SweepTable

__all__ = [
    "SweepError",
    "SweepSpec",
    "SweepTable",
    "Flight",
    "DISTRIBUTIONS",
    "FLIGHT_METRICS",
    "DIAGNOSTIC_COLUMNS",
    "sweep",
    "load_sweep",
    "fly_chunk",
    "convergence_time_s",
    "spec_fingerprint",
    "check_chunk_memory",
    "check_chunk_size",
    "column_label",
]
