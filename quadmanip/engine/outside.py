"""Python controllers on the engine's compiled plant step: N vehicles, one call per group.

A :class:`~quadmanip.interfaces.BatchController` (or N single-vehicle controllers through
:class:`~quadmanip.interfaces.PerVehicle`) flies its vehicles in the engine's batched step:
each is an :class:`OutsideVehicle`, a built vehicle whose row commands through the engine's
outside-command hook, the ``action`` of :data:`~.paper_step.X` at the
:data:`~.paper_step.ACTION_WRENCH` level (:func:`~.paper_step.agent_command`: thrust u [N],
body torque Γ [N·m], arm torques [N·m] in place of the built-in laws'), so the compiled mixer,
motor lag, rotor faults and plant step act on the controller's command. Per step, before the
engine's compiled control call, :class:`OutsideControl` (the runner's component) does, for
each :class:`ControllerGroup` (one controller and its rows):

1. the measurements of its rows in one compiled call (:func:`~.step.observe_sensed`: the
   exact state, or with the step's noise where the scenario's noise is on) into preallocated
   rows that the group's :class:`~quadmanip.interfaces.BatchMeasurement` views, then those
   of the rows with sensors read from Python (a loop's own: :meth:`ControllerGroup.set_sensors`);
2. the references of its rows (the engine's set points; their derivatives are zero);
3. one call of the controller's ``compute`` over all its rows, whose output is checked
   (shapes; a finite command for the vehicles still flying:
   :func:`~quadmanip.interfaces.check_batch_command`);
4. the action rows written, and the declared signals copied into the group's preallocated
   logs at the recorded steps (the engine's ``every`` and ``count``).

What such a vehicle takes: any sensors; no load estimator (its estimate stays at the
scenario's ``load_mass_estimate_initial_kg``), the loop's window estimator (the compiled one
of the built-in laws on the controller's thrust) or an estimator of yours (run from Python:
:meth:`ControllerGroup.set_estimator`), each new estimate going to the controller's
``switch_load_estimate`` after that step's ``compute`` (:meth:`ControllerGroup.switch`); the
engine's plant (free flyer or pivot bench) in the world of the loop's plant (its integrator,
ground and air: a ``Plant(model)`` has no ground, whatever the scenario says), a plant of
yours (:attr:`~.build.Vehicle.own_plant`) or, for a batch controller, the scenario's; the
scenario's events (pushes, gusts, rotor faults, load changes). The built-in laws still run
in the row (their state is never read), and their outputs cannot reach the command: the
``wrench`` level replaces the wrench and the arm torques (the arm's effort limits of the row
are set to infinity, so the arm torques pass unclipped); the result keeps only the series the
loop records itself (:data:`quadmanip.series.LOOP_SERIES`) and the controller's own signals,
the others NaN / False. The runner computes no CRBA for these rows (the built-in laws read
the start's, once): the truth diagnostics (true S, ζc, Γarm) are computed after the run from
the recorded states on the vehicle's true model (:func:`fill_truth_diagnostics`).

ABA: these vehicles' plant steps run ``pin.aba`` one vehicle at a time, never
``pin.abaInParallel`` (whose round-off differs by about 1e-12), so a vehicle flown among N
equals the same vehicle flown alone to the bit. A row of a group cannot be restarted
(:meth:`~.runner.Session.restart` refuses it).
"""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin

from ..interfaces import (
    MEASUREMENT_COLUMNS,
    BatchCommand,
    BatchMeasurement,
    BatchReference,
    check_batch_command,
    check_batch_controller,
    check_batch_estimating,
    check_batch_finite,
    check_measurement,
    estimator_sample,
    is_builtin,
)
from ..kernels import kernel
from ..results import ControlLimits
from ..series import _SERIES_BY_NAME, LOOP_SERIES, SERIES
from . import paper_step as ps
from .build import Vehicle
from .step import STATE_OBSERVATION_SIZE, observe_all, observe_sensed, vehicle_time_s

X_ACTION = ps.X_ACTION  # a module constant for the compiled kernels

__all__ = ["ControllerGroup", "OutsideVehicle", "OutsideControl", "build_outside_vehicles",
           "fill_truth_diagnostics"]


class ControllerGroup:
    """One :class:`~quadmanip.interfaces.BatchController` and the ``n`` vehicles it flies:
    its state (n, state_size), its measurement, reference and command rows, its signal logs
    (n, samples, *shape), preallocated; ``rows``: the vehicles' rows of the engine's data."""

    def __init__(self, controller, n: int) -> None:
        self.signals = check_batch_controller(controller)
        self.controller = controller
        self.n = int(n)
        self.state = np.zeros((self.n, int(controller.state_size)))
        self.obs = np.zeros((self.n, STATE_OBSERVATION_SIZE))
        self.measurement = BatchMeasurement.of_rows(self.obs)
        self.ref_rows = np.zeros((self.n, ps.NREF))
        zeros = BatchReference.zeros(self.n)
        self.reference = BatchReference(
            self.ref_rows[:, 0:3], self.ref_rows[:, 3], self.ref_rows[:, 4:7],
            zeros.velocity_world_m_s, zeros.accel_world_m_s2, zeros.yaw_rate_rad_s)
        self.command = BatchCommand.allocate(self.n, self.signals)
        self.rows = np.full(self.n, -1, dtype=np.int64)
        self.vehicles: list = [None] * self.n
        self.logs: dict[str, np.ndarray] = {}
        self.active_pos = np.arange(self.n)
        self.all_active = True
        self.sensors: list = [None] * self.n
        """Per vehicle, sensors read from Python (``measure(q, v)``: yours, or a
        :class:`~quadmanip.sensors.NoisySensors` a loop holds), or ``None``: the engine's
        (perfect, or the noise an event turned on, :func:`~.step.observe_sensed`)."""
        self._own_sensors: list[int] = []  # the positions with sensors read from Python
        self.estimators: list = [None] * self.n
        """Per vehicle, a load estimator of yours run from Python after each ``compute``
        (:meth:`set_estimator`), or ``None`` (none, or the compiled window estimator)."""
        self._own_estimators: list[int] = []
        self._sensors_active: list[int] = []  # of those, the vehicles still flying
        self._estimators_active: list[int] = []
        self._est = {}  # position -> [state, switched, estimate [kg], unclipped reader]
        self._handed: list[tuple[int, float]] = []  # this step's hand-overs (position, kg)
        self._unclipped: dict[int, float] = {}  # this step's unclipped estimates [kg]

    def set_estimator(self, position: int, estimator) -> None:
        """Vehicle ``position`` runs ``estimator`` (a load estimator of yours) from Python:
        after each step's ``compute``, a sample of the controller's thrust and measurement,
        its new estimates handed to the controller (:func:`~quadmanip.interfaces.
        estimator_sample`, the hand-over rule)."""
        self.estimators[position] = estimator
        self._own_estimators = [j for j, e in enumerate(self.estimators) if e is not None]
        self._own_active()

    def set_sensors(self, position: int, sensors) -> None:
        """Vehicle ``position`` reads through ``sensors`` (``None``: the engine's)."""
        self.sensors[position] = sensors
        self._own_sensors = [j for j, s in enumerate(self.sensors) if s is not None]
        self._own_active()

    def _own_active(self) -> None:
        """The positions still flying with sensors / an estimator read from Python (set when
        either list or the vehicles still flying change, not per step)."""
        active = set(self.active_pos.tolist())
        self._sensors_active = [j for j in self._own_sensors if j in active]
        self._estimators_active = [j for j in self._own_estimators if j in active]

    def _measure_own(self, data, positions) -> None:
        """The measurements of the vehicles at ``positions`` with sensors read from Python
        into their observation rows (what sensors of yours return is checked)."""
        for j in positions:
            sensors, n = self.sensors[j], int(self.rows[j])
            meas = sensors.measure(data.q[n].copy(), data.v[n].copy())
            if not is_builtin(sensors):
                check_measurement(meas, sensors, 3)
            row = self.obs[j]
            for name, a, b in MEASUREMENT_COLUMNS:
                row[a:b] = getattr(meas, name)

    def start(self, data) -> None:
        """Bind to the engine's ``data`` (every vehicle of the group has its row): the signal
        logs, the recording periods and the controller's initial state."""
        if np.any(self.rows < 0):
            raise ValueError("every vehicle of a controller group must fly in the session; "
                             f"{int(np.sum(self.rows < 0))} of {self.n} are not in it")
        n_samples = data.log_t.shape[1]
        self.logs = {s.name: np.full((self.n, n_samples, *s.shape), np.nan)
                     for s in self.signals}
        self.every = data.every[self.rows].copy()
        self.every_common = int(self.every[0]) if np.all(self.every == self.every[0]) else 0
        observe_all(data.q, data.v, self.rows, self.obs)
        self._measure_own(data, self._own_sensors)
        for j in self._own_estimators:  # their initial states, once a run
            estimator = self.estimators[j]
            self._est[j] = [estimator.initial_state(), False,
                            float(self.vehicles[j].scenario.load_mass_estimate_initial_kg),
                            getattr(estimator, "unclipped_estimate", None)]
        estimate = np.array([veh.scenario.load_mass_estimate_initial_kg
                             for veh in self.vehicles], dtype=float)
        self.controller.initial_state(self.measurement, estimate, self.state)

    def set_active(self, active: set) -> None:
        """The group's vehicles still flying (``active``: rows of the engine's data)."""
        pos = [j for j, n in enumerate(self.rows) if int(n) in active]
        self.active_pos = np.array(pos, dtype=np.int64)
        self.active_rows = self.rows[self.active_pos]
        self.all_active = len(pos) == self.n
        self._obs_active = np.zeros((len(pos), STATE_OBSERVATION_SIZE))
        self._own_active()

    def switch(self, data, positions, load_mass_estimate_kg) -> None:
        """Hand the load estimates [kg] of this step to the controller for its vehicles at
        ``positions`` (after this step's ``compute``, with its measurement and reference) and
        to their rows of ``data`` (the estimate the next step records)."""
        self.controller.switch_load_estimate(self.state, np.asarray(positions, dtype=np.int64),
                                             np.asarray(load_mass_estimate_kg, dtype=float),
                                             self.measurement, self.reference)
        for j, mass_kg in zip(positions, load_mass_estimate_kg, strict=True):
            n = int(self.rows[j])
            data.x[n, ps.X_LOAD], data.x[n, ps.X_SWITCHED] = mass_kg, 1.0

    def step(self, data, k: int, dt_s: float) -> None:
        """The session's step ``k`` (``dt_s`` [s]): measure, compute, check, write the action
        rows and record the signals (see the module docstring)."""
        rows = self.rows
        x, slot, cursor, noise = data.x, data.noise_slot, data.noise_cursor, data.noise_rows
        if self.all_active:
            observe_sensed(data.q, data.v, x, slot, cursor, noise, rows, self.obs)
        else:  # the vehicles that stopped or ended keep their last measurement
            observe_sensed(data.q, data.v, x, slot, cursor, noise, self.active_rows,
                           self._obs_active)
            self.obs[self.active_pos] = self._obs_active
        if self._sensors_active:
            self._measure_own(data, self._sensors_active)
        np.take(data.ref, rows, axis=0, out=self.ref_rows)
        cmd = self.command
        self.controller.compute(self.state, self.measurement, self.reference, dt_s, cmd)
        check_batch_command(cmd, self.controller, self.n, self.signals)
        if write_actions(data.x, rows, self.active_pos, cmd.thrust_N, cmd.torque_body_Nm,
                         cmd.arm_torque_Nm) >= 0:  # a vehicle still flying: not finite
            check_batch_finite(cmd, self.controller, self.active_pos)
        if self._estimators_active:
            self._sample_estimators(data, k, dt_s)
        if self.logs:
            self._record(data, k)

    def _sample_estimators(self, data, k: int, dt_s: float) -> None:
        """This step's sample of each estimator of yours (vehicles still flying), at the
        vehicle's time; each new estimate is handed over after the step's compiled call
        (:meth:`after_control`: the step records the estimate it was computed with)."""
        for j in self._estimators_active:
            est = self._est[j]
            read = est[3]
            unclipped = None if read is None else read(est[0])
            self._unclipped[j] = math.nan if unclipped is None else float(unclipped)
            n = int(self.rows[j])
            t_s = vehicle_time_s(k, int(data.k0[n]), dt_s)
            meas = self.measurement.row(j)
            est[0], new = estimator_sample(self.estimators[j], est[0], t_s,
                                           float(self.command.thrust_N[j]), meas, est[1],
                                           est[2])
            if new is not None:
                est[1], est[2] = True, new
                self._handed.append((j, new))

    def after_control(self, data, k: int) -> None:
        """After the step's compiled call: the hand-overs of the estimators of yours into
        their rows (the estimate the next step records) and this step's unclipped estimates
        into the step's outputs and, where the step was recorded, its log row."""
        out, log_out = data.out, data.log_out
        if self._handed:
            self.switch(data, [j for j, _ in self._handed], [kg for _, kg in self._handed])
            self._handed.clear()
        for j, value in self._unclipped.items():
            n = int(self.rows[j])
            out[n, ps.O_LOAD_UNCLIPPED] = value
            if (k - int(data.k0[n])) % int(data.every[n]) == 0 and data.count[n] > 0:
                log_out[n, data.count[n] - 1, ps.O_LOAD_UNCLIPPED] = value
        self._unclipped.clear()

    def _record(self, data, k: int) -> None:
        """The signals of the vehicles that record the session's step ``k`` (as the
        engine's ``record_all``: their step a multiple of their ``every``; the groups'
        vehicles start with the session), into row ``count`` of their logs."""
        if self.every_common:
            if k % self.every_common:
                return
            due = self.active_pos
        else:
            pos = self.active_pos
            due = pos[k % self.every[pos] == 0]
        if not len(due):
            return
        signals = self.command.signals
        for name, log in self.logs.items():
            record_rows(log, self.rows, due, data.count, np.ascontiguousarray(signals[name]))


@kernel
def write_actions(x, rows, positions, thrust_N, torque_body_Nm, arm_torque_Nm):
    """The commands of a group's vehicles (row ``j`` for the engine's row ``rows[j]``) into
    the ``action`` of their rows ``x`` (:data:`~.paper_step.X`: thrust u [N], body torque Γ
    [N·m], arm torques [N·m]); returns the first of ``positions`` (the vehicles still
    flying) whose command is not finite, or -1."""
    for j in range(len(rows)):
        r = rows[j]
        x[r, X_ACTION] = thrust_N[j]
        for i in range(3):
            x[r, X_ACTION + 1 + i] = torque_body_Nm[j, i]
            x[r, X_ACTION + 4 + i] = arm_torque_Nm[j, i]
    for p in range(len(positions)):
        j = positions[p]
        s = thrust_N[j] * 0.0
        for i in range(3):
            s += torque_body_Nm[j, i] * 0.0 + arm_torque_Nm[j, i] * 0.0
        if s != 0.0:  # NaN or inf
            return j
    return -1


@kernel
def record_rows(log, rows, positions, count, values):
    """Copy ``values[j]`` (a signal of a group's vehicles) into row ``count[rows[j]]`` of
    ``log[j]`` for the vehicles ``positions`` of the group that record this step (as the
    engine's ``record_all``, which then advances ``count``; a full log keeps its rows)."""
    flat = log.reshape(log.shape[0], log.shape[1], -1)
    vals = values.reshape(values.shape[0], -1)
    for p in range(len(positions)):
        j = positions[p]
        c = count[rows[j]]
        if c < flat.shape[1]:
            for i in range(vals.shape[1]):
                flat[j, c, i] = vals[j, i]


class OutsideVehicle(Vehicle):
    """A built vehicle flown by a Python controller (its :class:`ControllerGroup`, row
    ``position`` of it); see the module docstring. ``allocation``: the mixer's method,
    ``config``: a :class:`~quadmanip.simulation.ControllerConfig` whose motor lag the rotors
    have (its gains are not flown); ``world``: ``{"integrator", "ground", "aero"}`` of the
    plant (a loop's own plant), or ``None``: the scenario's; ``estimator``: the loop's window
    load estimator (:class:`~quadmanip.estimation.thrust_average.ThrustAverageEstimator`, its
    window, switch time and mass without load flown by the compiled estimator on the
    controller's thrust; its estimate handed to the controller through
    :meth:`ControllerGroup.switch`), or ``None``. The result names ``scenario``."""

    def __init__(self, index, scenario, config, params, pool, templates, group, position,
                 allocation, world=None, estimator=None, own_plant=None) -> None:
        flown = scenario.replace(controller="paper", estimate_load=False, **(world or {}))
        super().__init__(index, flown, config, params, pool, templates)
        self.result_scenario = scenario
        self.own_plant = own_plant
        self.group, self.position = group, position
        group.vehicles[position] = self
        p, x = self.p, self.x
        p[ps.P_ACTION_LEVEL] = ps.ACTION_WRENCH
        p[ps.P_EST_KIND] = 0.0
        if estimator is not None:
            check_batch_estimating(group.controller)
            p[ps.P_EST_KIND] = ps.ESTIMATOR_WINDOW
            p[ps.P_EST_START], p[ps.P_EST_END] = estimator.window_s
            p[ps.P_EST_SWITCH] = estimator.switch_time_s
            p[ps.P_EST_M0] = estimator.mass_without_load_kg  # g: the model's (P_G)
        p[ps.P_EFFORT:ps.P_EFFORT + 3] = math.inf  # the arm torques pass unclipped
        p[ps.P_ATT_FIRST] = 1.0 if allocation == "attitude_first" else 0.0
        controller = group.controller
        mass = controller.mass_without_load_kg
        if mass is None:  # the vehicle's own mass: its true model without its load
            true = self.truth_model
            mass = true.total_mass_kg - true.load_mass_kg
        rotors = params.rotors
        x[ps.X_SPEED:ps.X_SPEED + 4] = rotors.hover_speed_rad_s(mass, self.model.gravity_m_s2)
        limit = controller.torque_limit_body_Nm
        self.limits = ControlLimits(
            tuple(limit) if limit is not None else ControlLimits().torque_bound_Nm,
            rotors.max_thrust_N)

    @property
    def truth_model(self):
        """The model of the vehicle's true dynamics (a plant of yours: its own): its mass
        without load starts the rotors, and the truth diagnostics are computed on it."""
        return self.model if self.own_plant is None else self.own_plant.model

    def take_log(self, data, n: int, copy: bool = True) -> None:
        super().take_log(data, n, copy)
        self.signal_logs = {name: log[self.position, :self.count].copy()
                            for name, log in self.group.logs.items()}

    def result(self, wall_time_s: float):
        """The vehicle's result: the series the loop records, the controller's signals (a
        series of :data:`~quadmanip.series.SERIES` by its name, the others in
        ``result.signals``); the built-in controller's series NaN / False."""
        result = super().result(wall_time_s)
        result.scenario = self.result_scenario
        m, c = result.n_samples, self.count
        for spec in SERIES:
            if spec.name not in LOOP_SERIES:
                getattr(result, spec.name)[...] = False if spec.dtype is bool else np.nan
        own, declared = {}, {}
        for s in self.group.signals:
            values = np.full((m, *s.shape), np.nan)
            values[:c] = self.signal_logs[s.name][:m]
            spec = _SERIES_BY_NAME.get(s.name)
            if spec is not None:
                getattr(result, s.name)[:c] = (values[:c] != 0.0 if spec.dtype is bool
                                               else values[:c])
            else:
                own[s.name], declared[s.name] = values, s
        result.signals, result.signal_declarations = own, declared
        fill_truth_diagnostics(result, self.truth_model)
        return result



def fill_truth_diagnostics(result, model) -> None:
    """Fill ``first_moment_true_kg_m`` [kg·m], ``com_offset_true_m`` [m] and
    ``gamma_arm_true_Nm`` [N·m] (base frame) of every sample of ``result`` from its state,
    true load and applied thrust (free-flight form), on a copy of ``model`` (the vehicle's
    true model, which is not touched)."""
    if result.n_samples == 0:
        return
    work = model.copy()
    arm_q = model.layout.arm_q
    loads = result.load_mass_true_kg
    for load in np.unique(loads):
        work.set_load_mass(float(load))
        for k in np.nonzero(loads == load)[0]:
            s = work.arm_first_moment(result.q[k, arm_q])
            result.first_moment_true_kg_m[k] = s
            result.com_offset_true_m[k] = s / work.arm_mass_kg
            result.gamma_arm_true_Nm[k] = work.gamma_arm_from_first_moment(
                s, thrust_N=float(result.thrust_applied_N[k]))

def build_outside_vehicles(builder, scenarios, controller, configs, allocations, worlds=None,
                           estimators=None, plants=None):
    """One :class:`OutsideVehicle` per scenario, all flown by ``controller`` (a
    :class:`~quadmanip.interfaces.BatchController`, row ``i`` for ``scenarios[i]``), built
    by ``builder`` (:class:`~.build.VehicleBuilder`: the session's pool); ``configs``: one
    :class:`~quadmanip.simulation.ControllerConfig` per scenario (its motor lag),
    ``allocations``: one mixer method per scenario; ``worlds``: one plant world per scenario
    (:class:`OutsideVehicle`), or ``None``: the scenarios' own; ``estimators``: one window
    load estimator (or ``None``) per scenario, or ``None``: none; ``plants``: one plant of
    yours (:attr:`~.build.Vehicle.own_plant`) or ``None`` per scenario, or ``None``: the
    engine's."""
    group = ControllerGroup(controller, len(scenarios))
    none = [None] * len(scenarios)
    worlds = none if worlds is None else worlds
    estimators = none if estimators is None else estimators
    plants = none if plants is None else plants
    return [
        OutsideVehicle(i, sc, cfg, builder.params, builder.pool, builder.templates, group, i,
                       allocation, world, estimator, plant)
        for i, (sc, cfg, allocation, world, estimator, plant) in enumerate(
            zip(scenarios, configs, allocations, worlds, estimators, plants, strict=True))
    ]


class OutsideControl:
    """The runner's component for the vehicles of Python controllers: their groups'
    :meth:`ControllerGroup.step` once per step, before the engine's compiled control call
    (:func:`of`: ``None`` when the session has no such vehicle)."""

    def __init__(self, run) -> None:
        self.run = run
        self.groups: list[ControllerGroup] = []
        for n, veh in enumerate(run.vehicles):
            group = veh.group
            if group is None:
                continue
            if all(g is not group for g in self.groups):
                self.groups.append(group)
            group.rows[veh.position] = n
        data = run.data
        for group in self.groups:
            for n in group.rows:  # the built-in laws' inertia, once (never read for a command)
                c0, e0, c1, e1 = run.c_models[n]
                data.m0[n] = pin.crba(c0, e0, data.q[n])
                data.m1[n] = pin.crba(c1, e1, data.q[n])
            group.start(data)
        self._n_active = len(run.active)
        self.estimating = [g for g in self.groups if g._own_estimators]
        """The groups with estimators of yours (:meth:`after_control` runs for them)."""

    @classmethod
    def of(cls, run):
        """The component of ``run`` (a :class:`~.runner._Runner`), or ``None``."""
        if all(veh.group is None for veh in run.vehicles):
            return None
        return cls(run)

    def before_control(self, k: int, dt_s: float) -> None:
        """The groups' step ``k`` (``dt_s`` [s]): their action rows and signal logs."""
        run = self.run
        if len(run.active) != self._n_active:
            active = set(run.active)
            self._n_active = len(active)
            for group in self.groups:
                group.set_active(active)
        data = run.data
        for group in self.groups:
            if group.all_active or len(group.active_pos):
                group.step(data, k, dt_s)

    def after_control(self, k: int) -> None:
        """After the step's compiled call: the groups' estimators of yours
        (:meth:`ControllerGroup.after_control`)."""
        data = self.run.data
        for group in self.estimating:
            group.after_control(data, k)

    def refuse_restart(self, n: int) -> None:
        """A row of a group cannot take another vehicle (its controller holds its state)."""
        if any(int(n) in group.rows for group in self.groups):
            raise ValueError(f"row {n} is flown by a Python controller's group; accepted: a "
                             f"row of a built-in vehicle")
