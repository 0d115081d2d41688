"""Batched evaluation over speeds: one compiled program for speeds × seeds equals the
one-speed-at-a-time loop, its batched gradient matches finite differences, the batch sharded
over two CPU devices equals the unsharded batch, the large-sphere count cap, and the batched
sweep's resume."""

import csv
import json
import os
import subprocess
import sys
import textwrap

import jax.numpy as jnp
import numpy as np
import pytest

import gearpd_jax as gp
import gearpd_jax.design.batch as B
import gearpd_jax.design.sweeps as sweep_mod
from gearpd_jax.design import objective as D

RPMS = (300.0, 900.0, 1500.0)
X = (4.0, 0.5, 0.7)  # 8 slots of 4 mm in a 10 mm × 10 mm hole
SPEC_KW = {"excitation": "sine", "seeds": (0, 1), "settle": 8e-4, "duration": 4e-4,
           "config": {"hole_depth_mm": 10.0, "hole_diameter_mm": 10.0}}
SPEC = D.DesignSpec(rpm=600.0, **SPEC_KW)


@pytest.fixture(scope="module")
def batched():
    """The batch of all speeds × seeds (one compilation)."""
    sb = B.prepare_speeds(SPEC, RPMS, [X])
    before = B.TRACES["count"]
    ev = B.evaluate_speeds(SPEC, RPMS, *X, batch=sb, devices=1)
    assert B.TRACES["count"] == before + 1  # one compilation for all speeds × seeds
    # other speeds, same structure (shared settings): the compiled program is reused
    ev2 = B.evaluate_speeds(SPEC, (450.0, 600.0, 750.0), *X, devices=1, settings=sb.settings)
    assert B.TRACES["count"] == before + 1 and ev2.per_seed_J.shape == (3, 2)
    return sb, ev


def _loop(sb, x):
    """The speeds one by one through the ensemble function of the design module."""
    fn = D.jitted_ensemble(sb.template)
    out = []
    for p in sb.preps:
        tot, bad = fn(p, jnp.asarray(x))[:2]
        assert not bool(np.any(bad))
        out.append(np.asarray(tot))
    return np.array(out)


def test_batched_equals_loop(batched):
    sb, ev = batched
    assert ev.per_seed_J.shape == (3, 2) and ev.members == 6 and ev.chunk == 2
    assert np.all(ev.per_seed_J > 0)
    # the speeds differ: the excitation's omega is a per-member leaf, not the first speed's
    assert len({round(float(v), 12) for v in ev.dissipated_J}) == 3
    omegas = np.asarray(sb.models.excitation.omega)
    np.testing.assert_allclose(omegas, np.asarray(RPMS) * 2 * np.pi / 60, rtol=1e-15)
    loop = _loop(sb, X)
    np.testing.assert_allclose(ev.per_seed_J, loop, rtol=1e-12, atol=0)
    # per-cycle scaling per speed: 60 / (24 rpm) over the window
    np.testing.assert_allclose(ev.dissipated_per_cycle_J * 24 * np.asarray(RPMS) / 60 * sb.template.measured_time,
                               ev.dissipated_J, rtol=1e-12)


@pytest.mark.slow
def test_batched_gradient_matches_fd_and_reverse():
    """Forward- and reverse-mode gradients batched over speeds (short horizon, smoothed contact
    switch): equal to each other and to central differences of the loop."""
    spec = D.DesignSpec(rpm=600.0, **{**SPEC_KW, "config": {**SPEC_KW["config"], "overlap_smoothing": 1e-8}})
    sb = B.prepare_speeds(spec, RPMS, [X])
    fwd = B.evaluate_speeds(spec, RPMS, *X, grad="forward", vary=("restitution",), batch=sb, devices=1)
    rev = B.evaluate_speeds(spec, RPMS, *X, grad="reverse", vary=("restitution",), batch=sb, devices=1)
    np.testing.assert_allclose(rev.grad_per_cycle, fwd.grad_per_cycle, rtol=1e-9)
    # forward mode's values come from the dual-number pass (the same steps, its sums in another
    # order than the forward kernel's SIMD lanes): equal to rounding
    np.testing.assert_allclose(fwd.per_seed_J, _loop(sb, X), rtol=1e-10)
    h = 1e-6
    fd = (_loop(sb, X[:2] + (X[2] + h,)) - _loop(sb, X[:2] + (X[2] - h,))).mean(axis=1) / (2 * h)
    scale = np.array([p.mesh_period / p.measured_time for p in sb.preps])
    # 300 and 900 rpm; at 1500 rpm the 1.2 ms rollout already crosses non-smooth events (a
    # tangential history reset when a contact opens) within the difference step: 12 % apart
    np.testing.assert_allclose(fwd.grad_per_cycle[:2, 0], (fd * scale)[:2], rtol=1e-3)


@pytest.mark.slow  # 20 s: the scale-out path (a subprocess with two CPU devices)
def test_sharded_over_two_cpu_devices_equals_unsharded(batched, tmp_path):
    _, ev = batched
    script = textwrap.dedent(f"""
        import json, sys
        import jax
        import gearpd_jax.design.batch as B
        from gearpd_jax.design import objective as D
        assert len(jax.devices()) == 2, jax.devices()
        spec = D.DesignSpec(rpm=600.0, **{SPEC_KW!r})
        ev = B.evaluate_speeds(spec, {RPMS!r}, *{X!r}, devices=None)
        # 6 members over 2 devices, 2 per vmap: each device pads its 3 members to 4
        assert ev.devices == 2 and ev.members == 6 and ev.chunk == 2
        json.dump({{"per_seed": ev.per_seed_J.tolist()}}, open(sys.argv[1], "w"))
    """)
    out = tmp_path / "sharded.json"
    env = dict(os.environ, XLA_FLAGS="--xla_force_host_platform_device_count=2", JAX_PLATFORMS="cpu")
    r = subprocess.run([sys.executable, "-c", script, str(out)], env=env, capture_output=True,
                       text=True, timeout=240, check=False)
    assert r.returncode == 0, r.stderr[-3000:]
    got = json.loads(out.read_text())
    np.testing.assert_allclose(np.array(got["per_seed"]), ev.per_seed_J, rtol=1e-12, atol=0)


def test_large_spheres_are_capped_at_the_packable_count():
    spec = D.DesignSpec(rpm=600.0, excitation="sine", seeds=(0, 1), settle=0.0, duration=1e-4)
    n_req = float(D.continuous_count(9e-3, 0.6, 7.5e-3, 30e-3))
    assert n_req == pytest.approx(5.0)
    prep = D.prepare(spec, [(9.0, 0.6, 0.7)])
    n_eff, n_asked, capped = D.counts(prep, 9.0, 0.6)
    assert capped and n_asked == pytest.approx(n_req) and n_eff == prep.n_cap < n_req
    assert prep.model.n == int(prep.n_cap) and prep.pos.shape == (2, prep.model.n, 3)
    # the capped slots are whole particles, not overlapping (at the design's 9 mm) and inside
    # the hole
    w = np.asarray(D.design_model(prep, jnp.asarray((9.0, 0.6, 0.7)), 0.0).occupancy)
    np.testing.assert_array_equal(w, np.ones(prep.model.n))
    for p in np.asarray(prep.pos):
        d = np.linalg.norm(p[:, None] - p[None], axis=-1) + np.eye(len(p))
        assert d.min() >= 9e-3
        assert np.all(np.hypot(p[:, 0], p[:, 1]) <= 7.5e-3 - 4.5e-3 + 1e-12)
    # a design the generator can pack is not capped
    small = D.prepare(spec, [(3.0, 0.6, 0.7)])
    assert small.n_cap == float("inf") and not D.counts(small, 3.0, 0.6)[2]
    # an explicit count keeps the clear error (the contract of gearpd simulate's generator)
    with pytest.raises(ValueError, match="^fill:"):
        D.prepare(spec, [(9.0, 0.6, 0.7)], n_slots=6)
    with pytest.raises(ValueError, match="^fill:"):
        gp.dem.random_packing(6, 4.5e-3, 7.5e-3, 30e-3)


def _rows(path):
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))


@pytest.mark.slow  # 60 s; the resume logic is also tested with a stub (tests/test_optimize.py)
def test_batched_sweep_appends_per_batch_and_resumes(monkeypatch, tmp_path):
    """One batched call per diameter over the missing speeds; interrupted after the first
    diameter's batch, the rerun computes only the other diameters."""
    calls = []

    def fake(spec, rpms, d, f, e, **kw):
        if len(calls) == 1 and not getattr(fake, "resumed", False):
            raise KeyboardInterrupt
        calls.append((d, tuple(rpms)))
        r = np.asarray(rpms, float)
        per_seed = np.stack([r * d * 1e-5] * 2, axis=1)
        return B.SpeedEvaluation(r, (d, f, e), r * d * 1e-6, r * 1e-9, r * d * 1e-5, per_seed,
                                 None, None, (), 7.0, 9.5 if d > 4 else 7.0, d > 4, 8,
                                 kw["settings"]["dt"], 20, 0.5, len(r) * 2, 1, 2)

    monkeypatch.setattr(sweep_mod, "evaluate_speeds", fake)
    out = tmp_path / "s.csv"
    kw = {"progress": False, "log": lambda m: None, "excitation": "sine"}
    with pytest.raises(KeyboardInterrupt):
        sweep_mod.sweep(str(out), [200, 400, 600], [3, 5], **kw)
    rows = _rows(out)
    assert len(rows) == 3 and {float(r["diameter_mm"]) for r in rows} == {3.0}
    fake.resumed = True
    new = sweep_mod.sweep(str(out), [200, 400, 600], [3, 5], **kw)
    assert len(new) == 3 and calls == [(3.0, (200.0, 400.0, 600.0)), (5.0, (200.0, 400.0, 600.0))]
    rows = _rows(out)
    assert len(rows) == 6
    capped = [r for r in rows if float(r["diameter_mm"]) == 5.0]
    assert all(r["status"].startswith("capped") and float(r["n_requested"]) == 9.5 for r in capped)
    for d in ("3.0", "5.0"):  # one dt for every speed of a diameter
        assert len({r["dt_s"] for r in rows if r["diameter_mm"] == d}) == 1
    # a new speed: only that speed is computed, with the sweep-wide settings of all speeds
    sweep_mod.sweep(str(out), [200, 400, 600, 800], [3, 5], **kw)
    assert calls[2:] == [(3.0, (800.0,)), (5.0, (800.0,))]
    assert len(_rows(out)) == 8


@pytest.mark.slow  # 26 s; the one-time re-run rule is also tested on the stencil (tests/test_design.py)
def test_sweep_reruns_a_tripped_batch_then_records_it_as_failed(monkeypatch, tmp_path):
    """Health flags trip: one re-run with more head-room and half the cadence; tripping again
    writes 'failed' rows, the sweep goes on, and a rerun of the sweep retries only those."""
    calls = []

    def fake(spec, rpms, d, f, e, **kw):
        calls.append((d, kw["settings"]["rebuild_every"], kw.get("batch") is not None))
        if d == 3.0 and not getattr(fake, "healed", False):
            raise FloatingPointError("speed batch: pair-list overflow")
        r = np.asarray(rpms, float)
        per_seed = np.stack([r * d * 1e-5] * 2, axis=1)
        return B.SpeedEvaluation(r, (d, f, e), r * d * 1e-6, r * 1e-9, r * d * 1e-5, per_seed,
                                 None, None, (), 7.0, 7.0, False, 8, kw["settings"]["dt"], 20,
                                 0.5, len(r) * 2, 1, 2)

    monkeypatch.setattr(sweep_mod, "evaluate_speeds", fake)
    monkeypatch.setattr(sweep_mod, "prepare_speeds", lambda *a, **k: ("batch", k["extra_capacity"]))
    out = tmp_path / "s.csv"
    kw = {"progress": False, "log": lambda m: None, "excitation": "sine"}
    sweep_mod.sweep(str(out), [600], [3, 4], **kw)
    cadence = calls[0][1]
    assert calls[:2] == [(3.0, cadence, False), (3.0, max(1, cadence // 2), True)]
    rows = _rows(out)
    assert [r["status"].split(":")[0] for r in rows] == ["failed", "ok"]
    fake.healed = True
    sweep_mod.sweep(str(out), [600], [3, 4], **kw)
    assert calls[-1][0] == 3.0 and len(calls) == 4  # only the failed diameter again
    assert [r["status"].split(":")[0] for r in _rows(out)] == ["failed", "ok", "ok"]
