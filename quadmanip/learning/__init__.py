"""Generic learners: Augmented Random Search for linear policies on Gymnasium vector environments.

Nothing here imports the rest of quadmanip; see :mod:`quadmanip.learning.ars`.
"""

from quadmanip.learning.ars import (
    IterationRecord,
    LinearPolicy,
    RolloutResult,
    RunningStats,
    TrainResult,
    evaluate,
    rollout_returns,
    train,
)

__all__ = [
    "IterationRecord",
    "LinearPolicy",
    "RolloutResult",
    "RunningStats",
    "TrainResult",
    "evaluate",
    "rollout_returns",
    "train",
]
