"""Gradient-safe primitives: the only place where kinks and divisions by zero are handled.

Each function has a smoothing scale whose zero limit is the sharp function; at scale 0 it is
the sharp function itself, written with the double-``where`` trick so that gradients stay finite
(zero) at the kink instead of NaN.
"""

from __future__ import annotations

import jax.numpy as jnp


def safe_norm(x, axis=-1, keepdims=False):
    """Euclidean norm with a zero (not NaN) gradient at x = 0."""
    sq = jnp.sum(x * x, axis=axis, keepdims=keepdims)
    pos = sq > 0
    return jnp.where(pos, jnp.sqrt(jnp.where(pos, sq, 1.0)), 0.0)


def safe_div(a, b):
    """a / b where b != 0, else 0 (gradient-safe)."""
    nz = b != 0
    return jnp.where(nz, a / jnp.where(nz, b, 1.0), 0.0)


def safe_pow(x, p):
    """x**p for x > 0, else 0, gradient-safe (used for δ^{1/2}, δ^{1/4} at the contact edge)."""
    pos = x > 0
    return jnp.where(pos, jnp.where(pos, x, 1.0) ** p, 0.0)


def smooth_relu(x, eps):
    """Positive part ``max(x, 0)`` smoothed over the scale ``eps`` (softplus).

    ``eps * log(1 + exp(x / eps))``: error at most ``eps·ln 2`` (at x = 0), decays as
    ``eps·exp(-|x|/eps)``; exactly ``max(x, 0)`` when ``eps == 0``. ``eps`` is a Python float
    (static), so the sharp and smooth laws compile to different code.
    """
    if eps == 0.0:
        return jnp.maximum(x, 0.0)
    return eps * jnp.logaddexp(x / eps, 0.0)


def smooth_saturation(x, eps):
    """Smooth ``min(x, 1)`` for ``x >= 0``, with s(0) = 0 and s(∞) = 1 exactly.

    ``s(x) = (m(x) - m(0)) / (1 - m(0))`` with the hyperbolic soft minimum
    ``m(x) = (x + 1 - sqrt((x - 1)² + eps²)) / 2``. This is the regularised Coulomb limit:
    the friction force is ``μ F_n s(|F_trial| / (μ F_n))``. Sharp ``min(x, 1)`` at eps = 0;
    the deviation from it is O(eps) near x = 1 and O(eps²) elsewhere.
    """
    if eps == 0.0:
        return jnp.minimum(x, 1.0)
    m0 = 0.5 * (1.0 - jnp.sqrt(1.0 + eps * eps))
    m = 0.5 * (x + 1.0 - jnp.sqrt((x - 1.0) ** 2 + eps * eps))
    return (m - m0) / (1.0 - m0)
