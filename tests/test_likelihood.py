"""The likelihood-ratio feasibility measures: the direct acceleration derivative at a fixed state
against central differences, the score's variance rate from it, the noise bound."""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from gearpd_jax.dem.integrate import evaluate
from gearpd_jax.design import estimators as E
from gearpd_jax.design import likelihood as L
from gearpd_jax.design import objective as D

X = (4.0, 0.6, 0.7, 0.3)


@pytest.fixture(scope="module")
def settled():
    # shaken hard so that the bed has sliding and impacting contacts at the sampled state
    spec = D.DesignSpec(rpm=600.0, excitation="sine", seeds=(0,), settle=1.5e-3, duration=2e-4,
                        config={"hole_depth_mm": 10.0, "hole_diameter_mm": 12.0,
                                "sine_accel": 1000.0})
    prep = D.prepare(spec, [X])
    states = eqx.filter_jit(E.settled_states)(prep, jnp.asarray(X))
    state = jax.tree_util.tree_map(lambda a: a[0, 0], states)
    return prep, state, prep.angles[0]


def _accelerations(prep, x, state, angle):
    model = D.design_model(prep, jnp.asarray(x), angle)
    s = state
    ev = evaluate(model, s.pos, s.vel, s.angvel, s.t, s.pairs, s.wall_xi, s.wall_touching,
                  s.carrier.z, s.carrier.zdot, prep.backend)
    w = model.occupancy if model.occupancy is not None else jnp.ones(model.n)
    return (ev.forces.force / (w[:, None] * model.mass[:, None]),
            ev.forces.torque / (w[:, None] * model.inertia[:, None]))


def test_acceleration_derivative_matches_central_differences(settled):
    prep, state, angle = settled
    da, dal = L.acceleration_derivative(prep, X, ("restitution", "friction"), state, angle)
    assert float(jnp.linalg.norm(da[0])) > 0 and float(jnp.linalg.norm(dal[1])) > 0
    for k, name in enumerate(("restitution", "friction")):
        i = D.INDEX[name]
        h = 1e-6
        up = _accelerations(prep, tuple(v + (h if j == i else 0.0) for j, v in enumerate(X)),
                            state, angle)
        dn = _accelerations(prep, tuple(v - (h if j == i else 0.0) for j, v in enumerate(X)),
                            state, angle)
        for got, a, b in ((da[k], up[0], dn[0]), (dal[k], up[1], dn[1])):
            fd = (a - b) / (2 * h)
            scale = float(jnp.linalg.norm(fd))
            if scale == 0.0:
                assert float(jnp.linalg.norm(got)) == 0.0
            else:
                assert float(jnp.linalg.norm(got - fd)) / scale < 1e-4, name


def test_score_variance_rate_sums_translation_and_weighted_spin(settled):
    prep, state, angle = settled
    vary = ("restitution", "friction")
    da, dal = L.acceleration_derivative(prep, X, vary, state, angle)
    model = D.design_model(prep, jnp.asarray(X), angle)
    r2 = np.asarray(model.inertia / model.mass)  # 0.4 r²
    w = np.asarray(model.occupancy)  # the partial slot counts by its weight
    assert w.min() < 1.0
    expect = [float(np.sum(w * (np.sum(np.asarray(da[k]) ** 2, -1)
                                + r2 * np.sum(np.asarray(dal[k]) ** 2, -1)))) for k in range(2)]
    got = np.asarray(L.score_variance_rate(prep, X, vary, state, angle))
    np.testing.assert_allclose(got, expect, rtol=1e-12)
    assert np.all(got > 0)


def test_geometry_variables_are_refused(settled):
    prep, state, angle = settled
    with pytest.raises(ValueError, match="vary: 'diameter'"):
        L.acceleration_derivative(prep, X, ("diameter",), state, angle)


def test_noise_for_bias_injects_that_fraction_of_the_power():
    sigma = L.noise_for_bias(0.01, 0.48, 0.015)
    assert L.noise_power(sigma, 0.015) == pytest.approx(0.01 * 0.48, rel=1e-12)
    for kw, name in (({"beta": 0.0}, "beta"), ({"dissipated_power": -1.0}, "dissipated_power"),
                     ({"bed_mass": 0.0}, "bed_mass")):
        args = {"beta": 0.01, "dissipated_power": 0.48, "bed_mass": 0.015, **kw}
        with pytest.raises(ValueError, match=name):
            L.noise_for_bias(**args)
