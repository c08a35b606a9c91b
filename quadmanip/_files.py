"""Writing files all or nothing, and only files the package can prove it wrote.

:func:`atomic_write` opens a temporary file beside the target and renames it into place only
when everything was written (and flushed to disk), so a reader never sees a half-written file
and a failure leaves the target as it was.

Every command that writes a folder (``run``, ``sweep``, ``compare``) writes a *set* of files
with :func:`commit_files`: rendered into a staging folder inside ``--out``, then swapped in
all or nothing, recorded in the folder's manifest (:data:`MANIFEST`: each file's SHA-256).
A command replaces or deletes a file only when the manifest proves it wrote it (same bytes):
your own files, and files you changed since, stay; a name that would overwrite one of them is
refused before any work starts (:func:`check_replaceable`). Names are plain file names,
never paths (:func:`check_plain_name`), so nothing is written or deleted outside ``--out``,
whatever a manifest or a journal left in the folder says. A process killed mid-swap leaves its
staging folder, which the next command writing there rolls back and removes
(:func:`remove_stale_staging`).

Its length: every rule that keeps a folder whole (atomic writes, the manifest, all-or-
nothing file sets, stale staging) is here, in one place, so that no command writes files
another way.
"""

from __future__ import annotations

import hashlib
import json
import os
import re
import shutil
import stat
import tempfile
from collections.abc import Iterable, Iterator, Mapping, Sequence
from contextlib import contextmanager, suppress
from pathlib import Path
from typing import IO, Any

from .errors import OutputError

__all__ = [
    "MANIFEST",
    "STAGING_PREFIX",
    "atomic_write",
    "atomic_write_text",
    "check_plain_name",
    "check_replaceable",
    "commit_files",
    "owned_files",
    "read_manifest",
    "remove_stale_staging",
]


def _umask() -> int:
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


@contextmanager
def atomic_write(path: str | os.PathLike, mode: str = "wb") -> Iterator[IO[Any]]:
    """Open a temporary file beside ``path``; on success rename it to ``path``.

    On any error the temporary file is removed, ``path`` is left as it was and an
    :class:`OutputError` (for OS errors) or the original exception propagates.
    """
    path = Path(path)
    try:
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    except OSError as exc:
        raise OutputError(f"cannot write {str(path)!r}: {exc}") from exc
    try:
        with os.fdopen(fd, mode) as handle:
            yield handle
            handle.flush()
            os.fsync(handle.fileno())
        os.chmod(tmp, 0o666 & ~_umask())  # mkstemp makes 0600; give a plain file's mode
        os.replace(tmp, path)
    except OSError as exc:
        with suppress(FileNotFoundError):
            os.unlink(tmp)
        raise OutputError(f"cannot write {str(path)!r}: {exc}") from exc
    except BaseException:
        with suppress(FileNotFoundError):
            os.unlink(tmp)
        raise


def atomic_write_text(path: str | os.PathLike, text: str) -> Path:
    """Write ``text`` (UTF-8) to ``path`` with :func:`atomic_write`; returns the path."""
    with atomic_write(path, "w") as handle:
        handle.write(text)
    return Path(path)


# ----------------------------------------------------------------------------- file sets
MANIFEST = ".quadmanip-manifest.json"
"""Name of the manifest in an output folder: for every set of files a command wrote there
(``"run"``, ``"compare"``, ``"sweep:<name>"``, ...) each file's SHA-256 and size. A file is
this package's to replace or delete only when the manifest lists it and its bytes still hash
to the listed value; every other file is the user's and is never touched."""

STAGING_PREFIX = ".quadmanip-staging-"
"""Name prefix of a staging folder: ``.quadmanip-staging-<pid>-<random>`` inside ``--out``."""

_LEGACY_STAGING = (".quadmanip-run-",)  # staging folders of earlier versions (same layout)
_STAGING_RE = re.compile(
    "(?:" + "|".join(re.escape(p) for p in (STAGING_PREFIX, *_LEGACY_STAGING)) + r")(\d+)-"
)
_PLAIN_NAME = re.compile(r"[A-Za-z0-9_][A-Za-z0-9_.+=-]{0,200}")
_HEX64 = re.compile(r"[0-9a-f]{64}")
_TAIL_MAX_BYTES = 1_000_000  # a growing file's unproved tail: one row at most
_MANIFEST_MAX_BYTES = 16_000_000  # far above any real manifest (about 150 bytes per file)
_JOURNAL = "journal.json"  # inside a staging folder: the names and hashes being swapped
_OLD = "previous"  # inside a staging folder: the replaced files during the swap
_COMMITTED = "committed"  # inside a staging folder: the new set is complete in place


def path_argument(value: Any, what: str) -> Path:
    """``value`` as a Path when it is a non-empty ``str`` or ``os.PathLike``, else an
    :class:`OutputError` naming ``what`` and the value."""
    if isinstance(value, (str, os.PathLike)) and str(os.fspath(value)).strip():
        return Path(value)
    raise OutputError(f"{what} must be a path (a non-empty str or os.PathLike); got {value!r}")


def check_plain_name(name: Any, what: str) -> str:
    """``name`` if it is a plain file name (letters, digits, ``_ . + = -``; no folder part, no
    leading dot or dash, at most 201 characters), else an :class:`OutputError` naming it."""
    if not isinstance(name, str) or not _PLAIN_NAME.fullmatch(name) or name in (".", ".."):
        raise OutputError(
            f"{what} {name!r} is not a plain file name: use letters, digits and _ . + = - "
            "(no '/', no leading '.' or '-', at most 201 characters)"
        )
    return name


def _sha256(path: Path, limit: int | None = None) -> str | None:
    """SHA-256 of the file (of its first ``limit`` bytes); ``None`` if it is not a regular
    file (a folder, a symbolic link, missing) or has fewer than ``limit`` bytes."""
    try:
        st = os.lstat(path)
    except OSError:
        return None
    if not stat.S_ISREG(st.st_mode) or (limit is not None and st.st_size < limit):
        return None
    digest = hashlib.sha256()
    left = st.st_size if limit is None else limit
    try:
        with open(path, "rb") as fh:
            while left > 0:
                block = fh.read(min(left, 1 << 20))
                if not block:
                    return None
                digest.update(block)
                left -= len(block)
    except OSError:
        return None
    return digest.hexdigest()


def file_record(path: str | os.PathLike, prefix: bool = False) -> dict[str, Any]:
    """The manifest record of a file: its SHA-256 and size (``prefix``: a file written as it
    grows, like a partial sweep table: its first ``size`` bytes are the package's, and what
    follows may only be the one line being written when the process was killed)."""
    path = Path(path)
    size = os.lstat(path).st_size
    record: dict[str, Any] = {"sha256": _sha256(path), "size": size}
    if prefix:
        record["prefix"] = True
    return record


def proved(out: Path, name: str, record: Any) -> bool:
    """Whether ``out/name`` is the file the manifest ``record`` describes (same bytes; for a
    ``prefix`` record, the same first ``size`` bytes)."""
    if not (isinstance(record, dict) and isinstance(record.get("sha256"), str)):
        return False
    size = record.get("size")
    if not isinstance(size, int) or isinstance(size, bool) or size < 0:
        return False
    path = out / name
    if record.get("prefix"):  # the first `size` bytes, then at most the one line written
        if _sha256(path, size) != record["sha256"]:  # just before the process was killed
            return False
        try:
            with open(path, "rb") as fh:
                fh.seek(size)
                tail = fh.read(_TAIL_MAX_BYTES + 1)
        except OSError:
            return False
        lines = 2 if size == 0 else 1  # an empty start: the header comes with the first row
        return len(tail) <= _TAIL_MAX_BYTES and tail.count(b"\n") <= lines
    try:
        if os.lstat(path).st_size != size:
            return False
    except OSError:
        return False
    return _sha256(path) == record["sha256"]


@contextmanager
def folder_lock(out: Path) -> Iterator[None]:
    """Hold an exclusive lock on the folder ``out`` (one writer of its manifest at a time)."""
    try:
        import fcntl
    except ImportError:  # pragma: no cover - not POSIX
        yield
        return
    fd = os.open(out, os.O_RDONLY)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX)
        yield
    finally:
        os.close(fd)


def read_manifest(out: Path) -> dict[str, dict[str, dict[str, Any]]]:
    """The sets of the manifest of ``out`` (``{}`` when there is none), names checked plain.
    A manifest that is not this package's format raises :class:`OutputError`."""
    path = out / MANIFEST
    if not os.path.lexists(path):
        return {}
    try:
        st = os.lstat(path)
        if not stat.S_ISREG(st.st_mode):
            raise ValueError("not a regular file")
        if st.st_size > _MANIFEST_MAX_BYTES:
            raise ValueError(f"{st.st_size} bytes, more than a manifest ever holds")
        data = json.loads(path.read_text(encoding="utf-8"))
        sets = data["sets"]
        if not isinstance(sets, dict):
            raise ValueError("'sets' is not a table")
        clean: dict[str, dict[str, dict[str, Any]]] = {}
        for key, files in sets.items():
            if not isinstance(key, str) or not isinstance(files, dict):
                raise ValueError(f"set {key!r} is not a table of files")
            clean[key] = {}
            for name, record in files.items():
                if not isinstance(name, str) or not _PLAIN_NAME.fullmatch(name):
                    continue  # never a path: such an entry proves nothing
                clean[key][name] = record
        return clean
    except (OSError, ValueError, KeyError, TypeError, UnicodeDecodeError, RecursionError) as exc:
        raise OutputError(
            f"{str(path)!r} is not a quadmanip manifest ({exc}); quadmanip will not touch the "
            "files of that folder: move it away or choose another --out"
        ) from None


def write_manifest(out: Path, sets: dict[str, dict[str, dict[str, Any]]]) -> None:
    """Write the manifest of ``out`` atomically (empty sets are dropped)."""
    kept = {k: v for k, v in sets.items() if v}
    with atomic_write(out / MANIFEST, "w") as fh:
        json.dump({"format": 1, "sets": kept}, fh, indent=1, sort_keys=True)


def owned_files(out: Path, key: str, sets=None) -> dict[str, dict[str, Any]]:
    """The files of the set ``key`` in ``out`` that are provably the package's (listed in the
    manifest and unchanged since)."""
    sets = read_manifest(out) if sets is None else sets
    return {n: r for n, r in sets.get(key, {}).items() if proved(out, n, r)}


def check_replaceable(out: Path, key: str, names: Iterable[str]) -> None:
    """Refuse (:class:`OutputError`) when a file ``names`` would replace in ``out`` is not a
    file of the set ``key`` that the package can prove it wrote: a user's own file, a file
    changed since, or a file of another set. Call it before the work starts."""
    if not out.exists():
        return
    sets = read_manifest(out)
    mine = owned_files(out, key, sets)
    for name in names:
        check_plain_name(name, "output file name")
        if name == MANIFEST or not os.path.lexists(out / name) or name in mine:
            continue
        other = next((k for k, f in sets.items() if k != key and proved(out, name, f.get(name))),
                     None)  # fmt: skip
        whose = f"written by quadmanip {other.split(':')[0]}" if other else (
            "not a file quadmanip wrote there (or changed since)")  # fmt: skip
        raise OutputError(
            f"{str(out / name)!r} exists and is {whose}; quadmanip replaces only its own "
            "files: move it away or choose another --out"
        )


def _pid_alive(pid: int) -> bool:
    if pid <= 0:
        return False
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # exists, owned by someone else
        return True
    return True


def new_staging(out: Path) -> Path:
    """A fresh staging folder ``.quadmanip-staging-<pid>-<random>`` inside ``out``."""
    return Path(tempfile.mkdtemp(prefix=f"{STAGING_PREFIX}{os.getpid()}-", dir=out))


def remove_stale_staging(out_dir: str | os.PathLike) -> list[Path]:
    """Remove staging folders in ``out_dir`` left by processes that no longer run.

    A staging folder caught halfway through a swap (journal written, not committed) is
    rolled back first: the new files it had moved in are removed (only those whose bytes
    hash to the journal's record) and the replaced files are moved back. Every name the
    journal holds is checked to be a plain file name (nothing outside ``out_dir`` is ever
    touched, whatever the journal says). Folders of live processes are left alone. Returns
    the folders removed.
    """
    out = Path(out_dir)
    removed: list[Path] = []
    try:
        entries = list(out.iterdir())
    except OSError:
        return removed
    for stage in entries:
        match = _STAGING_RE.match(stage.name)
        if not match or stage.is_symlink() or not stage.is_dir():
            continue
        pid = int(match.group(1))
        if pid == os.getpid() or _pid_alive(pid):
            continue
        journal = stage / _JOURNAL
        if stage.name.startswith(_LEGACY_STAGING):
            if _restore_legacy(out, stage):
                shutil.rmtree(stage, ignore_errors=True)
                removed.append(stage)
            continue
        if os.path.lexists(journal) and not os.path.lexists(stage / _COMMITTED):
            try:
                data = json.loads(journal.read_text(encoding="utf-8"))
                new, old = _journal_sets(data)
                listed = read_manifest(out).get(data.get("set"), {})
                if any(listed.get(n) != r for n, r in new.items()):  # not switched yet
                    _roll_back(out, stage, new, old)
            except (OSError, ValueError, KeyError, TypeError, AttributeError) as exc:
                raise OutputError(
                    f"cannot restore the files interrupted in {str(stage)!r}: {exc}; the "
                    f"replaced files are in {str(stage / _OLD)!r}"
                ) from None
        shutil.rmtree(stage, ignore_errors=True)
        removed.append(stage)
    return removed


def _restore_legacy(out: Path, stage: Path) -> bool:
    """A staging folder of an earlier version (no hashes to prove anything): move the
    previous run's files it holds back where nothing took their place, delete nothing in
    ``out``; True when nothing of the previous run is left in it (it can go)."""
    old = stage / "previous-run"
    if not old.is_dir() or old.is_symlink():
        return True
    left = False
    for entry in list(old.iterdir()):
        if _PLAIN_NAME.fullmatch(entry.name) and not os.path.lexists(out / entry.name):
            try:
                os.replace(entry, out / entry.name)
                continue
            except OSError:
                pass
        left = True
    return not left


def _journal_sets(data: Any) -> tuple[dict, dict]:
    if not isinstance(data, dict):
        raise ValueError("the journal is not a table")
    new, old = data["new"], data["old"]
    for table in (new, old):
        if not isinstance(table, dict):
            raise ValueError("the journal's 'new' and 'old' are not tables")
        for name in table:
            if not isinstance(name, str) or not _PLAIN_NAME.fullmatch(name):
                raise ValueError(f"the journal names {name!r}, not a plain file name")
    return new, old


def _roll_back(out: Path, stage: Path, new: dict, old: dict) -> None:
    """Undo a partial swap: the new files already moved in (proved by their hash) go back to
    the staging folder, the replaced ones come back."""
    for name, record in new.items():
        if not os.path.lexists(stage / name) and proved(out, name, record):
            os.replace(out / name, stage / name)
    for name in old:
        if os.path.lexists(stage / _OLD / name) and not os.path.lexists(out / name):
            os.replace(stage / _OLD / name, out / name)


def commit_files(
    out: Path,
    stage: Path,
    key: str,
    names: Sequence[str],
    keep: Mapping[str, dict[str, Any]] | None = None,
) -> None:
    """Replace the set ``key`` in ``out`` by the files ``names`` staged in ``stage``, all or
    nothing: the set's previous files (those the manifest proves) are moved aside, the new
    ones moved in, the manifest switched (the commit), then the previous files deleted. Any
    failure before the commit puts everything back. A name that would replace a file the
    package cannot prove it wrote is refused (:func:`check_replaceable`). ``keep``: records
    of files of the set that stay in place as they are (not replaced, not deleted).
    """
    with folder_lock(out):
        check_replaceable(out, key, names)
        sets = read_manifest(out)
        keep = dict(keep or {})
        old = {n: r for n, r in owned_files(out, key, sets).items() if n not in keep}
        new = {name: file_record(stage / name) for name in names}
        for name in old:
            if (out / name).is_dir():  # pragma: no cover - a proved file is a regular file
                raise OutputError(f"cannot replace {str(out / name)!r}: it is a folder")
        atomic_write_text(stage / _JOURNAL, json.dumps({"set": key, "new": new, "old": old}))
        (stage / _OLD).mkdir()
        sets[key] = {**keep, **new}
        try:
            for name in old:
                os.replace(out / name, stage / _OLD / name)
            for name in names:
                os.replace(stage / name, out / name)
            write_manifest(out, sets)  # the commit point
        except BaseException as exc:
            try:
                _roll_back(out, stage, new, old)
            except OSError as undo:
                raise OutputError(
                    f"cannot write the files into {str(out)!r} ({exc}) nor put the previous "
                    f"ones back ({undo}); they are in {str(stage / _OLD)!r}"
                ) from exc
            if isinstance(exc, OSError) and not isinstance(exc, OutputError):
                raise OutputError(f"cannot write the files into {str(out)!r}: {exc}") from exc
            raise
        with suppress(OSError):
            (stage / _COMMITTED).touch()


def update_record(out: Path, key: str, name: str, record: dict[str, Any] | None) -> None:
    """Set (or with ``None`` drop) the manifest record of one file of the set ``key``."""
    with folder_lock(out):
        sets = read_manifest(out)
        files = dict(sets.get(key, {}))
        if record is None:
            files.pop(name, None)
        else:
            files[name] = record
        sets[key] = files
        write_manifest(out, sets)


def discard_staging(stage: Path) -> None:
    """Remove a staging folder of this process, unless it holds replaced files that could not
    be put back (then it stays, and the error that said so names it)."""
    old = stage / _OLD
    if old.is_dir() and any(old.iterdir()) and not (stage / _COMMITTED).exists():
        return
    shutil.rmtree(stage, ignore_errors=True)
