"""Many vehicles at once: the free flyer's Lie-group operations over a batch
(:mod:`quadmanip.batch.lie`) and the batched exact plant (:class:`BatchPlant`)."""

from .plant import BatchInput, BatchPlant

__all__ = ["BatchInput", "BatchPlant"]
