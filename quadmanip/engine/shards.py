"""A large batch in threads: shards of vehicles, each flown by a session of its own.

With the native library (:mod:`quadmanip.engine.native`), a session's steps between two that
need Python are one compiled call that releases Python's lock. A batch of N vehicles in T
threads is then T shards of about N / T vehicles, each built by its own
:class:`~quadmanip.engine.build.VehicleBuilder` (plants, models and work arrays of its own:
nothing Python-side is shared) and flown by its own :class:`~quadmanip.engine.runner.Session`
with the library's data slot of its thread. The vehicles do not interact, so each shard's
vehicles fly exactly as in one session of all of them (``tests/test_native.py`` checks every
vehicle, bit for bit).

A shard that fails (or an interrupt of the caller) cancels the others at their next check
(every 1000 steps: :class:`quadmanip.errors.Cancelled`), and no thread outlives the call.
"""

from __future__ import annotations

import threading
import time
from concurrent.futures import FIRST_EXCEPTION, ThreadPoolExecutor, wait

from . import native
from .runner import Session

__all__ = ["SHARD_MIN", "shard_count", "fly_shards"]

SHARD_MIN = 64
"""Vehicles per thread from which a batch is flown in shards (below it one session's ABA /
CRBA threads are enough)."""


def shard_count(n_vehicles: int, n_threads: int) -> int:
    """How many shards a batch of ``n_vehicles`` built-in vehicles flies in with
    ``n_threads`` threads: 1 (one session) unless the native library is used and every
    thread gets at least :data:`SHARD_MIN` vehicles."""
    if n_threads <= 1 or not native.enabled():
        return 1
    return max(1, min(n_threads, n_vehicles // SHARD_MIN))


def fly_shards(members, n_shards: int, build, *, progress_bar=None):
    """Fly ``members`` (a list of anything ``build`` takes) in ``n_shards`` contiguous shards,
    each in its own thread: ``build(shard)`` returns the shard's vehicles (with a builder of its
    own), flown by a :class:`Session` with the native data slot of its shard. Returns (the
    vehicles in the order of ``members``, the wall time [s]); ``progress_bar`` follows the
    first shard."""
    size = -(-len(members) // n_shards)
    shards = [members[i:i + size] for i in range(0, len(members), size)]
    native.reserve_threads(len(shards))  # one data slot per shard, before any flies
    cancel = threading.Event()

    def fly(slot: int, shard):
        vehicles = build(shard)
        session = Session(vehicles, native_slot=slot)
        session.cancel = cancel
        session.run(progress_bar if slot == 0 else None)
        return vehicles

    t0 = time.perf_counter()
    with ThreadPoolExecutor(len(shards), thread_name_prefix="quadmanip-shard") as pool:
        futures = [pool.submit(fly, slot, shard) for slot, shard in enumerate(shards)]
        try:
            done, _ = wait(futures, return_when=FIRST_EXCEPTION)  # the first failure, if any
            for future in done:
                if future.exception() is not None:
                    raise future.exception()
            flown = [future.result() for future in futures]
        except BaseException:
            cancel.set()  # the other shards stop at their next check; the pool joins them
            raise
    wall = time.perf_counter() - t0
    return [veh for vehicles in flown for veh in vehicles], wall
