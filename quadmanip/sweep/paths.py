"""Parameter paths into a scenario's or a gains file's tables.

A swept parameter is named by its path in the TOML schema (``arm_targets[0].angles_deg[1]``,
``gains.position.z.a1``): :func:`_parse_path` splits it, :func:`_set_path` sets it in the
nested dicts and lists (converting a vector given in the other unit, ``_deg`` / ``_rad``,
first), :func:`_merge` merges a table of overrides, and :func:`_plain` / :func:`_plain_tree`
turn numpy values and tuples into plain (TOML-like) Python values.
"""

from __future__ import annotations

import copy
import math
import re
from collections.abc import Mapping
from typing import Any

import numpy as np

from .errors import SweepError

_PATH_PART = re.compile(r"^([A-Za-z_][A-Za-z0-9_]*)((?:\[\d+\])*)$")


def _parse_path(path: str) -> list[str | int]:
    """``"arm_targets[0].angles_deg[1]"`` -> ``["arm_targets", 0, "angles_deg", 1]``."""
    if not isinstance(path, str) or not path:
        raise SweepError(f"a parameter name must be a non-empty string; got {path!r}")
    parts: list[str | int] = []
    for piece in path.split("."):
        match = _PATH_PART.match(piece)
        if match is None:
            raise SweepError(
                f"parameter {path!r}: {piece!r} is not a key with optional [index] parts "
                "(e.g. 'initial.quat_wxyz', 'arm_targets[0].angles_deg')"
            )
        parts.append(match.group(1))
        parts += [int(i) for i in re.findall(r"\[(\d+)\]", match.group(2))]
    return parts


def _unit_siblings(key: str) -> list[str]:
    """Other spellings of the same scenario field (``x_deg`` for ``x_rad`` and back)."""
    for a, b in (("_deg_s", "_rad_s"), ("_rad_s", "_deg_s"), ("_deg", "_rad"), ("_rad", "_deg")):
        if key.endswith(a):
            return [key[: -len(a)] + b]
    return []


def _set_path(data: Any, parts: list[str | int], value: Any, where: str) -> None:
    """Set ``data[parts...] = value`` in nested dicts / lists (lists of tables, vectors)."""
    node = data
    for depth, part in enumerate(parts[:-1]):
        nxt = parts[depth + 1]
        if isinstance(part, int):
            if not isinstance(node, list) or part >= len(node):
                size = len(node) if isinstance(node, list) else "no"
                raise SweepError(f"{where}: index [{part}] is out of range ({size} items)")
            node = node[part]
            continue
        if not isinstance(node, dict):
            raise SweepError(f"{where}: {part!r} is not inside a table")
        if part not in node:
            sibling = next((s for s in _unit_siblings(part) if s in node), None)
            if sibling is not None and isinstance(nxt, int):
                # a component in the other unit: convert the vector first
                factor = math.degrees(1.0) if part.endswith(("_deg", "_deg_s")) else None
                factor = factor or math.radians(1.0)
                node[part] = [float(x) * factor for x in node.pop(sibling)]
            else:
                node[part] = {} if isinstance(nxt, str) else []
        node = node[part]
    last = parts[-1]
    if isinstance(last, int):
        if not isinstance(node, list) or last >= len(node):
            raise SweepError(f"{where}: index [{last}] is out of range")
        node[last] = value
        return
    if not isinstance(node, dict):
        raise SweepError(f"{where}: {last!r} is not inside a table")
    for sibling in _unit_siblings(last):
        node.pop(sibling, None)
    node[last] = value


def _merge(base: dict, overrides: Mapping, where: str) -> None:
    """Tables merge key by key, everything else replaces (as a scenario's ``base``)."""
    for key, value in overrides.items():
        if isinstance(value, Mapping) and isinstance(base.get(key), dict):
            _merge(base[key], value, f"{where}.{key}")
        else:
            for sibling in _unit_siblings(key):
                base.pop(sibling, None)
            base[key] = copy.deepcopy(value)


def _plain(value: Any) -> Any:
    """numpy values and tuples as plain Python (TOML-like) values."""
    if isinstance(value, np.ndarray):
        return [_plain(v) for v in value.tolist()]
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    if isinstance(value, np.generic):
        return value.item()
    return value


def _plain_tree(value: Any) -> Any:
    if isinstance(value, Mapping):
        return {k: _plain_tree(v) for k, v in value.items()}
    return _plain(value)
