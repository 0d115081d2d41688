"""Gear geometry and mass properties against hand computations."""

import jax

jax.config.update("jax_enable_x64", True)

import math

import numpy as np
import pytest

from gearpd_jax.gear.geometry import GearPair

M, Z, ALPHA = 4.5e-3, 24, math.radians(20.0)


def test_radii_and_pitch_against_hand_values():
    g = GearPair()
    r = M * Z / 2  # 54 mm
    for value, expected in [
        (g.pitch_radii()[0], 54.0e-3),
        (g.base_radii()[1], r * math.cos(ALPHA)),  # 50.7434 mm
        (g.tip_radii()[0], 58.5e-3),
        (g.root_radii()[1], 54.0e-3 - 1.25 * 4.5e-3),  # 48.375 mm
        (g.base_pitch, math.pi * M * math.cos(ALPHA)),  # 13.2846 mm
        (g.center_distance, 108.0e-3),
    ]:
        assert float(value) == pytest.approx(expected, rel=1e-12)
    assert float(g.base_radii()[0]) == pytest.approx(50.7434e-3, abs=1e-7)
    assert float(g.base_pitch) == pytest.approx(13.2846e-3, abs=1e-7)


def test_contact_ratio_and_mesh_period():
    g = GearPair()
    rb, ra = 54e-3 * math.cos(ALPHA), 58.5e-3
    path = 2 * math.sqrt(ra**2 - rb**2) - 108e-3 * math.sin(ALPHA)
    assert float(g.path_of_contact) == pytest.approx(path, rel=1e-12)
    assert float(g.contact_ratio) == pytest.approx(
        path / (math.pi * M * math.cos(ALPHA)), rel=1e-12
    )
    assert float(g.contact_ratio) == pytest.approx(1.602, abs=5e-4)  # the issue's / paper's ≈1.60
    assert float(g.mesh_frequency(600.0)) == pytest.approx(240.0)
    assert float(g.mesh_period(600.0)) == pytest.approx(0.0042, abs=5e-5)  # paper: 0.0042 s


def test_contact_ratio_is_scale_free_and_base_pitch_gradient():
    # Standard gears: ε_α does not depend on the module; dp_b/dm = π cos α.
    d_eps = jax.grad(lambda m: GearPair(module=m).contact_ratio)(M)
    d_pb = jax.grad(lambda m: GearPair(module=m).base_pitch)(M)
    assert abs(float(d_eps)) < 1e-9
    assert float(d_pb) == pytest.approx(math.pi * math.cos(ALPHA), rel=1e-12)


def _polar_inertia_numeric(g: GearPair, holes: bool) -> float:
    """Independent check: I = ∫ ρ b f(r) r² dA on a polar grid (f = 1 in the blank, 1/2 in the
    tooth annulus) minus the holes integrated on a Cartesian grid."""
    rho, b = float(g.density), float(g.face_width)
    r0, rf, ra = float(g.bore_radius), float(g.root_radii()[1]), float(g.tip_radii()[1])
    r = np.linspace(r0, ra, 100_001)
    fill = np.where(r <= rf, 1.0, 0.5)
    i_blank = np.trapezoid(rho * b * fill * 2 * np.pi * r**3, r)
    if not holes:
        return i_blank
    rh, rp, depth = 0.5 * float(g.hole_diameter), float(g.hole_pitch_radius), float(g.hole_depth)
    n = 801
    x = np.linspace(-rh, rh, n)
    X, Y = np.meshgrid(x, x)
    inside = X**2 + Y**2 <= rh**2
    da = (x[1] - x[0]) ** 2
    one = rho * depth * np.sum(((X + rp) ** 2 + Y**2) * inside) * da
    return i_blank - g.n_holes * one


def test_inertias_against_numerical_integration():
    g = GearPair()
    i1, i2 = (float(v) for v in g.inertias())
    assert i1 == pytest.approx(_polar_inertia_numeric(g, holes=False), rel=1e-5)
    assert i2 == pytest.approx(_polar_inertia_numeric(g, holes=True), rel=2e-3)
    # The holes make the driven gear lighter; the mesh-mode mass is I2 / r_b2².
    assert i2 < i1
    assert float(g.equivalent_mass()) == pytest.approx(i2 / float(g.base_radii()[1]) ** 2)
    rb = float(g.base_radii()[0])
    assert float(g.equivalent_mass(rigid_drive=False)) == pytest.approx(
        1.0 / (rb**2 / i1 + rb**2 / i2)
    )


@pytest.mark.parametrize(
    "kwargs, name",
    [
        ({"module": -1.0}, "module"),
        ({"face_width": 0.0}, "face_width"),
        ({"n_teeth_driving": 5}, "n_teeth_driving"),
        ({"n_teeth_driven": 24.5}, "n_teeth_driven"),
        ({"poisson_ratio": 0.6}, "poisson_ratio"),
        ({"bore_radius": 0.05}, "bore_radius"),
        ({"hole_depth": -1e-3}, "hole_depth"),
    ],
)
def test_bad_parameters_raise_naming_the_argument(kwargs, name):
    with pytest.raises(ValueError, match=name):
        GearPair(**kwargs)


def test_is_a_pytree_with_static_tooth_numbers():
    g = GearPair(n_teeth_driving=30, n_teeth_driven=45)
    leaves = jax.tree_util.tree_leaves(g)
    assert len(leaves) == 12  # the array fields; tooth and hole counts are static
    assert float(g.ratio) == pytest.approx(1.5)
    # vmap over the face width: each gear's inertia is proportional to it.
    import jax.numpy as jnp

    b = jnp.array([0.02, 0.03])
    inertia = jax.vmap(lambda w: GearPair(face_width=w, hole_depth=0.0).inertias()[0])(b)
    assert float(inertia[1] / inertia[0]) == pytest.approx(1.5, rel=1e-12)


def test_with_holes_changes_the_driven_inertia_only():
    g = GearPair().with_holes(depth=30e-3, pitch_radius=32e-3)
    assert float(g.hole_depth) == 30e-3 and float(g.hole_pitch_radius) == 32e-3
    i1, i2 = (float(v) for v in g.inertias())
    assert i1 == pytest.approx(float(GearPair().inertias()[0]), rel=1e-15)
    assert i2 == pytest.approx(_polar_inertia_numeric(g, holes=True), rel=2e-3)
    with pytest.raises(ValueError, match="hole_pitch_radius"):
        GearPair().with_holes(pitch_radius=45e-3)  # the hole would cut the root circle
    with pytest.raises(ValueError, match="hole_depth"):
        GearPair().with_holes(depth=-1.0)


def test_number_of_holes_changes_the_inertia_and_overlap_is_refused():
    """``with_holes(n_holes=…)``: the driven gear loses that many holes (numerical
    integration); holes closer than their diameter overlap and are refused, naming
    ``n_holes``; the ligaments follow the count."""
    g4 = GearPair().with_holes(n_holes=4)
    assert g4.n_holes == 4
    assert float(g4.inertias()[1]) == pytest.approx(_polar_inertia_numeric(g4, holes=True), rel=2e-3)
    assert float(g4.inertias()[1]) > float(GearPair().inertias()[1])
    assert g4.hole_ligaments()["neighbour"] == pytest.approx(2 * 30e-3 * math.sin(math.pi / 4) - 15e-3)
    with pytest.raises(ValueError, match="^n_holes: 13 holes"):
        GearPair().with_holes(n_holes=13)  # centres 14.4 mm apart for 15 mm holes
    assert GearPair(n_holes=1).hole_ligaments()["neighbour"] == math.inf
