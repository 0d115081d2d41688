"""Oblique impacts of one sphere on a flat wall: the tangential law against LIGGGHTS 3.8.

Steel sphere (d 5 mm, E 206 GPa, ν 0.28, ρ 7850 kg/m³) hitting a flat steel wall at 1 m/s, at
impact angles θ from the wall normal (5–85°), with e 0.7 and μ 0.3 (Chung & Ooi 2011's test 4
set-up with this project's materials). For each angle it runs, on the same time step
(dt = Hertz contact time at the normal speed / 300):

* ours, with the contact law's Coulomb cap ``coulomb="liggghts"`` (LIGGGHTS ``tangential
  history``: the spring −k_t ξ capped at μ|F_n|, the damping −γ_t v_t only while sticking) and
  ``coulomb="trial"`` (the whole trial force −k_t ξ − γ_t v_t capped at μ max(F_n, 0)), both with
  the sharp cap (friction_smoothing 0) and with the default smoothing 1e-3;
* LIGGGHTS (``pair_style gran model hertz tangential history`` and ``fix wall/gran`` with the
  same model, ``fix nve/sphere``), when a ``liggghts`` / ``lmp_auto`` binary is on PATH.

Prints e_n = −v′_n / v_n, e_t = v′_t / v_t (the centre's tangential velocity) and the rebound
spin ω′ (rad/s) per angle, and the largest relative differences to LIGGGHTS; writes
``benchmarks/results/oblique_2026-12-17.json`` (or ``--out``).

    python benchmarks/oblique.py [--angles 5,10,...] [--out FILE] [--peer-bin PATH]
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import re
import shutil
import subprocess
import sys
import tempfile

from gearpd_jax import setup_jax  # noqa: E402

setup_jax()  # float64 and the XLA:CPU flag the engine was measured with

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.dirname(HERE))

import jax  # noqa: E402

jax.config.update("jax_enable_x64", True)
import jax.numpy as jnp  # noqa: E402

import gearpd_jax as gp  # noqa: E402
from gearpd_jax.dem.integrate import rebuild_pairs, step  # noqa: E402
from gearpd_jax.dem.materials import effective_youngs  # noqa: E402

D = 5e-3
R = D / 2
E, NU, RHO = 206e9, 0.28, 7850.0
E_REST, MU, V = 0.7, 0.3, 1.0
M = RHO * 4.0 / 3.0 * math.pi * R**3
STEPS_PER_CONTACT = 300
N_STEPS = 600  # the contact lasts ~300 steps; the sphere starts GAP_STEPS steps away from the wall
# Not a whole number: with a gap of exactly k steps the sphere lands on δ = 0 at one step, where
# LIGGGHTS already counts the contact (its history takes v_t dt there) and ours does not (δ > 0).
GAP_STEPS = 2.5
Z_WALL = -0.01  # ours: the hole's bottom; LIGGGHTS: the plane z = 0 (positions shifted)
ANGLES = tuple(range(5, 90, 5))
PEER_NAMES = ("liggghts", "lmp_auto", "lmp_serial", "lmp_mpi")
DEFAULT_OUT = os.path.join(HERE, "results", "oblique_2026-12-17.json")


def contact_time(vn: float) -> float:
    """Hertz contact time of the elastic impact at normal speed vn (the sphere on a rigid-law wall)."""
    e_star = float(effective_youngs(gp.Material(E, NU, RHO), gp.Material(E, NU, RHO)))
    return float(gp.dem.hertz_contact_time(R, M, e_star, vn))


def _dt(theta: float) -> float:
    return contact_time(V * math.cos(math.radians(theta))) / STEPS_PER_CONTACT


def _model(coulomb: str, eps: float, dt: float):
    steel = gp.Material(E, NU, RHO)
    skin = 0.2 * R
    cutoff = 2 * R + skin
    hole_r, depth = 0.02, 0.02
    law = gp.HertzMindlin(friction_smoothing=eps, coulomb=coulomb)
    return gp.Model(
        radius=jnp.asarray([R]), material=steel, wall_material=steel,
        restitution=jnp.asarray(E_REST), friction=jnp.asarray(MU), rolling_friction=jnp.asarray(0.0),
        cavity=gp.Cavity(hole_r, depth, 0.03), gravity=jnp.asarray(0.0),
        excitation=gp.ConstantSpeed(0.0), carrier=None, dt=jnp.asarray(dt), law=law, frame="full",
        skin=skin, rebuild_every=N_STEPS, r_max=R,
        box=(2 * hole_r + 2 * cutoff, 2 * hole_r + 2 * cutoff, depth + 2 * cutoff),
    )


@jax.jit
def _run(model, s):
    s = rebuild_pairs(model, s)
    s, _ = jax.lax.scan(lambda x, _: (step(model, x), None), s, None, length=N_STEPS)
    return s


def ours(theta: float, coulomb: str, eps: float) -> dict:
    th = math.radians(theta)
    vn, vt = V * math.cos(th), V * math.sin(th)
    dt = _dt(theta)
    model = _model(coulomb, eps, dt)
    pos = jnp.asarray([[0.0, 0.0, Z_WALL + R + GAP_STEPS * vn * dt]])
    pairs = gp.allocate_pairs(model, pos, min_per_particle=0)
    s = gp.initial_state(model, pos, pairs, vel=jnp.asarray([[vt, 0.0, -vn]]))
    s = _run(model, s)
    return dict(e_n=float(s.vel[0, 2]) / vn, e_t=float(s.vel[0, 0]) / vt,
                omega=float(s.angvel[0, 1]))


DECK = """\
atom_style granular
atom_modify map array
boundary f f f
newton off
communicate single vel yes
units si
hard_particles yes
region reg block -0.05 0.05 -0.05 0.05 -0.01 0.05 units box
create_box 1 reg
neighbor {skin} bin
neigh_modify delay 0
fix m1 all property/global youngsModulus peratomtype {E}
fix m2 all property/global poissonsRatio peratomtype {NU}
fix m3 all property/global coefficientRestitution peratomtypepair 1 {e}
fix m4 all property/global coefficientFriction peratomtypepair 1 {mu}
pair_style gran model hertz tangential history
pair_coeff * *
timestep {dt!r}
fix wall all wall/gran model hertz tangential history primitive type 1 zplane 0.0
create_atoms 1 single 0 0 {z0!r} units box
set atom 1 diameter {d!r} density {rho!r}
velocity all set {vt!r} 0 {vz!r} units box
fix integr all nve/sphere
dump d all custom {n} out.dump id x y z vx vy vz omegax omegay omegaz
dump_modify d format "%d %.17g %.17g %.17g %.17g %.17g %.17g %.17g %.17g %.17g"
run {n}
"""


def peer_binary(explicit: str | None = None) -> str | None:
    if explicit:
        return explicit if shutil.which(explicit) or os.path.exists(explicit) else None
    for name in PEER_NAMES:
        if shutil.which(name):
            return shutil.which(name)
    return None


def peer(theta: float, binary: str) -> dict:
    th = math.radians(theta)
    vn, vt = V * math.cos(th), V * math.sin(th)
    dt = _dt(theta)
    deck = DECK.format(skin=0.2 * R, E=E, NU=NU, e=E_REST, mu=MU, dt=dt, z0=R + GAP_STEPS * vn * dt, d=D,
                       rho=RHO, vt=vt, vz=-vn, n=N_STEPS)
    with tempfile.TemporaryDirectory() as tmp:
        with open(os.path.join(tmp, "in.oblique"), "w") as fh:
            fh.write(deck)
        proc = subprocess.run([binary, "-in", "in.oblique", "-echo", "none", "-log", "none"],
                              cwd=tmp, capture_output=True, text=True)
        if proc.returncode != 0:
            raise RuntimeError(f"LIGGGHTS failed at θ = {theta}°: {proc.stdout[-1500:]}{proc.stderr[-500:]}")
        with open(os.path.join(tmp, "out.dump")) as fh:
            last = [ln for ln in fh.read().splitlines() if re.match(r"^1 ", ln)][-1]
    vals = [float(x) for x in last.split()]
    vx, vz, wy = vals[4], vals[6], vals[8]
    return dict(e_n=vz / vn, e_t=vx / vt, omega=wy)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--angles", default=",".join(str(a) for a in ANGLES),
                    help="impact angles from the normal, degrees (comma-separated)")
    ap.add_argument("--out", default=DEFAULT_OUT)
    ap.add_argument("--peer-bin", default=None)
    args = ap.parse_args(argv)
    angles = [float(a) for a in args.angles.split(",")]
    binary = peer_binary(args.peer_bin)
    forms = [("liggghts", 0.0), ("trial", 0.0), ("liggghts", 1e-3), ("trial", 1e-3)]
    rows = []
    for th in angles:
        row = dict(theta_deg=th, dt_s=_dt(th))
        for coulomb, eps in forms:
            row[f"ours_{coulomb}_eps{eps:g}"] = ours(th, coulomb, eps)
        if binary:
            row["liggghts"] = peer(th, binary)
        rows.append(row)

    def rel(a, b):
        return a / b - 1.0

    print(f"{'θ°':>4} | {'LIGGGHTS e_n e_t ω′':^34} | {'ours liggghts (sharp) Δe_t Δω′':^30} | "
          f"{'ours trial (sharp) Δe_t Δω′':^26}")
    summary = {}
    for row in rows:
        a, b = row["ours_liggghts_eps0"], row["ours_trial_eps0"]
        if "liggghts" in row:
            p = row["liggghts"]
            print(f"{row['theta_deg']:4.0f} | {p['e_n']:.6f} {p['e_t']:.6f} {p['omega']:10.4f} | "
                  f"{rel(a['e_t'], p['e_t']):+.2e} {rel(a['omega'], p['omega']):+.2e}      | "
                  f"{rel(b['e_t'], p['e_t']):+.2e} {rel(b['omega'], p['omega']):+.2e}")
        else:
            print(f"{row['theta_deg']:4.0f} | liggghts {a['e_n']:.6f} {a['e_t']:.6f} {a['omega']:.4f} | "
                  f"trial {b['e_n']:.6f} {b['e_t']:.6f} {b['omega']:.4f}")
    if binary:
        for key in ("ours_liggghts_eps0", "ours_trial_eps0", "ours_liggghts_eps0.001", "ours_trial_eps0.001"):
            summary[key] = {q: max(abs(rel(r[key][q], r["liggghts"][q])) for r in rows)
                            for q in ("e_n", "e_t", "omega")}
        print("largest |relative difference| to LIGGGHTS:")
        for key, d in summary.items():
            print(f"  {key:24s} e_n {d['e_n']:.2e}  e_t {d['e_t']:.2e}  ω′ {d['omega']:.2e}")
    else:
        print("LIGGGHTS not found on PATH (liggghts / lmp_auto ...): ours only")
    out = dict(
        description="oblique sphere-wall impacts: steel d 5 mm, 1 m/s, e 0.7, mu 0.3; ours under "
                    "both Coulomb forms (sharp and friction_smoothing 1e-3) and LIGGGHTS 3.8",
        setup=dict(diameter_m=D, youngs_Pa=E, poisson=NU, density=RHO, restitution=E_REST,
                   friction=MU, speed_m_s=V, steps_per_contact=STEPS_PER_CONTACT, steps=N_STEPS),
        peer=binary, machine=platform.platform(), rows=rows, max_rel_diff_to_liggghts=summary,
    )
    os.makedirs(os.path.dirname(os.path.abspath(args.out)), exist_ok=True)
    with open(args.out, "w") as fh:
        json.dump(out, fh, indent=1)
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
