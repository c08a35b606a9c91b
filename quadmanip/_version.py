"""The package's version (one place: :data:`quadmanip.__version__` and the result metadata)."""

__version__ = "0.1.0"
