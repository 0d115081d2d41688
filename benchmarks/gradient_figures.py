"""Figures of the gradient study: the estimators' frontier and the bed's Lyapunov spectra.

Draws, from recorded results only (nothing is simulated):

* the frontier — rmse / |reference| against the cost in simulation-equivalents (S seeds × the
  estimator's cost per member), one panel per design variable, from the 32-packing reference's
  ``summary.json`` (``benchmarks/steady_gradient_reference.py``);
* the Lyapunov spectra λ_i (1/s) against i from ``benchmarks/lyapunov.py`` result files, with
  the number of positive exponents of each.

    python benchmarks/gradient_figures.py \
        --summary benchmarks/results/steady_gradient_reference_xiao2016_1200rpm_3mm_2026-12-22/summary.json \
        --lyapunov 'benchmarks/results/lyapunov_k64_xiao2016_*_2026-12-22.json,benchmarks/results/lyapunov_k128_*_2026-12-22.json' \
        --out docs/figures --tag 2026-12-22
"""

from __future__ import annotations

import argparse
import glob
import json
import os

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

UNITS = {"diameter": "J/cycle per mm", "fill": "J/cycle per unit ψ",
         "restitution": "J/cycle per unit e", "friction": "J/cycle per unit μ"}


def frontier_figure(summary: dict):
    """rmse / |ref| against simulation-equivalents, per variable and estimator."""
    variables = list(summary["variables"])
    fig, axes = plt.subplots(1, len(variables), figsize=(4.2 * len(variables), 3.8), sharey=True)
    for ax, v in zip(np.atleast_1d(axes), variables):
        rec = summary["variables"][v]
        for name, est in rec["estimators"].items():
            sizes = sorted(int(s) for s in est["relative_rmse"])
            cost = np.array(sizes, float) * est["cost_simulation_equivalents"]
            rmse = [est["relative_rmse"][str(s)] for s in sizes]
            style = "-o" if name.startswith("fd") else "--s"
            ax.loglog(cost, rmse, style, ms=3, label=name)
        ax.axhline(0.5, color="0.5", lw=0.8, ls=":")
        ax.set_title(f"{v}: ref {rec['reference']:+.2e} ± {rec['reference_stderr']:.1e}\n"
                     f"({UNITS.get(v, '')})", fontsize=9)
        ax.set_xlabel("simulation-equivalents (seeds × cost per member)")
        ax.legend(fontsize=7)
    np.atleast_1d(axes)[0].set_ylabel("rmse / |reference|")
    c = summary["case"]
    fig.suptitle(f"gradient estimators at steady state: d {c['design'][0]:g} mm, ψ {c['design'][1]:g},"
                 f" e {c['design'][2]:g}, μ {c['design'][3]:g}, {c['gear_preset']}, {c['rpm']:g} rpm,"
                 f" class {c['load_class']}; reference over {c['pool_seeds']} packings", fontsize=10)
    fig.tight_layout()
    return fig


def lyapunov_figure(paths: list[str]):
    """λ_i against i for every case of every file (the largest K per diameter drawn last)."""
    fig, ax = plt.subplots(figsize=(6.5, 4.2))
    for path in paths:
        data = json.load(open(path))
        for r in data["rows"]:
            lam = np.asarray(r["exponents_per_s"], float)
            u = int(np.sum(lam > 0))
            how = (f"{r.get('gear_preset', '')} gear {r['rpm']:g} rpm" if r["excitation"] == "gear"
                   else f"{r['excitation']} at {r['rpm']:g} rpm")
            ax.plot(np.arange(1, lam.size + 1), lam, ".-", ms=3,
                    label=f"{r['diameter_mm']:g} mm, N = {r['n_particles']}, {how}, "
                          f"window {1e3 * r['window_s']:.1f} ms, K = {lam.size}: {u} positive")
    ax.axhline(0.0, color="k", lw=0.8)
    ax.set_xlabel("index i")
    ax.set_ylabel("Lyapunov exponent λ_i (1/s)")
    ax.set_title("Lyapunov spectrum of the settled bed (Benettin, native tangents)", fontsize=10)
    ax.legend(fontsize=7)
    fig.tight_layout()
    return fig


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--summary", required=True, help="summary.json of steady_gradient_reference.py")
    p.add_argument("--lyapunov", required=True,
                   help="lyapunov.py result files: globs, comma-separated")
    p.add_argument("--out", default="docs/figures")
    p.add_argument("--tag", required=True, help="date of the measurements, in the file names")
    a = p.parse_args(argv)
    paths = sorted(p for pattern in a.lyapunov.split(",") for p in glob.glob(pattern))
    if not paths:
        raise SystemExit(f"--lyapunov {a.lyapunov!r} matches no file")
    os.makedirs(a.out, exist_ok=True)
    out1 = os.path.join(a.out, f"gradient_frontier_steady_{a.tag}.png")
    frontier_figure(json.load(open(a.summary))).savefig(out1, dpi=110)
    out2 = os.path.join(a.out, f"lyapunov_spectrum_{a.tag}.png")
    lyapunov_figure(paths).savefig(out2, dpi=110)
    print(out1)
    print(out2)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
