"""Process-wide JAX settings the engine was measured with: float64 and one XLA:CPU flag.

Nothing here runs on import. :func:`setup_jax` (``gearpd_jax.setup_jax``) applies both; the
``gearpd`` command, the tests and the benchmarks call it first, a user's own program may.

XLA:CPU (jaxlib 0.10) hands some reductions to YNNPACK ("ynn" fusions). For the engine's small
reductions (sums over a particle's 3 components, segment sums of a few thousand contacts) those
calls were measured 1.4× slower per step at N = 3 037 than XLA's own loops, and no faster at
N = 45 (docs/performance.md). ``-reduce`` removes reductions from the YNN fusion types.

Rules: the flag is appended to ``XLA_FLAGS`` only if
* ``GEARPD_KEEP_XLA_FLAGS`` is unset (set it to leave XLA_FLAGS exactly as you gave it),
* XLA_FLAGS does not already name ``xla_cpu_experimental_ynn_fusion_type``, and
* jaxlib is a version the flag is known to exist in (an unknown flag aborts the process).
It takes effect only if JAX's CPU backend has not started yet.
"""

from __future__ import annotations

import os
import sys

_FLAG = "--xla_cpu_experimental_ynn_fusion_type=-reduce"
_KNOWN_JAXLIB = ("0.10.",)


def configure() -> bool:
    """Append the flag when the rules above allow it; True if it was appended."""
    if os.environ.get("GEARPD_KEEP_XLA_FLAGS"):
        return False
    flags = os.environ.get("XLA_FLAGS", "")
    if "xla_cpu_experimental_ynn_fusion_type" in flags:
        return False
    from importlib.metadata import PackageNotFoundError  # noqa: PLC0415
    from importlib.metadata import version as _version

    try:  # the installed version, without importing jaxlib (the package import stays light)
        version = _version("jaxlib")
    except PackageNotFoundError:
        return False
    if not version.startswith(_KNOWN_JAXLIB):
        return False
    os.environ["XLA_FLAGS"] = (flags + " " + _FLAG).strip()
    return True


def setup_jax(x64: bool = True, xla_flags: bool = True) -> None:
    """Enable JAX's float64 mode (``x64``; the default ``precision=64`` needs it) and append the
    XLA:CPU flag by the rules above (``xla_flags``). Call it before JAX runs anything: float64
    applies to arrays made after it, the flag only before the CPU backend starts."""
    import sys  # noqa: PLC0415

    if xla_flags:
        configure()
    if x64:
        if "jax" in sys.modules:
            sys.modules["jax"].config.update("jax_enable_x64", True)
        else:
            os.environ["JAX_ENABLE_X64"] = "1"


def enable_compilation_cache() -> str | None:
    """Persistent XLA compilation cache for the command line and its cluster workers (not for
    library imports).

    Every ``gearpd`` run compiles the same rollouts and hundreds of small host-side kernels of the
    pair-list allocation again; cached on disk, a second run of a small case took 14 s of CPU
    instead of 31 s (docs/performance.md). Directory: ``$GEARPD_CACHE_DIR`` or
    ``~/.cache/gearpd-jax/xla``; ``GEARPD_NO_CACHE=1`` turns it off; a cache directory the user
    already gave JAX (``JAX_COMPILATION_CACHE_DIR``) is left alone. Returns the directory used.
    """
    if os.environ.get("GEARPD_NO_CACHE") or os.environ.get("JAX_COMPILATION_CACHE_DIR"):
        return None
    path = os.environ.get("GEARPD_CACHE_DIR") or os.path.join(
        os.path.expanduser("~"), ".cache", "gearpd-jax", "xla")
    try:
        os.makedirs(path, exist_ok=True)
    except OSError:
        return None
    settings = {"jax_compilation_cache_dir": path, "jax_persistent_cache_min_compile_time_secs": 0.0,
                "jax_persistent_cache_min_entry_size_bytes": 0}
    if "jax" in sys.modules:
        for k, v in settings.items():
            sys.modules["jax"].config.update(k, v)
    else:  # read by JAX when a command imports it (a command that needs no JAX never does)
        os.environ.update({k.upper(): str(v) for k, v in settings.items()})
    return path
