"""Reading a sweep TOML file into a :class:`~quadmanip.sweep.spec.SweepSpec`.

:func:`load_sweep` reads the file (its schema is in :mod:`quadmanip.sweep`'s docstring),
refuses an unknown key, maps ``[random]`` to the spec's ``random`` and ``seed`` and
``certified_load_range_kg = false`` to uncertified, and names the file in every error.
"""

from __future__ import annotations

import re
import sys
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from .errors import SweepError
from .spec import SweepSpec

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - Python 3.10
    import tomli as tomllib

__all__ = ["load_sweep"]

_SPEC_KEYS = (
    "name",
    "description",
    "base",
    "metrics",
    "metrics_after_s",
    "settle_tilt_deg",
    "settle_position_error_m",
    "certified_load_range_kg",
    "chunk_size",
    "batched",
    "scenario",
    "gains",
    "grid",
    "random",
    "figure",
)


def load_sweep(path: str | Path) -> SweepSpec:
    """Read a sweep TOML file (schema in :mod:`quadmanip.sweep`); a relative ``base`` path is
    relative to the file. Raises :class:`SweepError` naming the file and the key."""
    if not isinstance(path, (str, Path)) or not str(path).strip():
        raise SweepError(f"the sweep file must be a path; got {path!r}")
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise SweepError(f"cannot read sweep file {str(path)!r}: {exc}") from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        from .._cli_base import _duplicate_key

        detail = str(exc)
        key = _duplicate_key(text) if detail.startswith("Cannot overwrite a value") else None
        if key is not None:
            detail = f"key {key!r} is defined twice ({detail})"
        raise SweepError(f"sweep file {str(path)!r} is not valid TOML: {detail}") from None
    for key in data:
        if key not in _SPEC_KEYS:
            raise SweepError(
                f"{path.name}: unknown key {key!r}; accepted keys: {', '.join(_SPEC_KEYS)}"
            )
    kwargs: dict[str, Any] = {k: v for k, v in data.items() if k not in ("random",)}
    kwargs.setdefault("name", re.sub(r"[^A-Za-z0-9_.+=-]", "_", path.stem).lstrip(".-") or "sweep")
    base = kwargs.get("base", "paper")
    if isinstance(base, str) and (base.endswith(".toml") or "/" in base):
        kwargs["base"] = str(path.parent / base)
    if "random" in data:
        table = data["random"]
        if not isinstance(table, Mapping):
            raise SweepError(f"{path.name}: [random] must be a table with seed and draws")
        for key in table:
            if key not in ("seed", "draws"):
                raise SweepError(
                    f"{path.name}: unknown key {key!r} in [random]; accepted: seed, draws"
                )
        kwargs["random"] = table.get("draws")
        kwargs["seed"] = table.get("seed", 0)
        if kwargs["random"] is None:
            raise SweepError(f"{path.name}: [random] needs [[random.draws]] groups")
    if "certified_load_range_kg" in kwargs:
        rng = kwargs["certified_load_range_kg"]
        if rng is False:
            kwargs["certified_load_range_kg"] = None
        elif isinstance(rng, list) and len(rng) == 2:
            kwargs["certified_load_range_kg"] = tuple(rng)
        else:
            raise SweepError(
                f"{path.name}: certified_load_range_kg must be [min, max] or false; got {rng!r}"
            )
    try:
        return SweepSpec(**kwargs)
    except SweepError as exc:
        raise SweepError(f"{path.name}: {exc}") from None
