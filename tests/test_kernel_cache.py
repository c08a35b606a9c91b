"""A corrupted compiled-kernel cache is rebuilt, and said so, instead of crashing every run.

A tiny kernel (``quadmanip.kernels.kernel``) is compiled and cached by one process; its
cache files are then overwritten with garbage (a truncated index, a corrupted data file);
the next process must still compute the right value, say once on stderr that it rebuilt the
cache, and the process after that must load the rebuilt cache silently.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

import quadmanip

REPO = Path(quadmanip.__file__).resolve().parents[1]

MODULE = """\
from quadmanip.kernels import kernel, ACTIVE

@kernel
def twice_plus_one(x):
    return 2.0 * x + 1.0

print(ACTIVE, twice_plus_one(20.5))
"""


def _run(folder: Path, cache: Path) -> subprocess.CompletedProcess:
    env = {**os.environ, "PYTHONPATH": f"{REPO}{os.pathsep}{folder}", "NUMBA_CACHE_DIR":
           str(cache), "QUADMANIP_KERNELS": "fast"}  # fmt: skip
    return subprocess.run([sys.executable, str(folder / "tiny_kernel.py")], env=env,
                          capture_output=True, text=True, timeout=300)  # fmt: skip


@pytest.mark.parametrize("suffix", [".nbi", ".nbc"])
def test_a_corrupted_cache_is_rebuilt_and_said_so(tmp_path, suffix):
    (tmp_path / "tiny_kernel.py").write_text(MODULE)
    cache = tmp_path / "cache"
    first = _run(tmp_path, cache)
    assert first.returncode == 0 and first.stdout.split() == ["fast", "42.0"], first.stderr
    files = [p for p in cache.rglob(f"*{suffix}")]
    assert files, list(cache.rglob("*"))
    for path in files:
        path.write_bytes(b"\x99garbage, not a pickle")

    healed = _run(tmp_path, cache)
    assert healed.returncode == 0, healed.stderr
    assert healed.stdout.split() == ["fast", "42.0"]
    assert "compiled-kernel cache" in healed.stderr and "rebuilding it" in healed.stderr
    assert "Traceback" not in healed.stderr

    again = _run(tmp_path, cache)
    assert again.returncode == 0 and again.stdout.split() == ["fast", "42.0"]
    assert "rebuilding" not in again.stderr, again.stderr
