"""The initial packing: the FCC path is unchanged, the grown fallback places every count that
fits (large spheres in the 15 mm hole), and a count that does not fit names ``fill`` and the
densest count reached."""

import math

import numpy as np
import pytest

import gearpd_jax as gp
from gearpd_jax.dem import packing as P

HOLE_R = 7.5e-3  # the 15 mm hole


# --- reference: random_packing's lattice path, verbatim (its packings stay bit for bit) ---

def _ref_fcc_sites(radius, hole_radius, half_depth, spacing, shift):
    a = spacing * math.sqrt(2.0)
    basis = np.array([[0, 0, 0], [0.5, 0.5, 0], [0.5, 0, 0.5], [0, 0.5, 0.5]]) * a
    rmax = hole_radius - radius
    zmax = half_depth - radius
    nxy = int(math.ceil(rmax / a)) + 1
    nz = int(math.ceil(zmax / a)) + 1
    ii = np.arange(-nxy, nxy + 1)
    kk = np.arange(-nz, nz + 1)
    g = np.stack(np.meshgrid(ii, ii, kk, indexing="ij"), -1).reshape(-1, 3) * a
    pts = (g[:, None, :] + basis[None, :, :]).reshape(-1, 3) + shift
    ok = (np.hypot(pts[:, 0], pts[:, 1]) <= rmax) & (np.abs(pts[:, 2]) <= zmax)
    return pts[ok]


def _ref_lattice_packing(n, radius, hole_radius, hole_depth, seed=0, gap=0.02, tries=16):
    """The previous random_packing when a lattice holds n (None otherwise)."""
    rng = np.random.default_rng(seed)
    spacing = 2 * radius * (1 + gap)
    best = None
    for _ in range(tries):
        shift = rng.uniform(-0.5, 0.5, 3) * spacing
        sites = _ref_fcc_sites(radius, hole_radius, hole_depth / 2, spacing, shift)
        if len(sites) >= n:
            best = sites
            break
    if best is None:
        return None
    pts = best[rng.choice(len(best), size=n, replace=False)]
    pts = pts + rng.uniform(-1.0, 1.0, pts.shape) * (0.45 * gap * radius)
    rho = np.hypot(pts[:, 0], pts[:, 1])
    lim = hole_radius - radius
    pts[:, :2] *= np.where(rho > lim, lim / np.maximum(rho, 1e-300), 1.0)[:, None]
    pts[:, 2] = np.clip(pts[:, 2], -(hole_depth / 2 - radius), hole_depth / 2 - radius)
    return pts


def _ref_relax_fill(n, radius, hole_radius, hole_depth, spacing, rng, iters=5000):
    rmax = hole_radius - radius
    zmax = hole_depth / 2 - radius
    rr = rmax * np.sqrt(rng.uniform(size=n))
    ph = rng.uniform(0, 2 * np.pi, n)
    p = np.stack([rr * np.cos(ph), rr * np.sin(ph), rng.uniform(-zmax, zmax, n)], 1)
    iu = np.triu_indices(n, 1)
    for _ in range(iters):
        d = p[:, None, :] - p[None, :, :]
        dist = np.linalg.norm(d, axis=-1) + np.eye(n)
        ov = np.maximum(spacing * 1.001 - dist, 0.0)
        if ov[iu].max(initial=0.0) <= 1e-3 * spacing:
            break
        p = p + (d / dist[..., None] * (0.5 * ov)[..., None]).sum(1)
        rho = np.hypot(p[:, 0], p[:, 1])
        p[:, :2] *= np.where(rho > rmax, rmax / np.maximum(rho, 1e-300), 1.0)[:, None]
        p[:, 2] = np.clip(p[:, 2], -zmax, zmax)
    return p


def _ref_small_fallback(n, radius, hole_radius, hole_depth, seed=0, gap=0.02, tries=16):
    """The previous random_packing when no lattice holds n and its overlap removal succeeds."""
    rng = np.random.default_rng(seed)
    spacing = 2 * radius * (1 + gap)
    for _ in range(tries):
        shift = rng.uniform(-0.5, 0.5, 3) * spacing
        assert len(_ref_fcc_sites(radius, hole_radius, hole_depth / 2, spacing, shift)) < n
    best = _ref_relax_fill(n, radius, hole_radius, hole_depth, 2 * radius * 1.002, rng)
    assert np.min(np.linalg.norm(best[:, None] - best[None], axis=-1) + 1e9 * np.eye(n)) >= 2 * radius
    pts = best[rng.choice(n, size=n, replace=False)]
    pts = pts + rng.uniform(-1.0, 1.0, pts.shape) * (0.45 * gap * radius)
    rho = np.hypot(pts[:, 0], pts[:, 1])
    lim = hole_radius - radius
    pts[:, :2] *= np.where(rho > lim, lim / np.maximum(rho, 1e-300), 1.0)[:, None]
    pts[:, 2] = np.clip(pts[:, 2], -(hole_depth / 2 - radius), hole_depth / 2 - radius)
    return pts


def _lattice_count(radius, hole_radius, hole_depth, seed=0, gap=0.02, tries=16):
    rng = np.random.default_rng(seed)
    spacing = 2 * radius * (1 + gap)
    return max(len(_ref_fcc_sites(radius, hole_radius, hole_depth / 2, spacing,
                                  rng.uniform(-0.5, 0.5, 3) * spacing)) for _ in range(tries))


def assert_valid(p, n, radius, hole_radius, hole_depth):
    """n centres, no two closer than 2r, all inside the walls (no tolerance)."""
    assert p.shape == (n, 3) and np.all(np.isfinite(p))
    d = np.linalg.norm(p[:, None] - p[None], axis=-1) + np.eye(n) * 1.0
    assert d.min() >= 2 * radius
    assert np.hypot(p[:, 0], p[:, 1]).max() <= hole_radius - radius
    assert np.abs(p[:, 2]).max() <= hole_depth / 2 - radius


@pytest.mark.parametrize("n, radius, hole_radius, hole_depth, seed, gap", [
    (45, 1.5e-3, HOLE_R, 10e-3, 4, 0.02),            # 3 mm, 15 × 10 mm, ψ 0.6
    (456, 1e-3, HOLE_R, 30e-3, 1, 0.02),             # 2 mm, 15 × 30 mm, ψ 0.6
    (57, 2e-3, HOLE_R, 30e-3, 0, 0.02),              # 4 mm, 15 × 30 mm, ψ 0.6
    (6, 1.5e-3 * 1.001, 4.5e-3, 7e-3, 5, 0.004),     # a small bed, a narrower gap
])
def test_lattice_path_is_unchanged(n, radius, hole_radius, hole_depth, seed, gap):
    ref = _ref_lattice_packing(n, radius, hole_radius, hole_depth, seed=seed, gap=gap)
    assert ref is not None  # a lattice holds n: the path under test
    got = gp.dem.random_packing(n, radius, hole_radius, hole_depth, seed=seed, gap=gap)
    np.testing.assert_array_equal(got, ref)


def test_valid_small_fallback_beds_are_unchanged():
    # the 8-sphere bed of test_gradients: no lattice holds it, the overlap removal did (validly)
    args = (8, 1.5e-3 * 1.001, 4.5e-3, 7e-3)
    ref = _ref_small_fallback(*args, seed=5, gap=0.004)
    assert_valid(ref, *args)
    np.testing.assert_array_equal(gp.dem.random_packing(*args, seed=5, gap=0.004), ref)


@pytest.mark.parametrize("seed", range(16))
def test_ten_5mm_spheres_in_the_15x10_hole(seed):
    r, depth = 2.5e-3, 10e-3
    assert gp.dem.particle_count(2 * r, 0.6, HOLE_R, depth) == 10
    p = gp.dem.random_packing(10, r, HOLE_R, depth, seed=seed)
    assert_valid(p, 10, r, HOLE_R, depth)


def test_grown_packing_is_reproducible():
    r, depth = 2.5e-3, 10e-3
    assert _lattice_count(r, HOLE_R, depth, seed=3) < 10  # the grown path
    a = gp.dem.random_packing(10, r, HOLE_R, depth, seed=3)
    np.testing.assert_array_equal(a, gp.dem.random_packing(10, r, HOLE_R, depth, seed=3))
    assert not np.array_equal(a, gp.dem.random_packing(10, r, HOLE_R, depth, seed=4))


@pytest.mark.parametrize("diameter_mm", [6.0, 7.0])
def test_large_spheres_at_fill_06_in_the_15x30_hole(diameter_mm):
    r, depth = diameter_mm * 0.5e-3, 30e-3
    n = gp.dem.particle_count(2 * r, 0.6, HOLE_R, depth, 0.6)  # 17 and 11
    for seed in range(8):
        assert _lattice_count(r, HOLE_R, depth, seed=seed) < n  # beyond the lattice
        assert_valid(gp.dem.random_packing(n, r, HOLE_R, depth, seed=seed), n, r, HOLE_R, depth)


def _column_bound(radius, hole_radius, hole_depth):
    """Most spheres a narrow hole holds (2 (R − r) < 2r): any two centres are at most 2 (R − r)
    apart across, so at least √((2r)² − (2(R − r))²) apart along z."""
    across = 2 * (hole_radius - radius)
    return 1 + math.floor((hole_depth - 2 * radius) / math.sqrt((2 * radius) ** 2 - across**2))


@pytest.mark.parametrize("diameter_mm, most", [(8.0, 6), (9.0, 4)])
def test_8_and_9mm_at_fill_06_do_not_fit_and_the_densest_count_is_reached(diameter_mm, most):
    # ψ 0.6 asks for 7 × 8 mm and 5 × 9 mm: more than the column holds (6 and 4)
    r, depth = diameter_mm * 0.5e-3, 30e-3
    n = gp.dem.particle_count(2 * r, 0.6, HOLE_R, depth, 0.6)
    assert _column_bound(r, HOLE_R, depth) == most < n
    for seed in range(2):
        assert P.densest_count(r, HOLE_R, depth, seed=seed) == most
        assert_valid(gp.dem.random_packing(most, r, HOLE_R, depth, seed=seed), most, r, HOLE_R, depth)
        with pytest.raises(ValueError, match=f"^fill: .*at most {most} \\(densest count"):
            gp.dem.random_packing(n, r, HOLE_R, depth, seed=seed)


def test_impossible_count_names_fill_and_the_densest_count():
    r, depth = 2.5e-3, 10e-3
    n = 30  # 30 × 5 mm spheres: more solid volume than the hole (1.1 ×)
    assert n * math.pi / 6 * (2 * r) ** 3 > math.pi * HOLE_R**2 * depth
    most = P.densest_count(r, HOLE_R, depth, seed=2)
    assert 10 <= most < n
    assert P.max_packable(r, HOLE_R, depth, seed=2) == most
    with pytest.raises(ValueError, match=f"^fill: {n} particles .*at most {most} \\(densest count"):
        gp.dem.random_packing(n, r, HOLE_R, depth, seed=2)
    # one more than the densest count fails the same way; the densest count itself is placed
    with pytest.raises(ValueError, match=f"at most {most} "):
        gp.dem.random_packing(most + 1, r, HOLE_R, depth, seed=2)
    assert_valid(gp.dem.random_packing(most, r, HOLE_R, depth, seed=2), most, r, HOLE_R, depth)


def test_densest_count_is_at_least_the_lattice():
    r, depth = 3e-3, 30e-3
    assert P.densest_count(r, HOLE_R, depth, seed=0) > _lattice_count(r, HOLE_R, depth, seed=0)


@pytest.mark.parametrize("d1, d2, mix, fill", [(7.0, 3.0, 0.5, 0.3), (3.0, 7.0, 0.3, 0.6),
                                               (5.0, 2.0, 0.8, 0.6)])
def test_mixed_bed_counts_and_packing(d1, d2, mix, fill):
    """Two sizes: the counts hold the fill's solid volume (to one sphere of either size) with
    the asked number fraction; the packing has no overlap, stays inside the walls, puts the
    first size first and is reproducible from the seed."""
    depth = 30e-3
    n1, n2 = P.mixed_counts(d1 * 1e-3, d2 * 1e-3, mix, fill, HOLE_R, depth, 0.6)
    v1, v2 = math.pi / 6 * (d1 * 1e-3) ** 3, math.pi / 6 * (d2 * 1e-3) ** 3
    target = fill * 0.6 * math.pi * HOLE_R**2 * depth
    assert abs(n1 * v1 + n2 * v2 - target) <= max(v1, v2)
    assert abs(n2 / (n1 + n2) - mix) <= 1.0 / (n1 + n2)
    r = np.r_[np.full(n1, d1 * 0.5e-3), np.full(n2, d2 * 0.5e-3)]
    pos = P.mixed_packing(n1, d1 * 0.5e-3, n2, d2 * 0.5e-3, HOLE_R, depth, seed=3)
    assert pos.shape == (n1 + n2, 3)
    dist = np.linalg.norm(pos[:, None] - pos[None], axis=-1) + np.eye(len(pos))
    assert np.all(dist >= r[:, None] + r[None, :])
    assert np.all(np.hypot(pos[:, 0], pos[:, 1]) + r <= HOLE_R + 1e-15)
    assert np.all(np.abs(pos[:, 2]) + r <= depth / 2 + 1e-15)
    np.testing.assert_array_equal(pos, P.mixed_packing(n1, d1 * 0.5e-3, n2, d2 * 0.5e-3, HOLE_R,
                                                       depth, seed=3))


def test_mixed_bed_that_does_not_pack_names_fill():
    with pytest.raises(ValueError, match="^fill: .*no room"):
        P.mixed_packing(10, 2.5e-3, 200, 1.5e-3, HOLE_R, 10e-3, seed=0, attempts_per_sphere=2000)
