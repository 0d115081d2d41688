"""Lyapunov exponents by Benettin's method: K tangent directions, QR re-orthonormalised.

:func:`lyapunov_spectrum` works on any flow ``x -> x(t + τ)`` of a flat state (pure, forward
differentiable); :func:`dem_lyapunov` wraps a DEM rollout, whose tangents in K directions come
from one dual-number pass of the native block (``resolve_backend(model, tangent="native")``) or
from the JAX steps. The exponents decide which gradient estimators of the long-window objective
can work (the number of positive ones is the cost of shadowing). Units: 1/s.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jax.flatten_util import ravel_pytree


class LyapunovResult(NamedTuple):
    """``exponents`` (K,) 1/s, largest first; ``history`` (n, K) the running estimates after each
    re-orthonormalisation (their convergence); ``time`` the time they average over, s;
    ``kaplan_yorke`` the Kaplan–Yorke dimension of the K exponents (K if their sum stays
    positive); ``n_positive`` the exponents above ``positive_tol``."""

    exponents: np.ndarray
    history: np.ndarray
    time: float
    kaplan_yorke: float
    n_positive: int


def kaplan_yorke(exponents) -> float:
    """D_KY = j + (λ_1 + … + λ_j) / |λ_{j+1}|, j the largest index with a non-negative sum."""
    lam = np.sort(np.asarray(exponents, float))[::-1]
    s = np.cumsum(lam)
    j = int(np.sum(s >= 0))
    if j == 0:
        return 0.0
    if j == lam.size:
        return float(lam.size)
    return j + s[j - 1] / abs(lam[j])


def _qr_step(w):
    q, r = jnp.linalg.qr(w)
    d = jnp.diagonal(r)
    sign = jnp.where(d < 0, -1.0, 1.0).astype(w.dtype)
    return q * sign[None, :], jnp.log(jnp.abs(d))


def lyapunov_spectrum(flow, x0, k: int, n_renorm: int, tau: float, *, key=None,
                      positive_tol: float = 0.0, transient: int = 0) -> LyapunovResult:
    """The K leading Lyapunov exponents of ``flow`` (one step of duration ``tau`` s).

    Args:
        flow: ``x -> x'`` on a flat array (D,), pure; or ``x -> (x', aux)`` is not supported
            here (see :func:`dem_lyapunov` for states with discrete parts).
        x0: start (D,), on or near the attractor.
        k: directions (1 ≤ k ≤ D).
        n_renorm: re-orthonormalisations averaged over.
        tau: time per flow step, s.
        key: PRNG key of the random start directions (default 0).
        transient: flow steps (with renormalisation) discarded before averaging.
    """
    x0 = jnp.asarray(x0)
    d = x0.shape[0]
    if not 1 <= k <= d:
        raise ValueError(f"k: expected 1 <= k <= {d}, got {k}")
    if n_renorm < 1:
        raise ValueError(f"n_renorm: expected >= 1, got {n_renorm}")
    key = jax.random.PRNGKey(0) if key is None else key
    q0, _ = jnp.linalg.qr(jax.random.normal(key, (d, k), x0.dtype))

    def one(carry, _):
        x, q = carry
        y, w = jax.vmap(lambda t: jax.jvp(flow, (x,), (t,)), in_axes=1, out_axes=(None, 1))(q)
        q, logs = _qr_step(w)
        return (y, q), logs

    run = jax.jit(lambda c, n: jax.lax.scan(one, c, None, length=n), static_argnums=1)
    carry = (x0, q0)
    if transient:
        carry, _ = run(carry, transient)
    _, logs = run(carry, n_renorm)
    logs = np.asarray(logs)
    hist = np.cumsum(logs, axis=0) / (tau * np.arange(1, n_renorm + 1))[:, None]
    lam = hist[-1]
    return LyapunovResult(lam, hist, float(tau * n_renorm), kaplan_yorke(lam),
                          int(np.sum(lam > positive_tol)))


def _float_part(s):
    """The continuous state a DEM tangent lives in: positions, velocities, spins, contact
    histories, the carrier's displacement and velocity and the forces of the current step (the
    Verlet kick reads them)."""
    return (s.pos, s.vel, s.angvel, s.pairs.xi, s.wall_xi, s.carrier.z, s.carrier.zdot, s.forces)


def _with_float_part(s, part):
    return eqx.tree_at(lambda st: (st.pos, st.vel, st.angvel, st.pairs.xi, st.wall_xi,
                                   st.carrier.z, st.carrier.zdot, st.forces), s, part)


def dem_lyapunov(model, state, k: int, blocks_per_renorm: int, n_renorm: int, backend=None, *,
                 key=None, positive_tol: float = 0.0, transient: int = 0) -> LyapunovResult:
    """The K leading Lyapunov exponents of a DEM bed from ``state`` (settled first by the
    caller): ``n_renorm`` re-orthonormalisations, each after ``blocks_per_renorm`` pair-list
    blocks. The tangent space is the continuous state (:func:`_float_part`); pair lists, contact
    flags and rebuild decisions follow the primal trajectory, as in the engine's tangents.
    ``backend``: the rollout's (default ``resolve_backend(model, tangent="native")``, all K
    directions in one dual-number pass per block). ``transient``: re-orthonormalisations run and
    discarded first (the random start directions, in mixed units, need a few to align)."""
    from gearpd_jax.dem.integrate import run_blocks  # noqa: PLC0415
    from gearpd_jax.rollout import resolve_backend  # noqa: PLC0415

    backend = resolve_backend(model, tangent="native") if backend is None else backend
    x0, unravel = ravel_pytree(_float_part(state))
    d = x0.shape[0]
    if not 1 <= k <= d:
        raise ValueError(f"k: expected 1 <= k <= {d}, got {k}")
    key = jax.random.PRNGKey(0) if key is None else key
    q0, _ = jnp.linalg.qr(jax.random.normal(key, (d, k), x0.dtype))
    tau = float(model.dt) * model.rebuild_every * blocks_per_renorm

    def advance(s):
        return run_blocks(model, s, blocks_per_renorm, False, backend)[0]

    @jax.jit
    def one(s: Any, q):
        def f(xf):
            nxt = advance(_with_float_part(s, unravel(xf)))
            return ravel_pytree(_float_part(nxt))[0], nxt

        def jvp(t):
            y, ty, nxt = jax.jvp(f, (ravel_pytree(_float_part(s))[0],), (t,), has_aux=True)
            return ty, nxt

        w, nxt = jax.vmap(jvp, in_axes=1, out_axes=(1, None))(q)
        q, logs = _qr_step(w)
        return nxt, q, logs

    s, q, kept = state, q0, []
    for i in range(transient + n_renorm):
        s, q, lg = one(s, q)
        if i >= transient:
            kept.append(np.asarray(lg))
    logs = np.stack(kept)
    hist = np.cumsum(logs, axis=0) / (tau * np.arange(1, n_renorm + 1))[:, None]
    lam = hist[-1]
    return LyapunovResult(lam, hist, tau * n_renorm, kaplan_yorke(lam),
                          int(np.sum(lam > positive_tol)))
