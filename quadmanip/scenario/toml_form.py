"""A scenario as TOML keys and back: ``to_dict``, ``from_dict`` and ``to_toml`` (a base class of
:class:`~quadmanip.scenario.Scenario`), the ``_deg`` forms of ``_rad`` keys, the refusal of
unknown keys and the building of each table and event from its keys.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping, Sequence
from dataclasses import MISSING, asdict, fields
from pathlib import Path
from typing import Any

from ..errors import ScenarioError
from ..scenario_bounds import _fail, _number
from .bases import _from_dict_chain
from .dated_events import _EVENT_FIELDS
from .tables import _TABLE_FIELDS


class _TomlForm:
    """The TOML form of :class:`~quadmanip.scenario.Scenario` (a base class of it: it reads the
    scenario's fields and holds no data)."""

    __slots__ = ()

    def to_dict(self) -> dict[str, Any]:
        """Plain dict (lists, floats, strings) with the TOML keys; ``from_dict`` inverts it."""
        out: dict[str, Any] = {}
        for f in fields(self):
            value = getattr(self, f.name)
            if f.name in _TABLE_FIELDS:  # (a None is a key left to its default)
                out[f.name] = {k: v for k, v in _plain(asdict(value)).items() if v is not None}
            elif f.name in _EVENT_FIELDS:
                out[f.name] = [_plain(asdict(e)) for e in value]
            else:
                out[f.name] = _plain(value)
        return out

    @classmethod
    def from_dict(
        cls,
        data: Mapping[str, Any],
        where: str = "scenario",
        base_dir: str | Path | None = None,
    ) -> Any:
        """Build and validate from a dict with the TOML keys (``_deg`` forms accepted).

        A ``base`` key names a built-in scenario, or the path of a TOML scenario file
        (relative to ``base_dir``, default the current folder), whose keys this dict
        overrides. A base may have its own base; a chain that comes back to a scenario
        already in it is refused with the chain.
        """
        if base_dir is not None and not isinstance(base_dir, (str, Path)):
            raise _fail(f"{where} base_dir", base_dir, "a folder path (str or Path) or None")
        folder = Path.cwd() if base_dir is None else Path(base_dir)
        return _from_dict_chain(cls, data, where, folder, ())

    @classmethod
    def _build_merged(cls, data: Mapping[str, Any], where: str, base: Any):
        """Validate ``data`` (no ``base`` key) over the keys of ``base`` (if any)."""
        accepted = [f.name for f in fields(cls)]
        top = _normalise_keys(data, accepted, where)
        if base is not None:
            merged = base.to_dict()
            for key, value in top.items():
                if key in _TABLE_FIELDS and isinstance(value, Mapping):
                    sub_accepted = [f.name for f in fields(_TABLE_FIELDS[key])]
                    value = {
                        **merged[key],
                        **_normalise_keys(value, sub_accepted, f"{where}.{key}"),
                    }
                merged[key] = value
            top = merged
        kwargs: dict[str, Any] = {}
        for key, value in top.items():
            if key in _TABLE_FIELDS:
                kwargs[key] = _build(_TABLE_FIELDS[key], value, f"{where}.{key}")
            elif key in _EVENT_FIELDS:
                if not isinstance(value, Sequence) or isinstance(value, (str, bytes)):
                    raise _fail(f"{where}.{key}", value, "an array of tables ([[...]] in TOML)")
                kwargs[key] = tuple(
                    _build(_EVENT_FIELDS[key], item, f"{where}.{key}[{i}]")
                    for i, item in enumerate(value)
                )
            elif isinstance(value, list):
                kwargs[key] = tuple(value)
            else:
                kwargs[key] = value
        return cls(**kwargs)

    def to_toml(self) -> str:
        """TOML text that :func:`load_scenario` (or ``from_dict(tomllib.loads(...))``) reads
        back to an equal scenario."""
        d = self.to_dict()
        lines = [f"# quadmanip scenario {self.name!r}"]
        for key, value in d.items():
            if key not in _TABLE_FIELDS and key not in _EVENT_FIELDS:
                lines.append(f"{key} = {_toml_value(value)}")
        for key in _TABLE_FIELDS:
            lines += ["", f"[{key}]"] + [f"{k} = {_toml_value(v)}" for k, v in d[key].items()]
        for key in _EVENT_FIELDS:
            for item in d[key]:
                lines += ["", f"[[{key}]]"] + [f"{k} = {_toml_value(v)}" for k, v in item.items()]
        return "\n".join(lines) + "\n"


def _plain(value: Any) -> Any:
    if isinstance(value, Mapping):
        return {k: _plain(v) for k, v in value.items()}
    if isinstance(value, (tuple, list)):
        return [_plain(v) for v in value]
    return value


def _toml_value(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        return repr(value)
    if isinstance(value, str):
        return json.dumps(value, ensure_ascii=False)
    if isinstance(value, list):
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    raise ScenarioError(f"cannot write {value!r} ({type(value).__name__}) to TOML")


_UNIT_ALTERNATIVES = (
    ("_deg_s", "_rad_s", math.radians),
    ("_deg", "_rad", math.radians),
    ("_rad", "_deg", math.degrees),
)


def _convert(value: Any, func, where: str) -> Any:
    if isinstance(value, list):
        return [_convert(v, func, f"{where}[{i}]") for i, v in enumerate(value)]
    return func(_number(where, value))


def _normalise_keys(data: Mapping[str, Any], accepted: list[str], where: str) -> dict[str, Any]:
    """Map ``_deg`` keys to their ``_rad`` field (and back), refuse unknown keys."""
    out: dict[str, Any] = {}
    origin: dict[str, str] = {}
    for key, value in data.items():
        target, conv = key, None
        if key not in accepted:
            for given, wanted, func in _UNIT_ALTERNATIVES:
                if key.endswith(given) and key[: -len(given)] + wanted in accepted:
                    target, conv = key[: -len(given)] + wanted, func
                    break
            else:
                hints = [a for a in accepted if a.startswith(f"{key}_")]
                hint = f"; did you mean {hints[0]!r}? (key names carry their unit)" if hints else ""
                raise ScenarioError(
                    f"unknown key {key!r} in {where}{hint}; accepted keys: {accepted} "
                    "(and *_deg in place of *_rad)"
                )
        if target in out:
            raise ScenarioError(
                f"{where} gives both {origin[target]!r} and {key!r} (= {value!r}); "
                "expected exactly one of them"
            )
        out[target] = _convert(value, conv, f"{where}.{key}") if conv else value
        origin[target] = key
    return out


def _build(cls: type, data: Any, where: str):
    if isinstance(data, cls):
        return data
    if not isinstance(data, Mapping):
        raise _fail(where, data, f"a table with the keys of {cls.__name__}")
    kwargs = _normalise_keys(data, [f.name for f in fields(cls)], where)
    kwargs = {k: tuple(v) if isinstance(v, list) else v for k, v in kwargs.items()}
    try:
        return cls(**kwargs)
    except TypeError as exc:  # a required key is missing
        required = [
            f.name for f in fields(cls) if f.default is MISSING and f.default_factory is MISSING
        ]
        raise ScenarioError(f"{where}: {exc}; required keys: {required}") from None
    except ScenarioError as exc:
        raise ScenarioError(f"{where}: {exc}") from None
