"""Rollouts with the backend chosen once: the native C++ kernel on the CPU, or pure JAX.

:func:`resolve_backend` is the one place where the engine is chosen; :func:`initial_state`,
:func:`step` and :func:`run_blocks` are :mod:`gearpd_jax.dem.integrate`'s with that choice made
for them (``backend=None``: ``resolve_backend(model)``).
"""

from __future__ import annotations

from gearpd_jax.dem import integrate as _integrate
from gearpd_jax.dem.integrate import JAX, Backend


def resolve_backend(model=None, kernel: str = "auto", tangent: str = "reference") -> Backend:
    """The backend a rollout of ``model`` runs on.

    Args:
        model: the :class:`~gearpd_jax.Model` (its law, parameter shapes and frame decide whether
            the native kernel can run it); None: decide by the platform alone.
        kernel: ``"auto"`` (the native kernel on the CPU backend when it builds and supports the
            model, else pure JAX; the environment variable ``GEARPD_KERNEL`` overrides
            ``"auto"``), ``"native"`` (raise if it cannot run) or ``"jax"``. Both give the same
            numbers (tests: native equals reference).
        tangent: how the native block is differentiated, ``"reference"`` or ``"native"`` (see
            :class:`~gearpd_jax.engine.backend.NativeBackend`); ignored by the JAX backend.
    """
    from gearpd_jax.engine import build  # noqa: PLC0415

    if build.resolve(kernel) == "jax":
        return JAX
    from gearpd_jax.engine.backend import NativeBackend  # noqa: PLC0415
    from gearpd_jax.engine.contacts import supports  # noqa: PLC0415

    if model is not None and not supports(model):
        requested, source = build.request(kernel)
        if requested == "native":
            raise ValueError(f"{source}: this model's contact law, parameter shapes or frame "
                             "are not supported by the native kernel (use 'jax' or 'auto')")
        return JAX
    return NativeBackend(tangent=tangent)


def initial_state(model, pos, pairs, vel=None, t0=0.0, backend: Backend | None = None):
    """:func:`gearpd_jax.dem.integrate.initial_state` on ``backend`` (default: resolved)."""
    backend = resolve_backend(model) if backend is None else backend
    return _integrate.initial_state(model, pos, pairs, vel, t0, backend)


def step(model, s, backend: Backend | None = None):
    """:func:`gearpd_jax.dem.integrate.step` on ``backend`` (default: resolved)."""
    return _integrate.step(model, s, resolve_backend(model) if backend is None else backend)


def run_blocks(model, s, n_blocks: int, checkpoint: bool = True, backend: Backend | None = None):
    """:func:`gearpd_jax.dem.integrate.run_blocks` on ``backend`` (default: resolved)."""
    backend = resolve_backend(model) if backend is None else backend
    return _integrate.run_blocks(model, s, n_blocks, checkpoint, backend)
