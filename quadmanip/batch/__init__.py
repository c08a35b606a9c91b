"""Many flights at once: :func:`simulate_batch` (the engine, N vehicles stepped together).

Kept as the documented home of :func:`simulate_batch` (it lives in
:mod:`quadmanip.simulation`, beside :func:`~quadmanip.simulation.simulate`, on the same
engine); :func:`batch_supports` says whether a scenario flies in the batch itself
(:func:`quadmanip.engine.engine_supports`) or one by one.
"""

from ..engine import engine_supports as batch_supports
from ..simulation import simulate_batch

__all__ = ["batch_supports", "simulate_batch"]
