"""Gain certifier: passes the defaults, and each condition fails when broken on purpose."""

from __future__ import annotations

import numpy as np
import pytest

from quadmanip.cli import main
from quadmanip.control.attitude import AttitudeGains
from quadmanip.control.certifier import certify_gains, worst_gamma_arm
from quadmanip.control.position import AxisGains, PositionGains


@pytest.fixture(scope="module")
def default_certificate():
    from quadmanip import QuadManipModel

    return certify_gains(QuadManipModel.from_params())


def _fails(cert, prefix: str) -> bool:
    return any(r.condition.startswith(prefix) for r in cert.failures)


def test_defaults_pass_with_warnings(default_certificate):
    cert = default_certificate
    assert cert.passed, cert.table()
    # README, difference 7: at hover the rotors cannot deliver M_i2: warnings, not failures.
    assert any("rotor authority" in r.condition for r in cert.warnings)
    assert "PASSED" in cert.table()


def test_delta_matches_the_extended_arm(model):
    """Worst |Γarm_1,2| is the horizontal, extended arm: (u/mT) |S| with S from Pinocchio."""
    model.set_load_mass(0.11)
    s = model.arm_first_moment(np.array([0.0, np.pi / 2, 0.0]))
    expected = 11.5 / model.total_mass_kg * np.linalg.norm(s)
    delta = worst_gamma_arm(model, 0.11, 11.5)
    assert delta[0] == pytest.approx(expected, rel=1e-6)
    assert delta[1] == pytest.approx(expected, rel=1e-6)
    assert delta[2] == 0.0  # free-flight form: thrust along e3 has no yaw moment


@pytest.mark.parametrize(
    ("kwargs", "condition"),
    [
        ({"attitude_gains": AttitudeGains(rho=(10 / 3, 3.0, 2.0))}, "common kappa"),
        ({"attitude_gains": AttitudeGains(inner_limit_Nm=(0.14, 0.15, 0.15))}, "M_i1 >= 3"),
        ({"load_mass_range_kg": (0.0, 0.2)}, "delta_i < M_i2 - M_i1"),
        ({"position_gains": PositionGains(x=AxisGains(0.6, 0.35, 0.3, 2.0))}, "a1 > a2 + a3"),
        ({"position_gains": PositionGains(y=AxisGains(0.8, 0.3, 0.35, 2.0))}, "a2 > a3"),
        (
            {"position_gains": PositionGains(z=AxisGains(2.1, 1.05, 1.0, 5.0))},
            "integral capacity: vs a3 > g m_l,max / m0",
        ),
        ({"gamma_arm_form": "pivot"}, "delta_i < M_i2 - M_i1"),
    ],
)
def test_each_condition_fails_when_broken(model, kwargs, condition):
    cert = certify_gains(model, **kwargs)
    assert not cert.passed
    assert _fails(cert, condition), cert.table()


def test_cli(tmp_path, capsys):
    assert main(["check-gains"]) == 0
    assert "PASSED" in capsys.readouterr().out
    bad = tmp_path / "gains.toml"
    bad.write_text("[attitude]\ninner_limit_Nm = [0.1, 0.15, 0.15]\n")
    assert main(["check-gains", "--params", str(bad)]) == 1
    err = capsys.readouterr().err
    assert "M_i1 >= 3 lambda_i rho_i" in err and "value=0.1" in err and "margin=-0.05" in err
    unknown = tmp_path / "unknown.toml"
    unknown.write_text("[position.z]\na4 = 1.0\n")
    assert main(["check-gains", "--params", str(unknown)]) == 2
    err = capsys.readouterr().err.strip()
    assert "'a4'" in err and "a1, a2, a3, accel_limit_m_s2" in err and "\n" not in err
    with pytest.raises(SystemExit) as exc:
        main(["check-gains", "--load-range", "0"])
    assert exc.value.code == 2
    assert len(capsys.readouterr().err.strip().splitlines()) == 1


def test_table_separates_required_conditions_from_advisory_rows(default_certificate):
    """Every row above the advisory heading is a condition that must hold (and does, since
    the certificate passes); every row below is advisory; no number prints as -0."""
    import re

    text = default_certificate.table()
    lines = text.splitlines()
    assert lines[0].startswith("Required conditions") and "must hold" in lines[0]
    split = next(i for i, line in enumerate(lines) if line.startswith("Advisory"))
    required = [line for line in lines[:split] if line.endswith(("holds", "FAILS"))]
    advisory = [line for line in lines[split:] if line.endswith(("ok", "exceeded"))]
    assert len(required) == sum(r.required for r in default_certificate.rows)
    assert len(advisory) == sum(not r.required for r in default_certificate.rows)
    assert all(line.endswith("holds") for line in required)
    assert all(float(line.split()[-2]) >= 0 for line in required)  # margins above: none < 0
    assert all(float(line.split()[-2]) < 0 for line in advisory if line.endswith("exceeded"))
    assert re.search(r"(^|\s)-0(\s|$)", text) is None, text
    assert "rotor authority" in "\n".join(advisory) and "rotor authority" not in "\n".join(
        required
    )
    assert lines[-1] == (
        f"certificate: PASSED (all {len(required)} required conditions hold; "
        f"{len(default_certificate.warnings)} of {len(advisory)} advisory rows exceeded)"
    )


def test_the_shipped_paper_gains_file_is_the_default_and_both_commands_take_gains(
    tmp_path, capsys
):
    import inspect

    from quadmanip.cli import build_parser, builtin_gains_path, load_gains_toml

    try:
        import tomllib
    except ModuleNotFoundError:  # pragma: no cover - Python 3.10
        import tomli as tomllib

    path = builtin_gains_path("paper")
    assert path.is_file() and path.parent.name == "gains"
    package_data = tomllib.loads((path.parents[2] / "pyproject.toml").read_text())["tool"][
        "setuptools"
    ]["package-data"]["quadmanip"]
    assert "gains/*.toml" in package_data  # shipped in the wheel
    gains = load_gains_toml(path)
    assert gains.attitude == AttitudeGains() and gains.position == PositionGains()
    defaults = inspect.signature(certify_gains).parameters
    assert gains.certifier == {k: defaults[k].default for k in gains.certifier}
    assert set(gains.certifier) == {"load_mass_range_kg", "thrust_max_N", "gamma_arm_form"}
    assert load_gains_toml("paper").attitude == gains.attitude  # `--gains paper`

    assert main(["check-gains", "--gains", "paper"]) == 0
    by_name = capsys.readouterr().out
    assert main(["check-gains", "--params", str(path)]) == 0  # older name, still accepted
    assert capsys.readouterr().out == by_name
    parser = build_parser()
    for command in ("run", "check-gains"):
        with pytest.raises(SystemExit):
            parser.parse_args([command, "--help"])
        helptext = capsys.readouterr().out
        assert "--gains" in helptext and "--params" not in helptext


def test_the_thrust_sign_row_reads_rbar_z_below_g():
    """``u > 0: rbar_z < g``: the value is r̄_z [m/s²] (7 for the paper), the bound g."""
    from quadmanip import QuadManipModel

    cert = certify_gains(QuadManipModel.from_params())
    (row,) = [r for r in cert.rows if r.condition == "u > 0: rbar_z < g"]
    assert (row.value, row.bound) == (7.0, 9.81) and row.margin == pytest.approx(2.81)
    assert row.holds
