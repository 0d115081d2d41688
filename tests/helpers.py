"""Shared builders for the tests: small models with no gravity or rotation unless asked."""

from __future__ import annotations

import jax
import jax.numpy as jnp

import gearpd_jax as gp
from gearpd_jax.dem.integrate import rebuild_pairs, step
from gearpd_jax.rollout import resolve_backend

STEEL = gp.Material(206e9, 0.28, 7850.0)


def make_model(radius, *, e=0.7, mu=0.0, mu_roll=0.0, dt=1e-8, law=None, omega=0.0, gravity=0.0,
               hole_radius=0.05, depth=0.1, excitation=None, frame="full", carrier=None,
               skin_frac=0.1, rebuild_every=10):
    radius = jnp.asarray(radius, float)
    r_max = float(jnp.max(radius))
    skin = skin_frac * 2 * r_max
    cutoff = 2 * r_max + skin
    box = (2 * hole_radius + 2 * cutoff, 2 * hole_radius + 2 * cutoff, depth + 2 * cutoff)
    return gp.Model(
        radius=radius, material=STEEL, wall_material=STEEL, restitution=jnp.asarray(e, float),
        friction=jnp.asarray(mu, float), rolling_friction=jnp.asarray(mu_roll, float),
        cavity=gp.Cavity(hole_radius, depth, 0.03), gravity=jnp.asarray(gravity, float),
        excitation=excitation if excitation is not None else gp.ConstantSpeed(omega),
        carrier=carrier, dt=jnp.asarray(dt, float), law=law if law is not None else gp.HertzMindlin(),
        frame=frame, skin=skin, rebuild_every=rebuild_every, r_max=r_max, box=box,
    )


def start(model, pos, vel=None, angvel=None, backend=None):
    pos = jnp.asarray(pos, float)
    pairs = gp.allocate_pairs(model, pos, min_per_particle=0)
    s = gp.initial_state(model, pos, pairs, vel=vel, backend=backend)
    if angvel is not None:
        s = s.__class__(**{**{k: getattr(s, k) for k in s.__dataclass_fields__},
                           "angvel": jnp.asarray(angvel, float)})
    return s


def trajectory(model, s, n_steps, backend=None):
    """Step-by-step scan (pair list rebuilt every rebuild_every steps) on ``backend`` (default:
    resolved); returns (state, states). ``states`` holds pos, vel, angvel (n_steps, N, 3) after
    each step."""
    m = model.rebuild_every
    assert n_steps % m == 0
    backend = resolve_backend(model) if backend is None else backend

    def block(st, _):
        st = rebuild_pairs(model, st, backend)

        def one(x, _):
            x = step(model, x, backend)
            return x, (x.pos, x.vel, x.angvel)

        return jax.lax.scan(one, st, None, length=m)

    s, out = jax.jit(lambda st: jax.lax.scan(block, st, None, length=n_steps // m))(s)
    return s, jax.tree.map(lambda a: a.reshape((-1,) + a.shape[2:]), out)
