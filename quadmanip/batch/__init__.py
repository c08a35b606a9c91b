"""Many vehicles at once.

* :mod:`quadmanip.batch.lie`: the free flyer's Lie-group operations over a batch axis;
* :class:`BatchPlant`: the exact coupled plant (RKMK4, ``pin.abaInParallel``) for N vehicles;
* :func:`simulate_batch`: N scenarios flown through the closed loop at once, one
  :class:`~quadmanip.results.SimulationResult` each, equal to ``quadmanip.simulate``'s.
"""

from .loop import batch_supports, simulate_batch
from .plant import BatchInput, BatchPlant

__all__ = ["BatchInput", "BatchPlant", "batch_supports", "simulate_batch"]
