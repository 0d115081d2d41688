# ---
# jupyter:
#   jupytext:
#     formats: py:percent
# ---

# %% [markdown]
# # 3. Particle motion in the centrifugal field
#
# The paper (Xiao et al. 2016, Sec. 4.1, Figs. 14–15) shows 3 mm particles at 600 rpm pressed
# against the hole's wall away from the rotation axis, high-energy particles in red and
# low-energy ones in blue, and the bed over one period of tooth engagement (load class 3):
# "at first … most particles move adhering to the wall. Then, because of the excitation of the
# gear, … particles start to bounce inward". This notebook runs the same case with `gearpd_jax`:
# the hole on the driven gear turning at 600 rpm with the gear-mesh excitation (`xiao2016`
# preset, calibrated to the paper's Adams results; notebook 2), settles the random packing and
# keeps a snapshot every eighth of a mesh period. It writes the snapshots as legacy VTK files
# for ParaView.
#
# Hole frame: origin at the hole centre, x radially outward from the gear axis, y along the
# rotation, z along the gear axis. Kinetic energies are relative to the gear.
#
# Quick setting (`GEARPD_QUICK=1`, used by the tests): 29 spheres of 5 mm made 100 times softer
# (E = 2.06 GPa, so the time step is 6 times longer), shaken by the sine shaker at the mesh
# frequency (240 Hz, 200 m/s²) in place of the gear-mesh solve (whose compilation alone takes
# ~10 s), 12 ms of settling and one mesh period: ~35 s CPU (60–75 s wall on the shared 2-core
# machine), almost all of it the engine's pair-list allocation and compilation. Full setting: the paper's 135 spheres of 3 mm (E = 206 GPa, e = 0.7, μ = 0.3)
# with the gear-mesh excitation, 20 ms of settling and two mesh periods (8.3 ms): 74 k steps,
# 2 min 35 s wall (74 s CPU) on the shared 2-core machine (`docs/results.md`).

# %%
import os
import tempfile
import time

import numpy as np

import gearpd_jax as gp
from gearpd_jax import setup_jax  # noqa: E402

setup_jax()  # float64 and the XLA:CPU flag the engine was measured with

QUICK = os.environ.get("GEARPD_QUICK") == "1"
OUT = os.environ.get("GEARPD_FIGURES", "docs/figures")
os.makedirs(OUT, exist_ok=True)
VTK_DIR = os.environ.get("GEARPD_OUT") or (
    tempfile.mkdtemp(prefix="gearpd03_") if QUICK else os.path.join("out", "03_particle_motion"))

RPM = 600.0
PERIOD = 60.0 / (24 * RPM)  # mesh period of the 24-tooth gear, s
SNAPS_PER_PERIOD = 8
if QUICK:
    cfg = gp.SimulationConfig(diameter_mm=5.0, youngs_modulus=2.06e9, wall_youngs_modulus=2.06e9,
                              rpm=RPM, excitation="sine", sine_freq=1 / PERIOD,
                              settle=0.012, duration=PERIOD)
else:
    cfg = gp.SimulationConfig(diameter_mm=3.0, rpm=RPM, load_class=3, gear_preset="xiao2016",
                              settle=0.02, duration=2 * PERIOD)

# %% [markdown]
# ## The case, and a snapshot schedule of 8 per mesh period
# `build` gives the particle count and the time step; compiled chunks of 1/8 mesh period make
# `simulate` keep a snapshot at each chunk end.

# %%
model, pos0, info = gp.build(cfg)
dt = float(model.dt)
chunk = max(1, round(PERIOD / SNAPS_PER_PERIOD / dt))
n_snap = int(np.ceil(cfg.duration / (chunk * dt))) + 1
print(f"{model.n} spheres of {cfg.diameter_mm:g} mm in a {cfg.hole_diameter_mm:g} × "
      f"{cfg.hole_depth_mm:g} mm hole at {cfg.hole_radius_mm:g} mm from the gear axis; "
      f"dt = {dt:.3g} s (contact time {info['contact_time']:.3g} s), chunks of {chunk} steps")
omega = RPM * 2 * np.pi / 60
print(f"centrifugal acceleration at the hole centre {omega**2 * cfg.hole_radius_mm * 1e-3:.0f} m/s² "
      f"= {omega**2 * cfg.hole_radius_mm * 1e-3 / 9.81:.1f} g")

# %%
t0 = time.perf_counter()
res = gp.simulate(cfg, snapshots=n_snap, chunk_steps=chunk, progress=not QUICK)
wall = time.perf_counter() - t0
s = res.summary
print(f"simulated {cfg.settle:g} s settling + "
      f"{s['duration_s']:.4g} s measured in {wall:.1f} s wall (compile {s['compile_time_s']:.1f} s); "
      f"{len(res.snapshots)} snapshots")
print(f"dissipated {s['dissipated_J']['total']:.3e} J (normal {s['dissipated_J']['normal']:.2e}, "
      f"tangential {s['dissipated_J']['tangential']:.2e}); energy balance error "
      f"{100 * s['energy_balance_rel_error']:.2f} %; collisions {s['collisions']}")

# %% [markdown]
# ## The bed pressed against the outer wall (the paper's Fig. 14)
# The centrifugal field (15 g at the hole centre) drives the bed to the wall farthest from the
# gear axis: the particle centres sit at x > 0, in a crescent against the mantle.

# %%
x_all = np.concatenate([np.asarray(p)[:, 0] for _, p, _ in res.snapshots])
rho = np.concatenate([np.hypot(np.asarray(p)[:, 0], np.asarray(p)[:, 1]) for _, p, _ in res.snapshots])
r_hole, r_p = cfg.hole_diameter_mm / 2e3, cfg.diameter_mm / 2e3
print(f"mean radial coordinate of the centres {1e3 * x_all.mean():+.2f} mm "
      f"(hole radius {1e3 * r_hole:g} mm); {100 * np.mean(x_all > 0):.0f} % of them at x > 0; "
      f"{100 * np.mean(rho > r_hole - r_p - 0.1 * r_p):.0f} % touching the mantle")
assert x_all.mean() > 0.2 * (r_hole - r_p), "the bed is not pressed outward"
# a clear majority at x > 0: not all can be (29 spheres of 5 mm would fill the outer half of the
# hole to a solid fraction of 0.72, above random close packing, 0.64)
assert np.mean(x_all > 0) > 0.6

fig = gp.plot.plot_particle_bed(res)
fig.savefig(os.path.join(OUT, "03_particle_bed.png"), dpi=110)

# %% [markdown]
# ## Over one mesh period (the paper's Fig. 15)

# %%
fig = gp.plot.plot_particle_snapshots(res, n=SNAPS_PER_PERIOD)
fig.savefig(os.path.join(OUT, "03_particle_snapshots.png"), dpi=110)
ke = [0.5 * np.asarray(model.mass) * np.sum(np.asarray(v) ** 2, axis=1) for _, _, v in res.snapshots]
print("bed kinetic energy at the snapshots (J):", " ".join(f"{k.sum():.2e}" for k in ke[-SNAPS_PER_PERIOD:]))

# %% [markdown]
# ## VTK for ParaView
# `gp.write_outputs` writes result.json, energy.csv and one `particles_XXXX.vtk` per snapshot
# (legacy ASCII polydata: points in m with `radius` (m), `kinetic_energy` (J) and `velocity`
# (m/s)). In ParaView: open the `particles_..vtk` group, apply a *Glyph* filter (sphere, scale by
# `radius`, factor 2), colour by `kinetic_energy`; play the series for the animation.

# %%
paths = gp.write_outputs(VTK_DIR, res)
vtk = sorted(p for p in paths if p.endswith(".vtk"))
print(f"wrote {len(paths)} files to {VTK_DIR} ({len(vtk)} VTK snapshots)")
# Read the last snapshot back: the points are the simulated positions.
with open(vtk[-1]) as fh:
    lines = fh.read().splitlines()
n = int(lines[4].split()[1])
pts = np.loadtxt(lines[5:5 + n])
np.testing.assert_allclose(pts, np.asarray(res.snapshots[-1][1]), rtol=1e-8, atol=1e-12)
