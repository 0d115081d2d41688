"""Names of a package loaded on first use, so that importing it does not import JAX."""

from __future__ import annotations

import importlib


def attach(package: str, exports: dict[str, str]):
    """``(__getattr__, __dir__, __all__)`` for ``package``: ``exports`` maps a public name to
    the module (relative to ``package``) that defines it, ``"module:name"`` where the name there
    differs, or ``"module:"`` for a submodule itself."""

    def __getattr__(name):
        try:
            where = exports[name]
        except KeyError:
            raise AttributeError(f"module {package!r} has no attribute {name!r}") from None
        mod, _, attr = where.partition(":")
        module = importlib.import_module(f"{package}.{mod}")
        value = module if where.endswith(":") else getattr(module, attr or name)
        setattr(importlib.import_module(package), name, value)  # later look-ups skip this
        return value

    def __dir__():
        return sorted(exports)

    return __getattr__, __dir__, sorted(exports)
