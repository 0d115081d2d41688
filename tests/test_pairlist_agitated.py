"""Pair-list completeness under strong agitation: no missed contact, no lost tangential history.

The case: 10 spheres of 5 mm in the 15 mm × 10 mm hole on a 500 m/s² shaker (240 Hz) on the
rotating gear (600 rpm: ~120 m/s² centrifugal), fixed dt = 5e-7 s (the default is 5.65e-7 s),
from the seed's packing at rest: 2 352 steps (1.18 ms, ~0.3 shaker cycles) with ~16 pair and
~11 wall impacts of ~20 steps each, plus spheres resting against each other.

Two kinds of check:

* per rebuild, exact (no chaos involved): from the bed in flight (after 1 176 steps) a scan
  rebuilds every 2 steps and, at every rebuild, compares the pair slots before and after it
  (every touching pair keeps its history bit for bit and its touching flag), checks the old list
  against brute-force distances (every pair in contact now was in the list the block used) and
  the new one (every pair closer than the cutoff, less the paths travelled since a kept list was
  built, is in it). On the native path also with a real C++ cell-list rebuild at every block
  (otherwise the native rebuild keeps a list while no particle moved 1/8 skin: 7 real rebuilds
  in 2 352 steps). Measured: native 4 841 contact histories carried (1 152 of 1 176 forced
  rebuilds crossed contacts), jax 898 over 376 of 400 rebuilds; nothing missed or changed.
* the driver end to end (``simulate``): rebuilding every 1, 2, 3 steps and at the derived default
  cadence (28 at this dt) gives the same rollout to round-off. The tolerance is the measured
  chaos floor: the same rollout from the packing with one coordinate moved by one ulp (native:
  1.0e-16 m, 1.8e-12 m/s, 7.9e-13 relative dissipation, 7.9e-18 m history). Measured on this
  tree: the pure-JAX path is bit-identical across cadences 1, 2, 3, 28; the native path differs
  by ≤ 4.8e-18 m, 1.6e-13 m/s, 9.1e-14 relative dissipation, 6.0e-19 m history (its kinematics
  table takes the step times as t0 + k dt from the block start, so the excitation's phase
  differs by an ulp between cadences; with a time-independent excitation it is bit-identical
  too). Dropping the carried histories at every rebuild, the fault guarded against, moves the
  positions by ~2e-5 m and the dissipation by ~10 %.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from gearpd_jax import simulation as _simulate
from gearpd_jax.config import SimulationConfig
from gearpd_jax.dem import pairs as _pairs
from gearpd_jax.dem.integrate import JAX, initial_state, rebuild_pairs, run_blocks
from gearpd_jax.engine import build as _native
from gearpd_jax.engine import rebuild as _rebuild
from gearpd_jax.engine.backend import NativeBackend
from gearpd_jax.simulation import allocate_pairs, build, simulate

DT = 5e-7
SETTLE_STEPS = 1176  # = 42 * 28: whole blocks at cadences 1, 2, 3 and the default 28
CFG = SimulationConfig(diameter_mm=5.0, fill=0.62, hole_diameter_mm=15.0, hole_depth_mm=10.0,
                       excitation="sine", sine_accel=500.0, settle=SETTLE_STEPS * DT,
                       duration=SETTLE_STEPS * DT, dt=DT, seed=0)
STEPS = 2 * SETTLE_STEPS

KERNELS = [
    "jax",
    pytest.param("native", marks=pytest.mark.skipif(not _native.available(),
                                                    reason="native kernel not available")),
]


def _model(kernel, rebuild_every):
    model, pos, _ = build(CFG)
    return dataclasses.replace(model, rebuild_every=rebuild_every), pos


def _backend(kernel):
    return NativeBackend() if kernel == "native" else JAX


def test_case_is_ten_spheres_with_default_cadence_28():
    model, _pos, info = build(CFG)
    assert model.n == 10
    assert model.rebuild_every == 28
    assert info["dt_default"] > DT
    assert SETTLE_STEPS % model.rebuild_every == 0 and SETTLE_STEPS % 3 == 0


# -- per rebuild: exact --------------------------------------------------------------------

def _dense(n, pairs):
    """(xi (N, N, 3), touching (N, N), listed (N, N)) of the slots, i < j (padding dropped)."""
    i, j = pairs.idx[0], pairs.idx[1]
    valid = j < n
    xi = jnp.zeros((n + 1, n + 1, 3), pairs.xi.dtype).at[i, j].set(
        jnp.where(valid[:, None], pairs.xi, 0.0))
    tch = jnp.zeros((n + 1, n + 1), bool).at[i, j].set(pairs.touching & valid)
    listed = jnp.zeros((n + 1, n + 1), bool).at[i, j].set(valid)
    return xi[:n, :n], tch[:n, :n], listed[:n, :n]


@pytest.fixture(scope="module")
def agitated():
    """The state after the first 1 176 steps from the packing at rest (default cadence, native
    kernel when available): the bed is then in flight, with impacts and lasting contacts."""
    kernel = "native" if _native.available() else "jax"
    model, pos = _model(kernel, 28)
    backend = _backend(kernel)
    s = initial_state(model, pos, allocate_pairs(model, pos), backend=backend)
    s, _ = jax.jit(lambda m, x: run_blocks(m, x, SETTLE_STEPS // 28, True, backend))(model, s)
    return s


def _rollout_checked(s, kernel, force_real_rebuild, n_blocks, m=2):
    model, _ = _model(kernel, m)
    n, r, cutoff = model.n, float(model.r_max), float(model.cutoff)
    upper = jnp.triu(jnp.ones((n, n), bool), 1)
    backend = _backend(kernel)

    def block(st, _):
        d = jnp.linalg.norm(st.pos[:, None, :] - st.pos[None, :, :], axis=-1)
        xi0, t0, l0 = _dense(n, st.pairs)
        if force_real_rebuild:  # a path over KEEP_FRACTION * skin (< skin / 2) forces a real one
            st = dataclasses.replace(st, pairs=dataclasses.replace(
                st.pairs, path=jnp.maximum(st.pairs.path, 0.2 * model.skin)))
        st = rebuild_pairs(model, st, backend)
        xi1, t1, l1 = _dense(n, st.pairs)
        real = jnp.all(st.pairs.path == 0)  # a kept native list keeps its paths
        out = {
            "missed_old": jnp.sum(upper & (d < 2 * r) & ~l0),  # a contact the last block's list lacked
            # the new list is incomplete: a pair missing from a list built when i and j have
            # since travelled path_i + path_j (0 after a real rebuild; a kept native list keeps
            # its paths) was at least the cutoff apart then, so it is that much closer now at most
            "missed_new": jnp.sum(upper & (d < cutoff - (st.pairs.path[:, None] + st.pairs.path[None, :]))
                               & ~l1),
            "lost_touch": jnp.sum(t0 & ~t1),
            "gained_touch": jnp.sum(t1 & ~t0),
            "xi_changed": jnp.sum(jnp.any(xi0 != xi1, axis=-1)),
            "carried": jnp.sum(t0 & t1 & jnp.any(xi0 != 0, axis=-1)),
            "real": real,
        }
        return backend.block(model, st), out

    s, out = jax.jit(lambda st: jax.lax.scan(block, st, None, length=n_blocks))(s)
    led = s.ledger
    return s, jax.tree.map(np.asarray, out), led


@pytest.mark.parametrize("kernel,force", [pytest.param("jax", False, marks=pytest.mark.slow),
                                          ("native", False), ("native", True)],
                         ids=["jax", "native-keep", "native-rebuild"])
def test_every_rebuild_keeps_every_contact_and_history(agitated, kernel, force):
    if kernel == "native" and not _native.available():
        pytest.skip("native kernel not available")
    n_blocks = STEPS // 2 if kernel == "native" else 400  # the JAX rebuild is slow: 800 steps
    _s, out, led = _rollout_checked(agitated, kernel, force, n_blocks)
    assert not bool(led.overflow) and not bool(led.skin_violation)
    new_pp = int(led.collisions_pp) - int(agitated.ledger.collisions_pp)
    new_pw = int(led.collisions_pw) - int(agitated.ledger.collisions_pw)
    assert new_pp >= 3 and new_pw >= 3, (new_pp, new_pw)
    # nothing missed, nothing lost, histories bit for bit
    for k in ("missed_old", "missed_new", "lost_touch", "gained_touch", "xi_changed"):
        assert out[k].sum() == 0, (k, np.nonzero(out[k])[0][:10])
    # ... and the check had something to check: contacts carried across many real rebuilds
    # (measured: jax 898 contacts over 376 of 400 rebuilds; native 4 841 contacts, its 7 real
    # rebuilds all crossing contacts when it keeps lists, 1 152 of 1 176 when every one is real)
    crossing = (out["carried"] > 0) & out["real"]
    assert out["carried"].sum() >= (150 if kernel == "jax" else 1500), out["carried"].sum()
    need = {("jax", False): 100, ("native", False): 2, ("native", True): 500}[kernel, force]
    assert crossing.sum() >= need, crossing.sum()


def test_a_dropped_history_is_caught(agitated, monkeypatch):
    """The checks can fail: with a rebuild that forgets the carried tangential histories the
    per-rebuild check reports them, and the rollout leaves the round-off band by far."""
    kernel = "native" if _native.available() else "jax"
    name = "rebuild_native" if kernel == "native" else "rebuild"
    n_blocks = STEPS // 2 if kernel == "native" else 400
    good, _, _ = _rollout_checked(agitated, kernel, True, n_blocks)
    where = _rebuild if kernel == "native" else _pairs
    orig = getattr(where, name)

    def forgetful(ps, *args, **kwargs):
        new, overflow, violated = orig(ps, *args, **kwargs)
        return dataclasses.replace(new, xi=jnp.zeros_like(new.xi)), overflow, violated

    monkeypatch.setattr(where, name, forgetful)
    bad, out, _ = _rollout_checked(agitated, kernel, True, n_blocks)
    assert out["xi_changed"].sum() > 100
    assert np.abs(np.asarray(bad.pos) - np.asarray(good.pos)).max() > 1e3 * CEILING["pos"]
    d_good, d_bad = float(good.ledger.dissipated), float(bad.ledger.dissipated)
    assert abs(d_bad - d_good) / d_good > 1e3 * CEILING["diss"]


# -- the driver end to end: cadences agree to round-off --------------------------------------

def _simulate_with(monkeypatch, kernel, rebuild_every, pos=None):
    orig = _simulate.resolve_backend
    monkeypatch.setattr(_simulate, "resolve_backend", lambda *a, **k: _backend(kernel))
    start = None if pos is None else {"pos": pos, "vel": np.zeros_like(pos)}
    res = simulate(CFG, rebuild_every=rebuild_every, progress=False, chunk_steps=SETTLE_STEPS,
                   log=lambda msg: None, start=start)
    monkeypatch.setattr(_simulate, "resolve_backend", orig)
    assert res.summary["reruns"] == {"overflow": 0, "skin": 0}
    assert float(res.state.t) == pytest.approx(STEPS * DT, rel=1e-12)
    return res


def _touching_xi(state):
    p = state.pairs
    key, xi, tch = np.asarray(p.key), np.asarray(p.xi), np.asarray(p.touching)
    return {int(k): xi[q] for q, k in enumerate(key) if tch[q]}


def _diffs(a, b):
    sa, sb = a.state, b.state
    da, db = a.summary["dissipated_J"], b.summary["dissipated_J"]
    xa, xb = _touching_xi(sa), _touching_xi(sb)
    assert set(xa) == set(xb), (sorted(xa), sorted(xb))  # the same pairs in contact at the end
    return {
        "pos": np.abs(np.asarray(sa.pos) - np.asarray(sb.pos)).max(),
        "vel": np.abs(np.asarray(sa.vel) - np.asarray(sb.vel)).max(),
        "angvel": np.abs(np.asarray(sa.angvel) - np.asarray(sb.angvel)).max(),
        "diss": abs(da["total"] - db["total"]) / da["total"],
        "diss_t": abs(da["tangential"] - db["tangential"]) / da["tangential"],
        "xi": max([np.abs(xa[k] - xb[k]).max() for k in xa] + [
            np.abs(np.asarray(sa.wall_xi) - np.asarray(sb.wall_xi)).max()]),
    }


# Absolute ceilings, far above round-off (the one-ulp floor: ~1e-16 m, ~1e-12 relative) and far
# below what a loss does (dropped histories: ~2e-5 m, ~10 % of the dissipation).
CEILING = {"pos": 1e-10, "vel": 1e-7, "angvel": 1e-4, "diss": 1e-7, "diss_t": 1e-7, "xi": 1e-12}


def _check_cadences(monkeypatch, kernel, cadences):
    ref = _simulate_with(monkeypatch, kernel, 1)
    assert ref.summary["collisions"]["particle_particle"] >= 8
    assert ref.summary["collisions"]["particle_wall"] >= 5
    _, pos0, _ = build(CFG)
    pert = pos0.copy()
    pert[0, 0] = np.nextafter(pert[0, 0], 1.0)
    floor = _diffs(ref, _simulate_with(monkeypatch, kernel, 1, pert))
    assert floor["pos"] > 0  # the floor is a real divergence, not a no-op perturbation
    for m in cadences:
        res = _simulate_with(monkeypatch, kernel, m)
        assert res.summary["rebuild_every"] == (m or 28)
        assert res.summary["collisions"] == ref.summary["collisions"], m
        d = _diffs(ref, res)
        for q, v in d.items():
            assert v <= max(10 * floor[q], 1e-300) and v <= CEILING[q], (m, q, v, floor[q])
        assert abs(res.summary["energy_balance_rel_error"]
                   - ref.summary["energy_balance_rel_error"]) < 1e-9, m


@pytest.mark.skipif(not _native.available(), reason="native kernel not available")
def test_cadences_agree_to_round_off_native(monkeypatch):
    _check_cadences(monkeypatch, "native", [2, None])


@pytest.mark.slow
@pytest.mark.parametrize("kernel", KERNELS)
def test_cadences_agree_to_round_off_slow(monkeypatch, kernel):
    _check_cadences(monkeypatch, kernel, [2, 3, None])


# -- a skin violation in a chunk's last block ------------------------------------------------

def test_skin_violation_in_a_chunks_last_block_is_rerun(monkeypatch):
    """A block is skin-checked by the rebuild after it, so a chunk's last block is checked at
    the chunk's end: left to the next chunk, its (possibly incomplete) list would be accepted and
    the next chunk's re-runs, all starting from the same over-skin path, would halve the cadence
    down to 1 and raise a false "moved more than half the skin in one step". The halving itself
    must work on the static ``rebuild_every``. Chunks of one block (settle = 0) and a 6 m/s bed at
    rebuild_every = 100 (0.3 mm > skin / 2 = 0.25 mm per block): the first chunk must be re-run
    once at 50, and the run equal one made at 50."""
    kernel = "native" if _native.available() else "jax"
    cfg = CFG.replace(settle=0.0, duration=1000 * DT)
    _, pos, _ = build(cfg)
    vel = np.zeros_like(pos)
    vel[:, 0] = 6.0
    monkeypatch.setattr(_simulate, "resolve_backend", lambda *a, **k: _backend(kernel))
    msgs = []
    runs = {m: simulate(cfg, rebuild_every=m, progress=False, log=msgs.append,
                        start={"pos": pos, "vel": vel}) for m in (100, 50)}
    a, b = runs[100], runs[50]
    assert a.summary["reruns"] == {"overflow": 0, "skin": 1}, msgs
    assert a.summary["rebuild_every"] == 50
    assert b.summary["reruns"] == {"overflow": 0, "skin": 0}
    assert float(a.state.t) == float(b.state.t)
    np.testing.assert_allclose(np.asarray(a.state.pos), np.asarray(b.state.pos), rtol=0, atol=1e-12)
    assert a.summary["collisions"] == b.summary["collisions"]
