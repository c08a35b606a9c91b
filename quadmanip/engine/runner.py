"""The engine's runner: N ≥ 1 vehicles with built-in components, one step over all of them.

:func:`fly` steps the vehicles built by :func:`quadmanip.engine.build.build_vehicles` with the
compiled calls of :mod:`quadmanip.engine.step` on data preallocated for N
(:class:`EngineData`): per step, whatever N, a fixed number of calls plus two CRBA per vehicle
(the controller's inertia at loads 0 and 1 kg). Python runs per vehicle only where something
happens to that vehicle: an event (:class:`quadmanip.events.EventTimeline`, the one timing
rule), a reference change, a load switch, the ground within reach (that vehicle's step then
runs :meth:`quadmanip.plant.Plant.step`; so does one under external forces without the native
library), a flagged state (the stop rule, :func:`quadmanip.stopping.stop_cause`). With the
native library (:mod:`.native`) the ABA and CRBA are called from the compiled step, external
forces are applied there, and the steps between two that need Python are one compiled call
(:mod:`.native_step`). ``simulate(scenario)`` is the case N = 1.

Its length: the preallocated data, the per-vehicle bookkeeping (events, references, noise,
forced steps, the stop rule) and the session that steps them are one state machine.
"""

from __future__ import annotations

import bisect
import math
import time

import numpy as np
import pinocchio as pin

from .._lifeline import raise_if_stop_requested
from ..errors import Cancelled, InterfaceError, QuadmanipError
from ..events import EventTimeline, World, scenario_events
from ..interfaces import check_plant_step
from ..kernels.plant_step import ROW_Q, ROW_V
from ..plant import IntegrationError, Plant, PlantInput
from ..results import DivergenceDiagnostic
from ..sensors import NOISE_ROW_SIZE, NoisySensors, PerfectSensors
from . import native
from . import paper_step as ps
from . import step as st
from .build import Vehicle
from .native import JOINTS_MAX, PUSH_COLUMNS, PUSH_MAX

__all__ = ["EngineData", "Session", "fly"]

PARALLEL_MIN_GROUP = 8
"""Vehicles of one true load from which ABA runs as ``pin.abaInParallel`` (``pin.aba`` in a
loop below: it is faster for a handful of states)."""
NOISE_BLOCK_STEPS = 256
"""Steps of sensor noise drawn at once per noisy vehicle (the same numbers as one draw per
step: :meth:`quadmanip.sensors.NoisySensors.noise_rows`)."""


class EngineData:
    """Everything that changes during a run of N vehicles, preallocated (leading axis N).

    Attributes: ``p``, ``x``, ``ref``, ``true``, ``out`` (rows of the layouts of
    :mod:`.paper_step`); ``q``, ``v`` (the state, Pinocchio layout; the plant step overwrites
    it); ``m0``, ``m1`` (controller CRBA at loads 0 and 1 kg); ``nle`` (the base rows of RNEA at the
    arm rates, zero acceleration and no gravity, loads 0 and 1 kg: for the arm's reaction
    wrench, :func:`~.paper_step.arm_reaction`; vehicles without it leave zeros); ``work``
    (RKMK4 rows);
    ``ref_next`` (reference position [m] of the next step, for the stop screen); ``flags``;
    ``qc``, ``vc``, ``tauc``, ``ac`` (ABA columns, Fortran order); the logs ``log_t``,
    ``log_q``, ``log_v``, ``log_out`` and ``count`` (rows written per vehicle; the rows from
    ``count`` on are not written yet, and hold anything); the sensor
    noise: ``noise_rows`` (one block of :data:`NOISE_BLOCK_STEPS` rows of
    :data:`quadmanip.sensors.NOISE_ROW` per noisy vehicle), ``noise_slot`` (its block, -1:
    perfect sensors), ``noise_cursor`` (the row of the next step); ``k0`` (the session's step
    at which each vehicle took its own first step: every vehicle keeps its own clock,
    :func:`~.step.vehicle_time_s`); ``rotor_coeffs`` (b, k, d, Jr of the rotors); ``idx``,
    ``cols`` (the active rows and the batched ones in ABA column order, filled to the counts
    of :meth:`set_batches`). All but ``noise_rows`` are views of the arena ``F``, ``I``
    (:mod:`.step`), which the step's compiled calls take.
    """

    def __init__(self, vehicles, nq: int, nv: int) -> None:
        n = len(vehicles)
        n_samples = max(veh.scenario.n_samples for veh in vehicles)
        shapes = st.float_shapes(n, nq, nv, n_samples, len(vehicles[0].aero))
        ends = np.cumsum([0] + [math.prod(shape) for shape in shapes])
        self.F = np.zeros(int(ends[-1]))
        """The float arena (:data:`~.step.FLOAT_BLOCKS`, :func:`~.step.float_arrays`)."""
        self.I = np.zeros(st.H_SIZE + len(st.INT_BLOCKS) * n, dtype=np.int64)
        """The int arena: its header (:data:`~.step.H_SIZE` ints), then the int blocks."""
        self.I[[st.H_N, st.H_NQ, st.H_NV, st.H_SAMPLES, st.H_AERO]] = (
            n, nq, nv, n_samples, len(vehicles[0].aero))
        self.I[st.H_F:st.H_SIZE] = ends
        # the compiled kernels box their views with dtype objects of their own: numpy's view
        # of each gives back numpy's float64 / int64 dtype (which `dtype is` tests compare,
        # e.g. Plant.step's fast path), on the same memory
        for name, view in zip(st.FLOAT_BLOCKS, st.float_arrays(self.F, self.I), strict=True):
            setattr(self, name, view.view(np.float64))
        self.I[st.H_ACTIVE] = self.I[st.H_BATCHED] = n  # whole blocks, for the views below
        for name, view in zip(st.INT_BLOCKS, st.int_arrays(self.I), strict=True):
            setattr(self, name, view.view(np.int64))
        self.set_batches(0, 0, 0)
        # the ABA columns as abaInParallel reads and writes them: (n, N) in Fortran order
        self.qc, self.vc = self.qc_rows.T, self.vc_rows.T
        self.tauc, self.ac = self.tauc_rows.T, self.ac_rows.T
        self.ground_ceiling_m[:] = -np.inf  # set with each vehicle's plant
        self.noise_rows = np.zeros((0, NOISE_BLOCK_STEPS, NOISE_ROW_SIZE))
        self.noise_slot[:] = -1
        for row, veh in enumerate(vehicles):
            self._set_row(row, veh)

    def set_batches(self, n_active: int, n_batched: int, n_rkmk4: int) -> None:
        """The arena's counts of active vehicles (the first ``n_active`` of ``idx``), batched
        ones (of ``cols``) and of those the RKMK4 ones (the first ``n_rkmk4`` of ``cols``)."""
        self.I[[st.H_ACTIVE, st.H_BATCHED, st.H_RKMK4]] = (n_active, n_batched, n_rkmk4)

    def _set_row(self, n: int, veh) -> None:
        """Row ``n``'s settings and start from vehicle ``veh``: its packed rows, state,
        reference, stop limits, recording period and air."""
        self.p[n], self.x[n], self.ref[n] = veh.p, veh.x, veh.ref
        self.q[n], self.v[n] = veh.q_row, veh.v_row
        self.state_offset[n], self.root_dim[n] = veh.state_offset, veh.root_dim
        self.ref_next[n] = self.ref[n, 0:3]
        self.cos_tilt_min[n] = veh.cos_tilt_min
        self.max_distance_m[n] = veh.max_distance_m
        self.max_body_rate_rad_s[n] = veh.max_body_rate_rad_s
        self.every[n] = veh.every
        self.aero[n] = veh.aero

    def load_row(self, n: int, veh) -> None:
        """Row ``n`` set to vehicle ``veh`` before its first step (a vehicle that takes the
        place of another: :meth:`Session.restart`); its log emptied."""
        if veh.scenario.n_samples > self.log_t.shape[1]:
            raise ValueError(
                f"a vehicle that records {veh.scenario.n_samples} samples cannot take a row "
                f"of this session, whose logs hold {self.log_t.shape[1]}; accepted: a "
                f"scenario of at most that many samples (duration_s / dt_s / record_every)")
        self._set_row(n, veh)
        self.true[n] = 0.0
        self.out[n] = 0.0
        self.m0[n] = 0.0
        self.m1[n] = 0.0
        self.nle[n] = 0.0
        self.work[n] = 0.0
        self.flags[n] = 0
        self.count[n] = 0  # the log rows from count on are not read
        self.noise_slot[n] = -1
        self.noise_cursor[n] = 0


class _TrueLoad:
    """What the events change on the plant side of one vehicle: ``set_load_mass`` picks the
    pool's plant of that true load (the pool's models are never changed)."""

    def __init__(self, runner, row: int, load_mass_kg: float) -> None:
        self._runner, self._row = runner, row
        self.set_load_mass(load_mass_kg)

    def set_load_mass(self, mass_kg: float) -> None:
        sc = self._runner.vehicles[self._row].scenario
        self.plant = self._runner.pool.get(mass_kg, sc.ground, sc.aero, sc.integrator,
                                           sc.plant)
        self._runner.load_changed(self._row, self.plant)

    @property
    def model(self):
        return self.plant.model


class _OwnPlant:
    """A plant of yours as one vehicle's world plant (:attr:`~.build.Vehicle.own_plant`):
    ``set_load_mass`` sets the true load on it."""

    def __init__(self, runner, row: int, plant, load_mass_kg: float) -> None:
        self._runner, self._row, self.plant = runner, row, plant
        self.set_load_mass(load_mass_kg)

    def set_load_mass(self, mass_kg: float) -> None:
        if self.plant.model.load_mass_kg != mass_kg:
            self.plant.set_load_mass(mass_kg)
        self._runner.load_changed(self._row, self.plant)

    @property
    def model(self):
        return self.plant.model


def _contact(plant):
    """The ground contact of a vehicle's plant (:class:`~quadmanip.contact.GroundContact`), or
    ``None``: no ground, or a plant of yours (it brings its own world)."""
    return plant.contact if isinstance(plant, Plant) else None


class _Runner:
    def __init__(self, vehicles) -> None:
        self.vehicles = vehicles
        self.pool = vehicles[0].pool
        c_model = vehicles[0].c_model0  # the rows' sizes: the free flyer's (the controller's)
        self.nq, self.nv = c_model.nq, c_model.nv
        self.data = EngineData(vehicles, self.nq, self.nv)
        self.plants = [None] * len(vehicles)
        self.c_models = [(veh.c_model0, veh.c_data0, veh.c_model1, veh.c_data1)
                         for veh in vehicles]
        self.groups_dirty = True
        self.aba_all = self.aba_rkmk4 = ([], [])  # ABA calls (regroup)
        self.n_rkmk4 = self.n_euler = 0  # batched vehicles of each integrator (regroup)
        rotors = self.pool.params.rotors
        self.data.rotor_coeffs[:] = (
            rotors.thrust_coefficient_N_s2, rotors.drag_coefficient_Nm_s2, rotors.arm_length_m,
            rotors.rotor_inertia_kgm2,
        )
        self.active = list(range(len(vehicles)))
        self.forced: list[int] = []
        self.near_ground: set[int] = set()  # vehicles whose next step may touch the ground
        self.own: set[int] = set()  # vehicles stepped by a plant of yours (always forced)
        self.noise_slots: dict[int, int] = {}  # row -> its block of noise rows, once drawn
        for n, veh in enumerate(vehicles):
            self.setup(n, veh)
        self.start_state: dict[int, tuple] = {}
        self.forced_errors: dict[int, str] = {}
        self.next_python_step = 0
        self.leaving: list[int] = []  # forced vehicles that go back to the batched step
        # Pinocchio's ABA / CRBA from the compiled step (engine.native), when the library is
        # loaded and rebuilds every model of the step (regroup); H: its handles table
        self.native = False
        self.slot = 0  # the first native data slot of its steps (Session's native_slot)
        self.H = np.zeros((4, len(vehicles)), dtype=np.int64)
        self.n_crba = 0
        self._handles: dict[int, tuple] = {}  # id(pin model) -> (model, handle)
        # external forces of the compiled step (native_step): per vehicle its forces and their
        # count; per ABA column the work rows (placements, wrenches, flags)
        n = len(vehicles)
        self.X = np.zeros((n, PUSH_MAX, PUSH_COLUMNS))
        self.XN = np.zeros(n, dtype=np.int64)
        self.P = np.zeros((n, JOINTS_MAX, 4, 4))
        self.W = np.zeros((n, JOINTS_MAX, 6))
        self.PF = np.zeros(n, dtype=np.int64)
        from .outside import OutsideControl

        self.outside = OutsideControl.of(self)  # the vehicles of Python controllers, or None

    # ------------------------------------------------------------------ bookkeeping
    def setup(self, n: int, veh) -> None:
        """Row ``n``'s world (its true load's plant), event timeline and contact, before the
        vehicle's first step."""
        load = veh.scenario.load_mass_true_kg
        if veh.own_plant is None:
            veh.world = World(_TrueLoad(self, n, load), None, load)
        else:  # a plant of yours: every step is its own (forced)
            veh.world = World(_OwnPlant(self, n, veh.own_plant, load), None, load)
            self.own.add(n)
            if n not in self.forced:
                self.forced.append(n)
        veh.timeline = EventTimeline((*scenario_events(veh.scenario), *veh.events), veh.dt,
                                     veh.n_steps, model=veh.model)
        veh.factor_seen = None
        veh.sensors_seen = None
        if veh.own_sensors is not None:  # a Python controller's loop reads its own sensors
            veh.world.sensors = veh.sensors_seen = veh.own_sensors
            veh.group.set_sensors(veh.position, veh.own_sensors)
        if veh.own_estimator is not None:  # and runs its own load estimator
            veh.group.set_estimator(veh.position, veh.own_estimator)
        contact = _contact(self.plants[n])
        if contact is not None and contact.may_touch(veh.q, veh.v, veh.dt):
            self.near_ground.add(n)
            if n not in self.forced:  # (a plant of yours is forced already)
                self.forced.append(n)

    def restart(self, n: int, veh, k: int) -> None:
        """Vehicle ``veh`` takes row ``n``, its first step at the session's step ``k``."""
        if veh.pool is not self.pool:
            raise ValueError("a vehicle that takes a row of a session must be built by the "
                             "session's builder (the VehicleBuilder that built its vehicles)")
        if self.outside is not None or veh.group is not None:
            if veh.group is not None:
                raise ValueError("a vehicle of a Python controller cannot take a row of a "
                                 "running session; accepted: a built-in vehicle")
            self.outside.refuse_restart(n)
        self.data.load_row(n, veh)
        self.data.k0[n] = k
        self.vehicles[n] = veh
        self.c_models[n] = (veh.c_model0, veh.c_data0, veh.c_model1, veh.c_data1)
        if n in self.forced:
            self.forced.remove(n)
        self.XN[n] = 0
        self.near_ground.discard(n)
        self.own.discard(n)
        self.start_state.pop(n, None)
        self.forced_errors.pop(n, None)
        if n in self.leaving:
            self.leaving.remove(n)
        self.setup(n, veh)
        if n not in self.active:
            bisect.insort(self.active, n)
        self.groups_dirty = True

    def load_changed(self, n: int, plant) -> None:
        self.plants[n] = plant
        contact = _contact(plant)
        self.data.ground_ceiling_m[n] = -np.inf if contact is None else contact.ceiling_m
        model = plant.model
        self.data.true[n] = (model.load_mass_kg, model.arm_mass_kg, model.total_mass_kg)
        self.groups_dirty = True

    def regroup(self) -> None:
        """Index arrays of the active vehicles and their batched columns by plant (true load,
        world, integrator): the RKMK4 columns ``cols_rkmk4``, then the semi-implicit Euler
        columns ``cols_euler`` (ABA output ``ac_euler``)."""
        d = self.data
        batched = [n for n in self.active if n not in self.forced]
        by_plant: dict[tuple, list[int]] = {}
        for n in batched:  # vehicles of Python controllers apart: pin.aba each (engine.outside)
            key = (id(self.plants[n]), self.vehicles[n].group is None)
            by_plant.setdefault(key, []).append(n)
        cols, groups = [], []
        # the RKMK4 vehicles' columns first, then those of the semi-implicit Euler integrator
        # (their step ends after the first ABA)
        for euler in (False, True):
            for (_, parallel_ok), members in by_plant.items():
                plant = self.plants[members[0]]
                if (plant.integrator == "semi_implicit_euler") != euler:
                    continue
                j0 = len(cols)
                cols.extend(members)
                groups.append((plant, j0, len(cols), parallel_ok))
        n_rk = sum(j1 - j0 for plant, j0, j1, _ in groups if plant.integrator == "rkmk4")
        d.idx[:len(self.active)] = self.active
        d.cols[:len(cols)] = cols
        d.set_batches(len(self.active), len(cols), n_rk)
        self.n_rkmk4, self.n_euler = n_rk, len(cols) - n_rk
        # ABA calls: (model, data, q, v, tau, a) of pin.aba per vehicle, (pool, Q, V, TAU, A)
        # of pin.abaInParallel per large group; all of them, and those of the RKMK4 stages 2-4
        single, parallel, single_rk, parallel_rk = [], [], [], []
        for plant, j0, j1, parallel_ok in groups:
            rk = plant.integrator == "rkmk4"
            nq, nv = plant.model.layout.nq, plant.model.layout.nv  # the plant's own state
            if (parallel_ok and j1 - j0 >= PARALLEL_MIN_GROUP
                    and (nq, nv) == (self.nq, self.nv)):
                call = (self.pool.model_pool(plant), d.qc[:, j0:j1], d.vc[:, j0:j1],
                        d.tauc[:, j0:j1], d.ac[:, j0:j1])
                parallel.append(call)
                if rk:
                    parallel_rk.append(call)
                continue
            model, data = plant.model.model, plant.model.data
            for j in range(j0, j1):
                call = (model, data, d.qc[:nq, j], d.vc[:nv, j], d.tauc[:nv, j], d.ac[:nv, j])
                single.append(call)
                if rk:
                    single_rk.append(call)
        self.aba_all, self.aba_rkmk4 = (single, parallel), (single_rk, parallel_rk)
        self.crba_rows = [  # not for Python controllers' vehicles (engine.outside)
            (*self.c_models[n], d.q[n], d.m0[n], d.m1[n]) for n in self.active
            if self.vehicles[n].group is None
        ]
        self.rnea_rows = [
            (*self.vehicles[n].reaction_models, d.q[n], d.v[n], d.nle[n])
            for n in self.active if self.vehicles[n].reaction_models is not None
        ]
        self.native = native.enabled() and self._native_handles(cols)
        self.next_python_step = self._next_python_step()
        self.groups_dirty = False
        if not self.native and self.XN.any():  # the forces go to the plant's own step
            for n in np.flatnonzero(self.XN):
                if n not in self.forced:
                    self.forced.append(int(n))
            self.XN[:] = 0
            self.regroup()

    def switch_loads(self, built) -> None:
        """The bumpless switch of every active vehicle whose estimator asked for it this
        step (``built``: the session's built vehicles, by row)."""
        d = self.data
        for n in self.active:
            if d.out[n, ps.O_NEW] == 0.0:
                continue
            veh, estimate = built[n], d.out[n, ps.O_NEW_KG]
            if veh.group is None:
                veh.switch_load(ps.paper_switch, d.p[n], d.x[n], d.q[n], d.v[n], d.ref[n],
                                d.m0[n], d.m1[n], d.nle[n], estimate)
            else:  # a Python controller takes it (engine.outside), and its row
                veh.group.switch(d, [veh.position], [estimate])

    def _handle(self, model) -> int | None:
        """The native library's handle of the ``pin.Model`` ``model`` (None: not rebuilt)."""
        held = self._handles.get(id(model))
        if held is None:
            held = self._handles[id(model)] = (model, native.model_handle(model))
        return held[1]

    def _native_handles(self, cols) -> bool:
        """Fill the handles table ``H`` (:mod:`.native_step`) for the batched columns ``cols``
        and the controllers' CRBA of the active built-in vehicles; False when a model cannot
        be rebuilt by the native library (the step then calls ``pin.aba`` / ``pin.crba``)."""
        from . import native_step
        from .native_step import H_COLUMN, H_CRBA, H_MODEL0, H_MODEL1

        self.ns = native_step
        H = self.H
        for j, n in enumerate(cols):
            handle = self._handle(self.plants[n].model.model)
            if handle is None:
                return False
            H[H_COLUMN, j] = handle
        rows = [n for n in self.active if self.vehicles[n].group is None]
        for i, n in enumerate(rows):
            c0, _, c1, _ = self.c_models[n]
            h0, h1 = self._handle(c0), self._handle(c1)
            if h0 is None or h1 is None or c0.nv != self.nv or c1.nv != self.nv:
                return False
            H[H_CRBA, i], H[H_MODEL0, n], H[H_MODEL1, n] = n, h0, h1
        self.n_crba = len(rows)
        return True

    def _next_python_step(self):
        """The session's next step at which some vehicle needs Python (each vehicle's
        :meth:`~.build.Vehicle.next_python_step` is on its own clock)."""
        k0 = self.data.k0
        return min((self.vehicles[n].next_python_step() + int(k0[n]) for n in self.active),
                   default=math.inf)

    def reaction_terms(self) -> None:
        """The arm's velocity terms of its reaction wrench (RNEA at the arm rates, no
        gravity, loads 0 and 1 kg), per vehicle that needs them."""
        rnea = pin.rnea
        for r0, e0, r1, e1, rates, zero, q, v, nle in self.rnea_rows:
            rates[6:9] = v[6:9]
            nle[0] = rnea(r0, e0, q, rates, zero)[0:6]
            nle[1] = rnea(r1, e1, q, rates, zero)[0:6]

    # ------------------------------------------------------------------ per-vehicle events
    def python_work(self, k_session: int) -> None:
        """Events, reference changes and external forces of the vehicles due at the session's
        step ``k_session`` (each at its own step ``k``)."""
        d = self.data
        forced_before = list(self.forced)
        for n in self.active:
            veh = self.vehicles[n]
            k = k_session - int(d.k0[n])
            if k >= veh.timeline.next_step:
                world = veh.world
                veh.timeline.apply(k, world)
                factor = world.rotor_thrust_factor
                if factor is not veh.factor_seen:
                    veh.factor_seen = factor
                    d.x[n, ps.X_FACTOR_ON] = 1.0
                    d.x[n, ps.X_FACTOR:ps.X_FACTOR + 4] = factor
                if world.sensors is not veh.sensors_seen:
                    self.sensors_changed(n, k)
                # external forces: in the compiled step when it takes them, else the plant's
                compiled = self._compiled_forces(n, world)  # writes X, XN (0: none)
                plant_step = bool(world.external_forces) and not compiled
                if plant_step and n not in self.forced:
                    self.forced.append(n)
                elif (not plant_step and n in self.forced and n not in self.near_ground
                      and n not in self.own):
                    self.forced.remove(n)
            if k >= veh.noise_refill_step:
                self.draw_noise(n, k)
            if k >= veh.next_ref:
                veh.advance_reference()
                d.ref[n] = veh.ref
            d.ref_next[n] = veh.reference_position_after(k + 1)
        if self.forced != forced_before:
            self.groups_dirty = True
        if self.groups_dirty:
            self.regroup()
        else:
            self.next_python_step = self._next_python_step()

    def _compiled_forces(self, n: int, world) -> bool:
        """Write vehicle ``n``'s external forces into its rows of ``X`` for the compiled step
        (:mod:`.native_step`); False (and none written) when there are none or that step
        cannot take them: no native library, too many forces, a model it does not rebuild."""
        forces = world.external_forces
        plant = world.plant.plant
        self.XN[n] = 0
        if (not forces or n in self.own or not native.enabled() or len(forces) > PUSH_MAX
                or plant.model.model.njoints > JOINTS_MAX
                or self._handle(plant.model.model) is None):
            return False
        for i, ext in enumerate(forces):
            joint, point = plant._point(ext.frame, ext.point_local_m)
            self.X[n, i] = (joint, *point, *ext.force_world_N, *ext.torque_world_Nm)
        self.XN[n] = len(forces)
        return True

    def sensors_changed(self, n: int, k: int) -> None:
        """Vehicle ``n``'s sensors were set by an event at step ``k``: noisy sensors
        (:class:`~quadmanip.sensors.NoisySensors`) get a block of noise rows, drawn from
        their generator from this step on; ``None`` or
        :class:`~quadmanip.sensors.PerfectSensors` mean perfect sensing; sensors of yours are
        read from Python for a Python controller (:meth:`.outside.ControllerGroup.set_sensors`)
        and refused for the built-in one (:class:`~quadmanip.errors.InterfaceError`: they fly
        in a loop, ``ClosedLoop(..., sensors=...)``)."""
        d, veh = self.data, self.vehicles[n]
        sensors = veh.world.sensors
        veh.sensors_seen = sensors
        engine_read = sensors is None or type(sensors) in (NoisySensors, PerfectSensors)
        if veh.group is not None:
            veh.group.set_sensors(veh.position, None if engine_read else sensors)
        elif not engine_read:
            raise InterfaceError(
                f"an event set the sensors of {veh.scenario.name!r} to "
                f"{type(sensors).__module__}.{type(sensors).__qualname__} at t = "
                f"{k * veh.dt:.6g} s: the engine's vehicles read perfect sensors or "
                "quadmanip.sensors.NoisySensors; sensors of your own fly in a loop "
                "(simulate(scenario, loop=ClosedLoop(plant, controller, sensors=...)))")
        if type(sensors) is not NoisySensors:
            d.x[n, ps.X_NOISE_ON] = 0.0
            d.noise_slot[n] = -1
            veh.noise_refill_step = math.inf
            return
        if d.noise_slot[n] < 0:
            slot = self.noise_slots.get(n)
            if slot is None:  # the row's first noisy vehicle: a block of its own
                slot = self.noise_slots[n] = d.noise_rows.shape[0]
                grown = np.zeros((slot + 1, NOISE_BLOCK_STEPS, NOISE_ROW_SIZE))
                grown[:slot] = d.noise_rows
                d.noise_rows = grown
            d.noise_slot[n] = slot
        d.x[n, ps.X_NOISE_ON] = 1.0
        d.x[n, ps.X_NOISE_ATT] = 1.0 if sensors.attitude_noise else 0.0
        self.draw_noise(n, k)

    def draw_noise(self, n: int, k: int) -> None:
        """The noise rows of vehicle ``n``'s steps ``k`` to ``k + NOISE_BLOCK_STEPS - 1``."""
        d, veh = self.data, self.vehicles[n]
        d.noise_rows[d.noise_slot[n]] = veh.world.sensors.noise_rows(NOISE_BLOCK_STEPS)
        d.noise_cursor[n] = 0
        veh.noise_refill_step = k + NOISE_BLOCK_STEPS

    def forced_step(self, n: int, dt: float) -> None:
        """The plant step of vehicle ``n`` under external forces or near the ground
        (:meth:`Plant.step`), in place; the state it started from is kept for the stop rule.
        A vehicle whose next step may touch the ground is flagged for the stop rule (its
        crash part); one that left the ground's reach returns to the batched step."""
        d, veh = self.data, self.vehicles[n]
        world = veh.world
        o = d.out[n]
        q, v = self.plant_state(n)
        self.start_state[n] = (q, v)
        inp = PlantInput(o[ps.O_SPEED:ps.O_SPEED + 4].copy(), o[ps.O_ARM:ps.O_ARM + 3].copy(),
                         world.external_forces, world.rotor_thrust_factor)
        plant = world.plant.plant
        try:
            self._check_command(n)
            if n in self.own:  # a plant of yours: what it returns is checked
                q_next, v_next = check_plant_step(plant.step(q, v, inp, dt), plant, len(q),
                                                  len(v))
            else:
                q_next, v_next = plant.step(q, v, inp, dt)
        except InterfaceError:  # a plant of yours broke its interface: not a divergence
            raise
        except QuadmanipError as exc:  # e.g. IntegrationError: stop with a diagnostic
            d.flags[n] = st.SCREEN_NON_FINITE
            self.forced_errors[n] = f"{type(exc).__name__}: {exc}"
            return
        s = veh.state_offset
        d.q[n, s:], d.v[n, s:] = q_next, v_next
        d.flags[n] = st.screen_one(d.q[n], d.v[n], d.ref_next[n], d.cos_tilt_min[n],
                                   d.max_distance_m[n], d.max_body_rate_rad_s[n])
        if d.flags[n] == st.SCREEN_NON_FINITE and n in self.own:
            self.forced_errors[n] = f"non-finite state from {type(plant).__qualname__}.step"
        contact = _contact(plant)
        if contact is not None and contact.may_touch(q_next, v_next, dt):
            self.near_ground.add(n)
            if d.flags[n] == st.SCREEN_OK:
                d.flags[n] = st.SCREEN_CHECK
        elif n in self.near_ground:
            self.near_ground.discard(n)
            if not world.external_forces and n not in self.own:  # yours: always its own step
                self.leaving.append(n)

    def _check_command(self, n: int) -> None:
        o = self.data.out[n]
        speed, arm = o[ps.O_SPEED:ps.O_SPEED + 4], o[ps.O_ARM:ps.O_ARM + 3]
        if not math.isfinite(o[ps.O_THRUST] + float(speed.sum()) + float(arm.sum())):
            raise IntegrationError(
                f"the controller's command is not finite (thrust {o[ps.O_THRUST]!r} N, rotor "
                f"speeds {speed.tolist()} rad/s, arm torques {arm.tolist()} N·m)")

    def start(self, n: int):
        """The state vehicle ``n`` started this step from (copies, the plant's layout)."""
        if n in self.start_state:
            q, v = self.start_state[n]
            return q.copy(), v.copy()
        w, s = self.data.work[n], self.vehicles[n].state_offset
        return w[ROW_Q, : self.nq - s].copy(), w[ROW_V, : self.nv - s].copy()

    def plant_state(self, n: int):
        """Vehicle ``n``'s state now in its plant's layout (copies; the rows hold the
        free-flyer state: :attr:`~.build.Vehicle.state_offset`)."""
        d, s = self.data, self.vehicles[n].state_offset
        return d.q[n, s:].copy(), d.v[n, s:].copy()

    def flagged(self, k_session: int, dt: float) -> None:
        """The stop rule on the vehicles the screen flagged after the session's step
        ``k_session`` (their new state is in ``data.q``, ``data.v``; each at its own step
        ``k``, time ``t`` [s])."""
        from ..stopping import stop_cause

        d = self.data
        for n in list(self.active):
            flag = d.flags[n]
            if flag == st.SCREEN_OK:
                continue
            k = k_session - int(d.k0[n])
            t = k * dt
            if flag == st.SCREEN_GROUND:  # a batched vehicle whose next step may touch
                self.near_ground.add(n)
                if n not in self.forced:
                    self.forced.append(n)
                self.groups_dirty = True
                continue
            veh = self.vehicles[n]
            q, v = self.start(n)
            if flag == st.SCREEN_NON_FINITE:  # as a step that raised: not recorded
                if k % veh.every == 0:
                    d.count[n] -= 1
                cause = self.forced_errors.pop(n, None)
                if cause is None:
                    try:
                        self._check_command(n)
                        o = d.out[n]
                        inp = PlantInput(o[ps.O_SPEED:ps.O_SPEED + 4].copy(),
                                         o[ps.O_ARM:ps.O_ARM + 3].copy(),
                                         veh.world.external_forces,
                                         veh.world.rotor_thrust_factor)
                        cause = "IntegrationError: " + veh.world.plant.plant._blow_up_message(
                            q, v, inp, dt, *self.plant_state(n))
                    except IntegrationError as exc:
                        cause = f"IntegrationError: {exc}"
                self.stop(n, DivergenceDiagnostic(t, cause, q, v), t, q, v)
                continue
            cause = stop_cause(veh.scenario, veh.series_layout, (k + 1) * dt,
                               *self.plant_state(n), d.ref_next[n], _contact(self.plants[n]))
            if cause is not None:
                self.stop(n, DivergenceDiagnostic((k + 1) * dt, cause, q, v), t, q, v)

    def stop(self, n: int, diagnostic, t_good: float, q, v) -> None:
        self.vehicles[n].stop(diagnostic, t_good, q, v)
        self.active.remove(n)
        if n in self.forced:
            self.forced.remove(n)
        self.near_ground.discard(n)
        self.own.discard(n)
        self.groups_dirty = True


class Session:
    """A run of ``vehicles`` (same ``dt_s``) that the caller steps: :meth:`step` takes one
    step of every vehicle still flying, on one clock; :meth:`close` ends the run and fills the
    vehicles' logs and final states. :func:`fly` is ``Session(...).run()``: stepping by hand
    gives the same trajectories to the bit (``tests/test_engine_session.py``).

    ``vehicles`` are built vehicles (:func:`~quadmanip.engine.build.build_vehicles`: the
    built-in controllers; :func:`~quadmanip.engine.outside.build_outside_vehicles`: Python
    controllers, your loops among them), one compiled step over all of them.
    ``on_sample(t_s, q)`` follows
    ``vehicles[0]``, every ``sample_period_s`` of simulated time; ``n_threads``: threads of
    ABA (and CRBA with the native library, :mod:`quadmanip.engine.native`);
    ``native_slot``: the first of that library's Pinocchio data its steps use (``n_threads``
    from it; sessions that fly at the same time in threads need slots of their own).

    Between steps, :attr:`k` is the index of the next step (its start time :attr:`t_s` [s]),
    :attr:`active` the indices (into ``vehicles``) of the vehicles still flying and
    :meth:`state` a vehicle's current ``(q, v)`` (copies; Pinocchio's layout: position in the
    world frame [m], quaternion xyzw, arm angles [rad]; base velocities in the base frame).

    Every vehicle keeps its own clock: :meth:`restart` puts a new built vehicle in the place
    of one (ended, stopped or still flying), and it takes its first step, at its time 0, at
    the session's next step, while the others fly on (how a vector environment resets one
    episode among many: :mod:`quadmanip.envs`). Its trajectory is that of the same vehicle
    flown alone (``tests/test_engine_session.py``).
    """

    def __init__(self, vehicles, *, n_threads: int = 1, on_sample=None,
                 sample_period_s: float = 1.0 / 30.0, native_slot: int = 0) -> None:
        vehicles = list(vehicles)
        if not vehicles:
            raise ValueError("a session needs at least one vehicle; got none")
        for i, veh in enumerate(vehicles):
            if not isinstance(veh, Vehicle):
                raise ValueError(f"vehicles[{i}] is {veh!r}; accepted: vehicles built by "
                                 f"quadmanip.engine.build_vehicles or build_outside_vehicles")
        designs = {veh.pool.params for veh in vehicles}
        if len(designs) != 1:
            raise ValueError(f"the vehicles of one session must be of one vehicle design "
                             f"(VehicleParams); got {len(designs)}")
        self.vehicles = vehicles
        self.built = vehicles  # vehicles[i] flies in row i of the engine's data
        dts = {veh.dt for veh in vehicles}
        if len(dts) != 1:
            raise ValueError(f"the vehicles of one run need one time step; got {sorted(dts)}")
        self.dt_s = float(dts.pop())
        self.n_steps_max = max(veh.n_steps for veh in vehicles)  # the session's last step + 1
        self._n_threads = n_threads
        self._on_sample = on_sample
        self._sample_period_s = float(sample_period_s)
        self._run = _Runner(self.built)
        self._run.slot = int(native_slot)
        if n_threads > 1 or native_slot > 0:
            native.reserve_threads(native_slot + n_threads)
        self.cancel = None
        """A ``threading.Event`` (or None): when set, :meth:`run` raises
        :class:`quadmanip.errors.Cancelled` at its next check (every 1000 steps)."""
        self._ends = sorted({veh.n_steps for veh in self.built})  # session steps of the ends
        self._next_sample_t = 0.0
        self.k = 0
        self.closed = False

    # ------------------------------------------------------------------ state
    @property
    def t_s(self) -> float:
        """Start time [s] of the next step (``k · dt_s``)."""
        return self.k * self.dt_s

    @property
    def active(self) -> list[int]:
        """Indices into ``vehicles`` of the vehicles still flying."""
        return sorted(self._run.active)

    @property
    def done(self) -> bool:
        """Whether no vehicle is flying any more (each reached its end or stopped)."""
        return not self._run.active

    def state(self, index: int) -> tuple[np.ndarray, np.ndarray]:
        """``(q, v)`` of ``vehicles[index]`` now (copies; its last state once it stopped)."""
        return self._run.plant_state(self.row(index))

    # ------------------------------------------------------------------ stepping
    def step(self) -> bool:
        """Take step :attr:`k` of every vehicle still flying; returns whether any still
        flies afterwards (False: the run is over, :meth:`close` it)."""
        if self.closed:
            raise RuntimeError("this session is closed; start a new one to fly again")
        if self.done or self.k >= self.n_steps_max:
            return False
        run, built, k = self._run, self.built, self.k
        dt = self.dt_s
        h, c = dt, 0.5 * dt
        t = k * dt
        on_sample = self._on_sample
        sample_due = on_sample is not None and t + 1e-12 >= self._next_sample_t
        if run.active:
            # on_sample follows vehicles[0], the engine data's row 0
            sample_row = 0 if sample_due and 0 in run.active else None
            _engine_step(run, built, k, h, c, self._n_threads, on_sample, sample_row)
            if sample_row is not None:
                self._next_sample_t += self._sample_period_s
        self.k = k = k + 1
        return self._after_step(k)

    def _after_step(self, k: int) -> bool:
        """End the vehicles whose last step was the session's step ``k - 1``; whether any
        still flies."""
        if k >= self.n_steps_max:  # every vehicle's last step is taken
            self._end_all()
            return False
        ends, run = self._ends, self._run
        if run is not None and ends and k >= ends[0]:  # vehicles whose last step was this one
            while ends and k >= ends[0]:
                ends.pop(0)
            k0, built = run.data.k0, self.built
            for n in list(run.active):
                if k >= built[n].n_steps + k0[n]:
                    self._end(n)
        return not self.done

    def _run_built(self, progress_bar) -> None:
        """:meth:`run`'s loop when every vehicle is built and nothing samples the flight:
        :meth:`step`'s work without its per-step checks (the same steps, to the bit)."""
        run, built, n_threads = self._run, self.built, self._n_threads
        h = self.dt_s
        c = 0.5 * h
        k, ends = self.k, self._ends
        going = bool(run.active) and k < self.n_steps_max
        status = np.zeros(2, dtype=np.int64)
        while going:
            if (run.native and k < run.next_python_step and not run.groups_dirty
                    and not run.forced and not run.rnea_rows and run.outside is None):
                # the steps up to the next that needs Python, in one compiled call
                k_stop = int(min(run.next_python_step, ends[0] if ends else self.n_steps_max,
                                 (k // 1000 + 1) * 1000))
                k = _native_steps(run, built, k, k_stop, h, c, n_threads, status)
            else:
                _engine_step(run, built, k, h, c, n_threads, None, None)
                k += 1
            self.k = k
            going = self._after_step(k) if not ends or k >= ends[0] else bool(run.active)
            if k % 1000 == 0:
                raise_if_stop_requested()  # a stop signal whose exception was swallowed
                if self.cancel is not None and self.cancel.is_set():
                    raise Cancelled("the run was cancelled (another shard of its batch failed "
                                    "or was interrupted)")
                if progress_bar is not None:
                    progress_bar.update(k - progress_bar.n)

    @property
    def data(self):
        """The engine's data (:class:`EngineData`: one row per built vehicle, in the order of
        ``vehicles``; a component that writes a row between steps, e.g. an environment's
        action into ``x``, does it here). Only the built vehicles have rows."""
        return self._run.data

    def row(self, index: int) -> int:
        """The engine data's row of ``vehicles[index]``."""
        return range(len(self.vehicles))[index]

    def restart(self, index: int, vehicle) -> None:
        """``vehicle`` (built with the same vehicle parameters and step as this session's:
        :meth:`quadmanip.engine.build.VehicleBuilder.build`) takes the place of
        ``vehicles[index]``, a built vehicle, and takes its own first step at the session's
        next step :attr:`k`. The vehicle it replaces is dropped, flying or not (take its log
        first, once it ended: :meth:`log_of`)."""
        if self.closed:
            raise RuntimeError("this session is closed; start a new one to fly again")
        n = self.row(index)
        if vehicle.dt != self.dt_s:
            raise ValueError(f"a vehicle of step {vehicle.dt} s cannot join a session of step "
                             f"{self.dt_s} s; accepted: the session's step")
        run = self._run
        run.restart(n, vehicle, self.k)
        self.vehicles[n] = vehicle
        end = self.k + vehicle.n_steps
        self.n_steps_max = max(self.n_steps_max, end)
        if end not in self._ends:
            bisect.insort(self._ends, end)

    def log_of(self, index: int):
        """The :class:`~quadmanip.results.SimulationResult` of ``vehicles[index]``, a built
        vehicle that ended (its scenario's end) or stopped (the stop rule), as
        :meth:`close` leaves it (wall time 0)."""
        n = self.row(index)
        if n in self._run.active:
            raise ValueError(f"vehicles[{index}] is still flying; accepted: a vehicle that "
                             f"ended or stopped (not in Session.active)")
        veh = self.built[n]
        veh.take_log(self._run.data, n)
        return veh.result(0.0)

    def _end(self, n: int) -> None:
        """Built vehicle ``n`` ends here: its final state is its current one."""
        run = self._run
        self.built[n].finish(*run.plant_state(n))
        run.active.remove(n)
        if n in run.forced:
            run.forced.remove(n)
        run.groups_dirty = True

    def _end_all(self) -> None:
        """Every vehicle still flying ends here, at its current state."""
        for n in list(self._run.active):
            self._end(n)

    def run(self, progress_bar=None) -> float:
        """Step to the end of every vehicle's scenario (or its stop), then :meth:`close`;
        returns the wall time [s] of the steps. ``progress_bar`` (tqdm) advances by steps."""
        wall_start = time.perf_counter()
        n_max = self.n_steps_max
        if self.closed:
            raise RuntimeError("this session is closed; start a new one to fly again")
        if self._on_sample is None:
            self._run_built(progress_bar)
        while self.step():
            k = self.k - 1
            if k % 1000 == 999:
                raise_if_stop_requested()  # a stop signal whose exception was swallowed
                if progress_bar is not None:
                    progress_bar.update(k + 1 - progress_bar.n)
        if progress_bar is not None:
            progress_bar.update(min(self.k, n_max) - progress_bar.n)
        wall = time.perf_counter() - wall_start
        self.close()
        return wall

    def close(self) -> None:
        """End the run: the vehicles still flying end here (their final state is the current
        one), and every built vehicle takes its log. Closing twice does nothing."""
        if self.closed:
            return
        self.closed = True
        self._end_all()
        for n, veh in enumerate(self.built):
            veh.take_log(self._run.data, n, copy=False)


def fly(vehicles, *, n_threads: int = 1, progress_bar=None, on_sample=None,
        sample_period_s: float = 1.0 / 30.0) -> float:
    """Step ``vehicles`` (same ``dt_s``) to the end of each scenario or to its stop; fills the
    vehicles' logs and final states; returns the wall time [s] (:class:`Session`, stepped to
    its end)."""
    session = Session(vehicles, n_threads=n_threads, on_sample=on_sample,
                      sample_period_s=sample_period_s)
    return session.run(progress_bar)


def _engine_step(run, built, k, h, c, n_threads, on_sample, sample_row,
                 crba=pin.crba, aba=pin.aba, parallel_aba=pin.abaInParallel) -> None:
    """The session's step ``k`` (``h`` [s] the step, ``c`` half of it) of the built vehicles;
    ``on_sample(t, q)`` of row ``sample_row`` (unless None) with the state the step starts
    from, at that vehicle's time ``t`` [s]. The ABA calls ``(single, parallel)`` of
    :meth:`_Runner.regroup` (``pin.aba`` per vehicle of a small group, ``pin.abaInParallel``
    per large one, into the arena's columns) are made here, not through a helper: a Python
    call per stage costs about 0.7 µs, a tenth of the four ABA at N = 1."""
    d = run.data
    if k >= run.next_python_step or run.groups_dirty:
        run.python_work(k)
    if run.rnea_rows:
        run.reaction_terms()
    if run.outside is not None:  # Python controllers' commands into their action rows
        run.outside.before_control(k, h)
    if run.native:
        switch = run.ns.native_before(d.F, d.I, run.H, run.n_crba, d.noise_rows, k, h,
                                      n_threads, run.slot)
        if run.outside is not None and run.outside.estimating:
            run.outside.after_control(k)
        _native_rest(run, built, k, h, c, n_threads, switch, on_sample, sample_row)
        return
    for c0, e0, c1, e1, q, m0, m1 in run.crba_rows:  # the controllers' inertia at 0 and 1 kg
        m0[:] = crba(c0, e0, q)
        m1[:] = crba(c1, e1, q)
    F, I = d.F, d.I
    if st.before_dynamics(F, I, d.noise_rows, k, h):
        run.switch_loads(built)
    if run.outside is not None and run.outside.estimating:
        run.outside.after_control(k)
    if sample_row is not None:
        on_sample((k - int(d.k0[sample_row])) * h, d.q[sample_row].copy())
    n_flagged = 0
    if run.n_rkmk4 or run.n_euler:  # the first stage of RKMK4; the one ABA of Euler
        single, parallel = run.aba_all
        for model, data, q, v, tau, a in single:
            a[:] = aba(model, data, q, v, tau)
        for pool, q, v, tau, a in parallel:
            parallel_aba(n_threads, pool, q, v, tau, a)
        if run.n_euler:
            n_flagged = st.euler_end(F, I, h)
    if run.n_rkmk4:
        single, parallel = run.aba_rkmk4
        for stage, coefficient in ((1, c), (2, c), (3, h)):  # the stages 2-4 of RKMK4
            st.stage_step(F, I, stage, coefficient)
            for model, data, q, v, tau, a in single:
                a[:] = aba(model, data, q, v, tau)
            for pool, q, v, tau, a in parallel:
                parallel_aba(n_threads, pool, q, v, tau, a)
        n_flagged += st.rkmk4_end(F, I, h)
    _after_dynamics(run, k, h, n_flagged)


def _native_rest(run, built, k, h, c, n_threads, switch, on_sample=None,
                 sample_row=None) -> None:
    """The session's step ``k`` after :func:`~.native_step.native_before` (its count of load
    switches ``switch``): the switches, the sample, then the compiled dynamics
    (:func:`~.native_step.native_dynamics`) and :func:`_after_dynamics`."""
    d = run.data
    if switch:
        run.switch_loads(built)
    if sample_row is not None:
        on_sample((k - int(d.k0[sample_row])) * h, d.q[sample_row].copy())
    _after_dynamics(run, k, h, run.ns.native_dynamics(d.F, d.I, run.H, h, c, n_threads,
                                                      run.slot, run.X, run.XN, run.P, run.W,
                                                      run.PF))


def _native_steps(run, built, k, k_stop, h, c, n_threads, status) -> int:
    """The session's steps ``k`` to ``k_stop - 1`` in one compiled call
    (:func:`~.native_step.native_steps`), with Python only at a step that needs it (a load
    switch, a flagged vehicle); returns the index of the next step."""
    ns, d = run.ns, run.data
    k = ns.native_steps(d.F, d.I, run.H, run.n_crba, d.noise_rows, k, k_stop, h, c, n_threads,
                        run.slot, status, run.X, run.XN, run.P, run.W, run.PF)
    if status[0] == ns.RUN_SWITCH:  # step k stopped before its dynamics: the rest of it
        _native_rest(run, built, k, h, c, n_threads, True)
        return k + 1
    if status[0] == ns.RUN_FLAGGED:  # step k - 1 flagged vehicles
        _after_dynamics(run, k - 1, h, int(status[1]))
    return k


def _after_dynamics(run, k, h, n_flagged) -> None:
    """The end of the session's step ``k`` after the batched dynamics: the forced
    vehicles' plant steps, the stop rule of the flagged ones (``n_flagged`` of the batched
    ones), a regroup when the groups changed."""
    d = run.data
    run.start_state.clear()  # this step's starts of the vehicles stepped by their plant
    if run.forced:
        for n in run.forced:
            run.forced_step(n, h)
            n_flagged += int(d.flags[n] != st.SCREEN_OK)
        if run.leaving:
            for n in run.leaving:
                if n in run.forced:
                    run.forced.remove(n)
            run.leaving.clear()
            run.groups_dirty = True
    if n_flagged:
        run.flagged(k, h)
    if run.groups_dirty and run.active:
        run.regroup()
