"""What the commands of :mod:`quadmanip.cli` share (the command modules import this, never
``cli``): the argument parser class, the usage error (exit code 2), the ``--out`` type, the
reader of TOML files and the state an interrupted command reports (:data:`_STATE`, new for
each :func:`quadmanip.cli.main`).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from .errors import QuadmanipError

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - Python 3.10
    import tomli as tomllib

__all__ = ["output_folder"]


class _Parser(argparse.ArgumentParser):
    """Argument errors as one line on stderr and exit code 2."""

    def error(self, message: str) -> None:  # type: ignore[override]
        self.exit(2, f"{self.prog}: error: {message}\n")


class _UsageError(QuadmanipError):
    """A bad argument or input file (exit code 2)."""


def output_folder(text: str) -> Path:
    """The ``--out`` argument as a Path; an empty one is refused (it would be the current
    folder, which nobody means)."""
    if not text.strip():
        raise argparse.ArgumentTypeError(
            f"{text!r} is not an output folder; give a folder path (e.g. out/run)"
        )
    return Path(text)


def _duplicate_key(text: str) -> str | None:
    """The first key assigned twice in the same table of ``text`` (a line-based scan used only
    to name the key after tomllib reported an overwrite)."""
    import re

    seen: set[tuple[str, str]] = set()
    table = ""
    for line in text.splitlines():
        stripped = line.strip()
        header = re.match(r"^\[\[?\s*([^\]]+?)\s*\]\]?", stripped)
        if header:
            table = header.group(1).replace(" ", "")
            continue
        assign = re.match(r"^([A-Za-z0-9_.\-\"' ]+?)\s*=", stripped)
        if assign:
            key = assign.group(1).replace(" ", "").replace('"', "").replace("'", "")
            if (table, key) in seen:
                return f"{table}.{key}" if table else key
            seen.add((table, key))
    return None


def _read_toml(path: Path, what: str) -> dict:
    """The TOML table of the file ``path``; one-line :class:`_UsageError` when it cannot be
    read, is not UTF-8 or not valid TOML (a duplicated key is named)."""
    try:
        raw = path.read_bytes()
    except OSError as exc:
        raise _UsageError(f"cannot read {what} {str(path)!r}: {exc.strerror}") from None
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise _UsageError(
            f"{what} {str(path)!r} is not UTF-8 text (byte 0x{raw[exc.start]:02x} at offset "
            f"{exc.start}); save it as UTF-8"
        ) from None
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        detail = str(exc)
        if detail.startswith("Cannot overwrite a value"):
            key = _duplicate_key(text)
            if key is not None:
                detail = f"key {key!r} is defined twice ({detail})"
        raise _UsageError(f"{what} {str(path)!r} is not valid TOML: {detail}") from None


class _RunState:
    """What an interrupted command can report: the simulated time reached [s] and whether
    the run's files are in place."""

    def __init__(self) -> None:
        self.time_s: float | None = None
        self.written = False
        self.kept: str | None = None  # what an interrupted sweep or comparison kept

    def clocked(self, on_sample):
        """``on_sample`` (or nothing) wrapped to remember the simulated time it is called at."""

        def tick(t_s, q):
            self.time_s = float(t_s)
            if on_sample is not None:
                on_sample(t_s, q)

        return tick


_STATE = _RunState()
