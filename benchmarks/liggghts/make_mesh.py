"""Write the lightening hole as a closed triangulated cylinder (ASCII STL, metres) for LIGGGHTS.

The mantle is a prism of ``segments`` rectangular faces (two triangles each) whose vertices lie
on the circle of radius ``radius`` (an inscribed polygon: the flat faces sit at most
``radius (1 - cos(pi / segments))`` inside the analytic cylinder — 4.0 µm for 7.5 mm and 96
segments); the end plates are triangle fans about the axis. Facet normals point out of the hole
(LIGGGHTS does not use their sign for contact; particles touch the mesh from either side).

    python benchmarks/liggghts/make_mesh.py OUT.stl [--radius 7.5e-3] [--depth 10e-3]
        [--centre 0.03 0 0] [--segments 96]
"""

from __future__ import annotations

import argparse
import math


def cylinder_triangles(radius, depth, centre=(0.0, 0.0, 0.0), segments=96):
    """Triangles (v0, v1, v2) of a closed cylinder with axis z through ``centre``."""
    cx, cy, cz = centre
    z0, z1 = cz - depth / 2, cz + depth / 2
    ring = [(cx + radius * math.cos(2 * math.pi * k / segments),
             cy + radius * math.sin(2 * math.pi * k / segments)) for k in range(segments)]
    tris = []
    for k in range(segments):
        (xa, ya), (xb, yb) = ring[k], ring[(k + 1) % segments]
        tris.append(((xa, ya, z0), (xb, yb, z0), (xb, yb, z1)))
        tris.append(((xa, ya, z0), (xb, yb, z1), (xa, ya, z1)))
        tris.append(((cx, cy, z0), (xb, yb, z0), (xa, ya, z0)))  # bottom plate
        tris.append(((cx, cy, z1), (xa, ya, z1), (xb, yb, z1)))  # top plate
    return tris


def _normal(a, b, c):
    u = [b[i] - a[i] for i in range(3)]
    v = [c[i] - a[i] for i in range(3)]
    n = (u[1] * v[2] - u[2] * v[1], u[2] * v[0] - u[0] * v[2], u[0] * v[1] - u[1] * v[0])
    s = math.sqrt(sum(x * x for x in n)) or 1.0
    return tuple(x / s for x in n)


def write_stl(path, tris, name="hole"):
    with open(path, "w") as fh:
        fh.write(f"solid {name}\n")
        for a, b, c in tris:
            n = _normal(a, b, c)
            fh.write(f"  facet normal {n[0]:.9e} {n[1]:.9e} {n[2]:.9e}\n    outer loop\n")
            for p in (a, b, c):
                fh.write(f"      vertex {p[0]:.9e} {p[1]:.9e} {p[2]:.9e}\n")
            fh.write("    endloop\n  endfacet\n")
        fh.write(f"endsolid {name}\n")


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("out")
    ap.add_argument("--radius", type=float, default=7.5e-3)
    ap.add_argument("--depth", type=float, default=10e-3)
    ap.add_argument("--centre", type=float, nargs=3, default=(0.03, 0.0, 0.0))
    ap.add_argument("--segments", type=int, default=96)
    a = ap.parse_args()
    write_stl(a.out, cylinder_triangles(a.radius, a.depth, tuple(a.centre), a.segments))


if __name__ == "__main__":
    main()
