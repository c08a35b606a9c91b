"""Build the engine's vehicles: scenario + vehicle parameters + gains → packed rows and pools.

:func:`build_vehicles` flies every scenario (every controller variant of
:data:`quadmanip.scenario.CONTROLLER_VARIANTS`; perfect or noisy sensors (the noise of
:class:`quadmanip.sensors.NoisySensors`, the same draws per seed), RKMK4 or semi-implicit
Euler, free flyer or pivot bench; motor lag, both allocations, pushes, gusts, rotor faults and
load changes included): it packs each vehicle's settings into a
:data:`~quadmanip.engine.paper_step.P` row and its state into an
:data:`~quadmanip.engine.paper_step.X` row, from the controller objects the variant's
builder makes (:data:`quadmanip.controllers.VARIANTS`), so the compiled laws and those
objects, flown in a loop (:class:`quadmanip.closed_loop.ClosedLoop`), fly the same gains. The
plant models are looked up by true load in a :class:`PlantPool`.
"""

from __future__ import annotations

import math

import numpy as np

from ..model import QuadManipModel
from ..plant import Plant
from ..results import ControlLimits, SimulationResult
from ..series import SERIES, SeriesLayout
from . import paper_step as ps

__all__ = ["PlantPool", "VehicleBuilder", "build_vehicles"]


class PlantPool:
    """Plants of one vehicle design by true load [kg], world (ground, air) and integrator:
    built on first use, never changed."""

    def __init__(self, params) -> None:
        self.params = params
        self._plants: dict[tuple, Plant] = {}

    def get(self, load_mass_kg: float, ground=None, aero=None, integrator="rkmk4",
            root="free_flyer") -> Plant:
        """The plant carrying ``load_mass_kg`` [kg] over ``ground`` in the air ``aero``
        (:class:`~quadmanip.scenario.Ground`, :class:`~quadmanip.scenario.Aerodynamics`)
        with ``integrator`` (:data:`quadmanip.plant.INTEGRATORS`) on the root joint ``root``
        (:data:`quadmanip.model.ROOT_TYPES`); its model is never changed."""
        key = (float(load_mass_kg), ground, aero, integrator, root)
        plant = self._plants.get(key)
        if plant is None:
            model = QuadManipModel.from_params(self.params, root=root)
            model.set_load_mass(key[0])  # once, at creation: the pool's models never change
            plant = self._plants[key] = Plant(model, integrator=integrator, ground=ground,
                                              aero=aero)
        return plant

    def model_pool(self, plant):
        """A ``pin.ModelPool`` of ``plant``'s model (for ``pin.abaInParallel``), cached."""
        pools = self.__dict__.setdefault("_pools", {})
        pool = pools.get(id(plant))
        if pool is None:
            import pinocchio as pin

            pool = pools[id(plant)] = pin.ModelPool(plant.model.model, 2)
        return pool


class Vehicle:
    """One vehicle's rows, pools, reference cursor and log (what :func:`fly` steps)."""

    group = None
    """The :class:`~.outside.ControllerGroup` of a vehicle flown by a Python controller
    (:class:`~.outside.OutsideVehicle`); ``None``: the built-in controller flies it."""

    events = ()
    """More events of yours (objects with an ``actions`` method, :mod:`quadmanip.events`),
    played after the scenario's own, on the same timing rule."""

    own_sensors = None
    """Sensors of a loop of yours read from Python each step (``measure(q, v)``), for a
    vehicle of a Python controller (:class:`~.outside.OutsideVehicle`); ``None``: the
    engine's (perfect, or the scenario's noise)."""

    own_estimator = None
    """A load estimator of a loop of yours run from Python each step, for a vehicle of a
    Python controller (:meth:`~.outside.ControllerGroup.set_estimator`); ``None``: none, or
    the compiled window estimator."""

    own_plant = None
    """A plant of yours (:class:`~quadmanip.interfaces.PlantInterface`, e.g.
    :class:`~quadmanip.mujoco_plant.MujocoPlant`) that takes this vehicle's plant steps, one
    Python call a step, with its own world (ground, air, integrator); the events' load changes
    go to its ``set_load_mass``. ``None``: the engine's Pinocchio plant of the true load
    (:class:`PlantPool`)."""

    def __init__(self, index, scenario, config, params, pool, templates) -> None:
        from ..controllers.variants import online_estimator, window_estimator
        from ..run_setup import check_certified_loads, initial_configuration

        check_certified_loads(scenario, config.certified_load_range_kg)
        template = templates.get(scenario, config, params)
        model, controller, variant = template.model, template.controller, template.variant
        fault_aware = template.fault_aware
        if fault_aware is not None:  # the controller it wraps holds the laws
            controller = fault_aware.inner
        scenario.check_arm_limits(model.arm_joint_limits_rad)
        m0, gravity = controller.mass_without_load_kg, model.gravity_m_s2
        estimator = None  # the variant's estimator (as its builder makes it)
        if template.estimator_kind == "online":
            estimator = online_estimator(m0, gravity, config)
        elif template.estimator_kind == "window":
            estimator = window_estimator(scenario, m0, gravity)
        flight, servo = controller.flight, controller.arm_servo
        self.index = index
        self.scenario = scenario
        self.model = model
        self.pool = pool
        self.dt = scenario.dt_s
        self.n_steps = scenario.n_steps
        self.every = scenario.record_every
        self.vehicle = flight.vehicle  # the controller's LoadDependentModel (masses by load)
        # the controller's model at loads 0 and 1 kg, on the free flyer (the pivot bench's
        # M is its angular and arm block: paper_step.controller_quantities)
        empty, unit = (template.crba_vehicle or self.vehicle)._affine
        self.c_model0, self.c_data0 = empty.model, empty.data
        self.c_model1, self.c_data1 = unit.model, unit.data
        rotors = params.rotors
        allocation = variant.allocation or scenario.allocation
        tau = config.motor_time_constant_s
        p = np.zeros(ps.NP)
        p[ps.P["flight"]] = np.asarray(flight._kernel_params, dtype=float)
        g = servo.gains
        p[ps.P_WN] = g.reference_natural_frequency_rad_s
        p[ps.P_WB] = g.bandwidth_rad_s
        p[ps.P_ZETA] = g.damping_ratio
        p[ps.P["arm_effort_limit_Nm"]] = servo.effort_limit_Nm
        p[ps.P_B] = rotors.thrust_coefficient_N_s2
        p[ps.P_K] = rotors.drag_coefficient_Nm_s2
        p[ps.P_D] = rotors.arm_length_m
        p[ps.P_SMAX2] = rotors.max_speed_rad_s**2
        p[ps.P_ATT_FIRST] = 1.0 if allocation == "attitude_first" else 0.0
        if estimator is not None and hasattr(estimator, "window_s"):
            p[ps.P_EST_KIND] = ps.ESTIMATOR_WINDOW
            p[ps.P_EST_START], p[ps.P_EST_END] = estimator.window_s
            p[ps.P_EST_SWITCH] = estimator.switch_time_s
            p[ps.P_EST_M0] = estimator.mass_without_load_kg
        elif estimator is not None:
            p[ps.P_EST_KIND] = ps.ESTIMATOR_ONLINE
            p[ps.P_EST_M0] = estimator.mass_without_load_kg
            p[ps.P_OL:ps.P_OL + 7] = (
                estimator.filter_time_constant_s, estimator.forgetting_time_s,
                estimator.start_s, estimator.release_s, estimator.threshold_kg,
                estimator.min_interval_s, estimator.max_load_kg,
            )
        p[ps.P_G] = model.gravity_m_s2
        p[ps.P_TAU] = 0.0 if tau is None else tau
        p[ps.P_DT] = self.dt
        observer = controller.observer
        if observer is not None:
            j, bandwidth, limit = observer._rows()
            p[ps.P_OBS_ON] = 1.0
            p[ps.P_OBS_J:ps.P_OBS_J + 9] = j
            p[ps.P_OBS_L] = bandwidth
            p[ps.P_OBS_LIM:ps.P_OBS_LIM + 3] = limit
        coupling = controller.coupling
        self.reaction_models = None  # RNEA models of the arm's reaction (load 0, 1 kg)
        if coupling is not None:
            # on the pivot bench, the free flyer's (its rows hold the free-flyer state with
            # the base at O and still: the angular rows are the pivot's torque about O)
            coupling = template.reaction_vehicle or coupling
            (r0, r1), (e0, e1) = coupling._models, coupling._buffers.data
            self.reaction_models = (r0, e0, r1, e1, np.zeros(r0.nv), np.zeros(r0.nv))
            p[ps.P_COUPLING] = 1.0
        from ..controllers.geometric import GeometricController

        if isinstance(controller, GeometricController):
            p[ps.P_GEO_ON] = 1.0
            p[ps.P_GEO:ps.P_GEO + len(controller.kernel_rows())] = controller.kernel_rows()
        if fault_aware is not None:  # told the rotor factors (X_FACTOR) of the fault events
            p[ps.P_FAULT_AWARE] = 1.0
            p[ps.P_BEARING:ps.P_BEARING + 4] = fault_aware.rotor_bearing_rad
        q, v = initial_configuration(model, scenario)
        x = np.zeros(ps.NX)
        load_hat = float(scenario.load_mass_estimate_initial_kg)
        x[ps.X["servo_reference_rad"]] = q[model.layout.arm_q]
        x[ps.X_LOAD] = load_hat
        x[ps.X_MASS] = self.vehicle.total_mass_kg(load_hat)
        x[ps.X_ARM_MASS] = self.vehicle.arm_mass_kg(load_hat)
        x[ps.X["rotor_speed_rad_s"]] = rotors.hover_speed_rad_s(controller.mass_without_load_kg,
                                                                model.gravity_m_s2)
        if estimator is not None and not hasattr(estimator, "window_s"):
            start = estimator.initial_state()  # the online estimator's
            x[ps.X_OL:ps.X_OL + 7] = (
                start.t_last_s, start.thrust_filtered_N, start.velocity_filtered_m_s,
                start.total_mass_kg, start.covariance, start.released_t_s, start.handovers,
            )
        from ..run_setup import reference_schedule

        steps, refs = reference_schedule(scenario, self.n_steps + 1)
        self._ref_steps = steps + [math.inf]
        self._ref_rows = [
            np.array([*r.position_world_m, r.yaw_rad, *r.arm_targets_rad], dtype=float)
            for r in refs
        ]
        self._i_ref = 0
        self.next_ref = self._ref_steps[1]
        self.ref = self._ref_rows[0].copy()
        self.q, self.v = q, v  # the plant's state (its own layout)
        # the engine's rows hold the free-flyer state; the pivot bench's base is at O, still
        # the engine's rows hold the free-flyer state (q: position, quaternion (x, y, z, w),
        # arm; v: linear, angular, arm rates); the pivot bench's base is at O and still, its
        # own state (quaternion, arm) follows from ``state_offset`` in both rows
        pivot = model.layout.root != "free_flyer"
        self.state_offset = 3 if pivot else 0
        self.root_dim = model.layout.arm_v.start  # the root joint's dimension in v: 6 or 3
        self.q_row = np.concatenate([np.zeros(self.state_offset), q])
        self.v_row = np.concatenate([np.zeros(self.state_offset), v])
        p[ps.P_PIVOT] = 1.0 if pivot else 0.0
        x[ps.X_FACTOR:ps.X_FACTOR + 4] = 1.0
        if observer is not None:  # its state at the first measurement (perfect sensors)
            x[ps.X_OBS_Z:ps.X_OBS_Z + 3] = observer.initial_state(
                controller.flight.measure(q, v)).z_Nms
        self.p, self.x = p, x
        from ..kernels.aero import aero_coefficients

        self.aero = np.array(aero_coefficients(scenario.aero, rotors.arm_length_m))
        self.cos_tilt_min = math.cos(math.radians(scenario.max_tilt_deg))
        self.max_distance_m = float(scenario.max_distance_m)
        self.max_body_rate_rad_s = float(scenario.max_body_rate_rad_s)
        self.series_layout = SeriesLayout.from_state_layout(model.layout)
        self.limits = ControlLimits(
            config.attitude.outer_limit_Nm, params.rotors.max_thrust_N
        )
        self.diagnostic = None
        self.t_good = None
        self.final_q = self.final_v = None
        self.noise_refill_step = math.inf  # the step of the next block of sensor noise

    # ------------------------------------------------------------------ during the run
    def next_python_step(self) -> float:
        """The next step at which the runner must look at this vehicle (an event, the step
        before a reference change: the stop screen reads the next step's reference; the
        next block of sensor noise)."""
        return min(self.timeline.next_step, self.next_ref - 1, self.noise_refill_step)

    def advance_reference(self) -> None:
        self._i_ref += 1
        self.ref = self._ref_rows[self._i_ref]
        self.next_ref = self._ref_steps[self._i_ref + 1]

    def reference_position_after(self, k: int):
        """The reference position [m] in force at step ``k`` (the next step's)."""
        if k >= self.next_ref:
            return self._ref_rows[self._i_ref + 1][0:3]
        return self.ref[0:3]

    def switch_load(self, switch, p, x, q, v, ref, m0, m1, nle, load_mass_kg: float) -> None:
        """The bumpless switch of this vehicle's row ``x`` to the estimate [kg]."""
        load = float(load_mass_kg)
        switch(p, x, q, v, ref, m0, m1, nle, load, self.vehicle.total_mass_kg(load),
               self.vehicle.arm_mass_kg(load))

    def stop(self, diagnostic, t_good, q, v) -> None:
        self.diagnostic = diagnostic
        self.t_good = t_good
        self.final_q, self.final_v = q, v

    def finish(self, q, v) -> None:
        self.final_q, self.final_v = q, v

    def take_log(self, data, n: int, copy: bool = True) -> None:
        """Keep this vehicle's rows of the engine's logs: copies, or views of ``data`` when
        ``copy`` is False (a closed session: no vehicle takes the row again)."""
        c = int(data.count[n])
        self.count = c
        keep = np.copy if copy else np.asarray
        self.log_t = keep(data.log_t[n, :c])
        self.log_q = keep(data.log_q[n, :c, self.state_offset:])
        self.log_v = keep(data.log_v[n, :c, self.state_offset:])
        self.log_out = keep(data.log_out[n, :c])

    # ------------------------------------------------------------------ after the run
    def result(self, wall_time_s: float) -> SimulationResult:
        """The vehicle's :class:`SimulationResult`."""
        sc = self.scenario
        result = SimulationResult.allocate(sc, self.series_layout, limits=self.limits)
        n = self.count
        result.t_s[:n] = self.log_t[:n]
        result.q[:n] = self.log_q[:n]
        result.v[:n] = self.log_v[:n]
        for spec in SERIES:
            values = self.log_out[:n, ps.OUT[spec.name]]
            getattr(result, spec.name)[:n] = values != 0.0 if spec.dtype is bool else values
        if self.diagnostic is not None:
            result = result.truncated(n)
            result.diagnostic = self.diagnostic
            result.final_t_s = self.t_good
        else:
            result.final_t_s = sc.n_steps * sc.dt_s
        result.final_q = np.array(self.final_q, dtype=float)
        result.final_v = np.array(self.final_v, dtype=float)
        result.wall_time_s = wall_time_s
        return result


class _Template:
    """A built variant: the vehicle model, the controller and which load estimator the
    variant's builder gives it: ``"online"``, ``None`` (``no_estimation``) or ``"window"``
    (the paper's, when the scenario estimates the load); ``fault_aware``: the
    :class:`~quadmanip.controllers.fault_tolerant.FaultAwareController` that wraps the
    controller, or ``None`` (its estimator's freeze at the first fault is the engine's, from
    the rotor-factor events)."""

    def __init__(self, model, controller, estimator, variant) -> None:
        from ..controllers.fault_tolerant import FaultAwareController, FrozenAfterFault
        from ..estimation.online import OnlineLoadEstimator

        self.model, self.controller, self.variant = model, controller, variant
        self.crba_vehicle = None
        """The free-flyer vehicle model whose CRBA at loads 0 and 1 kg the controller reads on
        the pivot bench (``None``: the controller's own, on a free flyer)."""
        self.reaction_vehicle = None
        """The free flyer's :class:`~quadmanip.controllers.dynamic_coupling.ArmReaction`
        (RNEA at loads 0 and 1 kg) whose velocity terms a controller with the arm's reaction
        feed-forward reads on the pivot bench (``None``: the controller's own)."""
        self.fault_aware = controller if isinstance(controller, FaultAwareController) else None
        if isinstance(estimator, FrozenAfterFault):
            estimator = estimator.estimator
        if isinstance(estimator, OnlineLoadEstimator):
            self.estimator_kind = "online"
        elif variant.name == "no_estimation":
            self.estimator_kind = None
        else:
            self.estimator_kind = "window"


class _Templates:
    """The vehicle model and the built controller, shared by the vehicles that fly the same
    variant with the same gains (they are read, never changed, during a run)."""

    def __init__(self) -> None:
        self._built: dict = {}

    def get(self, scenario, config, params):
        from ..controllers import VARIANTS

        try:
            key = (id(params), hash(config), config, scenario.controller,
                   scenario.gamma_arm_form, scenario.plant)
        except TypeError:  # a configuration that cannot be hashed: its own template
            key = (id(params), id(config), scenario.controller, scenario.gamma_arm_form,
                   scenario.plant)
        entry = self._built.get(key)
        if entry is None:
            model = QuadManipModel.from_params(params, root=scenario.plant)
            variant = VARIANTS[scenario.controller]
            controller, estimator = variant.build(scenario, model, params, config)
            entry = self._built[key] = _Template(model, controller, estimator, variant)
            if scenario.plant != "free_flyer":
                from ..controllers.dynamic_coupling import ArmReaction
                from ..load_dependent import LoadDependentModel

                free_flyer = QuadManipModel.from_params(params)
                entry.crba_vehicle = LoadDependentModel(free_flyer)
                entry.reaction_vehicle = ArmReaction(free_flyer)
        return entry


class VehicleBuilder:
    """Builds :class:`Vehicle` s of one vehicle design (``params``) that share one plant pool
    and the models and controllers of equal settings: those of one session, and those that
    later take a place in it (:meth:`~quadmanip.engine.runner.Session.restart`)."""

    def __init__(self, params) -> None:
        self.params = params
        self.pool, self.templates = PlantPool(params), _Templates()

    def build(self, scenarios, configs) -> list[Vehicle]:
        """One :class:`Vehicle` per scenario, with its configuration (a
        :class:`~quadmanip.simulation.ControllerConfig`)."""
        return [
            Vehicle(i, sc, cfg, self.params, self.pool, self.templates)
            for i, (sc, cfg) in enumerate(zip(scenarios, configs, strict=True))
        ]


def build_vehicles(scenarios, configs, params) -> list[Vehicle]:
    """One :class:`Vehicle` per scenario (with its configuration), sharing one plant pool and
    the models and controllers of equal settings (:class:`VehicleBuilder`)."""
    return VehicleBuilder(params).build(scenarios, configs)
