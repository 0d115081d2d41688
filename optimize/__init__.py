"""The optax design search: Adam over (diameter, filling rate, restitution) with a selectable
gradient estimator, multi-start, an iterate log, and the brute-force sweep it is compared with.
``python -m optimize --help`` for the command line.

The names are loaded on first use, so that the command line's ``--help`` does not import JAX."""

__all__ = ["SearchResult", "bruteforce", "search"]


def __getattr__(name):
    if name in __all__:
        from . import _search  # noqa: PLC0415

        return getattr(_search, name)
    raise AttributeError(f"module 'optimize' has no attribute {name!r}")
