"""Flying on after a rotor fault (issue 16 item 4).

* The relaxed hover of Mueller & D'Andrea (ICRA 2014) with rotor 1 lost, for this vehicle:
  no rotor-3 thrust and no arm pose keeps the side rotors within their thrust, the roll–pitch
  rate within 2 rad/s and the cone of z_b within 15° (the survival rule's bounds).
* The arm alone (yaw held, no spin) cannot balance the lost rotor: the centre of mass would
  have to move d/2 towards rotor 3; the arm moves it 0.0204 m at most.
* ``fault_aware`` (told of the fault) rides out the 30 % fault of ``paper_rotor_fault`` with
  its heading held, the arm moves and the push after the fault included (slow).
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

import quadmanip as qm
from quadmanip.controllers import VARIANTS
from quadmanip.controllers.fault_tolerant import relaxed_hover_equilibrium
from quadmanip.model import QuadManipModel
from quadmanip.params import RotorParams
from quadmanip.scenario import Aerodynamics
from quadmanip.survival import survival

LOAD_KG = 0.110


def _vehicle(arm_deg):
    """Mass [kg], centre of mass (base frame) [m], inertia about it [kg·m²], load on."""
    model = QuadManipModel.from_params()
    model.set_load_mass(LOAD_KG)
    q = model.configuration(np.zeros(3), (1.0, 0.0, 0.0, 0.0), np.radians(arm_deg))
    data = model.model.createData()
    m = pin.crba(model.model, data, q)
    m = np.triu(m) + np.triu(m, 1).T
    mass = float(m[0, 0])
    com = pin.centerOfMass(model.model, data, q) - q[:3]
    inertia = m[3:6, 3:6] - mass * (com @ com * np.eye(3) - np.outer(com, com))
    return mass, com, inertia, model.gravity_m_s2


ARM_POSES_DEG = [(0, 0, 0), (0, 90, 0), (90, 90, 0), (180, 90, 0), (0, 45, 45)]


@pytest.mark.parametrize("arm_deg", ARM_POSES_DEG)
def test_no_relaxed_hover_within_the_survival_bounds(arm_deg):
    air = Aerodynamics.literature()
    rotors = RotorParams()
    mass, com, inertia, g = _vehicle(arm_deg)
    f_max = rotors.thrust_coefficient_N_s2 * rotors.max_speed_rad_s**2
    feasible = []
    for f3 in np.linspace(0.0, f_max, 30):
        e = relaxed_hover_equilibrium(rotors, inertia, mass, com[0], g, f3,
                                      air.yaw_drag_N_m_s_per_rad,
                                      air.rotor_drag_N_s2_per_m_rad)  # fmt: skip
        assert e.rate_body_rad_s[2] < 0.0  # the counter-clockwise pair wins: it spins clockwise
        if (np.all(e.rotor_fraction <= 1.0) and e.roll_pitch_rate_rad_s <= 2.0
                and e.cone_deg <= 15.0):  # fmt: skip
            feasible.append(f3)
    assert feasible == []


def test_best_relaxed_hover_numbers():
    """The best case: arm stretched towards rotor 3, side rotors at their largest thrust."""
    air = Aerodynamics.literature()
    rotors = RotorParams()
    mass, com, inertia, g = _vehicle((0, 90, 0))
    assert com[0] == pytest.approx(0.0204, abs=2e-4)
    f_max = rotors.thrust_coefficient_N_s2 * rotors.max_speed_rad_s**2
    e = relaxed_hover_equilibrium(rotors, inertia, mass, com[0], g, mass * g - 2 * f_max,
                                  air.yaw_drag_N_m_s_per_rad, air.rotor_drag_N_s2_per_m_rad)
    assert e.rotor_fraction[[1, 3]] == pytest.approx([1.0, 1.0])
    assert e.rate_body_rad_s[2] == pytest.approx(-13.5, abs=0.2)  # yaw-drag balance
    assert e.yaw_damping_N_m_s_per_rad == pytest.approx(7.44e-3, rel=0.01)
    assert e.roll_pitch_rate_rad_s == pytest.approx(4.0, abs=0.1)  # > 2 rad/s
    assert e.cone_deg > 15.0


def test_the_arm_alone_cannot_balance_a_lost_rotor():
    """Yaw held without a spin: rotors 1+3 and 2+4 must each give half the yaw torque, so
    rotor 3 carries W/2, more than its largest thrust, and its moment needs the centre of
    mass d/2 towards it; the arm's largest offset is 0.0204 m."""
    rotors = RotorParams()
    mass, _, _, g = _vehicle((0, 0, 0))
    f_max = rotors.thrust_coefficient_N_s2 * rotors.max_speed_rad_s**2
    assert mass * g / 2 > f_max  # 3.87 N > 2.88 N
    best = max(abs(_vehicle(pose)[1][0]) for pose in ARM_POSES_DEG)
    assert best == pytest.approx(0.0204, abs=2e-4)
    assert best < rotors.arm_length_m / 2  # 0.0705 m needed


def test_fault_aware_is_registered_and_does_not_spin():
    variant = VARIANTS["fault_aware"]
    assert not variant.spins
    assert variant.allocation == "attitude_first"
    assert "oracle" in variant.summary


@pytest.mark.slow
def test_fault_aware_rides_out_the_30_percent_fault():
    result = qm.simulate(qm.load_scenario("paper_rotor_fault").replace(controller="fault_aware"))
    verdict = survival(result)
    assert verdict.survived, verdict.detail
    t = result.t_s
    after = t >= 21.0  # the transient of the fault: 1 s
    err = np.linalg.norm(result.position_error_m(), axis=1)
    assert err[after].max() <= 1.0
    assert np.abs(result.angular_velocity_body_rad_s()[t >= 45.0, 2]).max() <= 0.5
