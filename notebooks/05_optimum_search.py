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
# **Recorded run** (issue 4's done-criterion (a) on a reduced case; the full 15 × 30 mm hole does
# not fit this machine): 600 rpm, load class 4, gear excitation (`physical` preset), one 15 × 10 mm
# hole, ψ = 0.6, e = 0.7, seeds 0 and 1, 2 ms settling, one mesh period measured, grid 1–9 mm:
#
#     gearpd optimize --rpm 600 --load-class 4 --compare-bruteforce --grid-mm 1:9:1 --json \
#         --out DIR --hole-depth-mm 10 --seeds 2 --settle 0.002 --duration 0.0041667
#
# 25.8 min on the shared 2-core machine (the 1 mm case alone 14 min). Its result object and
# iterates are stored in `benchmarks/results/criterion_a.json`; this notebook draws them.
#
# **Quick setting** (`GEARPD_QUICK=1`, the tests): the recorded run only (no simulation).
# **Full setting**: set `GEARPD_OPTIMIZE_OUT` to the `--out` directory of your own
# `gearpd optimize --compare-bruteforce` run to draw that one instead (`result.json`,
# `iterates.jsonl`).

# %%
import json
import os
import pathlib

import gearpd_jax as gp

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
    recorded = json.loads((ROOT / "benchmarks" / "results" / "criterion_a.json").read_text())
    result, iterates = recorded["result"], recorded["iterates"]
    label = "recorded run: " + recorded["case"]["hole_mm"] + f", seeds {recorded['case']['seeds']}"

# %% [markdown]
# ## The trajectory over the dissipation landscape

# %%
fig = gp.plot_search(result, iterates)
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
