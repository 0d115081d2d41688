"""The native block (K Verlet steps in one FFI call) against the JAX steps it replaces.

Short horizons only: the bed is chaotic, so two correct implementations that round differently
separate exponentially; over a few hundred steps they agree to ~1e-9 relative.
"""

from __future__ import annotations

import dataclasses

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import gearpd_jax as gp
from gearpd_jax.dem.integrate import JAX as JAX_BACKEND
from gearpd_jax.dem.integrate import run_blocks
from gearpd_jax.engine import build as _native
from gearpd_jax.engine.backend import NativeBackend
from gearpd_jax.engine.block import native_block, reference_block
from gearpd_jax.engine.contacts import supports
from gearpd_jax.engine.rebuild import KEEP_FRACTION, rebuild_native

NATIVE = NativeBackend()
NATIVE_T = NativeBackend(tangent="native")  # the block's tangent on dual numbers in C++
JAX = None  # run_blocks' default: the pure-JAX specification

pytestmark = pytest.mark.skipif(not _native.available(),
                                reason=f"native kernel not built: {_native.reason()}")


def _case(carrier=True, occupancy=False, frame="full", law="hertz", **kw):
    cfg = gp.SimulationConfig(diameter_mm=2.0, hole_depth_mm=6.0, fill=0.6, excitation="sine",
                              carrier=carrier, frame=frame, rolling_friction=0.02, law=law, **kw)
    model, pos, _ = gp.build(cfg)
    if occupancy:
        w = np.linspace(0.0, 1.0, model.n)
        model = eqx.tree_at(lambda m: m.occupancy, model, jnp.asarray(w), is_leaf=lambda x: x is None)
    pairs = gp.allocate_pairs(model, pos)
    vel = np.random.default_rng(1).normal(0.0, 0.5, (model.n, 3))
    s = gp.initial_state(model, pos, pairs, vel=vel)
    # run a little with the JAX kernel so that contacts, histories and spins are live
    s, _ = jax.jit(run_blocks, static_argnums=(2,))(model, s, 60)
    return model, s


def _compare(a, b, rtol):
    for path, x in jax.tree_util.tree_leaves_with_path(a):
        y = b
        for k in path:
            y = y[k.idx] if hasattr(k, "idx") else getattr(y, k.name)
        x, y = np.asarray(x), np.asarray(y)
        name = jax.tree_util.keystr(path)
        if x.dtype == bool or np.issubdtype(x.dtype, np.integer):
            np.testing.assert_array_equal(x, y, err_msg=name)
        else:
            scale = max(float(np.max(np.abs(y), initial=0.0)), 1e-30)
            np.testing.assert_allclose(x, y, rtol=0, atol=rtol * scale, err_msg=name)


@pytest.mark.parametrize("carrier,occupancy,frame,kw", [
    (True, False, "full", {}), (False, True, "full", {}), (False, False, "paper", {}),
    (False, False, "full", {"diameter2_mm": 1.2, "mix": 0.5})],
    ids=["carrier", "occupancy", "paper-frame", "two-size-bed"])
def test_native_block_equals_jax_steps(carrier, occupancy, frame, kw):
    model, s = _case(carrier, occupancy, frame, **kw)
    if kw:
        assert len(set(np.asarray(model.radius).tolist())) == 2
    assert all(np.all(np.isfinite(x)) for x in jax.tree.leaves(s) if jnp.issubdtype(x.dtype, jnp.floating))
    nat = NATIVE
    assert supports(model)
    assert int(s.ledger.collisions_pp) > 0 and int(s.ledger.collisions_pw) > 0
    a = jax.jit(lambda m, x: native_block("reference", m, x))(model, s)
    b = jax.jit(reference_block)(model, s)
    _compare(a, b, 1e-10)
    # and a few blocks with rebuilds through run_blocks (the path rollouts take)
    (sa, ra) = jax.jit(lambda m, x: run_blocks(m, x, 5, True, nat))(model, s)
    (sb, rb) = jax.jit(run_blocks, static_argnums=(2,))(model, s, 5)
    _compare(ra, rb, 1e-8)
    assert float(sa.ledger.dissipated) > float(s.ledger.dissipated)


@pytest.mark.parametrize("coulomb,eps", [("liggghts", 1e-3)], ids=["liggghts"])
def test_native_block_coulomb_forms(coulomb, eps):
    """LIGGGHTS' Coulomb cap (the default "trial" is covered above; its sharp form's forces in
    tests/test_forces.py): the block and its native tangent against the JAX steps."""
    model, s = _case(carrier=False)
    law = dataclasses.replace(model.law, coulomb=coulomb, friction_smoothing=eps)
    model = eqx.tree_at(lambda m: m.law, model, law)
    _compare(jax.jit(lambda m, x: native_block("reference", m, x))(model, s), jax.jit(reference_block)(model, s), 1e-10)
    ref = JAX

    def run(mu, backend):
        return run_blocks(eqx.tree_at(lambda m: m.friction, model, mu), s, 2, True,
                          backend or JAX_BACKEND)[0].ledger.dissipated

    mu0, one = jnp.asarray(0.3), jnp.ones(())
    t_nat = jax.jit(lambda x: jax.jvp(lambda q: run(q, NATIVE_T),
                                      (x,), (one,))[1])(mu0)
    t_ref = jax.jit(lambda x: jax.jvp(lambda q: run(q, ref), (x,), (one,))[1])(mu0)
    np.testing.assert_allclose(t_nat, t_ref, rtol=1e-8)


@pytest.mark.slow  # 51 s; the linear law's native forces are in tests/test_forces.py
def test_native_block_linear_law_and_gradients():
    model, s = _case(carrier=False, law="linear")
    nat = NATIVE
    _compare(jax.jit(lambda m, x: native_block("reference", m, x))(model, s), jax.jit(reference_block)(model, s), 1e-10)

    def objective(e, backend):
        mdl = eqx.tree_at(lambda m: m.restitution, model, e)
        st, _ = run_blocks(mdl, s, 2, True, backend or JAX_BACKEND)
        return st.ledger.dissipated

    e0 = jnp.asarray(0.7)
    ref = JAX
    g_nat = jax.jit(jax.grad(objective))(e0, nat)
    g_ref = jax.jit(jax.grad(objective))(e0, ref)
    np.testing.assert_allclose(g_nat, g_ref, rtol=1e-8)
    t_nat = jax.jvp(lambda e: objective(e, nat), (e0,), (jnp.ones(()),))[1]
    np.testing.assert_allclose(t_nat, g_ref, rtol=1e-8)


def test_native_block_vmap():
    model, s = _case(carrier=True)
    es = jnp.array([0.5, 0.9])
    f = jax.jit(jax.vmap(lambda e: native_block("reference", eqx.tree_at(lambda m: m.restitution, model, e), s)))
    batched = f(es)
    for q, e in enumerate(es):
        one = reference_block(eqx.tree_at(lambda m: m.restitution, model, e), s)
        _compare(jax.tree.map(lambda a, q=q: a[q], batched), one, 1e-10)


def _float_leaves(tree):
    return [np.asarray(x) for x in jax.tree.leaves(tree) if np.asarray(x).dtype != jax.dtypes.float0]


def _close(x, y, tol=1e-8):
    np.testing.assert_allclose(x, y, rtol=0, atol=tol * max(float(np.max(np.abs(y), initial=0)), 1e-30))


def test_native_tangent_equals_reference_jvp():
    """tangent="native" (the block on dual numbers in C++) gives the jvp of the JAX steps: every
    output's tangent, through rebuilds, for restitution, radius and friction at once; jacfwd (the
    directions as lanes of one dual pass) contracts to the same tangent; and under vmap. Reverse
    mode keeps the reference (tested above)."""
    model, s = _case(carrier=False, occupancy=True)
    nat = NATIVE_T
    ref = JAX

    def run(x, backend):  # x = (restitution, radius scale, friction)
        mdl = eqx.tree_at(lambda m: (m.restitution, m.radius, m.friction), model,
                          (x[0], model.radius * x[1], x[2]))
        return run_blocks(mdl, s, 3, True, backend or JAX_BACKEND)

    x0 = jnp.array([0.7, 1.0, 0.3])
    t = jnp.array([1.0, 0.01, 0.5])
    jvp_nat = jax.jit(lambda x, t: jax.jvp(lambda q: run(q, nat), (x,), (t,)))
    jvp_ref = jax.jit(lambda x, t: jax.jvp(lambda q: run(q, ref), (x,), (t,)))
    (pa, ta), (pb, tb) = jvp_nat(x0, t), jvp_ref(x0, t)
    _compare(pa[1], pb[1], 1e-8)  # the records (the jax-md neighbour list orders its slots differently)
    fa, fb = _float_leaves(ta), _float_leaves(tb)
    assert len(fa) == len(fb) and any(np.max(np.abs(y)) > 0 for y in fb)
    for x, y in zip(fa, fb):
        _close(x, y)
    def records(q):
        return [r for r in jax.tree.leaves(run(q, nat)[1]) if jnp.issubdtype(r.dtype, jnp.inexact)]

    jac = jax.jit(jax.jacfwd(records))(x0)  # 3 lanes, one dual pass per block
    for x, y in zip(jac, _float_leaves(tb[1]), strict=True):
        _close(np.asarray(x) @ np.asarray(t), y)
    # batched: vmap over the restitution, native tangents in the batched FFI call
    es = jnp.array([0.5, 0.9])
    vj = jax.jit(jax.vmap(lambda e: jax.jvp(lambda q: run(q, nat), (x0.at[0].set(e),), (t,))[1]))(es)
    for q, e in enumerate(es):
        one = jvp_ref(x0.at[0].set(e), t)[1]
        for x, y in zip(_float_leaves(jax.tree.map(lambda a, q=q: a[q], vj)), _float_leaves(one)):
            _close(x, y)


@pytest.mark.slow  # 36 s; one direction group is test_native_tangent_equals_reference_jvp
def test_native_tangent_direction_groups():
    """More directions than one dual pass holds (kMaxDir = 4: groups of 4 and 1) and two
    directions: jacfwd through the native tangent contracts to the reference jvp, and the value
    taken beside it (vmap of jvp, value unbatched) is the forward run's to rounding."""
    model, s = _case(carrier=True)
    nat = NATIVE_T
    ref = JAX

    def run(x, backend):  # 5 inputs: restitution and friction enter twice
        mdl = eqx.tree_at(lambda m: (m.restitution, m.radius, m.friction), model,
                          (x[0] + x[3], model.radius * x[1], x[2] + x[4]))
        st, rec = run_blocks(mdl, s, 2, True, backend or JAX_BACKEND)
        return rec.dissip_normal + rec.dissip_tangential, st.vel

    x0 = jnp.array([0.7, 1.0, 0.3, 0.0, 0.0])
    t = jnp.array([1.0, 0.01, 0.5, -0.3, 0.2])
    _, t_ref = jax.jit(lambda x: jax.jvp(lambda q: run(q, ref), (x,), (t,)))(x0)
    for k in (5, 2):
        basis = jnp.eye(5)[:k]
        val, jac = jax.jit(lambda x, b: jax.vmap(lambda tt: jax.jvp(lambda z: run(z, nat), (x,), (tt,)),
                                                  out_axes=(None, 0))(b))(x0, basis)
        fwd = jax.jit(lambda x: run(x, nat))(x0)
        for a, b in zip(val, fwd):
            np.testing.assert_allclose(np.asarray(a), np.asarray(b), rtol=1e-10, atol=1e-30)
        if k == 5:
            for j, r in zip(jac, t_ref):
                _close(np.tensordot(np.asarray(t), np.asarray(j), axes=(0, 0)), np.asarray(r))
        else:  # the first two directions alone: the reference jvp along each
            for q in range(2):
                _, rq = jax.jvp(lambda z: run(z, ref), (x0,), (basis[q],))
                for j, r in zip(jac, rq):
                    _close(np.asarray(j)[q], np.asarray(r))


def test_tangent_option_is_checked():
    with pytest.raises(ValueError, match="tangent"):
        NativeBackend(tangent="dual")


@pytest.mark.parametrize("d,depth", [(2.0, 6.0), (1.0, 8.0)])
def test_native_rebuild_equals_jax_md(d, depth):
    """Same pairs, order, history carry-over and flags as jax-md's cell list + sort."""
    from gearpd_jax.dem import pairs as _pairs
    from gearpd_jax.dem.integrate import shifted

    cfg = gp.SimulationConfig(diameter_mm=d, hole_depth_mm=depth, fill=0.6, excitation="sine")
    model, pos, _ = gp.build(cfg)
    ps = gp.allocate_pairs(model, pos)
    rng = np.random.default_rng(0)
    live = np.asarray(ps.idx[1] < model.n)  # padding slots never hold a history
    ps = eqx.tree_at(lambda q: (q.xi, q.touching, q.path), ps,
                     (jnp.asarray(rng.normal(size=ps.xi.shape) * live[:, None]),
                      jnp.asarray((rng.uniform(size=ps.touching.shape) < 0.5) & live),
                      jnp.asarray(rng.uniform(0, 0.6 * model.skin, model.n))))
    moved = pos + jnp.asarray(rng.normal(0, 0.2 * model.skin, pos.shape))
    a, oa, va = jax.jit(lambda q, x: rebuild_native(q, x, model.skin, model.cutoff))(ps, moved)
    b, ob, vb = jax.jit(lambda q, x: _pairs.rebuild(q, shifted(model, x), model.skin))(ps, moved)
    assert int(jnp.sum(a.idx[1] < model.n)) > model.n  # a real list
    assert int(jnp.sum(a.key != b.key)) == 0
    for x, y in ((a.idx, b.idx), (a.xi, b.xi), (a.touching, b.touching), (a.path, b.path)):
        np.testing.assert_array_equal(np.asarray(x), np.asarray(y))
    assert bool(oa) == bool(ob) is False and bool(va) == bool(vb) is True
    # overflow: a list too small for the pairs raises the flag
    small = eqx.tree_at(lambda q: (q.key, q.xi, q.touching), ps,
                        (ps.key[: model.n], ps.xi[: model.n], ps.touching[: model.n]))
    _, o_small, _ = rebuild_native(small, moved, model.skin, model.cutoff)
    assert bool(o_small)


def test_native_rebuild_keeps_a_list_that_is_still_complete():
    """While no particle has travelled more than KEEP_FRACTION of the skin, the native rebuild
    keeps the list (same slots, histories, accumulating paths), and the kept list still holds
    every pair a forced rebuild finds within the contact reach; past the fraction it rebuilds."""
    from gearpd_jax.dem import pairs as _pairs

    cfg = gp.SimulationConfig(diameter_mm=2.0, hole_depth_mm=6.0, fill=0.6, excitation="sine")
    model, pos, _ = gp.build(cfg)
    ps = gp.allocate_pairs(model, pos)
    rng = np.random.default_rng(1)
    live = np.asarray(ps.idx[1] < model.n)
    travel = KEEP_FRACTION * model.skin
    step = rng.normal(size=pos.shape)
    step *= 0.99 * travel / np.linalg.norm(step, axis=1, keepdims=True)  # each moved < travel
    ps = eqx.tree_at(lambda q: (q.xi, q.touching, q.path), ps,
                     (jnp.asarray(rng.normal(size=ps.xi.shape) * live[:, None]),
                      jnp.asarray((rng.uniform(size=ps.touching.shape) < 0.5) & live),
                      jnp.full((model.n,), 0.99 * travel)))
    moved = pos + jnp.asarray(step)
    kept, over, viol = jax.jit(lambda q, x: rebuild_native(q, x, model.skin, model.cutoff))(ps, moved)
    for x, y in ((kept.key, ps.key), (kept.idx, ps.idx), (kept.xi, ps.xi),
                 (kept.touching, ps.touching), (kept.path, ps.path)):
        np.testing.assert_array_equal(np.asarray(x), np.asarray(y))
    assert not bool(over) and not bool(viol)
    forced, _, _ = _pairs.rebuild(ps, moved + model.origin_shift, model.skin)
    i, j = np.asarray(forced.idx)
    real = j < model.n
    d = np.linalg.norm(np.asarray(moved)[i[real]] - np.asarray(moved)[j[real]], axis=1)
    r = np.asarray(model.radius)
    near = d < r[i[real]] + r[j[real]] + model.skin - 2 * travel
    assert near.any() and set(np.asarray(forced.key)[real][near]) <= set(np.asarray(kept.key).tolist())
    # one particle past the fraction: a real rebuild, paths reset
    far = eqx.tree_at(lambda q: q.path, ps, ps.path.at[0].set(1.01 * travel))
    new, _, _ = rebuild_native(far, moved, model.skin, model.cutoff)
    np.testing.assert_array_equal(np.asarray(new.key), np.asarray(forced.key))
    assert float(jnp.max(new.path)) == 0.0


def test_skin_check_ignores_zero_weight_slots():
    """A ghost slot (w = 0) may outrun the skin: it exerts nothing, so it trips nothing; a slot
    of any positive weight still does."""
    from gearpd_jax.dem import pairs as _pairs

    cfg = gp.SimulationConfig(diameter_mm=2.0, hole_depth_mm=6.0, fill=0.6, excitation="sine")
    model, pos, _ = gp.build(cfg)
    ps = gp.allocate_pairs(model, pos)
    path = jnp.zeros(model.n).at[3].set(model.skin)  # slot 3 moved a whole skin
    ps = eqx.tree_at(lambda q: q.path, ps, path)
    w = jnp.ones(model.n).at[3].set(0.0)
    for rebuild in (lambda q, wt: rebuild_native(q, pos, model.skin, model.cutoff, wt),
                    lambda q, wt: _pairs.rebuild(q, pos + model.origin_shift, model.skin, wt)):
        assert bool(rebuild(ps, None)[2]) and bool(rebuild(ps, w.at[3].set(0.01))[2])
        assert not bool(rebuild(ps, w)[2])
