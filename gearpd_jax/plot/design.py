"""Figures of the design search: the best diameter per speed or load with its tie, and the
optimum search against the brute-force grid."""

from __future__ import annotations

import numpy as np

from gearpd_jax.design.tables import sweep_optimum
from gearpd_jax.plot.dissipation import _label


def plot_design_map(panels: dict, *, z: float = 2.0, paper: bool = True):
    """Optimum diameter against speed and load — the design map (notebook 05).

    Args:
        panels: ``{by: rows}``, e.g. ``{"rpm": speed-sweep rows, "load_class": load rows}``
            (:func:`read_sweep_csv`); one panel per entry.
        z: tie threshold of :func:`sweep_optimum`.
        paper: shade the paper's optimum band (4–5 mm).

    Each panel: the best diameter (filled marker) and the diameters tied with it within ``z``
    combined standard errors (small open markers joined by a bar) — where the bar is long the
    ensemble does not resolve the optimum.
    """
    import matplotlib.pyplot as plt

    from gearpd_jax.gear import paper as _paper

    if not panels:
        raise ValueError("panels: expected at least one {by: rows} entry")
    fig, axes = plt.subplots(1, len(panels), figsize=(5.2 * len(panels), 3.9),
                             constrained_layout=True, squeeze=False)
    for ax, (by, rows) in zip(axes[0], panels.items()):
        opt = sweep_optimum(rows, by, z=z)
        xs = [o[by] for o in opt]
        for o in opt:
            ax.plot([o[by]] * 2, [min(o["tied_mm"]), max(o["tied_mm"])], color="C0", lw=6,
                    alpha=0.25, solid_capstyle="butt")
            ax.plot([o[by]] * len(o["tied_mm"]), o["tied_mm"], "o", mfc="none", color="C0", ms=5)
        ax.plot(xs, [o["optimum_diameter_mm"] for o in opt], "o-", color="C0", ms=8,
                label="best diameter (largest mean)")
        ax.plot([], [], color="C0", lw=6, alpha=0.25, label=f"tied within {z:g} s.e.")
        if paper:
            lo, hi = _paper.DEM_OPTIMUM_DIAMETER_MM
            ax.axhspan(lo, hi, color="C3", alpha=0.1, label="paper's optimum (4–5 mm)")
        allds = sorted({d for o in opt for d in o["diameters_mm"]})
        ax.set(xlabel=_label(by), ylabel="optimum particle diameter (mm)",
               ylim=(min(allds) - 0.5, max(allds) + 0.5), xticks=xs,
               title=f"optimum diameter vs {_label(by).split(' (')[0]}")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    return fig


def plot_search(result: dict, iterates=None):
    """The optimum search against the brute-force sweep (notebook 05).

    Args:
        result: the object ``gearpd optimize --compare-bruteforce --json`` prints (``optimum``,
            ``bruteforce.curve``, ``cost_simulation_equivalents``).
        iterates: rows of ``iterates.jsonl`` (``design``, ``objective`` in J per mesh cycle,
            ``start``, ``iteration``); default: none drawn.

    Left: the objective (dissipation per mesh cycle, J, or the result's ``objective``) vs
    diameter (mm), the sweep with ± one standard error
    over the ensemble (capped counts hollow), the search's iterates joined in order; right: the
    cost of each in simulation-equivalents.
    """
    import matplotlib.pyplot as plt

    curve = result["bruteforce"]["curve"]
    d = np.array([c["diameter_mm"] for c in curve], float)
    # the problem's objective (``value``) where the result has one, else the dissipation
    e = np.array([c.get("value", c.get("dissipated_per_cycle_J")) for c in curve], float)
    se = np.array([c.get("stderr", c.get("stderr_per_cycle_J", 0.0)) for c in curve], float)
    capped = np.array([str(c.get("status", "")).startswith("capped") for c in curve])
    fig, (ax, axc) = plt.subplots(1, 2, figsize=(11, 4), constrained_layout=True,
                                  gridspec_kw={"width_ratios": [3, 1]})
    ax.errorbar(d[~capped], e[~capped], yerr=se[~capped], fmt="o-", color="C0", capsize=3,
                label="brute force (± SE over seeds)")
    if capped.any():
        ax.errorbar(d[capped], e[capped], yerr=se[capped], fmt="o", mfc="none", color="C0",
                    capsize=3, label="brute force, count capped at the packable number")
    if iterates:
        for s in sorted({int(r.get("start", 0)) for r in iterates}):
            rows = sorted((r for r in iterates if int(r.get("start", 0)) == s),
                          key=lambda r: r["iteration"])
            x = [r["design"]["diameter"] for r in rows]
            y = [r["objective"] for r in rows]
            ax.plot(x, y, "s--", color=f"C{1 + s}", label=f"search iterates (start {s})")
            for r, xi, yi in zip(rows, x, y):
                ax.annotate(str(r["iteration"]), (xi, yi), textcoords="offset points", xytext=(4, 4),
                            fontsize=7)
    opt = result["optimum"]
    ax.axvline(opt["diameter_mm"], color="C3", lw=1, label=f"search optimum {opt['diameter_mm']:.2f} mm")
    ax.axvline(result["bruteforce"]["optimum_diameter_mm"], color="C0", lw=1, ls=":",
               label=f"brute-force optimum {result['bruteforce']['optimum_diameter_mm']:.2f} mm")
    ax.set_xlabel("particle diameter (mm)")
    obj = result.get("objective", {"name": "dissipation", "unit": "J per mesh cycle"})
    ax.set_ylabel(f"{obj['name']} ({obj['unit']})" if obj["name"] != "dissipation"
                  else "dissipation per mesh cycle (J)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    costs = [result["cost_simulation_equivalents"], result["bruteforce"]["cost_simulation_equivalents"]]
    axc.bar(["search", "brute force"], costs, color=["C3", "C0"])
    axc.set_ylabel("cost (simulation-equivalents)")
    return fig
