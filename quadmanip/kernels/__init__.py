"""Per-step kernels of the closed loop, written once: compiled by numba, or plain Python.

Every kernel in this package is a plain Python function on floats (scalars, tuples of floats, or
float64 numpy arrays indexed element by element). The decorator :func:`kernel` compiles it with
``numba.njit(cache=True)`` when numba is importable (the optional extra ``quadmanip[fast]``) and
returns it unchanged otherwise, so both paths run the SAME code.

Which path runs is decided once, at import, by the environment variable ``QUADMANIP_KERNELS``:

* ``auto`` (default): compiled when numba is importable, plain Python otherwise;
* ``fast``: compiled; importing this package raises :class:`KernelError` without numba;
* ``pure``: plain Python even when numba is installed.

:data:`ACTIVE` says which path is running (``"fast"`` or ``"pure"``). Compiled kernels are
cached on disk (``cache=True``), so a second process loads them instead of compiling. numba
writes the cache next to the sources when that folder is writable and otherwise in the folder
``NUMBA_CACHE_DIR``; when neither is usable (an installed package in a read-only
``site-packages`` and no ``NUMBA_CACHE_DIR``), this package sets ``NUMBA_CACHE_DIR`` to
``~/.cache/quadmanip/numba`` (or a folder in the temporary directory) before importing numba.

A kernel calls other kernels, and numba checks a cached kernel only against its own source
file: every kernel's cache is therefore tied to the sources of all of them (this package and
:mod:`quadmanip.engine`), so a change in any kernel recompiles every caller.

A cache entry that cannot be read (a truncated or corrupted ``.nbi`` / ``.nbc`` file) is not
fatal: that kernel is compiled again and cached anew, and stderr says so once per folder.

Arguments of compiled kernels: pass floats and tuples of floats (not ints), or C-contiguous
float64 arrays; each new combination of argument types is compiled (and cached) once.
"""

from __future__ import annotations

import os
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import TypeVar

from ..errors import QuadmanipError

__all__ = ["ACTIVE", "MODES", "ENV_VAR", "KernelError", "kernel", "numba_version"]

ENV_VAR = "QUADMANIP_KERNELS"
"""Name of the environment variable that selects the path (read once, at import)."""
MODES = ("auto", "fast", "pure")
"""Accepted values of ``QUADMANIP_KERNELS``."""

F = TypeVar("F", bound=Callable)


class KernelError(QuadmanipError):
    """The requested kernel path cannot be used (bad ``QUADMANIP_KERNELS``, numba missing)."""


def _requested_mode() -> str:
    mode = os.environ.get(ENV_VAR, "auto").strip().lower() or "auto"
    if mode not in MODES:
        raise KernelError(f"{ENV_VAR} must be one of {MODES}; got {os.environ.get(ENV_VAR)!r}")
    return mode


def _writable(folder: Path) -> bool:
    try:
        folder.mkdir(parents=True, exist_ok=True)
        probe = tempfile.NamedTemporaryFile(dir=folder, prefix=".probe", delete=True)
        probe.close()
        return True
    except OSError:
        return False


def _ensure_cache_dir() -> str | None:
    """Make sure numba has a writable cache folder; return the folder used (None: in-tree)."""
    if os.environ.get("NUMBA_CACHE_DIR"):
        return os.environ["NUMBA_CACHE_DIR"]
    here = Path(__file__).resolve().parent
    if _writable(here / "__pycache__"):
        return None  # numba's default: __pycache__ next to the sources
    for folder in (
        Path.home() / ".cache" / "quadmanip" / "numba",
        Path(tempfile.gettempdir()) / f"quadmanip-numba-{getattr(os, 'getuid', lambda: 0)()}",
    ):
        if _writable(folder):
            os.environ["NUMBA_CACHE_DIR"] = str(folder)
            return str(folder)
    return None  # numba then runs without a disk cache (it warns)


def _load() -> tuple[str, object | None]:
    mode = _requested_mode()
    if mode == "pure":
        return "pure", None
    cache = _ensure_cache_dir()
    try:
        import numba
    except ImportError as exc:
        if mode == "fast":
            raise KernelError(
                f"{ENV_VAR}=fast needs numba (pip install 'quadmanip[fast]'); "
                f"importing it failed: {exc}"
            ) from exc
        return "pure", None
    if cache is not None and getattr(numba.config, "CACHE_DIR", "") != cache:
        numba.config.CACHE_DIR = cache  # numba was imported before us
    return "fast", numba


ACTIVE, _numba = _load()
"""``"fast"`` (numba-compiled kernels) or ``"pure"`` (the same kernels as plain Python)."""


def numba_version() -> str | None:
    """Version of the numba that compiles the kernels, ``None`` on the pure path."""
    return None if _numba is None else str(_numba.__version__)


def kernel(func: F | None = None, *, nogil: bool = False, refcount: bool = True):
    """Compile ``func`` with ``numba.njit(cache=True)`` on the fast path; identity otherwise.

    The function must be plain Python on floats, tuples and float64 arrays (nopython mode):
    no objects, no dataclasses, no numpy calls on small arrays. ``@kernel(nogil=True)``: the
    compiled call releases Python's lock while it runs (for a kernel that other threads may
    run at the same time on data of their own).

    ``@kernel(refcount=False)``: compiled without numba's reference counting (``_nrt=False``),
    for an entry point called from Python on preallocated arrays (the engine's arena) that
    allocates no array and returns none (only numbers). Its arguments then carry no
    reference-counted memory record, so the views it and its callees make cost no atomic
    count (about a fifth of a vehicle's step); its callees may still allocate scratch arrays
    and free them themselves. ``tests/test_kernels.py`` checks that a flight through such
    entry points leaves no allocation behind.
    """
    if func is None:
        return lambda f: kernel(f, nogil=nogil, refcount=refcount)
    if _numba is None:
        return func
    dispatcher = _numba.njit(cache=True, nogil=nogil, _nrt=refcount)(func)
    _heal_cache_of(dispatcher)
    _tie_cache_to_package(dispatcher)
    return dispatcher


def _kernel_sources_stamp() -> tuple:
    """(name, mtime, size) of every source file that holds kernels (this package and the
    engine's): the stamp each kernel's cache entries are checked against."""
    here = Path(__file__).resolve().parent
    files = sorted([*here.glob("*.py"), *(here.parent / "engine").glob("*.py")])
    out = []
    for path in files:
        try:
            st = path.stat()
        except OSError:
            continue
        out.append((path.name, st.st_mtime, st.st_size))
    return tuple(out)


_STAMP: tuple | None = None


def _tie_cache_to_package(dispatcher) -> None:
    """Check ``dispatcher``'s cache entries against the stamp of all kernel sources instead of
    its own file only (numba does not follow calls into other files)."""
    global _STAMP
    cache_file = getattr(getattr(dispatcher, "_cache", None), "_cache_file", None)
    if cache_file is None or not hasattr(cache_file, "_source_stamp"):
        return  # numba's internals moved: keep numba's own check
    if _STAMP is None:
        _STAMP = _kernel_sources_stamp()
    cache_file._source_stamp = (cache_file._source_stamp, _STAMP)


_REBUILT: list[str] = []  # cache folders already reported as rebuilt (once per process)


def _heal_cache_of(dispatcher) -> None:
    """Make the on-disk cache of ``dispatcher`` rebuild itself when it cannot be read (a
    truncated or corrupted ``.nbi`` / ``.nbc`` file, e.g. after a disk filled up or a copy
    was interrupted): the index is emptied, the kernel is compiled again and cached anew,
    and stderr says so once per folder, instead of every run crashing on it."""
    try:
        from numba.core.caching import FunctionCache
    except ImportError:  # pragma: no cover - numba's internals moved: keep numba's behaviour
        return
    cache = getattr(dispatcher, "_cache", None)
    if type(cache) is FunctionCache:
        cache.__class__ = _healing_cache_class(FunctionCache)


def _healing_cache_class(base):
    cached = getattr(_healing_cache_class, "cls", None)
    if cached is not None:
        return cached

    class SelfHealingCache(base):
        def load_overload(self, sig, target_context):
            try:
                return super().load_overload(sig, target_context)
            except Exception as exc:  # unreadable cache entry: rebuild, do not crash
                folder = str(getattr(self, "_cache_path", "?"))
                try:
                    self._cache_file.flush()  # an empty index: the next save starts afresh
                except Exception:  # noqa: BLE001 - cannot even rewrite: compile uncached
                    self.disable()
                if folder not in _REBUILT:
                    _REBUILT.append(folder)
                    import sys

                    print(
                        f"quadmanip: the compiled-kernel cache in {folder} could not be read "
                        f"({type(exc).__name__}: {str(exc)[:80]}); rebuilding it (the kernels "
                        "compile again, 20-40 s)",
                        file=sys.stderr,
                        flush=True,
                    )
                return None

    _healing_cache_class.cls = SelfHealingCache
    return SelfHealingCache
