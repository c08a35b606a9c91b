"""Many flights at once: :func:`simulate_batch` (the engine, N vehicles stepped together).

Kept as the documented home of :func:`simulate_batch` (it lives in
:mod:`quadmanip.simulation`, beside :func:`~quadmanip.simulation.simulate`, on the same
engine), where every scenario flies.
"""

from ..simulation import simulate_batch

__all__ = ["simulate_batch"]
