"""Gains files: the schema of ``quadmanip/gains/paper.toml`` (the paper's gains) and its one
reader, used by every command that takes ``--gains`` (:mod:`quadmanip.cli`) and by the
sweeps' ``[gains]`` tables (:mod:`quadmanip.sweep`).
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from ._cli_base import _read_toml, _UsageError
from .errors import QuadmanipError

__all__ = [
    "load_gains_toml",
    "GainsFile",
    "builtin_gains_path",
    "resolve_gains_path",
    "config_from_gains_file",
    "gains_tables",
    "config_from_gains_tables",
]

_ATTITUDE_KEYS = {
    "lambda": "lambda_",
    "rho": "rho",
    "inner_limit_Nm": "inner_limit_Nm",
    "outer_limit_Nm": "outer_limit_Nm",
}
_AXIS_KEYS = ("a1", "a2", "a3", "accel_limit_m_s2")
_CERTIFIER_KEYS = ("load_mass_range_kg", "thrust_max_N", "gamma_arm_form")
_BUILTIN_GAINS = ("paper",)


def _check_keys(table: dict, accepted: Sequence[str], where: str) -> None:
    for key in table:
        if key not in accepted:
            raise _UsageError(
                f"unknown key {key!r} in [{where}]; accepted keys: {', '.join(accepted)}"
            )


def _is_number(x: Any) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool)


def _number(value: Any, where: str) -> float:
    if not _is_number(value):
        raise _UsageError(f"{where} must be a number; got {value!r}")
    return float(value)


def _numbers(value: Any, size: int, where: str) -> tuple[float, ...]:
    if not (isinstance(value, list) and len(value) == size and all(map(_is_number, value))):
        raise _UsageError(f"{where} must be a list of {size} numbers; got {value!r}")
    return tuple(float(x) for x in value)


def _text(value: Any, where: str) -> str:
    if not isinstance(value, str):
        raise _UsageError(f"{where} must be a string; got {value!r}")
    return value


class GainsFile:
    """Gains and certifier settings read from a TOML file (see :func:`load_gains_toml`)."""

    def __init__(self, attitude, position, certifier: dict) -> None:
        self.attitude = attitude
        self.position = position
        self.certifier = certifier


def builtin_gains_path(name: str) -> Path:
    """Path of a gains file shipped with quadmanip (``"paper"``: the paper's gains)."""
    from importlib import resources

    if name not in _BUILTIN_GAINS:
        raise _UsageError(f"no built-in gains {name!r}; built-in: {', '.join(_BUILTIN_GAINS)}")
    return Path(str(resources.files("quadmanip") / "gains" / f"{name}.toml"))


def resolve_gains_path(path: str | Path) -> tuple[Path, str]:
    """The file ``--gains`` names, and how it was chosen: a bare built-in name (``paper``)
    is always the built-in set, even when a local file of that name exists (then the text
    says so: pass ``./paper`` for the local file)."""
    text = str(path)
    if text in _BUILTIN_GAINS:
        chosen = builtin_gains_path(text)
        note = f"the built-in {text!r} gains ({chosen})"
        if Path(text).exists():
            note += f"; the local file {text!r} is not used (pass ./{text} to use it)"
        return chosen, note
    return Path(path), str(path)


def load_gains_toml(path: str | Path) -> GainsFile:
    """Read a gains file (schema: ``quadmanip/gains/paper.toml``, the paper's gains).

    Tables ``[attitude]`` (``lambda``, ``rho``, ``inner_limit_Nm``, ``outer_limit_Nm``: 3
    numbers each, roll/pitch/yaw), ``[position]`` (``form``; ``[position.x|y|z]`` with
    numbers ``a1``, ``a2``, ``a3``, ``accel_limit_m_s2``) and ``[certifier]``
    (``load_mass_range_kg = [min, max]``, ``thrust_max_N``, ``gamma_arm_form``). Missing keys
    keep the defaults; an unknown key, a value of the wrong type or shape, a non-UTF-8 file or
    a duplicated key raise a :class:`QuadmanipError` naming the key and what is accepted.
    ``path`` may also be the name of a built-in gains file (``"paper"``).
    """
    path, _ = resolve_gains_path(path)
    data = _read_toml(path, "gains file")
    try:
        return _gains_from_table(data)
    except _UsageError as exc:
        raise _UsageError(f"gains file {str(path)!r}: {exc}") from None


def _gains_from_table(data: dict) -> GainsFile:
    from dataclasses import replace

    from .control.attitude import AttitudeGains
    from .control.position import PositionGains

    _check_keys(data, ("attitude", "position", "certifier"), "top level")
    for name, table in data.items():
        if not isinstance(table, dict):
            raise _UsageError(f"{name!r} must be a table ([{name}]); got {table!r}")
    att_table = data.get("attitude", {})
    _check_keys(att_table, tuple(_ATTITUDE_KEYS), "attitude")
    attitude = AttitudeGains(
        **{_ATTITUDE_KEYS[k]: _numbers(v, 3, f"[attitude] {k}") for k, v in att_table.items()}
    )
    pos_table = dict(data.get("position", {}))
    _check_keys(pos_table, ("form", "x", "y", "z"), "position")
    position = PositionGains()
    axes = {}
    for ax in ("x", "y", "z"):
        sub = pos_table.pop(ax, {})
        if not isinstance(sub, dict):
            raise _UsageError(f"position.{ax} must be a table ([position.{ax}]); got {sub!r}")
        _check_keys(sub, _AXIS_KEYS, f"position.{ax}")
        values = {k: _number(v, f"[position.{ax}] {k}") for k, v in sub.items()}
        axes[ax] = replace(getattr(position, ax), **values)
    form = _text(pos_table.get("form", position.form), "[position] form")
    position = PositionGains(**axes, form=form)
    cert = dict(data.get("certifier", {}))
    _check_keys(cert, _CERTIFIER_KEYS, "certifier")
    if "load_mass_range_kg" in cert:
        cert["load_mass_range_kg"] = _numbers(
            cert["load_mass_range_kg"], 2, "[certifier] load_mass_range_kg ([min, max] in kg)"
        )
    if "thrust_max_N" in cert:
        cert["thrust_max_N"] = _number(cert["thrust_max_N"], "[certifier] thrust_max_N")
    if "gamma_arm_form" in cert:
        cert["gamma_arm_form"] = _text(cert["gamma_arm_form"], "[certifier] gamma_arm_form")
    return GainsFile(attitude, position, cert)


def config_from_gains_file(path: Path, config_type):
    """A controller configuration from a gains file; prints whether Theorem 3.2 certifies it
    (an uncertified set still runs: it is the user's experiment). The file's
    ``[certifier] load_mass_range_kg`` is the certified load range only when the certificate
    passes (as ``quadmanip check-gains --gains FILE``); otherwise nothing is certified and
    the run flies any load, uncertified."""
    from .control.certifier import DEFAULT_LOAD_RANGE_KG, certify_gains
    from .model import QuadManipModel

    gains = load_gains_toml(path)
    load_range = tuple(gains.certifier.get("load_mass_range_kg", DEFAULT_LOAD_RANGE_KG))
    settings = {k: v for k, v in gains.certifier.items() if k != "load_mass_range_kg"}
    cert = certify_gains(
        QuadManipModel.from_params(),
        gains.attitude,
        gains.position,
        load_mass_range_kg=load_range,
        **settings,
    )
    source = resolve_gains_path(path)[1]
    loads = f"loads {load_range[0]:g}-{load_range[1]:g} kg"
    if cert.passed:
        print(f"gains from {source}: certified for {loads}")
    else:
        print(
            f"gains from {source}: NOT certified for {loads} ({len(cert.failures)} required "
            f"condition(s) fail: see quadmanip check-gains --gains {path}); flying "
            "uncertified, any load"
        )
    return config_type(
        attitude=gains.attitude,
        position=gains.position,
        certified_load_range_kg=load_range if cert.passed else None,
    )


# ------------------------------------------------------------------ a sweep's [gains] tables
def gains_tables(config) -> dict[str, Any]:
    """The gains of a controller configuration (a
    :class:`~quadmanip.simulation.ControllerConfig`) as a gains file's ``[attitude]`` and
    ``[position]`` tables."""
    att = config.attitude
    pos = config.position
    return {
        "attitude": {k: list(getattr(att, f)) for k, f in _ATTITUDE_KEYS.items()},
        "position": {
            "form": pos.form,
            **{ax: {k: getattr(getattr(pos, ax), k) for k in _AXIS_KEYS} for ax in "xyz"},
        },
    }


def _is_numeric(value: Any) -> bool:
    if isinstance(value, (list, tuple)):
        return all(_is_numeric(v) for v in value)
    return isinstance(value, (int, float, np.integer, np.floating, bool, np.bool_))


def config_from_gains_tables(
    gains: Mapping[str, Any],
    load_range: tuple[float, float] | None,
    where: str,
    error: type[Exception],
):
    """A :class:`~quadmanip.simulation.ControllerConfig` from ``[attitude]`` and
    ``[position]`` tables (as :func:`gains_tables` gives them; missing keys keep the
    defaults) certified for ``load_range`` [kg]; a bad table raises ``error`` naming
    ``where`` and the key."""
    from .control.attitude import AttitudeGains
    from .control.position import AxisGains, PositionGains
    from .simulation import ControllerConfig

    def check(table: Any, accepted: Iterable[str], name: str) -> dict:
        if not isinstance(table, Mapping):
            raise error(f"{where}: [{name}] must be a table; got {table!r}")
        for key in table:
            if key not in accepted:
                raise error(
                    f"{where}: unknown key {key!r} in [{name}]; accepted: {', '.join(accepted)}"
                )
        return dict(table)

    top = check(gains, ("attitude", "position"), "gains")
    att = check(top.get("attitude", {}), tuple(_ATTITUDE_KEYS), "gains.attitude")
    pos = check(top.get("position", {}), ("form", "x", "y", "z"), "gains.position")
    for key, value in att.items():
        ok = isinstance(value, (list, tuple)) and len(value) == 3
        if not ok or not all(_is_numeric(x) and not isinstance(x, bool) for x in value):
            raise error(
                f"{where}: gains.attitude.{key} = {value!r} is not accepted; expected 3 numbers "
                "(roll, pitch, yaw)"
            )
    try:
        attitude = AttitudeGains(**{_ATTITUDE_KEYS[k]: tuple(v) for k, v in att.items()})
        axes = {}
        for ax in "xyz":
            sub = check(pos.get(ax, {}), _AXIS_KEYS, f"gains.position.{ax}")
            axes[ax] = AxisGains(**sub)
        position = PositionGains(**axes, form=pos.get("form", "nested"))
        return ControllerConfig(attitude, position, certified_load_range_kg=load_range)
    except (TypeError, ValueError) as exc:
        if isinstance(exc, QuadmanipError):
            raise error(f"{where}: {exc}") from None
        raise error(f"{where}: bad gain value: {exc}") from None
