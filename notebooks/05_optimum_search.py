# ---
# jupyter:
#   jupytext:
#     formats: py:percent
# ---

# %% [markdown]
# # 5. Optimum search: the optax trajectory against the brute-force sweep
#
# The question the library exists for: which particle diameter dissipates most per mesh cycle at
# a given speed and load? `gearpd optimize` (or `python -m optimize`, or `optimize.search` from
# Python) runs Adam on the design variables with an ensemble finite-difference gradient (common
# packings on both sides; see `docs/design.md` for why not the whole-rollout autodiff gradient),
# and `--compare-bruteforce` sweeps the same objective over a diameter grid with the same model
# and ensemble.
#
# **Recorded run** (criterion (a) of docs/design.md at full size): 600 rpm, load class 4, gear
# excitation, one 15 × 30 mm hole, ψ = 0.6, e = 0.7, seeds 0 and 1, 5 ms settling, 10 ms
# measured, grid 1–9 mm, three starts (5, 2.6 and 7.4 mm), box coordinates:
#
#     gearpd optimize --rpm 600 --load-class 4 --compare-bruteforce --grid-mm 1:9:1 --json \
#         --out DIR --seeds 2 --settle 0.005 --duration 0.01 --starts 3 --transform box
#
# 29.2 min on the 2-core machine (search 1 396 s, brute force 348 s; the 1 mm point alone 242 s
# per evaluation). Its `result.json` and `iterates.jsonl` are stored in
# `benchmarks/results/criterion_a_full/`; this notebook draws them.
#
# **Design map**: the optimum diameter against speed (load class 4) and against load class
# (600 rpm) from the full-size design study's sweeps (`benchmarks/results/study/*.csv`, written by
# `python benchmarks/study.py` — `gearpd sweep` at 2 seeds, 5 + 10 ms; commands and wall times in
# `docs/results.md` §4b), with the diameters the 2-seed ensemble cannot tell apart from the best.
#
# **Quick setting** (`GEARPD_QUICK=1`, the tests): the recorded run and the stored sweeps only (no
# simulation). **Full setting**: set `GEARPD_OPTIMIZE_OUT` to the `--out` directory of your own
# `gearpd optimize --compare-bruteforce` run and `GEARPD_STUDY_DIR` to the directory of your own
# sweeps to draw those instead (same run times as above).

# %%
import json
import os
import pathlib

import gearpd_jax as gp
from gearpd_jax import setup_jax  # noqa: E402

setup_jax()  # float64 and the XLA:CPU flag the engine was measured with

QUICK = os.environ.get("GEARPD_QUICK") == "1"
ROOT = pathlib.Path(__file__).resolve().parent.parent if "__file__" in globals() else pathlib.Path.cwd().parent
FIGURES = pathlib.Path(os.environ.get("GEARPD_FIGURES", ROOT / "docs" / "figures"))
FIGURES.mkdir(parents=True, exist_ok=True)

out_dir = None if QUICK else os.environ.get("GEARPD_OPTIMIZE_OUT")
if out_dir:
    result = json.loads(pathlib.Path(out_dir, "result.json").read_text())
    iterates = [json.loads(line) for line in pathlib.Path(out_dir, "iterates.jsonl").read_text().splitlines() if line.strip()]
    label = f"run in {out_dir}"
else:
    rec = ROOT / "benchmarks" / "results" / "criterion_a_full"
    result = json.loads((rec / "result.json").read_text())
    iterates = [json.loads(line) for line in (rec / "iterates.jsonl").read_text().splitlines()
                if line.strip()]
    settle = result["settle_s"]  # s; newer results: {"min", "max"} over the evaluations
    settle = settle["max"] if isinstance(settle, dict) else settle
    label = f"recorded run: 15 × 30 mm hole, {result['seeds']} seeds, {settle * 1e3:g} + " \
            f"{result['duration_s'] * 1e3:g} ms"

# %% [markdown]
# ## The trajectory over the dissipation landscape

# %%
fig = gp.plot.plot_search(result, iterates)
fig.suptitle(f"{result['rpm']:.0f} rpm, load class {result['load_class']} — {label}", fontsize=9)
fig.savefig(FIGURES / "05_optimum_search.png", dpi=120)

bf = result["bruteforce"]
curve = bf["curve"]
best = max(curve, key=lambda c: c["dissipated_per_cycle_J"])
print(f"search optimum {result['optimum']['diameter_mm']:.3f} mm, "
      f"{result['optimum']['dissipated_per_cycle_J']:.3e} J/cycle, "
      f"cost {result['cost_simulation_equivalents']:.0f} sim-equivalents, {result['iterations']} iterations")
print(f"brute force    {bf['optimum_diameter_mm']:.3f} mm, {bf['optimum_dissipated_per_cycle_J']:.3e} J/cycle, "
      f"cost {bf['cost_simulation_equivalents']:.0f} sim-equivalents")

# The brute-force optimum is the curve's maximum, and the search's iterates are designs inside the
# grid's range.
assert bf["optimum_diameter_mm"] == best["diameter_mm"]
assert all(1.0 <= r["design"]["diameter"] <= 9.0 for r in iterates)

# %% [markdown]
# ## Is the brute-force optimum resolved?
#
# The difference between the best and the runner-up grid point against their standard errors:
# when it is smaller than their combined SE, the sweep cannot tell them apart and "agreement
# within 0.5 mm" is not a test the ensemble can pass or fail.

# %%
ranked = sorted(curve, key=lambda c: -c["dissipated_per_cycle_J"])
a, b = ranked[0], ranked[1]
gap = a["dissipated_per_cycle_J"] - b["dissipated_per_cycle_J"]
se = (a["stderr_per_cycle_J"] ** 2 + b["stderr_per_cycle_J"] ** 2) ** 0.5
print(f"best {a['diameter_mm']} mm vs runner-up {b['diameter_mm']} mm: gap {gap:.2e} J, combined SE {se:.2e} J "
      f"-> {'resolved' if gap > 2 * se else 'NOT resolved (more seeds / longer windows needed)'}")
assert gap >= 0 and se >= 0

# %% [markdown]
# ## Design map: the optimum diameter against speed and load
#
# Each point is the grid diameter with the largest ensemble-mean dissipation per mesh period;
# the bar joins the diameters within two combined standard errors of it (`gp.design.sweep_optimum`).
# Where the bar spans most of the grid the 2-seed ensemble does not resolve the optimum at that
# operating point: read those speeds as "flat" rather than as an optimum.

# %%
import glob  # noqa: E402

study = pathlib.Path(os.environ.get("GEARPD_STUDY_DIR", ROOT / "benchmarks" / "results" / "study"))
# class 4: the speed sweep, and the 1 mm case at 600 rpm where it was run on its own
speed_rows = [r for f in ("lc4_600rpm_1mm.csv", "rpm_sweep_lc4.csv") if (study / f).exists()
              for r in gp.design.read_sweep_csv(study / f)]
speed_rows = list({(r["rpm"], r["diameter_mm"]): r for r in speed_rows}.values())  # later file wins
load_rows = [r for f in sorted(glob.glob(str(study / "lc*_600rpm*.csv"))) for r in gp.design.read_sweep_csv(f)]
load_rows += [r for r in speed_rows if r["rpm"] == 600.0 and r["load_class"] == 4.0]
# one row per (load class, diameter): the 600 rpm class-4 rows can be in both files
load_rows = list({(r["load_class"], r["diameter_mm"]): r for r in load_rows}.values())
fig = gp.plot.plot_design_map({"rpm": speed_rows, "load_class": load_rows})
fig.savefig(FIGURES / "05_design_map.png", dpi=120)
for by, rows in (("rpm", speed_rows), ("load_class", load_rows)):
    for o in gp.design.sweep_optimum(rows, by):
        print(f"{by} {o[by]:g}: best {o['optimum_diameter_mm']:g} mm "
              f"({o['dissipated_per_cycle_J']:.3e} ± {o['stderr_per_cycle_J']:.1e} J), tied: "
              f"{', '.join(f'{d:g}' for d in o['tied_mm'])} mm "
              f"(grid {min(o['diameters_mm']):g}–{max(o['diameters_mm']):g} mm)")
        assert o["optimum_diameter_mm"] in o["tied_mm"]

# %% [markdown]
# ## A designer's objective: damping effect over a speed range, under a mass budget
#
# `gearpd optimize --objective damping-effect --rpm 400:1200:400 --load-class 4 --aggregate mean
# --max-added-mass-g 12.5 --vary diameter,fill` (docs/design.md, "Objectives, operating points and
# the mass budget"): De of Eq. 17 with the hole on the equivalent carrier, averaged over three
# speeds evaluated as one compiled batch per design, the fill bounded by the mass the gear may
# carry (12.5 g in the one hole: ψ ≤ 0.50 on the bulk count, whatever d), the search against a
# grid with the same seeds. The recorded runs, with the mean and with the pooled De over the
# speeds, are in `benchmarks/results/robust_damping_effect[_pooled]_xiao2016_400-1200rpm_budget12.5g_2026-12-20/`
# (`command.txt` has each command); `GEARPD_ROBUST_OUT` points this cell at your own run's `--out`.
# Read docs/design.md ("Demonstration") before the numbers: those two runs started the carrier
# at rest, so De depended on the settle through the carrier's undamped free ringing, and the
# mean of De was the 800 rpm point alone. The third run (`_pooled_periodic_start`) repeats the
# pooled one with the carrier on its periodic response (the default now): there the particles
# raise the isolated hole's vibration many times over at every speed — these figures show the
# machinery, not a damper to build.

# %%
import matplotlib.pyplot as plt  # noqa: E402

RUNS = [ROOT / "benchmarks" / "results" / f"robust_damping_effect{kind}_xiao2016_400-1200rpm_budget12.5g_2026-12-20"
        for kind in ("", "_pooled", "_pooled_periodic_start")]
if os.environ.get("GEARPD_ROBUST_OUT"):
    RUNS = [pathlib.Path(os.environ["GEARPD_ROBUST_OUT"])]
for robust_dir in RUNS:
    if not (robust_dir / "result.json").exists():
        print(f"no recorded robust run in {robust_dir}")
        continue
    rob = json.loads((robust_dir / "result.json").read_text())
    rob_it = [json.loads(line) for line in (robust_dir / "iterates.jsonl").read_text().splitlines()
              if line.strip()]
    agg = rob["aggregate"]
    start = "periodic start" if "periodic_start" in robust_dir.name else "carrier from rest"
    grid = rob["bruteforce"]["grid"]
    fig, ax = plt.subplots(figsize=(7, 4), constrained_layout=True)
    for k, f in enumerate(sorted({r["fill"] for r in grid})):
        rows = sorted((r for r in grid if r["fill"] == f and r["value"] is not None),
                      key=lambda r: r["diameter_mm"])
        ax.errorbar([r["diameter_mm"] for r in rows], [r["value"] for r in rows],
                    yerr=[r["stderr"] for r in rows], fmt="o-", capsize=3, color=f"C{k}",
                    label=f"grid, ψ = {f:g}")
    ok = [r for r in rob_it if "objective" in r]
    ax.plot([r["design"]["diameter"] for r in ok], [r["objective"] for r in ok], "s--", color="C3",
            label="search iterates (ψ varies)")
    o = rob["optimum"]
    ax.set(xlabel="particle diameter (mm)", ylabel=f"De, {agg} over 400/800/1200 rpm",
           title=f"damping effect ({agg}, {start}), load class 4, mass budget "
                 f"{o['max_added_mass_g']:g} g")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    tag = agg + ("_periodic_start" if "periodic_start" in robust_dir.name else "")
    fig.savefig(FIGURES / f"05_robust_damping_effect_{tag}.png", dpi=120)
    print(f"[{agg}, {start}] search optimum d = {o['diameter_mm']:.2f} mm, ψ = {o['fill']:.3f}: De = "
          f"{o['value']:.4f} ± {o['stderr']:.4f}, {o['added_mass_g']:.2f} g ({o['status']}), cost "
          f"{rob['cost_simulation_equivalents']:.0f} sim-equivalents, {rob['wall_s']['search']:.0f} s")
    for p in o["points"]:
        print(f"  {p['rpm']:g} rpm: De = {p['value']:.4f} ± {p['stderr']:.4f}")
    bfo = rob["bruteforce"]["optimum"]
    print(f"[{agg}] grid optimum d = {bfo['diameter_mm']:g} mm, ψ = {bfo['fill']:g}: De = "
          f"{bfo['value']:.4f} ± {bfo['stderr']:.4f}, cost "
          f"{rob['bruteforce']['cost_simulation_equivalents']:.0f} sim-equivalents, "
          f"{rob['wall_s']['bruteforce']:.0f} s")
    if "confirmation" in o:
        c, cb = o["confirmation"], rob["bruteforce"]["confirmation"]
        print(f"[{agg}] on fresh seeds {c['seeds'][0]}–{c['seeds'][1]}: search optimum "
              f"{c['value']:.4f} ± {c['stderr']:.4f}, grid optimum {cb['value']:.4f} ± {cb['stderr']:.4f}")
    # the grid optimum is its best point that packs; every iterate respects the budget
    assert bfo["value"] == max(r["value"] for r in grid
                               if r["value"] is not None and r["status"] != "capped")
    assert all(r["design"]["fill"] <= o["fill_upper_bound"] + 1e-12 for r in rob_it)
