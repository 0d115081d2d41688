"""The model-form study: which modelling choices move the best particle diameter.

Each *level* changes one model choice of a base configuration (main effects), and one level is
the paper's complete combination. Every level is stated here before anything runs; none is
fitted to the paper's answer. For each level: the dissipation per mesh cycle against the
diameter, mean ± s.e. over the seeds, the best diameter and the diameters tied with it within two
combined s.e.

The base is the library's default model (Hertz–Mindlin, μ 0.3, μ_r 0, e 0.7, the full rotating
frame, the bulk filling-rate basis, E 206 GPa, ν 0.28, the ``trial`` Coulomb cap, the paper's
15 × 30 mm hole, ψ 0.6) under the ``xiao2016`` gear preset: the excitation calibrated to the
paper's Adams runs, under which the bed reaches a steady state (docs/results.md §0a). The
library's own ``physical`` preset is a level (its beds have no steady state within 0.5 s).

Cases run through :func:`gearpd_jax.run_cases` into one JSON-lines rows file per level
(``OUT/rows_<level>.jsonl``), so an interrupted study resumes where it stopped and two processes
can run different levels at once. ``--summary`` (no simulation) reads every rows file and writes
the summary JSON: one row per case (the factor levels, ``rpm``, ``load_class``,
``diameter_mm``, ``n_particles``, ``seed``, ``dissipated_per_cycle_J``, ``steady``,
``energy_balance_rel_error``, ``fill_capped``) and per (level, speed, load class) a summary row
with the per-diameter means and s.e., ``best_diameter_mm`` and ``tied_diameters_mm``.

    python benchmarks/model_form.py --levels base,law=table4 --diameters-mm 3:7:1 --seeds 4 \
        [--workers N | --scheduler ADDRESS]   # the cases on a Dask cluster (docs/scale.md)
    python benchmarks/model_form.py --summary --out benchmarks/results/model_form_2026-12-17
"""

from __future__ import annotations

import argparse
import glob
import json
import math
import os
import sys
import time

from gearpd_jax import setup_jax  # noqa: E402

setup_jax()  # float64 and the XLA:CPU flag the engine was measured with

BASE = {"gear_preset": "xiao2016"}

#: G = 77 GPa (the paper's shear modulus) with E = 206 GPa: ν = E / (2G) − 1.
NU_G77 = 206.0 / (2 * 77.0) - 1.0

#: The paper's rolling friction is not given; its complete combination uses the middle of the
#: levels below (stated before the run).
PAPER_ROLLING = 0.01

#: level name -> (factor, overrides of the base)
LEVELS = {
    "base": ("base", {}),
    "law=linear": ("law", {"law": "linear"}),
    "law=table4": ("law", {"law": "table4"}),
    "rolling=0.005": ("rolling_friction", {"rolling_friction": 0.005}),
    "rolling=0.01": ("rolling_friction", {"rolling_friction": 0.01}),
    "rolling=0.02": ("rolling_friction", {"rolling_friction": 0.02}),
    "rolling=0.05": ("rolling_friction", {"rolling_friction": 0.05}),
    "preset=physical": ("preset", {"gear_preset": "physical"}),
    "carrier=on": ("carrier", {"carrier": True}),
    "frame=paper": ("frame", {"frame": "paper"}),
    "fill_basis=solid": ("fill_basis", {"fill_basis": "solid"}),
    "material=G77": ("material", {"poisson": NU_G77}),
    "tangential=liggghts": ("tangential", {"tangential": "liggghts"}),
    "paper": ("paper", {"law": "table4", "rolling_friction": PAPER_ROLLING, "carrier": True,
                        "frame": "paper", "fill_basis": "solid", "poisson": NU_G77}),
}
#: The paper's combination with one choice set back to the base's: which of its choices makes
#: its bed amplify the carrier's acceleration (De < 0).
for _k, _v in (("frame", "full"), ("law", "hertz"), ("fill_basis", "bulk")):
    LEVELS[f"paper_{_k}={_v}"] = ("paper", {**LEVELS["paper"][1], _k: _v})
#: The shaker levels: the gear's mean speed with a tangential sine at the mesh frequency.
SHAKER = (100.0, 200.0, 500.0, 1000.0, 2000.0)
for _a in SHAKER:
    LEVELS[f"sine={_a:g}"] = ("excitation", {"excitation": "sine", "sine_accel": _a})
#: A shaker with the xiao2016 preset's hole acceleration at 600 rpm, load class 4: its rms as a
#: sine's amplitude (√2 × 445 m/s²) at its dominant frequency (3 840 Hz, the 16th mesh harmonic;
#: :func:`hole_acceleration`): does a sine of the gear's level and frequency stand in for it?
LEVELS["sine=629@3840Hz"] = ("excitation", {"excitation": "sine", "sine_accel": 629.0,
                                            "sine_freq": 3840.0})

FACTOR_FIELDS = ("law", "rolling_friction", "gear_preset", "carrier", "frame", "fill_basis",
                 "excitation", "sine_accel", "sine_freq", "poisson", "tangential")


def parse_values(text, name):
    if ":" in text:
        a, b, s = (float(v) for v in text.split(":"))
        n = int(round((b - a) / s)) + 1
        return [round(a + i * s, 9) for i in range(n)]
    try:
        return [float(v) for v in text.split(",") if v.strip()]
    except ValueError:
        raise SystemExit(f"model_form: error: {name}: expected a,b,c or start:stop:step, "
                         f"got {text!r}") from None


def configs_for(level, diameters, rpm, load_class, seeds):
    import gearpd_jax as gp

    _, over = LEVELS[level]
    out = []
    for d in diameters:
        for s in range(seeds):
            kw = {**BASE, **over, "diameter_mm": d, "rpm": rpm, "load_class": load_class, "seed": s}
            if kw.get("excitation") == "sine":
                kw.setdefault("sine_freq", 24 * rpm / 60.0)  # the mesh frequency by default
            out.append(gp.SimulationConfig(**kw))
    return out


def run(a):
    levels = [v.strip() for v in a.levels.split(",") if v.strip()]
    for lv in levels:
        if lv not in LEVELS:
            raise SystemExit(f"model_form: error: --levels: unknown level {lv!r}; "
                             f"expected some of {', '.join(LEVELS)}")
    ds = parse_values(a.diameters_mm, "--diameters-mm")
    from gearpd_jax import cluster

    flags = dict(workers_flag="--workers", scheduler_flag="--scheduler")
    try:
        cluster.check_options(a.workers, a.scheduler, **flags)
    except ValueError as err:
        raise SystemExit(f"model_form: error: {err}") from None
    os.makedirs(a.out, exist_ok=True)
    with cluster.connect(a.workers, a.scheduler, **flags) as client:
        _run_levels(a, levels, ds, client)


def _run_levels(a, levels, ds, client):
    import gearpd_jax as gp

    for lv in levels:
        for rpm in parse_values(a.rpm, "--rpm"):
            cfgs = configs_for(lv, ds, rpm, a.load_class, a.seeds)
            t0 = time.perf_counter()
            print(f"model_form: {lv} at {rpm:g} rpm: {len(cfgs)} cases", file=sys.stderr, flush=True)
            gp.run_cases(cfgs, out=os.path.join(a.out, f"rows_{lv}.jsonl"), tags=[lv] * len(cfgs),
                         progress=not a.no_progress, target_stderr=a.target_stderr,
                         max_seeds=a.max_seeds, client=client)
            print(f"model_form: {lv} at {rpm:g} rpm done in {time.perf_counter() - t0:.0f} s",
                  file=sys.stderr, flush=True)


def best_and_tied(stats):
    """stats: {d: (mean, se)} -> (best d, sorted tied ds incl. best). A diameter is tied when its
    mean is within two combined s.e. of the best's (one seed: s.e. unknown, counted as tied)."""
    best = max(stats, key=lambda d: stats[d][0])
    bm, bs = stats[best]
    tied = sorted(d for d, (m, s) in stats.items()
                  if d == best or not (bm - m > 2 * math.hypot(bs, s)))
    return best, tied


def _mean_se(values):
    """Mean and standard error of the mean (NaN for one value)."""
    import numpy as np

    x = np.asarray(values, dtype=float)
    return float(x.mean()), (float(x.std(ddof=1) / math.sqrt(x.size)) if x.size > 1 else math.nan)


def summarize(out_dir):
    import numpy as np

    import gearpd_jax as gp

    files = sorted(glob.glob(os.path.join(out_dir, "rows_*.jsonl")))
    rows = gp.read_cases(files) if files else []
    case_rows, groups = [], {}
    for r in rows:
        c = r["config"]
        car = r.get("carrier") or {}
        lv = r.get("tag")
        if lv not in LEVELS:
            continue
        case_rows.append({
            "level": lv, "factor": LEVELS[lv][0], **{k: c.get(k) for k in FACTOR_FIELDS},
            "rpm": r["rpm"], "load_class": r["load_class"], "diameter_mm": r["diameter_mm"],
            "n_particles": r["n_particles"], "n_particles_requested": r.get("n_particles_requested"),
            "fill_capped": r.get("fill_capped", False), "seed": c.get("seed"),
            "dissipated_per_cycle_J": r["dissipated_per_cycle_J"], "steady": r.get("steady"),
            "settle_s": r.get("settle_s"), "energy_balance_rel_error": r["energy_balance_rel_error"],
            "wall_time_s": r["wall_time_s"],
            # Eq. 17 on the carrier (the row holds the fraction 1 − a_p²/a_e²; here in %), its
            # start and whether its own window was stationary
            "De_percent": 100.0 * car["De"] if car.get("De") is not None else None,
            # rows recorded before the carrier had a start option started it at rest
            "carrier_start": car.get("start", "rest") if car else None,
            "carrier_steady": car.get("steady")})
        groups.setdefault((lv, r["rpm"], r["load_class"]), {}).setdefault(
            r["diameter_mm"], []).append(case_rows[-1])
    summary = []
    for (lv, rpm, lc), by_d in sorted(groups.items(), key=lambda kv: (list(LEVELS).index(kv[0][0]),
                                                                       kv[0][1], kv[0][2])):
        stats, per_d = {}, []
        for d in sorted(by_d):
            mean, se = stats[d] = _mean_se([q["dissipated_per_cycle_J"] for q in by_d[d]])
            per_d.append({"diameter_mm": d, "n_particles": sorted({q["n_particles"] for q in by_d[d]}),
                          "seeds": len(by_d[d]), "dissipated_per_cycle_J": mean,
                          "stderr_per_cycle_J": se,
                          "steady_windows": sum(1 for q in by_d[d] if q["steady"]),
                          "fill_capped": any(q["fill_capped"] for q in by_d[d]),
                          "max_energy_balance_rel_error": max(q["energy_balance_rel_error"]
                                                              for q in by_d[d]),
                          "wall_time_s_mean": float(np.mean([q["wall_time_s"] for q in by_d[d]]))})
            de = [q["De_percent"] for q in by_d[d] if q["De_percent"] is not None]
            if de:
                de_mean, de_se = _mean_se(de)
                per_d[-1].update({
                    "De_percent": de_mean, "De_stderr_percent": de_se,
                    "carrier_start": sorted({str(q["carrier_start"]) for q in by_d[d]}),
                    "carrier_steady_windows": sum(1 for q in by_d[d] if q["carrier_steady"])})
        best, tied = best_and_tied(stats)
        summary.append({"level": lv, "factor": LEVELS[lv][0], "overrides": LEVELS[lv][1],
                        "rpm": rpm, "load_class": lc, "per_diameter": per_d,
                        "best_diameter_mm": best, "tied_diameters_mm": tied})
    presets = [hole_acceleration(p, r, 4) for p in ("xiao2016", "physical") for r in (600.0, 1200.0)]
    return {"base": BASE, "levels": {k: {"factor": f, "overrides": o} for k, (f, o) in LEVELS.items()},
            "hole_acceleration": presets, "cases": case_rows, "summary": summary}


def hole_acceleration(preset, rpm, load_class, hole_radius_mm=30.0, t0=0.1, t1=0.3):
    """The gear preset's tangential acceleration of the hole centre, R_h α(t), over [t0, t1] s
    (after the start-up): rms, the amplitude of its mesh harmonic and its peak (m/s²), and Γ of
    a sine with the same rms, √2 rms / (ω² R_h)."""
    import numpy as np

    import gearpd_jax as gp
    from gearpd_jax.simulation import make_excitation

    cfg = gp.SimulationConfig(gear_preset=preset, rpm=rpm, load_class=load_class)
    import jax
    import jax.numpy as jnp

    exc = jax.tree.map(jnp.asarray, make_excitation(cfg, t1 + 0.01))  # host tables to device

    t = np.arange(t0, t1, 1e-5)
    alpha = np.asarray(jax.vmap(lambda ti: exc.kinematics(ti).alpha)(t))
    a = hole_radius_mm * 1e-3 * alpha
    a = a - a.mean()
    f_mesh = 24 * rpm / 60.0
    harmonic = 2 * abs(np.mean(a * np.exp(-2j * np.pi * f_mesh * t)))
    spec = np.abs(np.fft.rfft(a))
    freqs = np.fft.rfftfreq(a.size, 1e-5)
    dominant = float(freqs[1 + np.argmax(spec[1:])])
    omega = rpm * 2 * np.pi / 60
    rms = float(np.sqrt(np.mean(a * a)))
    return {"preset": preset, "rpm": rpm, "load_class": load_class, "rms_m_s2": rms,
            "mesh_harmonic_m_s2": float(harmonic), "peak_m_s2": float(np.max(np.abs(a))),
            "dominant_hz": dominant, "mesh_hz": f_mesh,
            "gamma_rms_equivalent": math.sqrt(2) * rms / (omega**2 * hole_radius_mm * 1e-3),
            "centrifugal_m_s2": omega**2 * hole_radius_mm * 1e-3}


def print_tables(res):
    for s in res["summary"]:
        print(f"\n{s['level']} ({s['rpm']:g} rpm, load class {s['load_class']}): best "
              f"{s['best_diameter_mm']:g} mm, tied {', '.join(f'{d:g}' for d in s['tied_diameters_mm'])}")
        for p in s["per_diameter"]:
            print(f"  {p['diameter_mm']:g} mm  N {p['n_particles']}  {p['dissipated_per_cycle_J']:.4g} ± "
                  f"{p['stderr_per_cycle_J']:.2g} J/cycle  seeds {p['seeds']}  steady "
                  f"{p['steady_windows']}/{p['seeds']}  wall {p['wall_time_s_mean']:.0f} s"
                  f"{'  CAPPED' if p['fill_capped'] else ''}")


def _fmt(m, e):
    if not math.isfinite(e):
        return f"{m * 1e6:.3g} (1 seed)"
    return f"{m * 1e6:.3g} ± {e * 1e6:.2g}"


def markdown(res) -> str:
    """The study as Markdown: one overview table (µJ per mesh cycle per level and diameter, the
    best and the tied diameters), then per level the seeds, steady windows and wall time."""
    ds = sorted({p["diameter_mm"] for s in res["summary"] for p in s["per_diameter"]})
    lines = ["| level | rpm | " + " | ".join(f"{d:g} mm" for d in ds) + " | best | tied |",
             "|---|---|" + "---|" * len(ds) + "---|---|"]
    for s in res["summary"]:
        by = {p["diameter_mm"]: p for p in s["per_diameter"]}
        cells = []
        for d in ds:
            p = by.get(d)
            if p is None:
                cells.append("—")
                continue
            txt = _fmt(p["dissipated_per_cycle_J"], p["stderr_per_cycle_J"])
            cells.append(f"**{txt}**" if d == s["best_diameter_mm"] else txt)
        lines.append(f"| {s['level']} | {s['rpm']:g} | " + " | ".join(cells) + f" | "
                     f"{s['best_diameter_mm']:g} | {', '.join(f'{d:g}' for d in s['tied_diameters_mm'])} |")
    lines += ["", "| level | rpm | d (mm) | N | seeds | steady windows | capped | max balance error |"
              " wall per case (s) |", "|---|---|---|---|---|---|---|---|---|"]
    for s in res["summary"]:
        for p in s["per_diameter"]:
            lines.append(f"| {s['level']} | {s['rpm']:g} | {p['diameter_mm']:g} | "
                         f"{', '.join(str(n) for n in p['n_particles'])} | {p['seeds']} | "
                         f"{p['steady_windows']}/{p['seeds']} | {'yes' if p['fill_capped'] else 'no'} | "
                         f"{p['max_energy_balance_rel_error']:.1e} | {p['wall_time_s_mean']:.0f} |")
    if any("De_percent" in p for s in res["summary"] for p in s["per_diameter"]):
        lines += ["", "De on the carrier (Eq. 17, %), mean ± s.e.:", "",
                  "| level | rpm | carrier start | " + " | ".join(f"{d:g} mm" for d in ds) + " |",
                  "|---|---|---|" + "---|" * len(ds)]
        for s in res["summary"]:
            by = {p["diameter_mm"]: p for p in s["per_diameter"] if "De_percent" in p}
            if not by:
                continue
            starts = sorted({st for p in by.values() for st in p["carrier_start"]})
            cells = [f"{by[d]['De_percent']:+.3g} ± {by[d]['De_stderr_percent']:.2g}" if d in by else "—"
                     for d in ds]
            lines.append(f"| {s['level']} | {s['rpm']:g} | {', '.join(starts)} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


#: The figure's panels: a title and the levels drawn in it.
PANELS = (
    ("contact law", ("base", "law=linear", "law=table4")),
    ("rolling friction", ("base", "rolling=0.005", "rolling=0.01", "rolling=0.02", "rolling=0.05")),
    ("excitation, frame, carrier", ("base", "preset=physical", "carrier=on", "frame=paper")),
    ("filling basis, material, cap", ("base", "fill_basis=solid", "material=G77",
                                      "tangential=liggghts")),
    ("the paper's combination", ("base", "paper", "paper_frame=full", "paper_law=hertz")),
    ("shaker at the mesh frequency", ("sine=100", "sine=200", "sine=500", "sine=1000", "sine=2000",
                                      "sine=629@3840Hz")),
)


def plot(res, path, rpm=600.0):
    """Dissipation per mesh cycle against the diameter, one panel per factor (log scale)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    by = {s["level"]: s for s in res["summary"] if s["rpm"] == rpm}
    fig, axes = plt.subplots(2, 3, figsize=(13, 7.5), constrained_layout=True)
    for ax, (title, levels) in zip(axes.flat, PANELS):
        for lv in levels:
            if lv not in by:
                continue
            pts = by[lv]["per_diameter"]
            d = [p["diameter_mm"] for p in pts]
            m = [p["dissipated_per_cycle_J"] for p in pts]
            e = [p["stderr_per_cycle_J"] if math.isfinite(p["stderr_per_cycle_J"]) else 0 for p in pts]
            ax.errorbar(d, m, yerr=e, marker="o", ms=4, capsize=2, label=lv)
        ax.axvspan(4, 5, color="0.9", zorder=0)
        ax.set_yscale("log")
        ax.set_title(title, fontsize=10)
        ax.set_xlabel("diameter (mm)")
        ax.set_ylabel("J per mesh cycle")
        ax.legend(fontsize=7)
    fig.suptitle(f"model form at steady state: {rpm:g} rpm, load class 4, 15 × 30 mm hole, ψ 0.6 "
                 "(grey: the paper's 4–5 mm)", fontsize=11)
    fig.savefig(path, dpi=110)


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--levels", default="base", help=f"comma-separated levels: {', '.join(LEVELS)}")
    p.add_argument("--diameters-mm", default="3:7:1")
    p.add_argument("--rpm", default="600", help="speeds, a,b,c (default 600)")
    p.add_argument("--load-class", type=int, default=4)
    p.add_argument("--seeds", type=int, default=4)
    p.add_argument("--target-stderr", type=float, default=None)
    p.add_argument("--max-seeds", type=int, default=32)
    p.add_argument("--out", default="benchmarks/results/model_form_2026-12-17",
                   help="directory of the rows files")
    p.add_argument("--summary", action="store_true",
                   help="no simulation: read the rows files, print the tables, write --json")
    p.add_argument("--json", default=None, help="summary file (default: OUT.json)")
    p.add_argument("--markdown", default=None, help="with --summary: write the tables as Markdown")
    p.add_argument("--plot", default=None, help="with --summary: the figure (PNG), one panel per factor")
    p.add_argument("--no-progress", action="store_true")
    p.add_argument("--workers", type=int, default=None,
                   help="run the cases on a local Dask cluster of N worker processes")
    p.add_argument("--scheduler", default=None, help="or on the Dask cluster at this address")
    a = p.parse_args(argv)
    if a.summary:
        res = summarize(a.out)
        print_tables(res)
        path = a.json or a.out.rstrip("/") + ".json"
        with open(path, "w") as fh:
            json.dump(res, fh, indent=1)
            fh.write("\n")
        print(f"model_form: wrote {path}", file=sys.stderr)
        if a.plot:
            plot(res, a.plot)
            print(f"model_form: wrote {a.plot}", file=sys.stderr)
        if a.markdown:
            with open(a.markdown, "w") as fh:
                fh.write(markdown(res) + "\n")
            print(f"model_form: wrote {a.markdown}", file=sys.stderr)
        return
    run(a)


if __name__ == "__main__":
    main()
