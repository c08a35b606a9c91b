"""The compiled part of quadmanip: Pinocchio's ABA and CRBA for the engine's kernels.

Everything else is in pyproject.toml. The library ``quadmanip/engine/native/_dynamics*.so`` is
built from ``quadmanip/engine/native/dynamics.cpp`` against the headers of the Pinocchio,
Boost and Eigen wheels of the build environment (``pin``, ``cmeel-eigen``: pyproject.toml's
build requirements). It is optional: without a C++ compiler the install goes on, and the
engine calls Pinocchio's Python functions instead (the same numbers, slower;
``quadmanip.engine.native.status()`` says which).
"""

import sys
from pathlib import Path

from setuptools import Extension, setup


def _cmeel_include_dirs() -> list[str]:
    """The cmeel prefix's include directories (Pinocchio, Boost; Eigen under eigen3/) found on
    the build environment's path."""
    for entry in sys.path:
        include = Path(entry) / "cmeel.prefix" / "include"
        if (include / "pinocchio").is_dir():
            dirs = [str(include)]
            if (include / "eigen3").is_dir():
                dirs.append(str(include / "eigen3"))
            return dirs
    return []


setup(
    ext_modules=[
        Extension(
            "quadmanip.engine.native._dynamics",
            sources=["quadmanip/engine/native/dynamics.cpp"],
            include_dirs=_cmeel_include_dirs(),
            language="c++",
            # Pinocchio's own compile definitions (its CMake targets'), header-only (no
            # PINOCCHIO_ENABLE_TEMPLATE_INSTANTIATION: nothing is linked from libpinocchio)
            define_macros=[
                ("NDEBUG", None),
                ("BOOST_MPL_LIMIT_LIST_SIZE", "30"),
                ("BOOST_MPL_LIMIT_VECTOR_SIZE", "30"),
                ("BOOST_MPL_CFG_NO_PREPROCESSED_HEADERS", None),
                ("BOOST_FUSION_INVOKE_MAX_ARITY", "12"),
            ],
            extra_compile_args=["-std=c++17", "-O3", "-g0", "-pthread", "-w"],
            extra_link_args=["-pthread"],
            optional=True,
        )
    ]
)
