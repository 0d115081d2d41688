"""The native contact kernel against its specification, the pure-JAX reference.

Every output of :func:`gearpd_jax.dem.forces.contacts` (forces, torques, histories, touching flags,
energies, counts, the carrier's wall force) must agree between the native kernel and
the JAX reference on dense random beds with spin, friction, rolling resistance, old histories,
occupancy weights and both contact laws; tangents (jvp, grad) and vmap go through the reference
and must agree too.
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import gearpd_jax as gp
from gearpd_jax.dem.forces import contacts as reference_contacts
from gearpd_jax.engine import build as _native
from gearpd_jax.engine.contacts import contacts as native_contacts
from gearpd_jax.rollout import resolve_backend

from .helpers import make_model

pytestmark = pytest.mark.skipif(not _native.available(),
                                reason=f"native kernel not built: {_native.reason()}")


def _bed(n=40, seed=0, law=None, occupancy=False, dtype=jnp.float64):
    """A jammed random bed in a small hole: many overlaps, walls touched, random motion."""
    rng = np.random.default_rng(seed)
    r = rng.uniform(0.9e-3, 1.1e-3, n)
    model = make_model(r, mu=0.3, mu_roll=0.05, law=law, hole_radius=3e-3, depth=6e-3)
    if occupancy:
        w = rng.uniform(0, 1, n)
        w[:3] = 0.0
        model = eqx.tree_at(lambda m: m.occupancy, model, jnp.asarray(w), is_leaf=lambda x: x is None)
    # positions inside a slightly too small cylinder -> overlaps with walls and each other
    rho = 2.4e-3 * np.sqrt(rng.uniform(0, 1, n))
    th = rng.uniform(0, 2 * np.pi, n)
    pos = np.stack([rho * np.cos(th), rho * np.sin(th), rng.uniform(-2.4e-3, 2.4e-3, n)], 1)
    pairs = gp.allocate_pairs(model, jnp.asarray(pos), min_per_particle=0)
    p = pairs.idx.shape[1]
    xi = rng.normal(0, 1e-7, (p, 3))
    touching = rng.uniform(0, 1, p) < 0.5
    wall_xi = rng.normal(0, 1e-7, (n, 3, 3))
    wall_touching = rng.uniform(0, 1, (n, 3)) < 0.5
    f = lambda a: jnp.asarray(a, dtype)  # noqa: E731
    args = (f(pos), f(rng.normal(0, 0.05, (n, 3))), f(rng.normal(0, 50, (n, 3))), pairs.idx,
            f(xi), jnp.asarray(touching), f(wall_xi), jnp.asarray(wall_touching))
    if dtype != jnp.float64:
        model = jax.tree.map(lambda a: a.astype(dtype) if eqx.is_inexact_array(a) else a, model)
    return model, args


_KERNELS = {"native": native_contacts, "jax": reference_contacts}


def _both(model, args):
    nat = jax.jit(lambda *a: native_contacts(model, *a))(*args)
    ref = jax.jit(lambda *a: reference_contacts(model, *a))(*args)
    return nat, ref


def _assert_close(nat, ref, rtol):
    for name in nat._fields:
        a, b = np.asarray(getattr(nat, name)), np.asarray(getattr(ref, name))
        assert a.shape == b.shape and a.dtype == b.dtype, name
        if a.dtype == bool or np.issubdtype(a.dtype, np.integer):
            np.testing.assert_array_equal(a, b, err_msg=name)
        else:
            scale = max(np.max(np.abs(b)), 1e-300)
            np.testing.assert_allclose(a, b, rtol=0, atol=rtol * scale, err_msg=name)


@pytest.mark.parametrize("law,occupancy", [
    *[pytest.param(law, occ, id=f"{name}-{'occupancy' if occ else 'whole'}")
      for name, law in (("hertz", gp.HertzMindlin()),
                        ("hertz-smooth", gp.HertzMindlin(overlap_smoothing=2e-7,
                                                         friction_smoothing=0.05)),
                        ("hertz-norolling", gp.HertzMindlin(rolling=False)),
                        ("linear", gp.LinearSpringDashpot()))
      for occ in (False, True)],
    # the other Coulomb cap and the sharp laws: the whole bed (occupancy does not touch the law)
    *[pytest.param(law, False, id=name)
      for name, law in (("hertz-sharp", gp.HertzMindlin(friction_smoothing=0.0)),
                        ("hertz-liggghts", gp.HertzMindlin(coulomb="liggghts")),
                        ("hertz-liggghts-sharp", gp.HertzMindlin(coulomb="liggghts",
                                                                 friction_smoothing=0.0)),
                        ("linear-liggghts", gp.LinearSpringDashpot(coulomb="liggghts")),
                        ("table4", gp.TabulatedSpringDashpot()))],
])
def test_native_equals_reference(law, occupancy):
    model, args = _bed(law=law, occupancy=occupancy)
    nat, ref = _both(model, args)
    assert int(ref.new_pp) > 0 and int(ref.new_pw) > 0  # the bed exercises every branch
    assert float(ref.u_n) > 0 and float(ref.u_t) > 0
    _assert_close(nat, ref, 1e-12)


def test_native_float32():
    model, args = _bed(dtype=jnp.float32)
    nat, ref = _both(model, args)
    assert nat.f_el.dtype == jnp.float32
    _assert_close(nat, ref, 2e-4)


def test_native_vmap_equals_loop():
    model, args = _bed()
    scale = jnp.array([1.0, 0.5, 2.0])
    f = jax.jit(jax.vmap(lambda s, *a: native_contacts(model, a[0], s * a[1], *a[2:]),
                         in_axes=(0,) + (None,) * len(args)))
    batched = f(scale, *args)
    for k, s in enumerate(scale):
        one = reference_contacts(model, args[0], s * args[1], *args[2:])
        _assert_close(jax.tree.map(lambda a, k=k: a[k], batched), one, 1e-12)


def test_native_tangents_are_the_references():
    """jvp and grad through the native path equal those of the reference (custom_jvp)."""
    model, args = _bed(n=20)
    nat_m, ref_m = "native", "jax"

    def energy(kernel, e, pos):
        mdl = eqx.tree_at(lambda m: m.restitution, model, e)
        c = _KERNELS[kernel](mdl, pos, *args[1:])
        return jnp.sum(c.f_nd * args[1]) + c.u_n + jnp.sum(c.f_t**2)

    e0 = jnp.asarray(0.7)
    g_nat = jax.jit(jax.grad(lambda e, p: energy(nat_m, e, p), argnums=(0, 1)))(e0, args[0])
    g_ref = jax.jit(jax.grad(lambda e, p: energy(ref_m, e, p), argnums=(0, 1)))(e0, args[0])
    for a, b in zip(g_nat, g_ref):
        np.testing.assert_allclose(a, b, rtol=1e-10, atol=1e-10 * float(jnp.max(jnp.abs(b))))
    t_nat = jax.jvp(lambda p: energy(nat_m, e0, p), (args[0],), (jnp.ones_like(args[0]),))
    t_ref = jax.jvp(lambda p: energy(ref_m, e0, p), (args[0],), (jnp.ones_like(args[0]),))
    np.testing.assert_allclose(t_nat, t_ref, rtol=1e-10)


def test_kernel_selection_errors():
    model, args = _bed(n=10)
    with pytest.raises(ValueError, match="kernel"):
        resolve_backend(model, "fortran")
    assert resolve_backend(model, "jax").name == "jax"
    assert resolve_backend(model, "native").name == "native"
    assert _native.resolve("jax") == "jax"
    assert _native.resolve("native") == "native"
    # a law the native kernel does not implement: 'auto' falls back, 'native' refuses
    odd = eqx.tree_at(lambda m: m.friction, model, jnp.full((10,), 0.3))
    assert resolve_backend(odd, "auto").name == "jax"
    with pytest.raises(ValueError, match="^kernel='native': .*not supported"):
        resolve_backend(odd, "native")


def test_kernel_env_native_refuses_unsupported_model(monkeypatch):
    """GEARPD_KERNEL=native is a request for the native kernel like kernel='native': a model it
    cannot run is refused, naming the variable, not run on the JAX kernel behind its back."""
    model, _ = _bed(n=10)
    odd = eqx.tree_at(lambda m: m.friction, model, jnp.full((10,), 0.3))
    monkeypatch.setenv("GEARPD_KERNEL", "native")
    assert resolve_backend(model).name == "native"
    with pytest.raises(ValueError, match="^GEARPD_KERNEL=native: .*not supported"):
        resolve_backend(odd)
    assert resolve_backend(odd, "jax").name == "jax"  # an explicit argument still wins
    monkeypatch.setenv("GEARPD_KERNEL", "jax")
    assert resolve_backend(model).name == "jax"


def test_fallback_without_compiler(monkeypatch):
    """No compiler: 'auto' warns once and uses the JAX kernel; 'native' raises, naming why."""
    monkeypatch.setattr(_native, "_STATE", {"ok": False, "path": None, "reason": "no C++ compiler found"})
    with pytest.warns(RuntimeWarning, match="pure-JAX"):
        assert _native.resolve("auto") == "jax"
    assert _native.resolve("auto") == "jax"  # warned once
    with pytest.raises(ValueError, match="^kernel='native': .*no C\\+\\+ compiler"):
        _native.resolve("native")
    monkeypatch.setenv("GEARPD_KERNEL", "jax")
    monkeypatch.setattr(_native, "_STATE", {"ok": True})
    assert _native.resolve("auto") == "jax"  # the environment overrides 'auto'
