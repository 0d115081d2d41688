"""Initial packing beyond the lattice: densest counts reached and placement times.

    python benchmarks/packing.py [--seeds 8] [--out FILE]

Prints, for 5–9 mm spheres in the 15 × 30 mm hole and 5 mm in the 15 × 10 mm hole, the lattice
count, the densest count :func:`gearpd_jax.dem.packing.densest_count` reaches per seed, the ψ 0.6
count and the column bound of narrow holes; then the time of ``random_packing`` for counts the
lattice cannot hold (wall clock, one process, numpy only). Writes the figures to
``benchmarks/results/packing_<date>.json`` (or ``--out``).
"""

import argparse
import json
import math
import os
import time

import numpy as np

from gearpd_jax import setup_jax  # noqa: E402
from gearpd_jax.dem import packing as P

setup_jax()  # float64 and the XLA:CPU flag the engine was measured with

HOLE_R = 7.5e-3


def lattice_count(radius, hole_radius, hole_depth, seed=0, gap=0.02, tries=16):
    return len(P._richest_lattice(radius, hole_radius, hole_depth, gap, tries,
                                  np.random.default_rng(seed)))


def column_bound(radius, hole_radius, hole_depth):
    across = 2 * (hole_radius - radius)
    if across >= 2 * radius:
        return None
    return 1 + math.floor((hole_depth - 2 * radius) / math.sqrt((2 * radius) ** 2 - across**2))


def check(p, radius, hole_radius, hole_depth):
    i, j = P._pairs(p, 2.5 * radius)
    dmin = np.linalg.norm(p[i] - p[j], axis=1).min(initial=np.inf)
    return (dmin >= 2 * radius and np.hypot(p[:, 0], p[:, 1]).max() <= hole_radius - radius
            and np.abs(p[:, 2]).max() <= hole_depth / 2 - radius)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=8)
    ap.add_argument("--out", default=os.path.join(os.path.dirname(os.path.abspath(__file__)),
                                                  "results", f"packing_{time.strftime('%Y-%m-%d')}.json"))
    a = ap.parse_args()
    figures = {"densest": [], "placement": []}
    print("densest counts (15 mm hole)")
    for d_mm, depth_mm in [(5, 10), (5, 30), (6, 30), (7, 30), (8, 30), (9, 30)]:
        r, depth = d_mm * 0.5e-3, depth_mm * 1e-3
        t = time.perf_counter()
        counts = [P.densest_count(r, HOLE_R, depth, seed=s) for s in range(a.seeds)]
        dt = (time.perf_counter() - t) / a.seeds
        figures["densest"].append({"diameter_mm": d_mm, "hole_depth_mm": depth_mm,
                                   "lattice": lattice_count(r, HOLE_R, depth), "densest": counts,
                                   "seconds_each": dt,
                                   "fill_0.6_count": P.particle_count(2 * r, 0.6, HOLE_R, depth),
                                   "column_bound": column_bound(r, HOLE_R, depth)})
        print(f"  {d_mm} mm, 15 × {depth_mm} mm: lattice {lattice_count(r, HOLE_R, depth)}, "
              f"densest {counts} ({dt:.2f} s each), ψ 0.6 → {P.particle_count(2 * r, 0.6, HOLE_R, depth)}, "
              f"column bound {column_bound(r, HOLE_R, depth)}")
    print("random_packing beyond the lattice (seed 0)")
    for d_mm, depth_mm, fill in [(5, 10, 0.6), (7, 30, 0.6), (6, 30, 0.6), (5, 30, 0.6),
                                 (4, 30, 0.95), (2, 30, 0.95), (1.5, 30, 0.95)]:
        r, depth = d_mm * 0.5e-3, depth_mm * 1e-3
        n = P.particle_count(2 * r, fill, HOLE_R, depth)
        t = time.perf_counter()
        try:
            res = "valid" if check(P.random_packing(n, r, HOLE_R, depth, seed=0), r, HOLE_R, depth) else "INVALID"
        except ValueError as e:
            res = str(e).split(": ", 1)[1].split(";")[0]
        wall = time.perf_counter() - t
        figures["placement"].append({"diameter_mm": d_mm, "hole_depth_mm": depth_mm, "fill": fill,
                                     "n": n, "result": res, "seconds": wall})
        print(f"  {d_mm} mm, 15 × {depth_mm} mm, ψ {fill}: N {n} (lattice "
              f"{lattice_count(r, HOLE_R, depth)}): {res}, {wall:.2f} s")
    with open(a.out, "w") as fh:
        json.dump(figures, fh, indent=2)
    print(f"written to {a.out}")


if __name__ == "__main__":
    main()
