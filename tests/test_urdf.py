"""URDF generator: shipped file in sync, variants load, kinematics are the corrected eq. (11)."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pinocchio as pin
import pytest

from quadmanip import QuadManipModel, VehicleParams, urdf_string, write_urdf
from quadmanip.urdf import ARM_TIP_LINK, END_EFFECTOR_FRAME, default_urdf_path

N_CASES = 30


def _u(alpha: float, theta1: float) -> np.ndarray:
    """Unit vector of a link swung by ``alpha`` away from -z_b at azimuth ``theta1``."""
    return np.array(
        [np.sin(alpha) * np.cos(theta1), np.sin(alpha) * np.sin(theta1), -np.cos(alpha)]
    )


def corrected_positions(params: VehicleParams, angles: np.ndarray) -> dict[str, np.ndarray]:
    """ϱ2, ϱ3, ϱl of README, difference 4 (eq. 11 with the elbow offset), plus the pivot offset."""
    a = params.arm
    t1, t2, t3 = angles
    offset = np.asarray(a.pivot_offset_m)
    return {
        "rho1": offset.copy(),
        "rho2": offset + a.link2_com_m * _u(t2, t1),
        "rho3": offset + a.link2_length_m * _u(t2, t1) + a.link3_com_m * _u(t2 + t3, t1),
        "rhol": offset + a.link2_length_m * _u(t2, t1) + a.link3_length_m * _u(t2 + t3, t1),
    }


def paper_eq11_positions(params: VehicleParams, angles: np.ndarray) -> dict[str, np.ndarray]:
    """ϱ3 and ϱl exactly as printed in eq. (11) (pivot at O)."""
    a = params.arm
    t1, t2, t3 = angles
    return {
        "rho3": (a.link2_length_m + a.link3_com_m) * _u(t2 + t3, t1),
        "rhol": (a.link2_length_m + a.link3_length_m) * _u(t2 + t3, t1),
    }


def _variant() -> VehicleParams:
    p = VehicleParams()
    arm = replace(
        p.arm,
        link2_length_m=0.10,
        link2_com_m=0.04,
        link3_length_m=0.08,
        link3_com_m=0.05,
        link2_mass_kg=0.05,
        link3_mass_kg=0.035,
        pivot_offset_m=(0.01, -0.02, -0.03),
    )
    return replace(p, arm=arm, load=replace(p.load, mass_kg=0.2), name="variant")


def _link_com_base(model: QuadManipModel, angles: np.ndarray, joint_id: int) -> np.ndarray:
    """CoM of the body of one Pinocchio joint, in the base frame (base at identity)."""
    q = pin.neutral(model.model)
    q[model.layout.arm_q] = angles
    pin.forwardKinematics(model.model, model.data, q)
    return model.data.oMi[joint_id].act(model.model.inertias[joint_id].lever)


def test_shipped_urdf_matches_generator():
    assert default_urdf_path().read_text() == urdf_string(VehicleParams()), (
        "urdf/quadmanip.urdf is out of date: regenerate it with `python -m quadmanip.urdf`"
    )


def test_written_variant_loads_with_its_masses(tmp_path):
    params = _variant()
    path = write_urdf(tmp_path / "variant.urdf", params)
    model = QuadManipModel.from_urdf(path)
    assert model.total_mass_kg == pytest.approx(params.total_mass_kg, rel=1e-14)
    assert model.load_mass_kg == pytest.approx(0.2, rel=1e-14)
    assert model.model.nq == 10 and model.model.nv == 9
    for angles in ([0.0, 0.0, 0.0], [0.4, -1.1, 0.7], [2.0, 0.5, -1.5]):
        np.testing.assert_allclose(
            model.frame_position_base(np.array(angles), END_EFFECTOR_FRAME),
            corrected_positions(params, np.array(angles))["rhol"],
            atol=1e-14,
        )


@pytest.mark.parametrize("params", [VehicleParams(), _variant()], ids=["default", "variant"])
def test_forward_kinematics_match_corrected_arm_kinematics(params, rng):
    model = QuadManipModel.from_params(params)
    ids = model.layout.arm_joint_ids
    a, ml = params.arm, params.load.mass_kg
    for _ in range(N_CASES):
        angles = rng.uniform(-np.pi, np.pi, 3)
        rho = corrected_positions(params, angles)
        np.testing.assert_allclose(
            model.frame_position_base(angles, END_EFFECTOR_FRAME), rho["rhol"], atol=1e-14
        )
        np.testing.assert_allclose(_link_com_base(model, angles, ids[0]), rho["rho1"], atol=1e-14)
        np.testing.assert_allclose(_link_com_base(model, angles, ids[1]), rho["rho2"], atol=1e-14)
        # Pinocchio merges the load (fixed joint) into the elbow body: its CoM is the mix.
        tip = (a.link3_mass_kg * rho["rho3"] + ml * rho["rhol"]) / (a.link3_mass_kg + ml)
        np.testing.assert_allclose(_link_com_base(model, angles, ids[2]), tip, atol=1e-14)
        s = (
            a.yaw_servo_mass_kg * rho["rho1"]
            + a.link2_mass_kg * rho["rho2"]
            + a.link3_mass_kg * rho["rho3"]
            + ml * rho["rhol"]
        )
        np.testing.assert_allclose(model.arm_first_moment(angles), s, atol=1e-15)


def test_link3_com_without_load(model, rng):
    model.set_load_mass(0.0)
    params = VehicleParams()
    for _ in range(N_CASES):
        angles = rng.uniform(-np.pi, np.pi, 3)
        rho3 = corrected_positions(params, angles)["rho3"]
        got = _link_com_base(model, angles, model.layout.arm_joint_ids[2])
        np.testing.assert_allclose(got, rho3, atol=1e-14)
    # The tip link frame sits at the elbow: ϱ(elbow) = l1 u(θ2).
    angles = np.array([0.4, 0.9, -0.3])
    np.testing.assert_allclose(
        model.frame_position_base(angles, ARM_TIP_LINK),
        params.arm.link2_length_m * _u(angles[1], angles[0]),
        atol=1e-15,
    )


def test_paper_eq11_wrong_with_elbow_bent_right_when_straight(model, rng):
    params = VehicleParams()
    for _ in range(N_CASES):
        angles = rng.uniform(-np.pi, np.pi, 3)
        if abs(angles[2]) < 0.2:
            continue
        paper = paper_eq11_positions(params, angles)
        assert (
            np.linalg.norm(model.frame_position_base(angles, END_EFFECTOR_FRAME) - paper["rhol"])
            > 1e-3
        ), "eq. (11) should misplace the load when the elbow is bent"
        # the straight-arm case: θ3 = 0, eq. (11) and Pinocchio agree
        straight = angles.copy()
        straight[2] = 0.0
        paper0 = paper_eq11_positions(params, straight)
        np.testing.assert_allclose(
            model.frame_position_base(straight, END_EFFECTOR_FRAME), paper0["rhol"], atol=1e-14
        )
        np.testing.assert_allclose(
            corrected_positions(params, straight)["rho3"], paper0["rho3"], atol=1e-15
        )
    # A concrete figure: elbow at 90°, shoulder at 0: eq. (11) puts the load 0.12 m to the
    # side, the arm really reaches 0.05 m sideways and 0.07 m down.
    angles = np.array([0.0, 0.0, np.pi / 2])
    np.testing.assert_allclose(
        model.frame_position_base(angles, END_EFFECTOR_FRAME), [0.05, 0.0, -0.07], atol=1e-15
    )
    np.testing.assert_allclose(
        paper_eq11_positions(params, angles)["rhol"], [0.12, 0.0, 0.0], atol=1e-15
    )


def test_positive_shoulder_swings_towards_plus_x(model):
    tip = model.frame_position_base(np.array([0.0, 0.3, 0.0]), END_EFFECTOR_FRAME)
    assert tip[0] > 0.0 and tip[2] < 0.0
    tip = model.frame_position_base(np.array([np.pi / 2, 0.3, 0.0]), END_EFFECTOR_FRAME)
    assert tip[1] > 0.0
