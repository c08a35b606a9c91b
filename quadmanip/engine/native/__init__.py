"""Pinocchio's ABA and CRBA called from the engine's compiled kernels.

The engine's step is a few compiled calls around Pinocchio's algorithms. From Python, each
``pin.aba`` / ``pin.crba`` call crosses into Python and back (about 0.6 µs of a 1.2 µs ABA on
the vehicle), and a step makes four ABA and two CRBA per vehicle. The library of this package
(``_dynamics``, built at install from ``dynamics.cpp`` against the Pinocchio headers) exposes
``pinocchio::aba`` and ``pinocchio::crba`` to the kernels of :mod:`quadmanip.engine.native_step`,
which call them with no Python in between, over all the vehicles of a step (and in up to
``n_threads`` threads for a large batch).

The numbers are Pinocchio's: each model is rebuilt in the library from the ``pin.Model`` of the
run, joint by joint (:func:`model_handle`), and checked there against ``pin.aba`` (with and
without external forces), ``pin.crba`` and ``pin.forwardKinematics`` on a state of its own to
the last bit before it is used; the library is used only
when it was compiled against the Pinocchio release that ``import pinocchio`` gives.

It is used when all of these hold (:func:`status` says which does not):

* the kernels are compiled (numba, :data:`quadmanip.kernels.ACTIVE` ``"fast"``);
* the library was built (a C++ compiler at install; without one the install goes on);
* its Pinocchio release is the running one;
* the environment variable ``QUADMANIP_NATIVE`` is not ``0`` (``1`` makes a missing library an
  error instead of a fallback).

Otherwise the engine calls ``pin.aba`` and ``pin.crba`` from Python: the same numbers (the test
suite checks the two paths for equality, bit for bit), slower.
"""

from __future__ import annotations

import importlib.machinery
import os
from pathlib import Path

import numpy as np
import pinocchio as pin

from ...errors import QuadmanipError

__all__ = ["ENV_VAR", "NativeError", "status", "enabled", "model_handle", "reserve_threads",
           "JOINT_TYPES", "PUSH_COLUMNS", "PUSH_MAX", "JOINTS_MAX"]

ENV_VAR = "QUADMANIP_NATIVE"
"""``0``: never use the library; ``1``: require it; unset or ``auto``: use it when it loads."""

PUSH_COLUMNS = 10
"""An external force of ``X``: the joint it acts on, the point in that joint's frame [m], the
force [N] and the pure torque [N·m] in the world frame (:class:`quadmanip.ExternalForce`)."""
PUSH_MAX = 4
"""External forces at once on one vehicle the compiled step takes (more: the vehicle's steps
run :meth:`quadmanip.plant.Plant.step`)."""
JOINTS_MAX = 8
"""Joints (the universe included) of a model the compiled pushed step takes."""

JOINT_TYPES = {"JointModelFreeFlyer": 0, "JointModelSpherical": 1, "JointModelRX": 2,
               "JointModelRY": 3, "JointModelRZ": 4, "JointModelRevoluteUnaligned": 5}
"""Pinocchio's joints the library rebuilds (``dynamics.cpp``: ``qm_model_new``), by code."""


class NativeError(QuadmanipError):
    """``QUADMANIP_NATIVE=1`` and the library cannot be used, or a bad ``QUADMANIP_NATIVE``."""


def _library_path() -> Path | None:
    here = Path(__file__).resolve().parent
    for suffix in importlib.machinery.EXTENSION_SUFFIXES:
        path = here / f"_dynamics{suffix}"
        if path.is_file():
            return path
    return None


def _pinocchio_release() -> int:
    major, minor, patch = (int(part) for part in pin.__version__.split(".")[:3])
    return major * 10000 + minor * 100 + patch


_STATE: dict = {}


def _load() -> tuple[bool, str]:
    """(usable, why): load the library into the process once (its symbols then resolve in the
    compiled kernels, also those loaded from numba's cache)."""
    mode = os.environ.get(ENV_VAR, "auto").strip().lower() or "auto"
    if mode not in ("0", "1", "auto"):
        raise NativeError(f"{ENV_VAR} must be 0, 1 or auto; got {os.environ.get(ENV_VAR)!r}")
    if mode == "0":
        return False, f"off ({ENV_VAR}=0)"
    from ... import kernels

    if kernels.ACTIVE != "fast":
        why = "off: the kernels run as plain Python (no numba, or QUADMANIP_KERNELS=pure)"
    elif (path := _library_path()) is None:
        why = "off: the library was not built (no C++ compiler at install)"
    else:
        import ctypes

        try:
            import llvmlite.binding as llvm  # numba's compiler, installed with it
        except ImportError as exc:
            raise NativeError(f"the compiled kernels need llvmlite (numba's): {exc}") from exc
        lib = ctypes.PyDLL(str(path))  # its calls from Python keep Python's lock
        lib.qm_pinocchio_version.restype = ctypes.c_int64
        built = int(lib.qm_pinocchio_version())
        if built != _pinocchio_release():
            why = (f"off: the library was built against Pinocchio {built // 10000}."
                   f"{built // 100 % 100}.{built % 100}, this process runs {pin.__version__}"
                   " (reinstall quadmanip to rebuild it)")
        else:
            llvm.load_library_permanently(str(path))
            _STATE["lib"] = lib
            _bind(lib)
            return True, f"on ({path.name}, Pinocchio {pin.__version__})"
    if mode == "1":
        raise NativeError(f"{ENV_VAR}=1 but the compiled ABA / CRBA cannot be used: {why}")
    return False, why


def _bind(lib) -> None:
    import ctypes

    i64, ptr = ctypes.c_int64, ctypes.c_void_p
    lib.qm_model_new.restype = i64
    lib.qm_model_new.argtypes = [i64, ptr, ptr, ptr, ptr, ptr, ptr, ptr, i64, i64]
    lib.qm_reserve_threads.restype = None
    lib.qm_reserve_threads.argtypes = [i64]
    lib.qm_aba_columns.restype = None
    lib.qm_aba_columns.argtypes = [i64, ptr, ptr, i64, ptr, ptr, ptr, i64, i64, i64, i64, ptr,
                                   ptr, i64]
    lib.qm_placements.restype = None
    lib.qm_placements.argtypes = [i64, i64, ptr, ptr]
    lib.qm_njoints.restype = i64
    lib.qm_njoints.argtypes = [i64]
    lib.qm_crba_rows.restype = None
    lib.qm_crba_rows.argtypes = [i64, ptr, ptr, ptr, ptr, i64, ptr, ptr, i64, i64, i64, i64]


def _loaded() -> tuple[bool, str]:
    if "usable" not in _STATE:
        _STATE["usable"], _STATE["why"] = _load()
    return _STATE["usable"], _STATE["why"]


def enabled() -> bool:
    """True when the engine's step calls the compiled ABA and CRBA (see the module's text)."""
    return _loaded()[0]


def status() -> str:
    """Whether the compiled ABA and CRBA are used, and if not, why."""
    return _loaded()[1]


def _description(model: pin.Model):
    """The arrays ``qm_model_new`` takes for ``model``, or None when a joint is not one of
    :data:`JOINT_TYPES`."""
    nj = model.njoints
    parents = np.array(model.parents, dtype=np.int64)
    types = np.zeros(nj, dtype=np.int64)
    axes = np.zeros((nj, 3))
    placements = np.zeros((nj, 12))
    inertias = np.zeros((nj, 10))
    for i in range(1, nj):
        joint = model.joints[i]
        code = JOINT_TYPES.get(joint.shortname())
        if code is None:
            return None
        types[i] = code
        if code == 5:
            axes[i] = joint.extract().axis
        placement = model.jointPlacements[i]
        placements[i, :9] = placement.rotation.ravel()
        placements[i, 9:] = placement.translation
        inertia = model.inertias[i]
        rot = inertia.inertia
        inertias[i] = (inertia.mass, *inertia.lever, rot[0, 0], rot[0, 1], rot[1, 1], rot[0, 2],
                       rot[1, 2], rot[2, 2])
    gravity = np.array(model.gravity.vector, dtype=float)
    armature = np.array(model.armature, dtype=float)
    return parents, types, axes, placements, inertias, gravity, armature


_HANDLES: dict[bytes, int | None] = {}


def model_handle(model: pin.Model) -> int | None:
    """The library's handle of a model equal to ``model`` (built once per distinct model), or
    None when it cannot be rebuilt (a joint of another kind) or its ABA / CRBA differ from
    ``pin.aba`` / ``pin.crba`` in any bit on a test state (then the caller uses those)."""
    if not enabled():
        return None
    arrays = _description(model)
    if arrays is None:
        return None
    key = b"".join(a.tobytes() for a in arrays) + np.array([model.nq, model.nv]).tobytes()
    if key in _HANDLES:
        return _HANDLES[key]
    lib = _STATE["lib"]
    handle = int(lib.qm_model_new(model.njoints, *(a.ctypes.data for a in arrays),
                                  model.nq, model.nv))
    if handle < 0 or not _same_as_pinocchio(lib, handle, model):
        _HANDLES[key] = None
        return None
    _HANDLES[key] = handle
    return handle


def _same_as_pinocchio(lib, handle: int, model: pin.Model) -> bool:
    """The library's ABA (without and with external forces), CRBA and joint placements of
    ``handle`` equal ``pin.aba``, ``pin.crba`` and ``pin.forwardKinematics`` of ``model`` bit
    for bit on a state with every coordinate moving."""
    rng = np.random.default_rng(20141)
    nq, nv, nj = model.nq, model.nv, model.njoints
    q = pin.randomConfiguration(model, -np.ones(nq), np.ones(nq))
    v, tau = rng.normal(size=nv), rng.normal(size=nv)
    rows = rng.normal(size=(nj, 6))
    fext = pin.StdVec_Force()
    for row in rows:
        fext.append(pin.Force(row))
    data = model.createData()
    a_ref, m_ref = pin.aba(model, data, q, v, tau), pin.crba(model, data, q)
    af_ref = pin.aba(model, data, q, v, tau, fext).copy()
    pin.forwardKinematics(model, data, q)
    p_ref = np.array([data.oMi[j].homogeneous for j in range(nj)])
    handles, index = np.array([handle], dtype=np.int64), np.zeros(1, dtype=np.int64)
    pushed = np.ones(1, dtype=np.int64)
    a, af, p = np.zeros(nv), np.zeros(nv), np.zeros((nj, 4, 4))
    m0, m1 = np.zeros((nv, nv)), np.zeros((nv, nv))
    lib.qm_aba_columns(1, handles.ctypes.data, q.ctypes.data, nq, v.ctypes.data,
                       tau.ctypes.data, a.ctypes.data, nv, 1, 1, 0, None, None, 0)
    lib.qm_aba_columns(1, handles.ctypes.data, q.ctypes.data, nq, v.ctypes.data,
                       tau.ctypes.data, af.ctypes.data, nv, 1, 1, 0, pushed.ctypes.data,
                       rows.ctypes.data, 6 * nj)
    lib.qm_crba_rows(1, index.ctypes.data, handles.ctypes.data, handles.ctypes.data,
                     q.ctypes.data, nq, m0.ctypes.data, m1.ctypes.data, nv ** 2, 1, 1, 0)
    lib.qm_placements(handle, 0, q.ctypes.data, p.ctypes.data)
    return bool(np.array_equal(a, a_ref) and np.array_equal(af, af_ref)
                and np.array_equal(m0, m_ref) and np.array_equal(m1, m_ref)
                and np.array_equal(p, p_ref) and int(lib.qm_njoints(handle)) == nj)


def reserve_threads(n_threads: int) -> None:
    """Let the library's ABA and CRBA run in up to ``n_threads`` threads at once (one
    Pinocchio data per model and thread: data slots ``0 .. n_threads - 1``); call it while
    nothing flies."""
    if enabled():
        _STATE["lib"].qm_reserve_threads(int(n_threads))
