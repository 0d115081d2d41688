"""Gradient estimators: exact autodiff on a short horizon (forward = reverse = central
differences), vmap of the gradient = gradient of vmap, and the long-horizon windowed estimator
against ensemble finite differences with common random packings on a tiny case."""


import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from gearpd_jax.design import estimators as E
from gearpd_jax.design import goals as G
from gearpd_jax.design import objective as D

X0 = (4.0, 0.6, 0.7)
BLOCKS = 5  # 5 blocks × 31 steps ≈ 75 µs of dense-bed contact dynamics


@pytest.fixture(scope="module")
def settled():
    spec = D.DesignSpec(rpm=600, excitation="sine", seeds=(0, 1), settle=1.5e-3, duration=1e-3,
                        config={"hole_depth_mm": 15.0, "overlap_smoothing": 1e-8})
    prep = D.prepare(spec, [X0])
    x = jnp.asarray(X0)
    states = eqx.filter_jit(E.settled_states)(prep, x)
    return spec, prep, x, states


def test_short_horizon_autodiff_fd_forward_reverse_and_vmap(settled):
    """Window of 5 blocks from settled members: grad (of the vmapped ensemble) = jacfwd = central
    differences, and vmap of the per-member gradient = gradient of the vmapped objective."""
    _, prep, x, states = settled

    def f(xx):
        return jnp.mean(E.window_objective(prep, xx, states, BLOCKS))

    ff = eqx.filter_jit(f)
    val = float(ff(x))
    assert val > 0
    g_rev = np.asarray(eqx.filter_jit(jax.grad(f))(x))
    g_fwd = np.asarray(eqx.filter_jit(jax.jacfwd(f))(x))
    np.testing.assert_allclose(g_fwd, g_rev, rtol=1e-8, atol=1e-14 * abs(val))
    # forward mode as the estimators run it: the native dual-number tangent (native kernel only)
    fprep = E._forward_mode(prep)
    g_nat = np.asarray(eqx.filter_jit(jax.jacfwd(
        lambda xx: jnp.mean(E.window_objective(fprep, xx, states, BLOCKS))))(x))
    np.testing.assert_allclose(g_nat, g_rev, rtol=1e-8, atol=1e-14 * abs(val))
    assert g_rev[2] < 0  # more elastic → less dissipated
    assert g_rev[0] != 0
    for k, h_rel, tol in ((0, 1e-6, 5e-2), (2, 1e-5, 1e-3)):
        h = h_rel * float(x[k])
        fd = (float(ff(x.at[k].add(h))) - float(ff(x.at[k].add(-h)))) / (2 * h)
        assert g_rev[k] == pytest.approx(fd, rel=tol), (k, g_rev[k], fd)
    # fill acts through the partial slot's weight only
    h = 1e-6
    fd_fill = (float(ff(x.at[1].add(h))) - float(ff(x.at[1].add(-h)))) / (2 * h)
    assert g_rev[1] == pytest.approx(fd_fill, rel=1e-3, abs=1e-9 * abs(val) / h)

    def member(xx, s):  # one seed's window dissipation (holes summed)
        one = jax.tree.map(lambda a: a[None], s)
        return E.window_objective(prep, xx, one, BLOCKS)[0]

    vg = np.asarray(eqx.filter_jit(jax.vmap(jax.grad(member), in_axes=(None, 0)))(x, states))
    np.testing.assert_allclose(vg.mean(axis=0), g_rev, rtol=1e-10, atol=1e-18)
    assert not np.allclose(vg[0], vg[1])  # the members differ


def test_windowed_estimator_finite_and_consistent_with_ensemble_fd():
    """Long-horizon estimators on a tiny case: dE/de from windowed differentiation and from
    ensemble central differences (common packings) are finite, negative, and agree within a
    factor the bias allows; FD reports its standard error."""
    spec = D.DesignSpec(rpm=600, excitation="sine", seeds=(0, 1, 2), settle=1.5e-3, duration=2e-3,
                        config={"hole_depth_mm": 15.0})
    fd = E.estimate_gradient("fd", spec, X0, vary=("restitution",), h_rel=0.25)
    w = E.estimate_gradient("windowed", spec, X0, vary=("restitution",), window_blocks=4, windows=4)
    for est in (w, fd):
        assert np.all(np.isfinite(est.grad)) and np.all(np.isfinite(est.stderr))
        assert est.value > 0 and est.cost > 0
    assert w.value == pytest.approx(fd.value, rel=0.3)  # same ensemble (windowed: extrapolated)
    for est in (w, fd):  # per-seed samples: one row per member, their mean and s.e. are the estimate
        assert est.samples.shape == (3, 1)
        np.testing.assert_allclose(est.samples.mean(axis=0), est.grad, rtol=1e-12)
        np.testing.assert_allclose(est.samples.std(axis=0, ddof=1) / np.sqrt(3), est.stderr, rtol=1e-12)
    assert fd.grad[0] < 0 and w.grad[0] < 0  # agree in sign
    assert abs(fd.grad[0]) > fd.stderr[0]
    # Magnitude: the windowed estimate ignores how e changes the bed's steady state, which
    # over-states |dE/de| here (see benchmarks/gradients.py); it must stay within a decade.
    assert 0.1 < w.grad[0] / fd.grad[0] < 10.0, (w, fd)


def _geometry(pos, radius, idx, depth=10e-3):
    from types import SimpleNamespace as NS

    from gearpd_jax.dem.cavity import Cavity
    pos = jnp.asarray(pos, float)
    model = NS(n=pos.shape[0], occupancy=None, cavity=Cavity(radius=7.5e-3, depth=depth),
               radius=jnp.full((pos.shape[0],), radius))
    return model, NS(pos=pos, pairs=NS(idx=jnp.asarray(idx, jnp.int32)))


def test_transport_tangent_closed_forms():
    r = 2e-3  # per mm of diameter the radius grows by 0.5 mm
    # a sphere resting on the bottom plate rises by the radius' growth
    model, s = _geometry([[0.0, 0.0, -5e-3 + r - 1e-7]], r, [[0], [1]])
    np.testing.assert_allclose(E.transport_tangent(model, s), [[0.0, 0.0, 0.5e-3]], atol=1e-12)
    # two touching spheres away from every wall move apart symmetrically
    model, s = _geometry([[-r + 5e-8, 0.0, 0.0], [r - 5e-8, 0.0, 0.0]], r, [[0], [1]])
    np.testing.assert_allclose(E.transport_tangent(model, s),
                               [[-0.5e-3, 0.0, 0.0], [0.5e-3, 0.0, 0.0]], rtol=1e-6, atol=1e-12)
    # a sphere in the corner of the mantle and the bottom plate moves in and up
    model, s = _geometry([[7.5e-3 - r + 1e-7, 0.0, -5e-3 + r - 1e-7]], r, [[0], [1]])
    np.testing.assert_allclose(E.transport_tangent(model, s), [[-0.5e-3, 0.0, 0.5e-3]],
                               atol=1e-12)
    # a sphere touching nothing stays
    model, s = _geometry([[0.0, 0.0, 0.0]], r, [[0], [1]])
    np.testing.assert_allclose(E.transport_tangent(model, s), [[0.0, 0.0, 0.0]], atol=1e-15)


def test_transported_window_start_keeps_the_settled_overlaps():
    """On a bed pressed to the wall by the rotation the transport removes most of the overlaps'
    growth a frozen resize causes (weighted least squares: never more), leaves a derivative in e
    unchanged, and gives a finite window derivative in d."""
    from gearpd_jax.dem.cavity import wall_geometry
    from gearpd_jax.dem.smooth import safe_norm
    spec = D.DesignSpec(rpm=600, excitation="none", seeds=(0,), settle=0.01, duration=1e-3,
                        config={"hole_depth_mm": 15.0, "overlap_smoothing": 1e-8})
    prep = D.prepare(spec, [X0])
    x = jnp.asarray(X0)
    states = eqx.filter_jit(E.settled_states)(prep, x)
    s = jax.tree_util.tree_map(lambda a: a[0, 0], states)
    model = D.design_model(prep, x, prep.angles[0])
    t = E.transport_tangent(model, s)
    n = model.n
    i, j = s.pairs.idx
    ic, jc = jnp.minimum(i, n - 1), jnp.minimum(j, n - 1)

    def overlaps(pos, rr):
        return jnp.concatenate([jnp.where(j < n, rr[ic] + rr[jc] - safe_norm(pos[ic] - pos[jc]), -1.0),
                                wall_geometry(model.cavity, pos, rr)[0].ravel()])

    o = overlaps(s.pos, model.radius)
    w = model.occupancy
    weight = jnp.concatenate([jnp.where(j < n, w[ic] * w[jc], 0.0), jnp.repeat(w, 3)])
    weight = jnp.where(o > 0, weight, 0.0)
    assert int(jnp.sum(weight > 0)) >= n  # a bed in contact
    dr = jnp.full_like(model.radius, 0.5e-3)
    frozen = jax.jvp(lambda rr: overlaps(s.pos, rr), (model.radius,), (dr,))[1]
    moved = jax.jvp(overlaps, (s.pos, model.radius), (t, dr))[1]
    res = lambda v: float(jnp.sqrt(jnp.sum(weight * v ** 2)))  # noqa: E731
    assert res(moved) < 0.5 * res(frozen), (res(moved), res(frozen))

    fprep = E._forward_mode(prep)

    def window_grad(k, start):
        return np.asarray(jax.jacfwd(lambda xv: E.window_objective(
            fprep, x.at[k].set(xv), states, 2, False, start))(x[k]))

    np.testing.assert_array_equal(window_grad(2, "transported"), window_grad(2, "frozen"))
    assert np.all(np.isfinite(window_grad(0, "transported")))
    with pytest.raises(ValueError, match="^start:"):
        E.estimate_gradient("windowed", spec, X0, vary=("diameter",), start="dilated")


def test_unknown_estimator_and_variable_are_value_errors():
    spec = D.DesignSpec(excitation="sine")
    with pytest.raises(ValueError, match="^estimator:"):
        E.estimate_gradient("magic", spec, X0)
    with pytest.raises(ValueError, match="^vary:"):
        E.estimate_gradient("fd", spec, X0, vary=("colour",))


def _fake_stencil(monkeypatch, fn, seeds=(0.0, 1.0, 2.0)):
    """Stand-in for the ensemble: per-seed totals fn(design) + a seed offset (common to every
    design, so it cancels in paired differences); per-cycle scaling = identity."""
    calls = []

    def stencil(self, designs, client=None):
        calls.append(list(designs))
        v = np.asarray([[fn(d) + 1e-3 * s for s in seeds] for d in designs])
        # settle_s: what the estimate reports as its settle
        return G.StencilValues(v[None], v, None, 0.05, (False,) * len(designs),
                               (10.0,) * len(designs), (None,))

    monkeypatch.setattr(G.DesignProblem, "stencil", stencil)
    return calls


def _smooth(d):  # f(d, ψ, e) with known derivatives
    return 2.0 * d[0] - 0.3 * d[0] ** 2 + 5.0 * d[1] ** 3 - 1.5 * d[2]


def _dsmooth(d):
    return np.array([2.0 - 0.6 * d[0], 15.0 * d[1] ** 2, -1.5])


def test_fd_one_sided_at_bounds_equals_analytic_derivative(monkeypatch):
    """At the lower diameter bound and the upper fill / restitution bounds the fd stencil is
    forward / backward with the same h (no ValueError), equals the one-sided difference of the
    smooth function exactly and its derivative to O(h); inside it stays central (O(h²))."""
    calls = _fake_stencil(monkeypatch, _smooth)
    spec = D.DesignSpec(excitation="sine")
    vary = ("diameter", "fill", "restitution")
    x = (1.0, 0.95, 0.95)  # a corner: d on its lower bound, ψ and e on their upper bounds
    h_rel = 0.01
    est = E.estimate_gradient("fd", spec, x, vary=vary, h_rel=h_rel)
    assert est.stencil == ("forward", "backward", "backward")
    assert est.cost == 4.0 and len(calls[-1]) == 4  # centre + one point per variable
    for dsg in calls[-1]:
        for v, c in zip(vary, dsg):
            lo, hi = D.BOUNDS[v]
            assert lo <= c <= hi
    h = np.asarray([h_rel * abs(c) for c in x])
    xs = np.asarray(x)
    one_sided = [(_smooth(xs + h * np.eye(3)[0]) - _smooth(xs)) / h[0],
                 (_smooth(xs) - _smooth(xs - h * np.eye(3)[1])) / h[1],
                 (_smooth(xs) - _smooth(xs - h * np.eye(3)[2])) / h[2]]
    np.testing.assert_allclose(est.grad, one_sided, rtol=1e-9)
    np.testing.assert_allclose(est.grad, _dsmooth(x), rtol=0.05)  # O(h) from the curvature
    assert np.all(est.stderr < 1e-9)  # the seed offsets cancel in the paired differences
    assert est.value == pytest.approx(_smooth(x) + 1e-3, rel=1e-12)
    assert est.value_stderr == pytest.approx(1e-3 / np.sqrt(3), rel=1e-9)
    inner = E.estimate_gradient("fd", spec, (4.0, 0.6, 0.7), vary=vary, h_rel=h_rel)
    assert inner.stencil == ("central",) * 3 and inner.cost == 7.0
    np.testing.assert_allclose(inner.grad, _dsmooth((4.0, 0.6, 0.7)), rtol=1e-3)
    # Within h of a bound (not on it) the stencil is one-sided too.
    near = E.estimate_gradient("fd", spec, (1.005, 0.6, 0.7), vary=("diameter",), h_rel=h_rel)
    assert near.stencil == ("forward",)


def test_spsa_one_sided_at_a_bound(monkeypatch):
    """SPSA at a bound: every perturbation stays inside, the bounded component points inward,
    the estimate is finite and, for one variable (no cross-talk), the one-sided difference."""
    calls = _fake_stencil(monkeypatch, _smooth)
    spec = D.DesignSpec(excitation="sine")
    x = (1.0, 0.6, 0.7)
    est = E.estimate_gradient("spsa", spec, x, vary=("diameter",), c_rel=0.01, directions=4)
    assert est.stencil == ("forward",) and est.cost == 5.0
    assert all(d[0] > 1.0 for d in calls[-1][1:])
    fwd = (_smooth((1.01, 0.6, 0.7)) - _smooth(x)) / 0.01
    np.testing.assert_allclose(est.grad, [fwd], rtol=1e-9)
    both = E.estimate_gradient("spsa", spec, (1.0, 0.95, 0.7), vary=("diameter", "fill"),
                               c_rel=0.01, directions=4)
    assert both.stencil == ("forward", "backward") and np.all(np.isfinite(both.grad))
    for dsg in calls[-1]:
        assert 1.0 <= dsg[0] <= 9.0 and 0.2 <= dsg[1] <= 0.95
    mixed = E.estimate_gradient("spsa", spec, (1.0, 0.6, 0.7), vary=("diameter", "fill"),
                                c_rel=0.01, directions=4)
    assert mixed.stencil == ("forward", "one-sided")
    central = E.estimate_gradient("spsa", spec, (4.0, 0.6, 0.7), vary=("diameter",), c_rel=0.01)
    assert central.stencil == ("central",) and central.cost == 9.0


def test_fd_one_sided_on_a_tiny_dem_case_agrees_with_central():
    """Restitution on its upper bound (0.95): the backward stencil runs (no ValueError), is
    finite and has the sign of a central difference inside (more elastic → less dissipated)."""
    spec = D.DesignSpec(rpm=600, excitation="sine", seeds=(0, 1, 2), settle=1.5e-3, duration=2e-3,
                        config={"hole_depth_mm": 15.0})
    edge = E.estimate_gradient("fd", spec, (4.0, 0.6, 0.95), vary=("restitution",), h_rel=0.25)
    mid = E.estimate_gradient("fd", spec, X0, vary=("restitution",), h_rel=0.25)
    assert edge.stencil == ("backward",) and mid.stencil == ("central",)
    assert edge.cost == 2.0 and mid.cost == 3.0
    for est in (edge, mid):
        assert np.all(np.isfinite(est.grad)) and est.value > 0
    assert edge.grad[0] < 0 and mid.grad[0] < 0
