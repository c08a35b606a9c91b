"""Faults and stress cases, and the runner's divergence watch.

The built-in fault scenarios (checked as data in test_scenario.py) are run as short variants:
the vehicle starts at hover at the reference with the arm where the paper timeline has it
just before the fault, and the fault comes at 0.5 s. Their full 40 s runs are in
``tests/benchmarks/fault_table.py``. Physics checked: the linear momentum balance across a push
(the impulse reaches the plant where and how the scenario says), the rotor fault's torque
(rotor numbering), the sign of the climb after a load drop or grasp, and, for runs built to
diverge, that the runner stops with a finite diagnostic and a consistent result.
"""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest

import quadmanip as qm
from quadmanip import quaternion as quat
from quadmanip.cli import main as cli_main
from quadmanip.model import QuadManipModel
from quadmanip.plant import Plant
from quadmanip.results import SimulationResult
from quadmanip.scenario import (
    TIME_TOLERANCE_S,
    ArmTarget,
    InitialState,
    RotorFault,
    Scenario,
    load_scenario,
)
from quadmanip.simulation import ControllerConfig, simulate

T_FAULT_S = 0.5
"""Time of the fault in the short variants [s]."""


def short_variant(name: str, t_event_s: float, window_s: float = 3.0, **changes) -> Scenario:
    """Built-in scenario ``name`` cut to ``[t_event_s - T_FAULT_S, + window_s)``, started at
    hover at the reference with the arm at its target of that time, load known."""
    sc = load_scenario(name)
    lo = t_event_s - T_FAULT_S
    hi = lo + window_s

    def inside(t: float) -> bool:
        return lo + TIME_TOLERANCE_S < t < hi - TIME_TOLERANCE_S

    load = sc.load_mass_at(lo)
    fields = dict(
        name=f"{name}_short",
        duration_s=window_s,
        estimate_load=False,
        load_mass_true_kg=load,
        load_mass_estimate_initial_kg=load,
        initial=InitialState(
            position_world_m=tuple(sc.reference_at(lo).position_world_m),
            arm_angles_rad=tuple(sc.arm_target_at(lo)),
        ),
        arm_targets=tuple(
            dataclasses.replace(a, time_s=a.time_s - lo) for a in sc.arm_targets if inside(a.time_s)
        ),
        disturbances=tuple(
            dataclasses.replace(d, start_s=d.start_s - lo)
            for d in sc.disturbances
            if inside(d.start_s) and d.end_s <= hi
        ),
        rotor_faults=tuple(
            dataclasses.replace(f, time_s=max(f.time_s - lo, 0.0))
            for f in sc.rotor_faults
            if f.time_s < hi
        ),
        load_mass_changes=tuple(
            dataclasses.replace(c, time_s=c.time_s - lo)
            for c in sc.load_mass_changes
            if inside(c.time_s)
        ),
    )
    return sc.replace(**{**fields, **changes})


def _model_with_load(mass_kg: float) -> QuadManipModel:
    model = QuadManipModel.from_params()
    model.set_load_mass(mass_kg)
    return model


# --------------------------------------------------------------------- pushes and gusts
@pytest.mark.parametrize(
    ("name", "t_event_s", "frame", "force_world_N", "duration_s"),
    [
        ("paper_push_2N", 30.0, "end_effector", (2.0, 0.0, 0.0), 0.1),
        ("paper_gust", 32.0, "base_link", (0.0, 1.5, 0.0), 1.0),
    ],
)
def test_push_obeys_the_momentum_balance_and_is_survived(
    name, t_event_s, frame, force_world_N, duration_s
):
    # in still air: the balance below has no aerodynamic term (tests/test_aero.py checks those)
    sc = short_variant(name, t_event_s, window_s=T_FAULT_S + duration_s + 0.5).replace(
        aero=qm.scenario.Aerodynamics())
    (push,) = sc.disturbances
    assert push.frame == frame and push.force_world_N == force_world_N
    assert push.duration_s == duration_s and push.start_s == pytest.approx(T_FAULT_S)
    res = simulate(sc)
    assert res.diagnostic is None, res.diagnostic
    # Linear momentum of the whole vehicle across the push: Δp = F Δt + ∫ (u R e3 - mT g e3) dt.
    model = _model_with_load(sc.load_mass_true_kg)
    plant = Plant(model)
    dt = sc.dt_s
    k0 = round(push.start_s / dt)
    k1 = round(push.end_s / dt)
    p0 = plant.momentum_world(res.q[k0], res.v[k0])[:3]
    p1 = plant.momentum_world(res.q[k1], res.v[k1])[:3]
    thrust_dir = res.rotation_matrices()[k0 : k1 + 1, :, 2]
    thrust = res.thrust_applied_N[k0 : k1 + 1, None] * thrust_dir
    rotor_impulse = dt * (0.5 * thrust[0] + thrust[1:-1].sum(axis=0) + 0.5 * thrust[-1])
    gravity_impulse = np.array([0.0, 0.0, -model.total_mass_kg * model.gravity_m_s2]) * (
        (k1 - k0) * dt
    )
    impulse = np.array(force_world_N) * duration_s
    residual = (p1 - p0) - (impulse + rotor_impulse + gravity_impulse)
    message = (
        f"{name}: Δp = {p1 - p0} N·s, push impulse {impulse}, rotors {rotor_impulse}, "
        f"residual {residual}"
    )
    assert np.linalg.norm(residual) < 1e-3 * np.linalg.norm(impulse), message
    # without the push nothing moves: the impulse is the only horizontal input
    assert np.linalg.norm((p1 - p0)[:2]) > 0.5 * np.linalg.norm(impulse), message
    err = np.linalg.norm(res.position_error_m(), axis=1)
    assert err[k0] < 1e-6 and err.max() > 0.01, "the push must move the vehicle"


# ------------------------------------------------------------------------- rotor fault
def test_rotor_fault_takes_thrust_from_rotor_one_only():
    sc = short_variant("paper_rotor_fault", 20.0, window_s=1.0)
    (fault,) = sc.rotor_faults
    assert (fault.rotor, fault.thrust_factor) == (1, 0.7)
    res = simulate(sc)
    rotors = Plant(_model_with_load(0.0)).rotors
    b, k_drag, d = (
        rotors.thrust_coefficient_N_s2,
        rotors.drag_coefficient_Nm_s2,
        rotors.arm_length_m,
    )
    after = (res.t_s >= fault.time_s - TIME_TOLERANCE_S) & ~np.any(res.rotor_saturated, axis=1)
    before = res.t_s < fault.time_s - TIME_TOLERANCE_S
    assert after.sum() > 100 and before.sum() > 100
    s1_sq = res.rotor_speed_rad_s[:, 0] ** 2
    lost_thrust = 0.3 * b * s1_sq
    # rotor 1 sits at -x (README, difference 2): losing thrust there lowers the pitch torque
    # (r1 × f e3 = (0, d f, 0)) and, its drag sign being +, the yaw torque.
    np.testing.assert_allclose(
        res.thrust_cmd_N[after] - res.thrust_applied_N[after], lost_thrust[after], rtol=1e-9
    )
    np.testing.assert_allclose(
        res.torque_cmd_Nm[after, 1] - res.torque_applied_Nm[after, 1],
        d * lost_thrust[after],
        rtol=1e-9,
        atol=1e-12,
    )
    np.testing.assert_allclose(
        res.torque_cmd_Nm[after, 2] - res.torque_applied_Nm[after, 2],
        0.3 * k_drag * s1_sq[after],
        rtol=1e-9,
        atol=1e-12,
    )
    np.testing.assert_allclose(
        res.torque_applied_Nm[after, 0], res.torque_cmd_Nm[after, 0], rtol=1e-9, atol=1e-12
    )
    np.testing.assert_allclose(res.torque_applied_Nm[before], res.torque_cmd_Nm[before], atol=1e-12)


# ------------------------------------------------------------------ load drop and grasp
@pytest.mark.parametrize(("name", "sign"), [("paper_load_drop", +1.0), ("paper_load_grasp", -1.0)])
def test_load_change_with_the_arm_hanging_moves_z_the_right_way(name, sign):
    # arm hanging (no Γarm from the load): the change is a vertical force the z chain absorbs
    sc = short_variant(name, 22.0, window_s=3.0, initial=InitialState((0.0, 0.0, 1.0)))
    sc = sc.replace(arm_targets=())
    (change,) = sc.load_mass_changes
    assert change.time_s == pytest.approx(T_FAULT_S)
    res = simulate(sc)
    assert res.diagnostic is None, res.diagnostic
    on = res.t_s >= change.time_s - TIME_TOLERANCE_S
    np.testing.assert_array_equal(res.load_mass_true_kg[~on], sc.load_mass_true_kg)
    np.testing.assert_array_equal(res.load_mass_true_kg[on], change.mass_kg)
    ez = res.position_error_m()[:, 2]
    assert np.max(np.abs(ez[~on])) < 1e-9
    peak = ez[on][np.argmax(np.abs(ez[on]))]
    assert np.sign(peak) == sign and 0.01 < abs(peak) < 0.5, f"peak z error {peak:.4f} m"
    assert np.max(res.tilt_deg()) < 1.0


def test_load_drop_with_the_arm_horizontal_tumbles_the_paper_controller():
    # The controller keeps its estimate: Γ̂arm then carries the dropped load's 0.13 N·m,
    # more than the attitude loop's restoring torque (λρ ≈ 0.05 N·m): a legitimate failure.
    sc = short_variant("paper_load_drop", 22.0, window_s=2.0)
    assert sc.initial.arm_angles_rad == pytest.approx((np.pi / 2, np.pi / 2, 0.0))
    res = simulate(sc)
    assert res.diagnostic is not None and "tilt" in res.diagnostic.cause
    assert res.diagnostic.time_s > T_FAULT_S


# ------------------------------------------------------------------------ sensor noise
def test_noise_perturbs_but_stays_small():
    noisy = short_variant("paper_noise", 20.0, window_s=2.0)
    clean = noisy.replace(
        noise=dataclasses.replace(noisy.noise, attitude_std_rad=0.0, rate_std_rad_s=0.0)
    )
    assert noisy.noise.enabled and not clean.noise.enabled
    a, b = simulate(noisy), simulate(clean)
    assert a.diagnostic is None and b.diagnostic is None
    diff = np.abs(a.torque_cmd_Nm - b.torque_cmd_Nm)
    # rate noise 0.02 rad/s through λ ≈ 0.015-0.025 N·m·s/rad: torque noise ~3e-4 N·m
    assert 1e-4 < float(np.std(diff[:, 0])) < 2e-3
    pos = np.linalg.norm(a.position_world_m() - b.position_world_m(), axis=1)
    assert pos.max() < 0.02, f"noise moved the vehicle by {pos.max():.4f} m"


# ------------------------------------------------------------------- divergence watch
def _arm_move_at_half_second(**changes) -> Scenario:
    """3 s at hover with the load known; the arm swings horizontal at 0.5 s."""
    base = {
        "name": "arm_move",
        "duration_s": 3.0,
        "estimate_load": False,
        "load_mass_estimate_initial_kg": 0.110,
        "initial": InitialState(position_world_m=(0.0, 0.0, 1.0)),
        "arm_targets": (ArmTarget(0.5, (np.pi / 2, np.pi / 2, 0.0)),),
    }
    return Scenario(**{**base, **changes})


DIVERGING = {
    "no_gamma_arm_feedforward": (
        _arm_move_at_half_second(),
        ControllerConfig(gamma_arm_feedforward=False),
    ),
    "pivot_form_on_free_flyer": (_arm_move_at_half_second(gamma_arm_form="pivot"), None),
    "rotor_at_10_percent": (
        _arm_move_at_half_second(arm_targets=(), rotor_faults=(RotorFault(0.5, 1, 0.1),)),
        None,
    ),
}


@pytest.mark.parametrize("case", list(DIVERGING))
def test_runs_built_to_diverge_stop_with_a_finite_diagnostic(case):
    sc, config = DIVERGING[case]
    res = simulate(sc, config=config)
    diag = res.diagnostic
    assert diag is not None, f"{case} should diverge"
    assert 0.5 < diag.time_s < 2.5, f"{case}: stopped at {diag.time_s}"
    assert "tilt" in diag.cause and f"{diag.time_s:.6g}" in diag.cause
    assert np.all(np.isfinite(diag.last_good_q)) and np.all(np.isfinite(diag.last_good_v))
    # The tilt of z_b from world z, from the recorded quaternions (R e3 · e3 = 1 − 2(x² + y²)):
    # below the scenario's limit at every recorded sample, and the run stopped at the first
    # step over it (one more step of the last tilt rate crosses the limit).
    x, y = res.q[:, 3], res.q[:, 4]
    tilt_deg = np.degrees(np.arccos(np.clip(1.0 - 2.0 * (x * x + y * y), -1.0, 1.0)))
    assert np.all(tilt_deg <= sc.max_tilt_deg), f"{case}: max tilt {tilt_deg.max()}"
    step_deg = tilt_deg[-1] - tilt_deg[-2]
    assert 0.0 < step_deg and tilt_deg[-1] + 1.5 * step_deg > sc.max_tilt_deg, (case, tilt_deg[-3:])
    reported = float(diag.cause.split()[1])  # "tilt 90.04 deg > max_tilt_deg = 90 at ..."
    assert sc.max_tilt_deg < reported < tilt_deg[-1] + 1.5 * step_deg
    # the series end at the last good state, which is the final state
    np.testing.assert_array_equal(res.q[-1], diag.last_good_q)
    np.testing.assert_array_equal(res.final_q, diag.last_good_q)
    assert res.final_t_s == pytest.approx(diag.time_s - sc.dt_s)
    # only the recorded samples up to the last good state, all finite
    assert res.n_samples == round(diag.time_s / sc.dt_s)
    assert res.t_s[-1] == pytest.approx(res.final_t_s) and res.t_s[-1] < diag.time_s
    assert res.all_finite()
    np.testing.assert_array_equal(res.q[-1], diag.last_good_q)
    m = res.metrics()
    assert m["diverged"] is True and m["finite"] is True
    assert m["divergence_time_s"] == diag.time_s and m["divergence_cause"] == diag.cause
    assert m["sim_time_s"] == res.final_t_s


def test_the_same_move_with_the_paper_controller_does_not_diverge():
    res = simulate(_arm_move_at_half_second(duration_s=2.5))
    assert res.diagnostic is None and np.max(res.tilt_deg()) < 10.0


class _PlantThatBreaks:
    """A Plant whose state turns NaN after ``t_break_s`` (a numerical blow-up)."""

    def __init__(self, model: QuadManipModel, integrator: str, t_break_s: float) -> None:
        self._plant = Plant(model, integrator=integrator)
        self.model, self.rotors = model, self._plant.rotors
        self.t_s, self.t_break_s = 0.0, t_break_s

    def set_load_mass(self, mass_kg: float) -> None:
        self._plant.set_load_mass(mass_kg)

    def step(self, q, v, inp, dt_s):
        q_next, v_next = self._plant.step(q, v, inp, dt_s)
        self.t_s += dt_s
        if self.t_s > self.t_break_s:
            v_next = v_next.copy()
            v_next[0] = np.nan
        return q_next, v_next


def test_non_finite_state_is_caught_and_never_recorded():
    sc = _arm_move_at_half_second(duration_s=1.0)
    res = simulate(sc, plant_factory=lambda m, i: _PlantThatBreaks(m, i, 0.3005))
    assert res.diagnostic is not None and "non-finite" in res.diagnostic.cause
    # the step from t = 0.300 s gave NaN: as a step of Pinocchio's plant that raised, it
    # is not recorded and the run ends at its start, the last good state
    assert "_PlantThatBreaks.step" in res.diagnostic.cause
    assert res.diagnostic.time_s == pytest.approx(0.300)
    assert res.all_finite() and res.n_samples == 300
    assert np.array_equal(res.diagnostic.last_good_q, res.final_q)


# ------------------------------------------------------------------------ CLI on a failure
def test_cli_on_a_diverging_scenario_exits_1_and_writes_consistent_files(tmp_path, capsys):
    sc = _arm_move_at_half_second(arm_targets=(), rotor_faults=(RotorFault(0.5, 1, 0.1),))
    sc = sc.replace(name="rotor_10", duration_s=1.5)
    toml = tmp_path / "rotor_10.toml"
    toml.write_text(sc.to_toml())
    out = tmp_path / "out"
    argv = ["run", str(toml), "--out", str(out), "--no-progress", "--csv", "--save-period", "0"]
    code = cli_main(argv)
    captured = capsys.readouterr()
    assert code == 1
    assert "diverged at t =" in captured.err
    files = sorted(p.name for p in out.iterdir() if p.name != ".quadmanip-manifest.json")
    assert files == sorted(
        [
            "metrics.json",
            "trajectory.npz",
            "trajectory.csv",
            "fig3.png",
            "fig4.png",
            "animation.html",
        ]
    )
    metrics = json.loads((out / "metrics.json").read_text())
    assert json.loads(captured.out[: captured.out.index("\n}\n") + 3]) == metrics
    loaded = SimulationResult.load(out)
    assert loaded.diagnostic is not None and metrics["diverged"] is True
    assert metrics["divergence_time_s"] == loaded.diagnostic.time_s
    assert metrics["divergence_cause"] == loaded.diagnostic.cause
    assert metrics["sim_time_s"] == loaded.final_t_s and loaded.all_finite()
    rows = (out / "trajectory.csv").read_text().strip().splitlines()
    assert len(rows) == 1 + loaded.n_samples
    last = np.array(rows[-1].split(","), dtype=float)
    assert last[0] == pytest.approx(loaded.t_s[-1])
    assert abs(loaded.t_s[-1] - loaded.diagnostic.time_s) <= sc.dt_s + 1e-12
    assert loaded.scenario == sc
    tilt = quat.rotation_matrix(quat.wxyz_from_pinocchio_xyzw(loaded.final_q[3:7]))
    assert tilt[2, 2] > np.cos(np.radians(sc.max_tilt_deg))


def test_simultaneous_pushes_give_the_same_run_to_the_last_bit_every_time():
    """Several pushes on one joint at once are summed in the order they started, not in the
    order of their events' memory addresses: two flights of equal scenarios (distinct event
    objects) in one process are the same flight, bit for bit."""
    import numpy as np

    import quadmanip as qm
    from quadmanip.events import World
    from quadmanip.scenario import Disturbance

    world = World(None, None, 0.0)
    for key, name in ((30, "a"), (10, "b"), (20, "c")):
        world.add_force(key, name)
    world.remove_force(10)
    world.add_force(5, "d")
    assert world.external_forces == ("a", "c", "d")

    def flight():
        pushes = tuple(Disturbance(force_world_N=(0.3 * (i + 1), -0.2 * i, 0.1), start_s=0.3,
                                   duration_s=0.3, frame="load") for i in range(3))
        paper = qm.load_scenario("paper")
        return qm.simulate(paper.replace(duration_s=1.0, arm_targets=(), estimate_load=False,
                                         disturbances=pushes))

    runs = [flight() for _ in range(4)]
    for run in runs[1:]:
        assert np.array_equal(run.q, runs[0].q) and np.array_equal(run.v, runs[0].v)
    assert np.ptp(runs[0].q[:, 0]) > 1e-4  # the pushes moved it
