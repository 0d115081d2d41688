# ---
# jupyter:
#   jupytext:
#     formats: py:percent
# ---

# %% [markdown]
# # 6. Damping effect De (Eq. 17)
#
# The paper's experiment (Xiao et al. 2016, Sec. 5): the particle dampers cut the gear's
# acceleration by about 20 % at 600 rpm and by more than 30 % at 1200 rpm; the best measured
# diameter is 4 mm (5 mm in the paper's own simulation). Eq. 17:
# De = 1 − ∫a_p² dt / ∫a_e² dt, the accelerations with (p) and without (e) particles.
#
# Here the hole rides on the paper's equivalent carrier (Eq. 2: Me, Ke, Ce from Eqs. 9–12 at each
# speed, `carrier=True`), two-way coupled to the particles. `simulate` integrates the carrier
# with the particles and, with the same scheme and excitation, without them, and reports
# De = 1 − ∫a_p²/∫a_e² of the hole's absolute tangential acceleration (the one direction the
# carrier moves in) over the measured window.
#
# **The carrier's start.** Both runs start the carrier on its periodic response to the imposed
# motion (`carrier_start="periodic"`, the default): its damping ratio is ~1e-3 (a decay time
# 2 Me/Ce of 17–90 s), so from rest it would ring at its natural frequency through any window
# and that ringing, not the damper, would set both rms values. The recorded rows drawn at the
# end of this notebook were measured from rest (docs/model-form.md, "The carrier's start").
#
# **Quick setting** (`GEARPD_QUICK=1`, the tests; illustrative, *not* the paper's case): the
# cases of notebook 4's quick setting (4 and 5 mm spheres in a 15 × 10 mm hole, the sine shaker
# at the mesh frequency, 2 ms settling, a 2 ms window) with the same time steps and cadences, so
# in one session (the test suite) they reuse notebook 4's compiled programs. **Full setting**
# (`python notebooks/06_damping_effect.py`): diameters 1–5 mm (ψ = 0.6 of larger spheres does not
# fit a 10 mm deep hole), 200–1200 rpm, the gear-mesh excitation (`xiao2016`, load class 4),
# settled until stationary (`settle="auto"`, docs/steady_state.md), ten mesh periods measured (the carrier's natural period is 0.1–0.2 s, so De needs long
# windows), 4 seeds: 120 cases. Parts of it: `GEARPD_DIAMETERS_MM="2,3,4,5"`, `GEARPD_SEEDS=2`
# (seeds 0…n−1) or `GEARPD_SEED_LIST="1"` (one process per seed on a multi-core machine),
# `GEARPD_ROWS_OUT=rows.jsonl` (`gp.run_cases`' rows file: each case's summary appended as it
# finishes; a rerun resumes from it); `GEARPD_ROWS_IN="dir/*.json*"` draws such files without
# simulating (the recorded run at steady state: `benchmarks/results/damping_steady_2026-12-22/`).
# The same cases from the command line: `gearpd cases` (docs/results.md §6). Measured on the
# 2-core machine (`docs/results.md` §6a): 2–5 mm, 96 cases, 2 614 s summed (6–159 s a case,
# beside two other runs); 1 mm, 24 cases, 276–762 s a case (two processes). A seed whose packing
# cannot place the bed is skipped (printed).

# %%
import os
import time

import numpy as np

import gearpd_jax as gp
from gearpd_jax import setup_jax  # noqa: E402
from gearpd_jax.gear import paper as _paper

setup_jax()  # float64 and the XLA:CPU flag the engine was measured with

QUICK = os.environ.get("GEARPD_QUICK") == "1"
OUT = os.environ.get("GEARPD_FIGURES", "docs/figures")
os.makedirs(OUT, exist_ok=True)
CPU0, WALL0 = time.process_time(), time.perf_counter()


def save(fig, name):
    if QUICK:
        fig.suptitle("quick setting (illustrative, not the paper case)", fontsize=9, color="C3")
    fig.savefig(os.path.join(OUT, name), dpi=110)

if QUICK:  # notebook 4's quick cases (same dt and cadence per diameter: same programs)
    DIAMETERS = (4.0, 5.0)
    SPEEDS = (400.0, 600.0, 1200.0)
    SEEDS = (0, 1)
    common = {"hole_depth_mm": 10.0, "excitation": "sine", "sine_accel": 200.0, "settle": 0.002,
                  "duration": 0.002, "carrier": True}
    PAIRS = 64
else:  # GEARPD_DIAMETERS_MM="2,3,4,5", GEARPD_SEEDS=2: a part of the full setting
    DIAMETERS = tuple(float(v) for v in os.environ.get("GEARPD_DIAMETERS_MM", "1,2,3,4,5").split(","))
    SPEEDS = (200.0, 400.0, 600.0, 800.0, 1000.0, 1200.0)
    SEEDS = tuple(range(int(os.environ.get("GEARPD_SEEDS", "4"))))
    if os.environ.get("GEARPD_SEED_LIST"):  # e.g. "1": one process per seed on a multi-core machine
        SEEDS = tuple(int(v) for v in os.environ["GEARPD_SEED_LIST"].split(","))
    common = {"hole_depth_mm": 10.0, "excitation": "gear", "gear_preset": "xiao2016", "load_class": 4,
                  "settle": "auto", "carrier": True}
    PAIRS = 7


def mesh_period(rpm):
    return 60.0 / (24 * rpm)


def config(d, rpm, seed):
    c = dict(common, diameter_mm=d, rpm=rpm, seed=seed)
    if c["excitation"] == "sine":
        c["sine_freq"] = 24 * rpm / 60.0
    else:
        c["duration"] = 10 * mesh_period(rpm)
    return gp.SimulationConfig(**c)


def run_all():
    cases = []
    for d in DIAMETERS:
        for n in SPEEDS:
            # the quick setting runs two seeds at 600 rpm (notebook 4's base cases), one elsewhere
            seeds = SEEDS if (not QUICK or n == 600.0) else SEEDS[:1]
            cases += [config(d, n, s) for s in seeds]
    # notebook 4's per-diameter settings: over its quick speeds and shaker amplitudes
    settings = {}
    for d in DIAMETERS:
        if QUICK:
            settings[d] = gp.shared_step(config(d, n, 0).replace(sine_accel=a)
                                         for n in SPEEDS for a in (200.0, 400.0))
        else:
            settings[d] = (None, None)
    rows = []
    for d in DIAMETERS:  # a diameter's cases share its time step and cadence
        dt, cadence = settings[d]
        # a seed whose random packing cannot place the bed (5 mm, seed 3) is skipped, printed
        rows += gp.run_cases([c if dt is None else c.replace(dt=dt) for c in cases if c.diameter_mm == d],
                             out=None if QUICK else os.environ.get("GEARPD_ROWS_OUT"),
                             progress=not QUICK, rebuild_every=cadence, min_pairs_per_particle=PAIRS)
    return rows


if os.environ.get("GEARPD_ROWS_IN") and not QUICK:  # draw recorded runs: a glob of ROWS_OUT files
    rows = gp.read_cases(os.environ["GEARPD_ROWS_IN"])
else:
    rows = run_all()
print(f"{len(rows)} cases in {time.process_time() - CPU0:.1f} s CPU, "
      f"{time.perf_counter() - WALL0:.1f} s wall")

# %% [markdown]
# ## The carrier's acceleration with and without particles

# %%
for r in rows:
    c = r["carrier"]
    assert np.isfinite(c["De"]) and c["accel_rms_empty_m_s2"] > 0 and c["accel_rms_m_s2"] > 0
    # Eq. 17 from the two rms values (same window): De = 1 − (a_p / a_e)²
    np.testing.assert_allclose(c["De"], 1 - (c["accel_rms_m_s2"] / c["accel_rms_empty_m_s2"]) ** 2,
                               rtol=1e-6, atol=1e-9)
    assert r["energy_balance_rel_error"] < 0.01
print(" d (mm)   rpm  seed   Me (kg)  Ke (N/m)   a_rms with / without (m/s²)   De (%)")
for r in rows:
    c = r["carrier"]
    print(f"{r['diameter_mm']:6g} {r['rpm']:5g} {r['seed']:5d} {c['mass_kg']:9.3f} "
          f"{c['stiffness_N_per_m']:9.0f}   {c['accel_rms_m_s2']:10.3g} / {c['accel_rms_empty_m_s2']:<10.3g}"
          f"   {100 * c['De']:7.1f}")

# %% [markdown]
# ## De vs speed and diameter, beside the experiment

# %%
fig = gp.plot.plot_damping_effect(rows)
save(fig, "06_damping_effect.png")
by_speed = gp.design.aggregate(rows, "rpm", "carrier.De")[None]
for n, m in zip(by_speed["x"], by_speed["mean"]):
    ref = _paper.EXPERIMENT_DE.get(int(n))
    print(f"{n:g} rpm: De = {100 * m:+.1f} % (mean over diameters and seeds)"
          + (f"; experiment {'>' if int(n) in _paper.EXPERIMENT_DE_LOWER_BOUND else '≈'}"
             f"{100 * ref:.0f} %" if ref else ""))
at_ref = [r for r in rows if r["rpm"] == 600.0]
by_d = gp.design.aggregate(at_ref, "diameter_mm", "carrier.De")[None]
best = by_d["x"][int(np.argmax(by_d["mean"]))]
print("600 rpm: " + ", ".join(f"{d:g} mm De = {100 * m:+.1f} %" for d, m in zip(by_d["x"], by_d["mean"]))
      + f"; largest at {best:g} mm (experiment {_paper.EXPERIMENT_BEST_DIAMETER_MM:g} mm, "
      f"paper's simulation {_paper.SIMULATION_BEST_DIAMETER_MM:g} mm)")

# %% [markdown]
# ## The paper's model beside the default (the model-form study)
# De from the recorded rows of `benchmarks/model_form.py` (docs/model-form.md, "The carrier levels
# from the periodic start"), not simulated here: the paper's 15 × 30 mm hole, ψ 0.6, load class 4,
# the `xiao2016` excitation, the carrier on its periodic response, settled until stationary, one
# revolution measured, 4 seeds. `carrier=on`: the default model with the hole on the equivalent
# carrier; `paper`: the paper's stated choices (`--config xiao2016-paper`), which include the
# carrier; `paper_frame=full`: the same choices in the full rotating frame.

# %%
import pathlib  # noqa: E402

ROOT = pathlib.Path(__file__).resolve().parent.parent if "__file__" in globals() else pathlib.Path.cwd().parent
MF = pathlib.Path(os.environ.get(
    "GEARPD_MODEL_FORM_CARRIER_IN", ROOT / "benchmarks" / "results" / "model_form_carrier_periodic_2026-12-22"))
mf_rows = [r for r in gp.read_cases(sorted(MF.glob("rows_*.jsonl")))
           if r["tag"] in ("carrier=on", "paper", "paper_frame=full")]
assert all(r["carrier"]["start"] == "periodic" for r in mf_rows)
for (tag, rpm), st in sorted(gp.design.aggregate(mf_rows, "diameter_mm", "carrier.De", ("tag", "rpm")).items()):
    ref = _paper.EXPERIMENT_DE.get(int(rpm))
    print(f"{tag}, {rpm:g} rpm: " + ", ".join(
        f"{d:g} mm De {100 * m:+.1f} ± {100 * e:.1f} %" for d, m, e in zip(st["x"], st["mean"], st["stderr"]))
        + (f" (experiment {'>' if int(rpm) in _paper.EXPERIMENT_DE_LOWER_BOUND else '≈'}"
           f"{100 * ref:.0f} %)" if ref else ""))
    assert np.all(np.isfinite(st["mean"]))
print(f"notebook: {time.process_time() - CPU0:.1f} s CPU, {time.perf_counter() - WALL0:.1f} s wall")
