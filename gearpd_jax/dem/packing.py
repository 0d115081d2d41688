"""Particle count from the filling rate, and a reproducible random non-overlapping packing.

Filling rate ψ is the bulk volume of the bed over the cavity volume; the bed's solid fraction is
φ_bed (default 0.6, a loose random packing), so the solid volume is ψ·φ_bed·V_cavity and

.. math::  N = \\mathrm{round}(ψ\\,φ_{bed}\\,V_{cavity} / v_{particle}).

The initial packing draws N sites at random from a randomly shifted FCC lattice of spacing
``2 r (1 + gap)`` that fits inside the hole, and jitters each within its gap, so particles never
overlap and the layout is reproducible from the seed. The bed is then settled by the body forces
(the ``settle`` phase of a simulation) before anything is measured.

A lattice cut by a cylinder wastes the space along the walls, so it holds far fewer large
spheres than fit (5 mm spheres in a 15 × 10 mm hole, 6–7 mm spheres in a 15 × 30 mm hole). When
the richest lattice has fewer than N sites, the packing is grown instead (:func:`_grow`,
geometric, numpy only): from that lattice's sites, spheres are inserted at the emptiest of
random candidate points, a few at a time, and the overlaps are removed by minimising the overlap
energy ½Σ(2r(1+ε) − d)²₊ with FIRE, the centres projected inside the walls; a jammed insertion
is shaken (random displacements of decreasing size) and relaxed again, and the growth stops
after a few insertions that fail. The growth has its own random stream of the seed and does not
depend on N (it stops at the first packing of N or more, of which N spheres are drawn), so
:func:`densest_count`, the end of the same growth, is the count the ``fill`` error reports when
N does not fit. For N ≤ 32 the single-start overlap removal (:func:`_relax_fill`) is tried
first and kept when valid, so the small beds it places stay as they are. Every fallback packing
has all pairs at least 2r apart and all centres inside the walls; it is denser and more ordered
than a settled bed, which the ``settle`` phase corrects. A narrow hole bounds the count: with
2(R − r) < 2r, sorted centres are at least √((2r)² − 4(R − r)²) apart along z, so ψ 0.6 of
8 mm (7) and 9 mm (5) spheres in the 15 × 30 mm hole do not fit (at most 6 and 4; both reached).
"""

from __future__ import annotations

import math

import numpy as np


def particle_count(diameter: float, fill: float, hole_radius: float, hole_depth: float,
                   bed_fraction: float = 0.6) -> int:
    """N = round(ψ · φ_bed · V_cavity / v_particle); all lengths in m.

    ``bed_fraction``: φ_bed on the bulk basis (ψ a bulk bed volume); 1 on the solid basis (ψ
    the spheres' own volume), :attr:`SimulationConfig.count_fraction`."""
    v_cav = math.pi * hole_radius**2 * hole_depth
    v_p = math.pi / 6.0 * diameter**3
    return int(round(fill * bed_fraction * v_cav / v_p))


def mixed_counts(diameter: float, diameter2: float, mix: float, fill: float, hole_radius: float,
                 hole_depth: float, bed_fraction: float = 0.6) -> tuple[int, int]:
    """(N1, N2) of a two-size bed whose number fraction of the second size is ``mix``: the
    solid volume ψ · φ_bed · V_cavity = N1 v1 + N2 v2 with N2 = round(mix (N1 + N2)); all
    lengths in m (``bed_fraction`` as in :func:`particle_count`)."""
    v_cav = math.pi * hole_radius**2 * hole_depth
    v1, v2 = math.pi / 6.0 * diameter**3, math.pi / 6.0 * diameter2**3
    n = int(round(fill * bed_fraction * v_cav / ((1.0 - mix) * v1 + mix * v2)))
    n2 = int(round(mix * n))
    return n - n2, n2


def mixed_packing(n1: int, radius1: float, n2: int, radius2: float, hole_radius: float,
                  hole_depth: float, seed: int = 0, gap: float = 0.02,
                  attempts_per_sphere: int = 20000) -> np.ndarray:
    """Random non-overlapping positions ((n1 + n2), 3), m, of a two-size bed: the ``n1``
    spheres of ``radius1`` first, then the ``n2`` of ``radius2``; reproducible from ``seed``.

    The larger spheres are placed by :func:`random_packing`; the smaller are then inserted one
    by one at uniformly drawn points inside the walls, kept when they clear every sphere placed
    so far by a gap ``gap`` of the pair's contact distance (random sequential addition). A
    loose bed (ψ ≤ 0.6 of φ_bed = 0.6) leaves room for that; a sphere that finds none within
    ``attempts_per_sphere`` draws raises.

    Raises:
        ValueError: naming ``fill`` when the bed cannot be placed.
    """
    big_first = radius1 >= radius2
    (nb, rb), (ns, rs) = ((n1, radius1), (n2, radius2)) if big_first else ((n2, radius2), (n1, radius1))
    big = random_packing(nb, rb, hole_radius, hole_depth, seed=seed, gap=gap) if nb else np.zeros((0, 3))
    rng = np.random.default_rng([seed, 1])  # a stream of its own: the big spheres' stays as it is
    lim, zlim = hole_radius - rs, hole_depth / 2 - rs
    if lim <= 0 or zlim < 0:
        raise ValueError(f"fill: a sphere of {2e3 * rs:g} mm does not fit in the hole")
    pts = list(big)
    radii = [rb] * len(big)
    for k in range(ns):
        for _ in range(attempts_per_sphere // 256 + 1):
            cand = rng.uniform(-1.0, 1.0, (256, 3)) * np.array([lim, lim, zlim])
            cand = cand[np.hypot(cand[:, 0], cand[:, 1]) <= lim]
            if pts:
                d = np.linalg.norm(cand[:, None, :] - np.asarray(pts)[None], axis=-1)
                ok = np.all(d >= (np.asarray(radii) + rs) * (1 + gap), axis=1)
                cand = cand[ok]
            if len(cand):
                pts.append(cand[0])
                radii.append(rs)
                break
        else:
            raise ValueError(
                f"fill: after {len(pts)} spheres ({nb} of {2e3 * rb:g} mm, {k} of {2e3 * rs:g} mm) "
                f"no room was found for the next {2e3 * rs:g} mm sphere; lower the fill or the mix")
    out = np.asarray(pts, float).reshape(-1, 3)
    if big_first:
        return out
    return np.concatenate([out[nb:], out[:nb]])  # the n1 spheres of radius1 first


def _fcc_sites(radius, hole_radius, half_depth, spacing, shift):
    a = spacing * math.sqrt(2.0)  # cubic cell edge of an FCC lattice with nearest distance = spacing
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


def _relax_fill(n, radius, hole_radius, hole_depth, spacing, rng, iters=5000):
    """Few large spheres: random points pushed apart until no two are closer than ``spacing``.

    A geometric overlap-removal (no dynamics): each iteration moves every overlapping pair
    apart by its overlap and projects the centres back inside the walls.
    """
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
        push = (d / dist[..., None] * (0.5 * ov)[..., None]).sum(1)
        p = p + push
        rho = np.hypot(p[:, 0], p[:, 1])
        p[:, :2] *= np.where(rho > rmax, rmax / np.maximum(rho, 1e-300), 1.0)[:, None]
        p[:, 2] = np.clip(p[:, 2], -zmax, zmax)
    return p


#: Up to this many spheres the fallback tries :func:`_relax_fill` first (one random start pushed
#: apart, then jittered like lattice sites) and keeps its packing when it is valid, so the small
#: beds it places stay as they are; its failures are cheap only for few spheres.
_SMALL = 32


def _small_fill(n, radius, hole_radius, hole_depth, gap, rng):
    """:func:`_relax_fill`'s packing, jittered and clipped like lattice sites; None unless it
    has every pair ≥ 2r apart and every centre inside the walls."""
    if hole_radius < radius or hole_depth < 2 * radius:
        return None
    relaxed = _relax_fill(n, radius, hole_radius, hole_depth, 2 * radius * 1.002, rng)
    if np.min(np.linalg.norm(relaxed[:, None] - relaxed[None], axis=-1) + 1e9 * np.eye(n)) < 2 * radius:
        return None
    pts = relaxed[rng.choice(n, size=n, replace=False)]
    pts = pts + rng.uniform(-1.0, 1.0, pts.shape) * (0.45 * gap * radius)
    rho = np.hypot(pts[:, 0], pts[:, 1])
    lim = hole_radius - radius
    pts[:, :2] *= np.where(rho > lim, lim / np.maximum(rho, 1e-300), 1.0)[:, None]
    pts[:, 2] = np.clip(pts[:, 2], -(hole_depth / 2 - radius), hole_depth / 2 - radius)
    pts = _inside(pts, radius, hole_radius, hole_depth)
    ok = np.min(np.linalg.norm(pts[:, None] - pts[None], axis=-1) + 1e9 * np.eye(n)) >= 2 * radius
    return pts if ok else None


#: Target separation of the growth, in diameters (1 + _EPS), and the overlap it accepts: accepted
#: packings have every distance ≥ (1 + _EPS − _TOL) · 2r.
_EPS, _TOL = 1e-3, 5e-4
_SKIN = 0.3  # pair-list skin, diameters
_SHAKE = (0.3, 0.15, 0.05)  # displacement scales (diameters) that unjam a failed insertion
_FAILS = 4  # single insertions that fail (after shaking) before the growth stops
_OFFSETS = np.array([(i, j, k) for i in (-1, 0, 1) for j in (-1, 0, 1) for k in (-1, 0, 1)
                     if (i, j, k) > (0, 0, 0)], dtype=np.int64)  # 13 half-space neighbour cells


def _pairs(p, cut):
    """Index pairs (i < j) closer than ``cut``: all pairs for a few hundred points, else a cell list."""
    n = len(p)
    if n <= 400:
        i, j = np.triu_indices(n, 1)
    else:
        idx = np.floor((p - p.min(0)) / cut).astype(np.int64)
        dims = idx.max(0) + 1
        key = (idx[:, 0] * dims[1] + idx[:, 1]) * dims[2] + idx[:, 2]
        order = np.argsort(key, kind="stable")
        cells = np.arange(int(np.prod(dims)))
        start = np.searchsorted(key[order], cells)
        count = np.searchsorted(key[order], cells, side="right") - start

        def gather(nk, ok):
            c = np.where(ok, count[np.where(ok, nk, 0)], 0)
            rep = np.repeat(np.arange(n), c)
            loc = np.arange(len(rep)) - np.repeat(np.cumsum(c) - c, c)
            return rep, order[np.repeat(start[np.where(ok, nk, 0)], c) + loc]

        i0, j0 = gather(key, np.ones(n, bool))
        keep = i0 < j0
        ii, jj = [i0[keep]], [j0[keep]]
        for off in _OFFSETS:
            nb = idx + off
            a, b = gather((nb[:, 0] * dims[1] + nb[:, 1]) * dims[2] + nb[:, 2],
                          np.all((nb >= 0) & (nb < dims), 1))
            ii.append(a)
            jj.append(b)
        i, j = np.concatenate(ii), np.concatenate(jj)
    close = np.sum((p[i] - p[j]) ** 2, 1) < cut * cut
    return i[close], j[close]


def _project(p, rmax, zmax):
    """Centres back inside the walls (in place)."""
    rho = np.hypot(p[:, 0], p[:, 1])
    p[:, :2] *= np.where(rho > rmax, rmax / np.maximum(rho, 1e-300), 1.0)[:, None]
    np.clip(p[:, 2], -zmax, zmax, out=p[:, 2])
    return p


def _relax(p, rmax, zmax, steps=4000):
    """FIRE descent of ½Σ(1 + _EPS − d)²₊ over the pairs (lengths in diameters), the centres
    projected inside the walls after each step. Stops when the largest overlap is ≤ _TOL, or
    when it has not shrunk by 10 % in 200 steps (jammed). Returns (positions, largest overlap)."""
    n = len(p)
    s = 1.0 + _EPS
    p = p.copy()
    v = np.zeros_like(p)
    dt, alpha, n_pos = 0.1, 0.1, 0
    ref = p.copy()
    i, j = _pairs(p, s + _SKIN)
    worst, check = np.inf, np.inf
    for it in range(steps):
        if np.max(np.sum((p - ref) ** 2, 1), initial=0.0) > (0.5 * _SKIN) ** 2:
            ref = p.copy()
            i, j = _pairs(p, s + _SKIN)
        d = p[i] - p[j]
        r = np.sqrt(np.sum(d * d, 1))
        ov = s - r
        m = ov > 0
        worst = ov[m].max(initial=0.0)
        if worst <= _TOL:
            break
        if it % 200 == 199:
            if worst > 0.9 * check:
                break
            check = worst
        fp = d[m] * (ov[m] / np.maximum(r[m], 1e-12))[:, None]
        f = np.stack([np.bincount(i[m], fp[:, k], n) - np.bincount(j[m], fp[:, k], n)
                      for k in range(3)], 1)
        if np.sum(f * v) > 0:
            v = (1 - alpha) * v + alpha * np.sqrt(np.sum(v * v) / max(np.sum(f * f), 1e-300)) * f
            n_pos += 1
            if n_pos > 5:
                dt, alpha = min(1.1 * dt, 0.5), 0.99 * alpha
        else:
            v[:] = 0.0
            dt, alpha, n_pos = 0.5 * dt, 0.1, 0
        v += dt * f
        p += dt * v
        _project(p, rmax, zmax)
    return p, worst


def _emptiest(p, m, rmax, zmax, rng, candidates=1024):
    """``m`` insertion points: of random points in the hole, greedily the farthest from the rest."""
    rr = rmax * np.sqrt(rng.uniform(size=candidates))
    ph = rng.uniform(0.0, 2 * np.pi, candidates)
    c = np.stack([rr * np.cos(ph), rr * np.sin(ph), rng.uniform(-zmax, zmax, candidates)], 1)
    far = np.full(candidates, np.inf)
    for k in range(0, len(p), 256):
        far = np.minimum(far, np.min(np.sum((c[:, None] - p[None, k:k + 256]) ** 2, -1), 1))
    out = np.empty((m, 3))
    for k in range(m):
        out[k] = c[int(np.argmax(far))]
        far = np.minimum(far, np.sum((c - out[k]) ** 2, 1))
    return out


def _grow(sites, n, radius, hole_radius, hole_depth, rng):
    """Grow a packing from ``sites`` (m; non-overlapping) until it holds ``n`` spheres (``None``:
    until it jams). Returns the last packing reached (k, 3), m: k ≥ n unless it jammed first.

    Each round inserts ``k // 8`` spheres (at least one) at the emptiest candidate points and
    relaxes; a failed round is retried with half as many, a failed single insertion is shaken
    and relaxed again at each of the _SHAKE scales, and _FAILS failed single insertions end the
    growth. Nothing depends on ``n`` but where it stops."""
    diam = 2.0 * radius
    rmax, zmax = (hole_radius - radius) / diam, (hole_depth / 2 - radius) / diam
    if rmax < 0 or zmax < 0:
        return np.empty((0, 3))
    p = np.empty((0, 3)) if sites is None else np.asarray(sites, float).reshape(-1, 3) / diam
    step = max(1, len(p) // 8)
    fails = 0
    while n is None or len(p) < n:
        q, worst = _relax(np.concatenate([p, _emptiest(p, step, rmax, zmax, rng)]), rmax, zmax)
        if worst > _TOL and step > 1:
            step = max(1, step // 2)
            continue
        for sig in _SHAKE if worst > _TOL else ():
            q, worst = _relax(_project(q + rng.normal(0.0, sig, q.shape), rmax, zmax), rmax, zmax)
            if worst <= _TOL:
                break
        if worst <= _TOL:
            p = q
            if fails == 0:
                step = max(1, len(p) // 8)
            continue
        fails += 1
        if fails >= _FAILS:
            break
    return _inside(p * diam, radius, hole_radius, hole_depth)


def _inside(p, radius, hole_radius, hole_depth):
    """Centres (m) beyond a wall by rounding moved just inside it (others untouched)."""
    p = np.array(p, float)
    lim = hole_radius - radius
    rho = np.hypot(p[:, 0], p[:, 1])
    p[:, :2] *= np.where(rho > lim, lim * (1.0 - 1e-12) / np.maximum(rho, 1e-300), 1.0)[:, None]
    np.clip(p[:, 2], -(hole_depth / 2 - radius), hole_depth / 2 - radius, out=p[:, 2])
    return p


def densest_count(radius: float, hole_radius: float, hole_depth: float, seed: int = 0,
                  gap: float = 0.02, tries: int = 16) -> int:
    """Most spheres :func:`random_packing` places for ``seed``: the richest of ``tries``
    lattices, grown until it jams (the packing its fallback grows; cached)."""
    key = _key(radius, hole_radius, hole_depth, seed, gap, tries)
    if key in _JAMMED:
        return _JAMMED[key]
    sites = _richest_lattice(radius, hole_radius, hole_depth, gap, tries, np.random.default_rng(seed))
    return _jammed(key, len(_grow(sites, None, radius, hole_radius, hole_depth, _grow_rng(seed))))


#: Count at which the growth jammed, per (radius, hole_radius, hole_depth, seed, gap, tries): the
#: growth is deterministic, so a count above it fails again without growing.
_JAMMED: dict = {}


def _key(radius, hole_radius, hole_depth, seed, gap, tries):
    """The cache key of a growth (None for an unseeded one, which is not reproducible)."""
    if seed is None:
        return None
    return (float(radius), float(hole_radius), float(hole_depth), int(seed), float(gap), int(tries))


def _jammed(key, count):
    if key is not None:
        if len(_JAMMED) >= 1024:
            _JAMMED.clear()
        _JAMMED[key] = count
    return count


def _grow_rng(seed):
    """The growth's own stream of ``seed`` (it does not depend on what the lattices and
    :func:`_small_fill` drew, so the growth is the same for every N)."""
    return np.random.default_rng(np.random.SeedSequence(seed).spawn(1)[0])


def _richest_lattice(radius, hole_radius, hole_depth, gap, tries, rng):
    """The sites of the richest of ``tries`` shifted lattices (the first of equals), drawn as
    :func:`random_packing` draws them when none holds its N."""
    spacing = 2 * radius * (1 + gap)
    best = None
    for _ in range(tries):  # the lattices random_packing tries, in its order (first richest)
        shift = rng.uniform(-0.5, 0.5, 3) * spacing
        sites = _fcc_sites(radius, hole_radius, hole_depth / 2, spacing, shift)
        if best is None or len(sites) > len(best):
            best = sites
    return best


def max_packable(radius: float, hole_radius: float, hole_depth: float, gap: float = 0.02,
                 seed: int = 0, tries: int = 16) -> int:
    """Largest N the initial-packing generator places for ``seed`` (:func:`densest_count`)."""
    return densest_count(radius, hole_radius, hole_depth, seed=seed, gap=gap, tries=tries)


def random_packing(n: int, radius: float, hole_radius: float, hole_depth: float, seed: int = 0,
                   gap: float = 0.02, tries: int = 16) -> np.ndarray:
    """Random non-overlapping positions (n, 3), m, in the hole frame; reproducible from ``seed``.

    Raises:
        ValueError: naming ``fill`` when n spheres cannot be placed.
    """
    rng = np.random.default_rng(seed)
    spacing = 2 * radius * (1 + gap)
    best = None
    for _ in range(tries):
        shift = rng.uniform(-0.5, 0.5, 3) * spacing
        sites = _fcc_sites(radius, hole_radius, hole_depth / 2, spacing, shift)
        if len(sites) >= n:
            best = sites
            break
        if best is None or len(sites) > len(best):
            best = sites
    if best is None or len(best) < n:
        return _fill(n, best, radius, hole_radius, hole_depth, seed, gap, tries, rng)
    pick = rng.choice(len(best), size=n, replace=False)
    pts = best[pick]
    # Jitter inside the gap, then clip back inside the walls.
    jit = rng.uniform(-1.0, 1.0, pts.shape) * (0.45 * gap * radius)
    pts = pts + jit
    rho = np.hypot(pts[:, 0], pts[:, 1])
    lim = hole_radius - radius
    scale = np.where(rho > lim, lim / np.maximum(rho, 1e-300), 1.0)
    pts[:, :2] *= scale[:, None]
    pts[:, 2] = np.clip(pts[:, 2], -(hole_depth / 2 - radius), hole_depth / 2 - radius)
    return pts


def _fill(n, sites, radius, hole_radius, hole_depth, seed, gap, tries, rng):
    """random_packing when no lattice holds n: :func:`_small_fill` (n ≤ _SMALL), else the growth
    from the richest lattice's ``sites`` (n of the first packing of n or more it reaches)."""
    if n <= _SMALL:
        pts = _small_fill(n, radius, hole_radius, hole_depth, gap, rng)
        if pts is not None:
            return pts
    key = _key(radius, hole_radius, hole_depth, seed, gap, tries)
    reached = _JAMMED.get(key, n)
    if reached >= n:
        grow_rng = _grow_rng(seed)
        grown = _grow(sites, n, radius, hole_radius, hole_depth, grow_rng)
        if len(grown) >= n:
            return grown[np.sort(grow_rng.choice(len(grown), size=n, replace=False))]
        reached = _jammed(key, len(grown))
    raise ValueError(
        f"fill: {n} particles of diameter {2e3 * radius:.3g} mm do not fit in the hole "
        f"({2e3 * hole_radius:.3g} mm × {1e3 * hole_depth:.3g} mm): the packing generator "
        f"placed at most {reached} (densest count, seed {seed}); lower the filling rate or "
        f"the bed fraction"
    )
