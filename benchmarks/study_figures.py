"""Draw the design study's full-size figures (docs/results.md §4b, notebook 05's design map) from
the CSVs `benchmarks/study.py` / `gearpd sweep` wrote. No simulation.

    python benchmarks/study_figures.py [--study-dir benchmarks/results/study] [--out docs/figures]
"""

from __future__ import annotations

import argparse
import glob
import os

import gearpd_jax as gp
from gearpd_jax import setup_jax  # noqa: E402

setup_jax()  # float64 and the XLA:CPU flag the engine was measured with


def main(argv=None):
    here = os.path.dirname(os.path.abspath(__file__))
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--study-dir", default=os.path.join(here, "results", "study"))
    p.add_argument("--out", default=os.path.join(here, "..", "docs", "figures"))
    a = p.parse_args(argv)
    os.makedirs(a.out, exist_ok=True)
    # class 4 over speed: the speed sweep and the 1 mm case run on its own (later file wins)
    speed = {}
    for f in ("lc4_600rpm_1mm.csv", "rpm_sweep_lc4.csv"):
        path = os.path.join(a.study_dir, f)
        if os.path.exists(path):
            speed.update({(r["rpm"], r["diameter_mm"]): r for r in gp.design.read_sweep_csv(path)})
    speed = list(speed.values())
    load = {}
    for f in sorted(glob.glob(os.path.join(a.study_dir, "lc*_600rpm*.csv"))):
        load.update({(r["load_class"], r["diameter_mm"]): r for r in gp.design.read_sweep_csv(f)})
    load.update({(r["load_class"], r["diameter_mm"]): r for r in speed if r["rpm"] == 600.0})
    load = list(load.values())
    figs = {
        "study_fig18_load_classes.png": gp.plot.plot_sweep_table(
            load, x="diameter_mm", by="load_class", title="Fig. 18 analogue: 600 rpm, full size"),
        "study_fig19_speeds.png": gp.plot.plot_sweep_table(
            speed, x="diameter_mm", by="rpm", title="Fig. 19 analogue: load class 4, full size"),
        "study_fig19_vs_speed.png": gp.plot.plot_sweep_table(
            speed, x="rpm", by="diameter_mm", paper=False,
            title="dissipation vs speed, load class 4, full size"),
        "05_design_map.png": gp.plot.plot_design_map({"rpm": speed, "load_class": load}),
    }
    for name, fig in figs.items():
        fig.savefig(os.path.join(a.out, name), dpi=110)
        print(os.path.join(a.out, name))


if __name__ == "__main__":
    main()
