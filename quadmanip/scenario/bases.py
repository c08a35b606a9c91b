"""Reading scenario TOML (text or file) and following its chain of ``base`` scenarios (built-in
names or files), with the cache of the built-in scenarios. Each function takes the scenario
class it builds (:class:`~quadmanip.scenario.Scenario`) as its first argument.
"""

from __future__ import annotations

import re
from collections.abc import Mapping
from pathlib import Path
from typing import Any

try:  # Python >= 3.11
    import tomllib
except ModuleNotFoundError:  # pragma: no cover - Python 3.10
    import tomli as tomllib

from ..errors import ScenarioError
from ..scenario_bounds import _fail
from .builtin import _builtin_file, builtin_scenarios

MAX_BASE_DEPTH = 16
"""Longest accepted chain of ``base`` scenarios."""
_BUILTIN_CACHE: dict[str, Any] = {}
"""Built-in scenarios already read, by name."""
_Chain = tuple[tuple[str, str], ...]
"""The scenarios being loaded, outermost first: (identity, name shown in messages)."""


def _chain_text(chain: _Chain, last: str) -> str:
    return " -> ".join([shown for _, shown in chain] + [last])


def _builtin(scenario_cls: type, name: str, chain: _Chain = ()) -> Any:
    if name not in _BUILTIN_CACHE:
        res = _builtin_file(name)
        chain = chain + ((f"builtin:{name}", name),)
        _BUILTIN_CACHE[name] = _from_toml_text(
            scenario_cls,
            res.read_text(encoding="utf-8"),
            name,
            res.name,
            Path(str(res)).parent,
            chain,
        )
    return _BUILTIN_CACHE[name]


def _resolve_base(
    scenario_cls: type, base: Any, where: str, base_dir: Path, chain: _Chain
) -> Any:
    """The scenario a ``base`` key names: a built-in name or a TOML file (relative paths
    from ``base_dir``); refuses cycles and chains longer than :data:`MAX_BASE_DEPTH`."""
    names = builtin_scenarios()
    if not isinstance(base, str) or not base.strip():
        raise _fail(f"{where}.base", base, f"one of {names} or the path of a TOML file")
    is_name = base in names and Path(base).suffix == "" and len(Path(base).parts) == 1
    if is_name:
        ident, shown = f"builtin:{base}", base
    else:
        path = Path(base).expanduser()
        path = path if path.is_absolute() else base_dir / path
        if not path.is_file():
            raise _fail(
                f"{where}.base",
                base,
                f"one of {names} or the path of a TOML file (no file {str(path)!r})",
            )
        ident, shown = f"file:{path.resolve()}", base
    known = [i for i, _ in chain]
    if ident in known:
        raise ScenarioError(
            f"{where}.base = {base!r} makes a cycle of base scenarios: "
            f"{_chain_text(chain, shown)}; expected a chain that ends at a scenario without "
            "a base"
        )
    if len(chain) >= MAX_BASE_DEPTH:
        raise ScenarioError(
            f"{where}.base = {base!r}: the chain of base scenarios "
            f"{_chain_text(chain, shown)} is longer than {MAX_BASE_DEPTH}; expected at most "
            f"{MAX_BASE_DEPTH} levels"
        )
    if is_name:
        return _builtin(scenario_cls, base, chain)
    return _from_file(scenario_cls, path, chain + ((ident, shown),))


def _from_dict_chain(
    scenario_cls: type, data: Any, where: str, base_dir: Path, chain: _Chain
) -> Any:
    if not isinstance(data, Mapping):
        raise _fail(where, data, "a table of scenario keys")
    data = dict(data)
    base_name = data.pop("base", None)
    base = (
        None
        if base_name is None
        else _resolve_base(scenario_cls, base_name, where, base_dir, chain)
    )
    return scenario_cls._build_merged(data, where, base)


_TOML_LINE = re.compile(r"\(at line (\d+), column \d+\)")


def _toml_error_text(text: str, exc: Exception) -> str:
    """The parser's message, plus the offending line and, for a key given twice, its name."""
    message = str(exc)
    found = _TOML_LINE.search(message)
    if found is None:
        return message
    lines = text.splitlines()
    number = int(found.group(1))
    line = lines[number - 1].strip() if 0 < number <= len(lines) else ""
    if "Cannot overwrite a value" in message and "=" in line:
        key = line.split("=", 1)[0].strip()
        return f"key {key!r} is given twice (line {number}: {line!r}); expected each key once"
    return f"{message}: {line!r}" if line else message


def _from_toml_text(
    scenario_cls: type,
    text: str,
    default_name: str,
    where: str,
    base_dir: Path,
    chain: _Chain = (),
) -> Any:
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(f"{where}: invalid TOML: {_toml_error_text(text, exc)}") from None
    data.setdefault("name", default_name)
    try:
        return _from_dict_chain(scenario_cls, data, Path(where).name, base_dir, chain)
    except ScenarioError as exc:
        raise ScenarioError(f"{where}: {exc}") from None


def _from_file(scenario_cls: type, path: Path, chain: _Chain) -> Any:
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise ScenarioError(f"scenario file {str(path)!r} cannot be read: {exc}") from None
    return _from_toml_text(scenario_cls, text, path.stem, str(path), path.parent, chain)
