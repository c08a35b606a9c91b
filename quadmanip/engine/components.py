"""A vehicle of Python components in the engine's runner (a
:class:`~quadmanip.closed_loop.ClosedLoop`): the loops the engine does not take
(:func:`quadmanip.simulation.engine_takes_loop`), chiefly quadmanip's own controller objects
in a loop, the per-component reference the compiled laws are tested against.

:class:`ComponentVehicle` takes one step per call of :meth:`~ComponentVehicle.step`, on the
runner's clock (step ``k`` at ``t = k · dt_s``), with the runner's timing rule for events
(:class:`quadmanip.events.EventTimeline`) and references (by cursor), its stop rule
(:func:`quadmanip.stopping.stop_cause`) and the recorder of the recorded signals
(:class:`quadmanip.recorder.Recorder`); the components do everything else, through their
interfaces (:mod:`quadmanip.interfaces`).
"""

from __future__ import annotations

import math

import numpy as np

from ..errors import InterfaceError, QuadmanipError
from ..events import EventTimeline, World, scenario_events
from ..interfaces import controller_options
from ..recorder import Recorder, fill_truth_diagnostics
from ..results import ControlLimits, DivergenceDiagnostic, SeriesLayout, SimulationResult

__all__ = ["ComponentVehicle"]


class ComponentVehicle:
    """One vehicle of Python components flying ``scenario``.

    Args:
        scenario: Timing, initial state, references, events, stop limits; its true load is
            set on the loop's plant.
        loop: The closed loop (controller, estimator, sensors, mixer, motors, plant).
        events: More events, played after the scenario's own.
    """

    def __init__(self, scenario, loop, events=()) -> None:
        from ..run_setup import initial_configuration, reference_schedule

        self.scenario = scenario
        self.loop = loop
        plant = loop.plant
        self.model = model = plant.model
        if model.load_mass_kg != scenario.load_mass_true_kg:
            plant.set_load_mass(scenario.load_mass_true_kg)
        self.layout = SeriesLayout.from_state_layout(model.layout)
        from ..plant import Plant

        self.contact = plant.contact if isinstance(plant, Plant) else None
        limit = controller_options(loop.controller).torque_limit_body_Nm
        limits = ControlLimits(
            limit if limit is not None else ControlLimits().torque_bound_Nm,
            plant.rotors.max_thrust_N,
        )
        self.result_rows = SimulationResult.allocate(scenario, self.layout, limits=limits)
        self.recorder = Recorder(self.result_rows, loop.log_signals)
        self.dt, self.every, self.n_steps = scenario.dt_s, scenario.record_every, scenario.n_steps
        self.world = World(plant, loop.sensors, scenario.load_mass_true_kg)
        self.timeline = EventTimeline((*scenario_events(scenario), *events), self.dt,
                                      self.n_steps, model=model)
        self._ref_steps, self._refs = reference_schedule(scenario, self.n_steps + 1)
        self.q, self.v = initial_configuration(model, scenario)
        self.state = loop.initial_state(self.q, self.v, scenario.load_mass_estimate_initial_kg)
        self._i_ref = 0
        self.reference = self._refs[0]
        self._next_ref = self._ref_steps[1] if len(self._ref_steps) > 1 else math.inf
        self.diagnostic = None
        self.t_good = 0.0  # time [s] of the state (q, v) held: the last one that passed

    def step(self, k: int, on_sample=None) -> bool:
        """Take step ``k``; False when the vehicle stopped (a diagnostic is then set).
        ``on_sample(t_s, q)`` is called with the state the step starts from."""
        from ..stopping import stop_cause

        loop, world, dt = self.loop, self.world, self.dt
        t = k * dt
        self.t_good = t
        if k >= self.timeline.next_step:
            self.timeline.apply(k, world)
        if k >= self._next_ref:
            self._i_ref += 1
            self.reference = self._refs[self._i_ref]
            steps = self._ref_steps
            self._next_ref = steps[self._i_ref + 1] if self._i_ref + 1 < len(steps) else math.inf
        q, v, state, reference = self.q, self.v, self.state, self.reference
        factor = world.rotor_thrust_factor
        try:
            meas = world.sensors.measure(q, v)
            command, after_control = loop.commands(state, meas, reference, dt)
            act, state_next = loop.actuate(after_control, command, dt, factor)
            q_next, v_next = loop.world_step(q, v, command, act, dt, world.external_forces,
                                             factor)
        except InterfaceError:  # a component of yours broke its interface: not a divergence
            raise
        except QuadmanipError as exc:  # e.g. a non-finite command: stop with a diagnostic
            self.diagnostic = DivergenceDiagnostic(t, f"{type(exc).__name__}: {exc}", q, v)
            return False
        if k % self.every == 0:
            self.recorder.write(
                t, q, v, command, act, state.load_mass_estimate_kg, world.load_mass_true_kg,
                loop.unclipped_load_estimate(state),
            )
        if on_sample is not None:
            on_sample(t, q)
        ref_next = self._refs[self._i_ref + 1] if k + 1 >= self._next_ref else reference
        t_next = (k + 1) * dt  # from the index, as the engine's stop (never t + dt)
        cause = stop_cause(
            self.scenario, self.layout, t_next, q_next, v_next, ref_next.position_world_m,
            self.contact,
        )
        if cause is not None:
            self.diagnostic = DivergenceDiagnostic(t_next, cause, q, v)
            return False
        self.q, self.v, self.state = q_next, v_next, state_next
        return True

    def result(self, wall_time_s: float) -> SimulationResult:
        """The vehicle's :class:`SimulationResult`."""
        result = self.result_rows
        if self.diagnostic is not None:
            result = result.truncated(self.recorder.count)
            result.diagnostic = self.diagnostic
            result.final_t_s = self.t_good  # final_q, final_v: the last good state
        else:
            result.final_t_s = self.n_steps * self.dt
        fill_truth_diagnostics(result, self.model)
        result.final_q = np.array(self.q, dtype=float)
        result.final_v = np.array(self.v, dtype=float)
        result.wall_time_s = wall_time_s
        return result
