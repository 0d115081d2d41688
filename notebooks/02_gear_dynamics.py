# ---
# jupyter:
#   jupytext:
#     formats: py:percent
# ---

# %% [markdown]
# # 2. Gear dynamics: the driven gear's speed and angular acceleration
#
# The paper (Xiao et al. 2016, Sec. 3.2–3.3) ran an Adams model of the gear pair at 600 rpm
# (3600 °/s), started by a STEP function over 0–0.1 s, and reported the driven (damping) gear's
# speed and angular acceleration at load classes 3 and 7 (Figs. 9–11) and against the load class
# (Fig. 12). Those motions are the DEM's boundary condition. gearpd-jax replaces Adams with a
# torsional mesh-stiffness model solved by diffrax (`docs/gear.md`): here it is run with the
# `xiao2016` preset (calibrated to the paper's four numbers) and beside it the `physical` preset
# (derived from the geometry alone), and the mesh stiffness k(t) and the dynamic transmission
# error are shown.
#
# Quick setting (`GEARPD_QUICK=1`, used by the tests): the two load classes of the paper with
# the `xiao2016` preset, 0.2 s from rest (about 15 s on a 2-core CPU, most of it compilation).
# Full setting: adds the `physical` preset and the load-class sweep 1–7 for both presets
# (Fig. 12 analogue), about 50 s.

# %%
import os

import numpy as np

import gearpd_jax as gp
from gearpd_jax import setup_jax  # noqa: E402

setup_jax()  # float64 and the XLA:CPU flag the engine was measured with

QUICK = os.environ.get("GEARPD_QUICK") == "1"
OUT = os.environ.get("GEARPD_FIGURES", "docs/figures")
os.makedirs(OUT, exist_ok=True)
DEG = 180.0 / np.pi

RPM = 600.0
T_END = 0.2  # s from rest; the start-up takes 0.1 s
STEADY_FROM = 0.15  # s: the steady window of docs/gear.md
ts = np.arange(0.0, T_END + 1e-12, 5e-6)  # 5 µs samples (the paper's Adams output: 100 µs)

params = gp.gear.torsional_preset("xiao2016")
gear = params.gear
print(f"contact ratio {float(gear.contact_ratio):.4f}, mesh frequency "
      f"{float(gear.mesh_frequency(RPM)):.1f} Hz, mesh period {1e3 * float(gear.mesh_period(RPM)):.3f} ms")

# %% [markdown]
# ## Load classes 3 and 7 (the paper's Figs. 9–11)

# %%
sols = {lc: gp.gear.solve_torsional(RPM, gp.gear.load_torque(lc), params, ts=ts) for lc in (3, 7)}
metrics = {lc: {k: float(v) for k, v in gp.gear.steady_metrics(s, RPM, gear, STEADY_FROM).items()}
           for lc, s in sols.items()}

PAPER = {3: (3587.9, 3505.0, 3640.0, 9.04e5), 7: (3598.6, 3470.0, 3830.0, 1.04e6)}
print(f"{'':10}{'mean speed °/s':>16}{'range in a mesh period °/s':>30}{'mean |α| °/s²':>16}")
for lc, m in metrics.items():
    mean, lo, hi, acc = PAPER[lc]
    print(f"class {lc}   ours {m['mean_speed'] * DEG:10.1f}   {m['speed_min'] * DEG:8.0f} – "
          f"{m['speed_max'] * DEG:6.0f} ({(m['speed_max'] - m['speed_min']) * DEG:4.0f})"
          f"   {m['mean_abs_accel'] * DEG:12.3g}")
    print(f"         paper {mean:10.1f}   {lo:8.0f} – {hi:6.0f} ({hi - lo:4.0f})   {acc:12.3g}"
          f"   (mean |α| {100 * (m['mean_abs_accel'] * DEG / acc - 1):+.0f} %)")

# The preset's calibration (docs/gear.md): mean |α| within 10 % of the paper at both classes,
# the mean driven speed equal to the driving speed, the fluctuation growing with the load.
for lc, m in metrics.items():
    assert abs(m["mean_abs_accel"] * DEG / PAPER[lc][3] - 1) < 0.10, lc
    assert abs(m["mean_speed"] * DEG - 3600.0) < 1.0, lc
assert metrics[7]["speed_max"] - metrics[7]["speed_min"] > metrics[3]["speed_max"] - metrics[3]["speed_min"]

# %%
fig = gp.plot.plot_gear_dynamics(sols, RPM, gear, steady_from=STEADY_FROM)
fig.savefig(os.path.join(OUT, "02_gear_dynamics.png"), dpi=110)

# %% [markdown]
# What agrees and what does not (details in `docs/results.md`): the mean driven speed is exactly
# the driving speed in steady state (the paper's 3587.9 and 3598.6 °/s cannot be sustained by a
# 1:1 pair — the angle difference would grow by 12° per second); the mean |α| is within 10 % at
# both classes; the class-3 range is too wide and the class-7 range too narrow, because a linear
# mesh model cannot widen the range 2.7-fold while the mean |α| grows by 15 % only.
#
# ## Mesh stiffness and transmission error
# k(t) alternates between single and double contact (ε_α = 1.60); the dynamic transmission error
# follows the static deflection F̄/k(t) under the mean mesh force plus the preset's static
# transmission error and the mesh-mode ringing (3.4 kHz) restarted at each transition.

# %%
fig = gp.plot.plot_mesh_stiffness(sols, RPM, gear)
fig.savefig(os.path.join(OUT, "02_mesh_stiffness.png"), dpi=110)
k = np.asarray(sols[3].stiffness)[ts >= STEADY_FROM]
print(f"k(t): mean {k.mean():.3g} N/m, min {k.min():.3g}, max {k.max():.3g} (ISO c_γα b wave)")
# the mean mesh force carries the load: F̄ = T / r_b2
rb2 = float(gear.base_radii()[1])
for lc, m in metrics.items():
    assert abs(m["mean_force"] / (gp.gear.load_torque(lc) / rb2) - 1) < 0.01, lc

# %% [markdown]
# ## Load classes 1–7 and the physical model (the paper's Fig. 12; full setting)
# The `physical` preset (potential-energy stiffness, ζ = 0.05, no transmission error) is linear
# in the load: its fluctuation is proportional to the torque and far below Adams'. The
# `xiao2016` preset's fluctuation is mostly load-independent (its static transmission error).

# %%
if not QUICK:
    sweep = {}
    for name in ("xiao2016", "physical"):
        p = gp.gear.torsional_preset(name)
        sweep[name] = {}
        for lc in range(1, 8):
            s = gp.gear.solve_torsional(RPM, gp.gear.load_torque(lc), p, ts=ts)
            sweep[name][lc] = {k: float(v) for k, v in
                               gp.gear.steady_metrics(s, RPM, p.gear, STEADY_FROM).items()}
    for name, rows in sweep.items():
        print(name, "mean |α| °/s²:", " ".join(f"{rows[c]['mean_abs_accel'] * DEG:.3g}" for c in rows))
        print(name, "range °/s:   ", " ".join(
            f"{(rows[c]['speed_max'] - rows[c]['speed_min']) * DEG:.0f}" for c in rows))
    fig = gp.plot.plot_load_classes(sweep, rpm=RPM)
    fig.savefig(os.path.join(OUT, "02_load_classes.png"), dpi=110)
    phys = gp.gear.torsional_preset("physical")
    sols_phys = {lc: gp.gear.solve_torsional(RPM, gp.gear.load_torque(lc), phys, ts=ts) for lc in (3, 7)}
    fig = gp.plot.plot_gear_dynamics(sols_phys, RPM, phys.gear, steady_from=STEADY_FROM, paper=True)
    fig.suptitle("physical preset (not calibrated), paper's Adams values in red", fontsize=9)
    fig.savefig(os.path.join(OUT, "02_gear_dynamics_physical.png"), dpi=110)
