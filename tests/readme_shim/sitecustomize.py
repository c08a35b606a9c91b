"""Imported at start-up by every Python that ``tests/test_readme.py`` starts (it puts this
folder on ``PYTHONPATH``): with ``QUADMANIP_README_FLIGHTS=N``, a sweep flies only the first
``N`` of its flights, so that the README's sweep recipe runs as written in a few seconds.
Nothing else changes; without the variable this module does nothing."""

import os

_FLIGHTS = os.environ.get("QUADMANIP_README_FLIGHTS")

if _FLIGHTS:
    try:
        import quadmanip.sweep as _sweep
    except Exception:  # not installed (yet): pip itself, a fresh venv
        _sweep = None
    if _sweep is not None:
        _all_flights = _sweep.SweepSpec.flights

        def _first_flights(self, *args, **kwargs):
            return _all_flights(self, *args, **kwargs)[: int(_FLIGHTS)]

        _sweep.SweepSpec.flights = _first_flights
