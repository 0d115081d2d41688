"""Gradients of a short rollout's dissipated energy: reverse = forward = central differences.

Short horizon (400 steps of a bed of 8 impacting spheres, friction and rolling resistance on):
the pathwise derivative is valid here; see docs/design.md for long horizons."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import gearpd_jax as gp
from gearpd_jax.rollout import run_blocks

from .helpers import make_model, start

R = 1.5e-3
N = 8


@pytest.fixture(scope="module")
def setup():
    pos = gp.dem.random_packing(N, R * 1.001, 0.0045, 0.007, seed=5, gap=0.004)
    vel = np.random.default_rng(5).normal(size=(N, 3)) * 0.6
    base = make_model(jnp.full(N, R), e=0.7, mu=0.3, mu_roll=0.01, dt=2e-7, omega=60.0,
                      gravity=9.81, hole_radius=0.0045, depth=0.007, rebuild_every=10,
                      law=gp.HertzMindlin(friction_smoothing=1e-2, overlap_smoothing=1e-8))
    s0 = start(base, pos, vel)
    return base, s0


def _dissipation(base, s0, n_blocks=40):
    def f(e, d):
        model = eqx_replace(base, e, d)
        s, _ = run_blocks(model, s0, n_blocks)
        return s.ledger.dissipated

    return f


def eqx_replace(base, e, d):
    import equinox as eqx

    return eqx.tree_at(lambda m: (m.restitution, m.radius), base, (e, jnp.full(N, 0.5 * d)))


def test_short_rollout_gradient_matches_finite_differences(setup):
    base, s0 = setup
    f = jax.jit(_dissipation(base, s0))
    e0, d0 = jnp.asarray(0.7), jnp.asarray(2 * R)
    val = float(f(e0, d0))
    assert val > 0
    g_rev = jax.grad(f, argnums=(0, 1))(e0, d0)
    t_e = jax.jvp(lambda e: f(e, d0), (e0,), (jnp.ones(()),))[1]
    t_d = jax.jvp(lambda d: f(e0, d), (d0,), (jnp.ones(()),))[1]
    assert np.isfinite(float(g_rev[0])) and np.isfinite(float(g_rev[1]))
    assert float(g_rev[0]) == pytest.approx(float(t_e), rel=1e-8)
    assert float(g_rev[1]) == pytest.approx(float(t_d), rel=1e-8)
    # Radius: the smoothed contact switch (1e-8 m) keeps the first-step stiffness of new
    # contacts bounded, so the finite difference converges at h ≪ ε.
    for h_rel, idx in ((1e-4, 0), (1e-7, 1)):
        x0 = (e0, d0)[idx]
        h = float(x0) * h_rel
        plus = list((e0, d0)); minus = list((e0, d0))
        plus[idx] = x0 + h
        minus[idx] = x0 - h
        fd = (float(f(*plus)) - float(f(*minus))) / (2 * h)
        assert float(g_rev[idx]) == pytest.approx(fd, rel=2e-3), (idx, float(g_rev[idx]), fd)
    # restitution up → less dissipated
    assert float(g_rev[0]) < 0


def test_vmap_of_rollout_equals_loop(setup):
    base, s0 = setup
    f = jax.jit(_dissipation(base, s0, n_blocks=10))
    es = jnp.array([0.5, 0.8])
    batched = jax.vmap(lambda e: f(e, jnp.asarray(2 * R)))(es)
    for k in range(2):
        assert float(batched[k]) == pytest.approx(float(f(es[k], jnp.asarray(2 * R))), rel=1e-10)


def test_density_and_hole_gradients_match_finite_differences(setup):
    """The design variables density, hole radius, depth and pitch radius are Model arrays: the
    tangent of a short rollout's dissipation (rotating hole: the pitch radius sets the
    centrifugal field; the bed touches the walls) equals central differences."""
    import equinox as eqx

    base, s0 = setup
    fields = {
        "density": lambda m: m.material.density,
        "hole_radius": lambda m: m.cavity.radius,
        "depth": lambda m: m.cavity.depth,
        "pitch_radius": lambda m: m.cavity.pitch_radius,
    }
    for name, where in fields.items():
        def f(v, where=where):
            s, _ = run_blocks(eqx.tree_at(where, base, v), s0, 40)
            return s.ledger.dissipated

        f = jax.jit(f)
        v0 = jnp.asarray(where(base))
        tangent = float(jax.jvp(f, (v0,), (jnp.ones(()),))[1])
        # lengths: a step well below the contact switch's smoothing (1e-8 m), as for the radius
        h = float(v0) * (1e-6 if name == "density" else 1e-8)
        fd = (float(f(v0 + h)) - float(f(v0 - h))) / (2 * h)
        assert np.isfinite(tangent) and tangent != 0.0, name
        assert tangent == pytest.approx(fd, rel=2e-3), (name, tangent, fd)
