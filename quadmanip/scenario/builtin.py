"""The built-in scenarios: the TOML files shipped in the package folder
``quadmanip/scenarios/`` (package data), found through :mod:`importlib.resources`.
"""

from __future__ import annotations

from importlib import resources
from importlib.abc import Traversable

_BUILTIN_PACKAGE = "quadmanip"
_BUILTIN_FOLDER = "scenarios"


def builtin_scenarios() -> list[str]:
    """Names of the scenarios shipped in ``quadmanip/scenarios/*.toml``."""
    folder = resources.files(_BUILTIN_PACKAGE) / _BUILTIN_FOLDER
    return sorted(p.name[: -len(".toml")] for p in folder.iterdir() if p.name.endswith(".toml"))


def _builtin_file(name: str) -> Traversable:
    """The TOML file of the built-in scenario ``name``."""
    return resources.files(_BUILTIN_PACKAGE) / _BUILTIN_FOLDER / f"{name}.toml"
