# ---
# jupyter:
#   jupytext:
#     formats: py:percent
# ---

# %% [markdown]
# # 4. Dissipation vs particle size, load and speed
#
# The paper (Xiao et al. 2016, Sec. 4.2, Figs. 16–19): the dissipated energy over time recurs
# with the mesh excitation (Fig. 16); smaller particles collide more often but dissipate less
# per collision (Fig. 17); the total dissipation is largest at 4–5 mm for every load class
# (Fig. 18) and every speed 200–1200 rpm (Fig. 19). This notebook runs the same studies with
# `gearpd_jax.simulation` over an ensemble of random packings (seeds), and splits the dissipation
# into normal damping, tangential damping and sliding, and rolling friction.
#
# **Quick setting** (`GEARPD_QUICK=1`, what the tests run; illustrative, *not* the paper's
# case): the paper's 15 mm hole made 10 mm deep, 4 and 5 mm spheres (19 and 10 of them at
# ψ = 0.6), the sine shaker at the mesh frequency 24·n/60 Hz (200 m/s²) in place of the gear
# solve, 2 ms of settling and a 2 ms window (half a mesh period at 600 rpm), 2 seeds at 600 rpm,
# one seed per extra amplitude (the quick stand-in for the load class) and speed. All cases of a
# diameter share one time step and pair-list cadence, so they share one compiled program
# (`simulate` caches it for the session); notebook 6 runs the same cases with the same program.
# Measured on the shared 2-core machine: see `docs/results.md` (about a minute of CPU standalone,
# almost all of it JAX/jax-md start-up and, per particle count, ~17 s CPU of pair-list
# allocation, initial-state and chunk compilation; a further case of a compiled count ~1–2 s).
#
# **Full setting** (`python notebooks/04_dissipation_vs_size.py`): notebook 6's hole and cases —
# the 15 × 10 mm hole with ψ = 0.6 and diameters 1–5 mm (ψ = 0.6 of 6–9 mm spheres does not fit
# a 10 mm deep hole; the paper's 30 mm deep hole with 1–9 mm is the design study's, `gearpd
# sweep`, docs/results.md §4b), the gear-mesh excitation (`xiao2016` preset) at load class 4 and
# 600 rpm with 4 seeds (Figs. 16–17 and the split), load classes 1–7 at 600 rpm and 200–1200 rpm
# at class 4 with seeds 0 and 1 (Figs. 18–19; two seeds is the ensemble `gearpd sweep` uses by
# default), settled until stationary (`settle="auto"`, docs/steady_state.md), one revolution
# (24 mesh periods) measured: 130 cases (seed 3 cannot pack ten 5 mm
# spheres: skipped, printed). The cases run through `gp.run_cases`, which appends each summary to
# a JSON-lines file and resumes from it. Parts of it: `GEARPD_DIAMETERS_MM="2,3"`,
# `GEARPD_SEED_LIST="0,2"` (one process per seed list on a multi-core machine),
# `GEARPD_ROWS_OUT=rows.jsonl` (the rows file, default none); `GEARPD_ROWS_IN="dir/*.jsonl"`
# draws such files without simulating (the recorded run at steady state:
# `benchmarks/results/dissipation_steady_2026-12-22/`). Measured run time and results:
# `docs/results.md` §4a (2–5 mm: 3 307 s summed over the 104 cases; 1 mm costs 15–25 min a case).

# %%
import os
import time

import numpy as np

import gearpd_jax as gp
from gearpd_jax import setup_jax  # noqa: E402

setup_jax()  # float64 and the XLA:CPU flag the engine was measured with

QUICK = os.environ.get("GEARPD_QUICK") == "1"
OUT = os.environ.get("GEARPD_FIGURES", "docs/figures")
os.makedirs(OUT, exist_ok=True)
CPU0, WALL0 = time.process_time(), time.perf_counter()


def save(fig, name):
    if QUICK:
        fig.suptitle("quick setting (illustrative, not the paper case)", fontsize=9, color="C3")
    fig.savefig(os.path.join(OUT, name), dpi=110)

if QUICK:
    DIAMETERS = (4.0, 5.0)
    SEEDS = (0, 1)
    BASE_RPM = 600.0
    AMPLITUDES = (400.0,)  # m/s², beside the base 200 m/s² (quick stand-in for the load)
    SPEEDS = (400.0, 1200.0)  # rpm, beside the base 600 rpm
    SPEED_DIAMETERS = DIAMETERS
    EXTRA_SEEDS = (0,)
    common = {"hole_depth_mm": 10.0, "excitation": "sine", "sine_accel": 200.0, "settle": 0.002,
                  "duration": 0.002, "carrier": True}
else:  # GEARPD_DIAMETERS_MM="2,3", GEARPD_SEED_LIST="0,2": a part of the full setting
    DIAMETERS = tuple(float(v) for v in
                      os.environ.get("GEARPD_DIAMETERS_MM", "1,2,3,4,5").split(","))
    SEEDS = tuple(int(v) for v in os.environ.get("GEARPD_SEED_LIST", "0,1,2,3").split(","))
    BASE_RPM = 600.0
    LOAD_CLASSES = (1, 2, 3, 4, 5, 6, 7)
    SPEEDS = (200.0, 400.0, 800.0, 1000.0, 1200.0)
    SPEED_DIAMETERS = DIAMETERS
    EXTRA_SEEDS = tuple(s for s in SEEDS if s in (0, 1))  # Figs. 18–19: seeds 0 and 1
    common = {"hole_depth_mm": 10.0, "excitation": "gear", "gear_preset": "xiao2016", "load_class": 4,
                  "settle": "auto", "carrier": True}


def mesh_period(rpm):
    return 60.0 / (24 * rpm)


def config(d, rpm, seed, **kw):
    c = dict(common, diameter_mm=d, rpm=rpm, seed=seed, **kw)
    if c["excitation"] == "sine":
        c["sine_freq"] = 24 * rpm / 60.0  # the mesh frequency of the 24-tooth gear
    if not QUICK:
        c.setdefault("duration", 24 * mesh_period(rpm))  # one revolution
    return gp.SimulationConfig(**c)


# %% [markdown]
# ## The cases, and one time step and cadence per diameter
# Every case of a diameter takes the smallest default time step and pair-list cadence over its
# speeds (the fastest speed's): then its cases differ only in array values (speed, amplitude,
# frequency, seed, carrier parameters) and `simulate` compiles its chunk program once.

# %%
cases = []  # (tag, config)
for d in DIAMETERS:
    for s in SEEDS:
        cases.append(("base", config(d, BASE_RPM, s)))
    if QUICK:
        for a in AMPLITUDES:
            for s in EXTRA_SEEDS:
                cases.append(("load", config(d, BASE_RPM, s, sine_accel=a)))
    else:
        for lc in LOAD_CLASSES:
            if lc != common["load_class"]:
                for s in EXTRA_SEEDS:
                    cases.append(("load", config(d, BASE_RPM, s, load_class=lc)))
for d in SPEED_DIAMETERS:
    for n in SPEEDS:
        for s in EXTRA_SEEDS:
            cases.append(("speed", config(d, n, s)))

# Pair slots per particle: in the quick setting the full list N(N-1)/2 (N <= 19), so that every
# seed gets the same pair capacity and hence the same compiled program.
PAIRS = 64 if QUICK else 7
settings = {}
for d in DIAMETERS:
    if QUICK:  # over the quick design conditions (notebook 6 uses the same: same programs)
        settings[d] = gp.shared_step(config(d, n, 0, sine_accel=a)
                                     for n in (BASE_RPM,) + SPEEDS for a in (200.0,) + AMPLITUDES)
    else:  # the gear's table differs per case: no shared program; each its own default
        settings[d] = (None, None)
print(f"{len(cases)} cases; per diameter (dt s, cadence): "
      + ", ".join(f"{d:g} mm: ({v[0]:.3g}, {v[1]})" if v[0] else f"{d:g} mm: default"
                  for d, v in settings.items()))

# %%
# Fig. 16 draws the base cases' seed-0 dissipation histories: `run_cases` keeps them in the rows.
def keep_history(c):  # the base condition (600 rpm, class 4 or the base shaker amplitude), seed 0
    return c.rpm == BASE_RPM and c.seed == 0 and c.load_class == 4 and c.sine_accel == 200.0


ROWS_IN = None if QUICK else os.environ.get("GEARPD_ROWS_IN")
if ROWS_IN:  # draw recorded runs (a glob of ROWS_OUT files) without simulating
    rows = gp.read_cases(ROWS_IN)
    SEEDS = tuple(sorted({r["seed"] for r in rows if r["tag"] == "base"}))
    print(f"read {len(rows)} cases from {ROWS_IN}")
else:
    rows = []
    for d in DIAMETERS:  # a diameter's cases share its time step and cadence (one program)
        dt, cadence = settings[d]
        mine = [(t, c if dt is None else c.replace(dt=dt)) for t, c in cases if c.diameter_mm == d]
        rows += gp.run_cases([c for _, c in mine], tags=[t for t, _ in mine], history=keep_history,
                             out=os.environ.get("GEARPD_ROWS_OUT") if not QUICK else None,
                             progress=not QUICK, rebuild_every=cadence, min_pairs_per_particle=PAIRS)
    for r in rows[:3] if QUICK else rows:
        print(f"{r['tag']:5s} d={r['diameter_mm']:g} mm {r['rpm']:g} rpm class {r['load_class']} "
              f"seed {r['seed']}: N={r['n_particles']}, dissipated {r['dissipated_J']['total']:.3e} J, "
              f"collisions {r['collisions']}, compile {r['compile_time_s']:.1f} s")
for r in rows:
    r.setdefault("sine_accel", r["config"]["sine_accel"])
print(f"ran {len(rows)} cases in {time.process_time() - CPU0:.1f} s CPU, "
      f"{time.perf_counter() - WALL0:.1f} s wall")

# %% [markdown]
# ## Checks: every case's energy ledger closes, the split sums to the total, particles collide

# %%
for r in rows:
    d = r["dissipated_J"]
    assert r["energy_balance_rel_error"] < 0.01, r["energy_balance_rel_error"]
    assert abs(d["normal"] + d["tangential"] + d["rolling"] - d["total"]) <= 1e-12 * max(d["total"], 1e-30)
    assert d["total"] > 0 and min(d["normal"], d["tangential"], d["rolling"]) >= 0
    assert r["collisions"]["particle_particle"] > 0 and r["collisions"]["particle_wall"] > 0
print("max energy balance error "
      f"{100 * max(r['energy_balance_rel_error'] for r in rows):.3f} % over {len(rows)} cases")

# %% [markdown]
# ## Time history of the dissipation (the paper's Fig. 16)
# Cumulative dissipation and its rate over the measured window, seed 0 at the base speed, one
# curve per diameter. The paper's peak "at about 0.0215 s" is on its own clock (start-up
# included); ours counts from the end of settling.

# %%
hist = {f"{r['diameter_mm']:g} mm": r for r in rows if "history" in r}
assert hist or (not QUICK and 0 not in SEEDS), "no case kept its history"
if hist:
    fig = gp.plot.plot_dissipation_history(hist, mesh_period=mesh_period(BASE_RPM))
    save(fig, "04_dissipation_history.png")
else:  # a part of the full setting without seed 0 (GEARPD_SEED_LIST="1,3")
    print("no seed-0 base case here: Fig. 16 is drawn by the part that runs seed 0")
for r in hist.values():
    rec = {k: np.asarray(v) for k, v in r["history"].items()}
    tot = rec["dissip_normal"] + rec["dissip_tangential"] + rec["dissip_rolling"]
    assert np.all(np.diff(tot) >= -1e-15), "cumulative dissipation decreased"
    np.testing.assert_allclose(tot[-1], r["dissipated_J"]["total"], rtol=1e-9)

# %% [markdown]
# ## Collisions per size (Fig. 17) and the normal / tangential / rolling split

# %%
base = [r for r in rows if r["tag"] == "base"]
fig = gp.plot.plot_collision_counts(base)
save(fig, "04_collision_counts.png")
fig = gp.plot.plot_dissipation_split(base)
save(fig, "04_dissipation_split.png")
coll = gp.design.aggregate(base, "diameter_mm", lambda r: sum(r["collisions"].values()))[None]
per = gp.design.aggregate(base, "diameter_mm", lambda r: r["dissipated_J"]["total"] / sum(r["collisions"].values()))[None]
share_t = gp.design.aggregate(base, "diameter_mm", lambda r: r["dissipated_J"]["tangential"] / r["dissipated_J"]["total"])[None]
for d, c, e, st in zip(coll["x"], coll["mean"], per["mean"], share_t["mean"]):
    print(f"{d:g} mm: {c:.0f} collisions, {e:.2e} J per collision, tangential share {100 * st:.0f} %")

# %% [markdown]
# ## Total dissipation vs diameter for the load (Fig. 18) and vs speed (Fig. 19)
# Ensemble mean ± standard error over the seeds (cases with one seed have no bar). In the quick
# setting the shaker amplitude stands for the load class (the gear's excitation grows with the
# load, notebook 2); the full setting uses the gear-mesh excitation's load classes 1–7.

# %%
load_rows = [r for r in rows if r["tag"] in ("base", "load")]
if QUICK:
    load_rows = [r for r in load_rows if r["seed"] in EXTRA_SEEDS]  # the same seeds per curve
fig = gp.plot.plot_dissipation_sweep(load_rows, x="diameter_mm",
                                by="sine_accel" if QUICK else "load_class",
                                title="dissipation vs diameter (Fig. 18 analogue)")
save(fig, "04_dissipation_vs_diameter.png")

speed_rows = [r for r in rows if r["tag"] == "speed"
              or (r["tag"] == "base" and r["diameter_mm"] in SPEED_DIAMETERS and r["seed"] in EXTRA_SEEDS)]
fig = gp.plot.plot_dissipation_sweep(speed_rows, x="rpm", by="diameter_mm",
                                title="dissipation vs speed (Fig. 19 analogue)")
save(fig, "04_dissipation_vs_speed.png")
for g, s in gp.design.aggregate(speed_rows, "rpm", "dissipated_J.total", "diameter_mm").items():
    print(f"{g:g} mm: " + ", ".join(f"{n:g} rpm {m:.2e} J" for n, m in zip(s["x"], s["mean"])))
    assert np.all(np.isfinite(s["mean"]))
stats = gp.design.aggregate(base, "diameter_mm", "dissipated_J.total")[None]
print("base ensemble (J): " + ", ".join(f"{d:g} mm {m:.2e} ± {e:.1e}"
                                        for d, m, e in zip(stats["x"], stats["mean"], stats["stderr"])))
# every seed where its packing could be placed (seed 3 cannot pack ten 5 mm spheres)
assert np.all(stats["n"] >= min(2, len(SEEDS))) and np.all(stats["n"] <= len(SEEDS))
assert np.all(np.isfinite(stats["mean"]))

# %% [markdown]
# ## The paper's model beside the default (the model-form study)
# Drawn from the recorded rows of `benchmarks/model_form.py` (docs/model-form.md), not simulated
# here: the paper's 15 × 30 mm hole, ψ 0.6, 600 rpm, load class 4, the `xiao2016` excitation,
# settled until stationary, one revolution measured, 4 seeds (more where the beds are bistable).
# `base` is the library's default model; `paper` the paper's stated choices
# (`--config xiao2016-paper`: Table 4's coefficients, Eq. 1's frame, the equivalent carrier on its
# periodic response, the solid filling-rate basis, μ_r 0.01, G 77 GPa; its rows are the
# periodic-start re-measurement); `law=table4` changes the law alone.

# %%
import pathlib  # noqa: E402

ROOT = pathlib.Path(__file__).resolve().parent.parent if "__file__" in globals() else pathlib.Path.cwd().parent
MF = pathlib.Path(os.environ.get("GEARPD_MODEL_FORM_IN",
                                 ROOT / "benchmarks" / "results" / "model_form_2026-12-17"))
MF_CARRIER = pathlib.Path(os.environ.get(
    "GEARPD_MODEL_FORM_CARRIER_IN", ROOT / "benchmarks" / "results" / "model_form_carrier_periodic_2026-12-22"))
mf_rows = [r for r in gp.read_cases(sorted(MF.glob("rows_*.jsonl")))
           if r["tag"] in ("base", "law=table4") and r["rpm"] == 600]
paper_rows = [r for r in gp.read_cases(sorted(MF_CARRIER.glob("rows_paper.jsonl"))) if r["rpm"] == 600]
assert paper_rows and all(r["carrier"]["start"] == "periodic" for r in paper_rows)
mf_rows += paper_rows
fig = gp.plot.plot_dissipation_sweep(mf_rows, x="diameter_mm", by="tag", quantity="per_cycle",
                                title="the paper's model beside the default (600 rpm, class 4)")
fig.savefig(os.path.join(OUT, "04_paper_model_vs_default.png"), dpi=110)
for tag, st in gp.design.aggregate(mf_rows, "diameter_mm", "dissipated_per_cycle_J", "tag").items():
    best = st["x"][int(np.argmax(st["mean"]))]
    print(f"{tag}: best {best:g} mm; " + ", ".join(
        f"{d:g} mm {m:.3g} ± {e:.1g}" for d, m, e in zip(st["x"], st["mean"], st["stderr"])))
    assert np.all(np.isfinite(st["mean"])) and np.all(st["n"] >= 4)
print(f"notebook: {time.process_time() - CPU0:.1f} s CPU, {time.perf_counter() - WALL0:.1f} s wall")
