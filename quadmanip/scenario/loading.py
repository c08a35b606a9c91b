"""``load_scenario``: a built-in scenario by name or a scenario TOML file by path."""

from __future__ import annotations

import copy
from pathlib import Path

from ..errors import ScenarioError
from ..scenario_bounds import _fail
from .bases import _builtin, _from_file
from .builtin import builtin_scenarios
from .definition import Scenario


def load_scenario(path_or_name: str | Path) -> Scenario:
    """A built-in scenario by name (see :func:`builtin_scenarios`) or a TOML file by path.

    Raises :class:`ScenarioError` for an unknown name, a missing or unreadable file, invalid
    TOML (with the parser's message) or an invalid scenario (naming the key and value).
    """
    if isinstance(path_or_name, str) and path_or_name in builtin_scenarios():
        return copy.copy(_builtin(Scenario, path_or_name))
    if not isinstance(path_or_name, (str, Path)):
        raise _fail("scenario", path_or_name, "a Scenario, a built-in name or a TOML path")
    path = Path(path_or_name)
    if not path.is_file():
        looks_like_name = (
            isinstance(path_or_name, str) and path.suffix == "" and len(path.parts) == 1
        )
        if looks_like_name:
            raise ScenarioError(
                f"unknown scenario {str(path_or_name)!r}; built-in scenarios: "
                f"{builtin_scenarios()}, or give the path of a TOML file"
            )
        raise ScenarioError(f"scenario file {str(path)!r} does not exist or is not a file")
    return _from_file(Scenario, path, ((f"file:{path.resolve()}", str(path)),))
