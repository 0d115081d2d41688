"""Outputs: the result JSON, the energy time series CSV, particle snapshots as legacy VTK."""

from __future__ import annotations

import csv
import json
import os

import numpy as np


def write_json(path, obj) -> None:
    with open(path, "w") as fh:
        json.dump(obj, fh, indent=2)
        fh.write("\n")


_CSV_COLUMNS = [
    ("t", "t_s"), ("dissip_normal", "dissipated_normal_J"),
    ("dissip_tangential", "dissipated_tangential_J"), ("dissip_rolling", "dissipated_rolling_J"),
    ("work_body", "work_input_J"), ("kinetic", "kinetic_J"), ("rotational", "rotational_J"),
    ("elastic", "elastic_J"), ("carrier_accel", "hole_accel_y_m_s2"),
    ("carrier_a2", "hole_accel_y_squared_integral_m2_s3"),
    ("collisions_pp", "collisions_particle_particle"), ("collisions_pw", "collisions_particle_wall"),
]


def write_energy_csv(path, records: dict) -> None:
    """One row per pair-list block: time, cumulative dissipation by kind, work, energies."""
    with open(path, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow([c for _, c in _CSV_COLUMNS])
        cols = [np.asarray(records[k]) for k, _ in _CSV_COLUMNS]
        for row in zip(*cols):
            w.writerow([f"{v:.10g}" for v in row])


def write_vtk(path, pos, vel, radius, mass, t) -> None:
    """Legacy ASCII VTK polydata: points (m) with radius (m), velocity (m/s), kinetic energy (J)."""
    pos = np.asarray(pos, float)
    vel = np.asarray(vel, float)
    n = len(pos)
    ke = 0.5 * np.asarray(mass) * np.sum(vel**2, axis=1)
    with open(path, "w") as fh:
        fh.write(f"# vtk DataFile Version 3.0\ngearpd-jax particles t={t:.9g} s\nASCII\n")
        fh.write(f"DATASET POLYDATA\nPOINTS {n} double\n")
        np.savetxt(fh, pos, fmt="%.9g")
        fh.write(f"VERTICES {n} {2 * n}\n")
        np.savetxt(fh, np.stack([np.ones(n, int), np.arange(n)], 1), fmt="%d")
        fh.write(f"POINT_DATA {n}\nSCALARS radius double 1\nLOOKUP_TABLE default\n")
        np.savetxt(fh, np.asarray(radius, float), fmt="%.9g")
        fh.write("SCALARS kinetic_energy double 1\nLOOKUP_TABLE default\n")
        np.savetxt(fh, ke, fmt="%.9g")
        fh.write("VECTORS velocity double\n")
        np.savetxt(fh, vel, fmt="%.9g")


def write_outputs(out_dir, result) -> list[str]:
    """Write result.json, energy.csv and particles_XXXX.vtk snapshots into ``out_dir``."""
    os.makedirs(out_dir, exist_ok=True)
    paths = []
    p = os.path.join(out_dir, "result.json")
    write_json(p, result.summary)
    paths.append(p)
    if result.records:
        p = os.path.join(out_dir, "energy.csv")
        write_energy_csv(p, result.records)
        paths.append(p)
    radius = np.asarray(result.model.radius)
    mass = np.asarray(result.model.mass)
    snaps = result.snapshots or [(float(result.state.t), np.asarray(result.state.pos),
                                  np.asarray(result.state.vel))]
    for k, (t, pos, vel) in enumerate(snaps):
        p = os.path.join(out_dir, f"particles_{k:04d}.vtk")
        write_vtk(p, pos, vel, radius, mass, t)
        paths.append(p)
    return paths
