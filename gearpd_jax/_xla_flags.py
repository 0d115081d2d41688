"""XLA:CPU settings the engine was measured with (applied once, at import, before JAX starts).

XLA:CPU (jaxlib 0.10) hands some reductions to YNNPACK ("ynn" fusions). For the engine's small
reductions (sums over a particle's 3 components, segment sums of a few thousand contacts) those
calls were measured 1.4× slower per step at N = 3 037 than XLA's own loops, and no faster at
N = 45 (docs/performance.md). ``-reduce`` removes reductions from the YNN fusion types.

Rules: the flag is appended to ``XLA_FLAGS`` only if
* ``GEARPD_KEEP_XLA_FLAGS`` is unset (set it to leave XLA_FLAGS exactly as you gave it),
* XLA_FLAGS does not already name ``xla_cpu_experimental_ynn_fusion_type``, and
* jaxlib is a version the flag is known to exist in (an unknown flag aborts the process).
It takes effect only if no JAX computation ran before ``import gearpd_jax``.
"""

from __future__ import annotations

import os

_FLAG = "--xla_cpu_experimental_ynn_fusion_type=-reduce"
_KNOWN_JAXLIB = ("0.10.",)


def configure() -> bool:
    """Append the flag when the rules above allow it; True if it was appended."""
    if os.environ.get("GEARPD_KEEP_XLA_FLAGS"):
        return False
    flags = os.environ.get("XLA_FLAGS", "")
    if "xla_cpu_experimental_ynn_fusion_type" in flags:
        return False
    from importlib.metadata import PackageNotFoundError, version as _version  # noqa: PLC0415

    try:  # the installed version, without importing jaxlib (the package import stays light)
        version = _version("jaxlib")
    except PackageNotFoundError:
        return False
    if not version.startswith(_KNOWN_JAXLIB):
        return False
    os.environ["XLA_FLAGS"] = (flags + " " + _FLAG).strip()
    return True
