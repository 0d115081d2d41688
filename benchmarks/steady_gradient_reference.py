"""The steady-state gradient reference: a 32-packing, five-point regression of the ensemble-mean
dissipation per mesh cycle in each design variable, and the estimators measured against it.

Every design is run with the same fixed settle (the centre's pilot, :func:`pilot_settle`, which
includes its margin) and the same window, on the pool of ``--seeds`` packings, and every design's
window is tested for stationarity (``steady`` in its row). Per variable v the designs are
x + s·h·e_v for s = −2, −1, 0, 1, 2 with h = ``--h-rel``·|x_v|; the reference slope of seed i is
the least-squares slope of its five values, (−2J₋₂ − J₋₁ + J₁ + 2J₂)/(10h), and the reference is
their mean ± s.e. over the pool. The central differences of the same runs at h and 2h are the
``fd`` estimator at those steps (they share seeds with the reference: their "bias" is a
curvature check, not an independent measurement). ``--stage windowed`` runs the ``windowed``
estimator on the same pool (its own preparation: an independent computation) for every variable
at once, and with the transported window start for d (:data:`WINDOWED`).

One process per variable group shares the machine's cores:

    R=benchmarks/results/steady_gradient_reference_xiao2016_1200rpm_3mm_2026-12-22
    python benchmarks/steady_gradient_reference.py --vary diameter,fill --out $R &
    python benchmarks/steady_gradient_reference.py --vary restitution,friction --out $R &
    wait
    python benchmarks/steady_gradient_reference.py --stage windowed --out $R
    python benchmarks/steady_gradient_reference.py --summary --out $R

Rows go to ``$R/rows_<variables>.jsonl`` as each design finishes (a re-run skips the designs
already there); ``--summary`` writes ``$R/summary.json`` and prints the table (per variable:
the reference, each estimator's bias, per-seed sd, rmse for ensembles of S = 1 … M seeds, cost in
simulation-equivalents and wall time).
"""

from __future__ import annotations

import argparse
import glob
import json
import math
import os
import platform
import sys
import time

import numpy as np

from gearpd_jax import setup_jax

setup_jax()

STEPS = (-2, -1, 1, 2)


def _spec(a, settle):
    from gearpd_jax.design.objective import DesignSpec
    return DesignSpec(rpm=a.rpm, load_class=a.load_class, seeds=tuple(range(a.seeds)),
                      settle=settle, duration=a.duration, config={"gear_preset": a.gear_preset})


def _centre(a):
    return (a.diameter_mm, a.fill, a.restitution, a.friction)


def _read(path):
    if not os.path.exists(path):
        return []
    with open(path) as fh:
        return [json.loads(line) for line in fh if line.strip()]


def _settle(a):
    """The fixed settle every design and stage shares: the centre's pilot, stored once."""
    from gearpd_jax.design.objective import pilot_settle
    path = os.path.join(a.out, "settle.json")
    if os.path.exists(path):
        with open(path) as fh:
            return json.load(fh)["settle_s"]
    t0 = time.perf_counter()
    s = float(pilot_settle(_spec(a, "auto"), _centre(a)))
    with open(path, "w") as fh:
        json.dump({"settle_s": s, "pilot_wall_s": time.perf_counter() - t0,
                   "design": _centre(a)}, fh)
    return s


def _designs(a, vary):
    from gearpd_jax.design.objective import INDEX
    x = _centre(a)
    out = [("centre", 0, x)]
    for v in vary:
        k = INDEX[v]
        h = a.h_rel * abs(x[k])
        for s in a.steps:
            d = list(x)
            d[k] = x[k] + s * h
            out.append((v, s, tuple(d)))
    return out


def run_designs(a, vary):
    from gearpd_jax.design.objective import (
        design_counts,
        per_cycle,
        prepare,
        run_stencil,
        window_stationarity,
    )
    settle = _settle(a)
    spec = _spec(a, settle)
    tag = "" if tuple(a.steps) == STEPS else "_steps" + "".join(f"{s:+d}" for s in a.steps)
    rows_path = os.path.join(a.out, f"rows_{'_'.join(vary)}{tag}.jsonl")
    done = {(r["variable"], r["step"]) for r in _read(rows_path)}
    designs = _designs(a, vary)
    prep = prepare(spec, [d for _, _, d in designs])
    for v, s, d in designs:
        if (v, s) in done:
            continue
        t0 = time.perf_counter()
        win: list = []
        prep_d, (tot,) = run_stencil(spec, [d], prep=prep, windows=win)
        st = window_stationarity(prep_d, win[0])
        n_eff, n_req, capped = design_counts(prep_d, d)
        per_seed = [float(per_cycle(prep_d, t)) for t in np.asarray(tot)]
        row = {"variable": v, "step": s, "design": list(d), "per_seed_J_per_cycle": per_seed,
               "mean_J_per_cycle": float(np.mean(per_seed)),
               "stderr_J_per_cycle": float(np.std(per_seed, ddof=1) / math.sqrt(len(per_seed))),
               "n_particles": float(n_eff), "n_slots": int(prep_d.model.n), "capped": bool(capped),
               "settle_s": float(prep_d.settle_s), "duration_s": a.duration,
               "steady": st.steady, "stationarity": st.to_dict(),
               "wall_s": time.perf_counter() - t0}
        with open(rows_path, "a") as fh:
            fh.write(json.dumps(row) + "\n")
        print(f"[{time.strftime('%H:%M:%S')}] {v} {s:+d}h: {row['mean_J_per_cycle']:.4e} ± "
              f"{row['stderr_J_per_cycle']:.1e} J/cycle, n {n_eff:.1f}, steady {st.steady}, "
              f"{row['wall_s']:.0f} s", file=sys.stderr, flush=True)


#: The windowed settings run by ``--stage windowed``: (blocks per window, windows, start,
#: variables or None for all of ``--vary``). The transported start differs from the frozen one
#: in d only (:func:`gearpd_jax.design.estimators.transport_tangent`).
WINDOWED = ((10, 4, "frozen", None), (10, 4, "transported", ("diameter",)))


def run_windowed(a, vary):
    from gearpd_jax.design.estimators import estimate_gradient
    path = os.path.join(a.out, "windowed.jsonl")
    done = {(r["window_blocks"], r["windows"], r.get("start", "frozen")) for r in _read(path)}
    spec = _spec(a, _settle(a))
    for wb, nw, start, only in WINDOWED:
        vv = tuple(v for v in vary if only is None or v in only)
        if (wb, nw, start) in done or not vv:
            continue
        t0 = time.perf_counter()
        est = estimate_gradient("windowed", spec, _centre(a), vv, window_blocks=wb, windows=nw,
                                start=start)
        row = {"estimator": "windowed", "window_blocks": wb, "windows": nw, "start": start,
               "vary": list(vv), "grad": est.grad.tolist(), "stderr": est.stderr.tolist(),
               "samples": np.asarray(est.samples).tolist(), "value": est.value,
               "cost_simulation_equivalents": est.cost, "wall_s": time.perf_counter() - t0}
        with open(path, "a") as fh:
            fh.write(json.dumps(row) + "\n")
        print(f"windowed {wb}×{nw} {start}: {row['grad']} ({row['wall_s']:.0f} s)",
              file=sys.stderr, flush=True)


#: Relative rmse targets of the frontier: the seeds, and simulation-equivalents, an estimator
#: needs to reach each.
TARGETS = (0.5, 0.25, 0.1)


def _frontier(bias, sd, ref, cost):
    """Seeds S with √(bias² + sd²/S) ≤ t·|ref| and their cost S·cost, per target t (None where
    the bias alone exceeds it)."""
    out = {}
    for t in TARGETS:
        room = (t * ref) ** 2 - bias ** 2
        n = math.ceil(sd ** 2 / room) if room > 0 else None
        out[str(t)] = {"seeds": n, "cost_simulation_equivalents": None if n is None else n * cost}
    return out


def _by_ensemble(samples, ref, sizes, cost=1.0):
    """Bias, per-seed sd and rmse(S) = √(bias² + sd²/S) of a per-seed estimator against ``ref``,
    and the frontier (:func:`_frontier`; ``cost``: simulation-equivalents per member)."""
    smp = np.asarray(samples, float)
    bias = float(smp.mean() - ref)
    sd = float(smp.std(ddof=1))
    return {"bias": bias, "relative_bias": bias / abs(ref), "sd_seed": sd,
            "relative_sd_seed": sd / abs(ref), "frontier": _frontier(bias, sd, ref, cost),
            "rmse": {str(s): math.sqrt(bias ** 2 + sd ** 2 / s) for s in sizes},
            "relative_rmse": {str(s): math.sqrt(bias ** 2 + sd ** 2 / s) / abs(ref)
                              for s in sizes}}


def _variable(a, v, group, c, windowed, sizes, wall_per_design):
    """Reference and estimator rows of one variable from its preparation's ``group`` of rows
    (``c``: the centre's per-seed values). A capped design (the stencil's packing holds fewer
    spheres than it asks for) is left out of the reference: with both sides the reference is
    the five-point line, with one side the quadratic through (0, h, 2h) (or its mirror)."""
    from gearpd_jax.design.objective import INDEX
    M = len(c)
    h = a.h_rel * abs(_centre(a)[INDEX[v]])
    rows = {r["step"]: r for r in group if r["variable"] == v}
    ok = {s_: np.asarray(r["per_seed_J_per_cycle"]) for s_, r in rows.items() if not r["capped"]}
    every = {s_: np.asarray(r["per_seed_J_per_cycle"]) for s_, r in rows.items()}
    if set(ok) >= set(STEPS):
        slope = (-2 * ok[-2] - ok[-1] + ok[1] + 2 * ok[2]) / (10 * h)
        kind, curv = "five-point line", (ok[2] - 2 * c + ok[-2]) / (4 * h * h)
    elif {1, 2} <= set(ok):
        slope = (-3 * c + 4 * ok[1] - ok[2]) / (2 * h)
        kind, curv = "quadratic through (0, h, 2h)", (ok[2] - 2 * ok[1] + c) / (h * h)
    elif {-1, -2} <= set(ok):
        slope = (3 * c - 4 * ok[-1] + ok[-2]) / (2 * h)
        kind, curv = "quadratic through (0, -h, -2h)", (ok[-2] - 2 * ok[-1] + c) / (h * h)
    else:
        return {"h": h, "reference": None, "capped_steps": sorted(set(rows) - set(ok))}
    ref = float(slope.mean())
    ref_se = float(slope.std(ddof=1) / math.sqrt(M))
    est = {}
    for name, k in (("fd h", 1), ("fd 2h", 2)):
        if k in ok and -k in ok:
            est[name] = {"cost": 3.0, "samples": (ok[k] - ok[-k]) / (2 * k * h)}
        else:
            if k in ok:
                est[name + " forward"] = {"cost": 2.0, "samples": (ok[k] - c) / (k * h)}
            if k in every and -k in every:  # what a stencil whose minus side caps returns
                est[name + " (capped side)"] = {"cost": 3.0,
                                               "samples": (every[k] - every[-k]) / (2 * k * h)}
    est.update(_windowed_rows(v, windowed))
    return {"h": h, "reference": ref, "reference_stderr": ref_se, "reference_kind": kind,
            "centre_mean_J_per_cycle": float(c.mean()),
            "centre_sd_seed_J_per_cycle": float(c.std(ddof=1)),
            "reference_t": ref / ref_se if ref_se > 0 else math.inf,
            "curvature": float(curv.mean()),
            "curvature_stderr": float(curv.std(ddof=1) / math.sqrt(M)),
            "capped_steps": sorted(set(rows) - set(ok)),
            "per_seed": {str(s_): ok[s_].tolist() for s_ in sorted(ok)},
            "means": {str(s_): float(every[s_].mean()) for s_ in sorted(every)},
            "estimators": _scored(est, ref, sizes, wall_per_design)}


def _windowed_rows(v, windowed):
    """The windowed runs' per-seed derivatives in ``v``, as estimator entries."""
    est = {}
    for w in windowed:
        if v in w["vary"]:
            i = w["vary"].index(v)
            est[f"windowed {w['window_blocks']}×{w['windows']} {w.get('start', 'frozen')}"] = {
                "cost": w["cost_simulation_equivalents"],
                "samples": np.asarray(w["samples"])[:, i], "wall_s": w["wall_s"]}
    return est


def _scored(est, ref, sizes, wall_per_design):
    """Each estimator entry's cost, wall time (FD: its designs × the mean wall per design) and
    its bias, spread and frontier against ``ref``."""
    return {name: {"cost_simulation_equivalents": e["cost"],
                   "wall_s": e.get("wall_s", e["cost"] * wall_per_design),
                   **_by_ensemble(e["samples"], ref, sizes, e["cost"])}
            for name, e in est.items()}


def _two_sides(v, pv, windowed, sizes, wall_per_design):
    """One variable whose plus and minus sides ran in two preparations (each with its centre):
    the reference is the mean of the two one-sided quadratics (independent: s.e. combined), the
    central differences pair step +k of one with −k of the other seed by seed (no common
    packings across the two)."""
    fwd = next((p_ for p_ in pv if p_.get("reference_kind", "").endswith("h, 2h)")), None)
    bwd = next((p_ for p_ in pv if p_.get("reference_kind", "").endswith("-2h)")), None)
    if fwd is None or bwd is None:
        return pv[0]
    ref = 0.5 * (fwd["reference"] + bwd["reference"])
    ref_se = 0.5 * math.hypot(fwd["reference_stderr"], bwd["reference_stderr"])
    h = fwd["h"]
    est = {}
    for name, k in (("fd h", 1), ("fd 2h", 2)):
        plus, minus = fwd["per_seed"].get(str(k)), bwd["per_seed"].get(str(-k))
        if plus is not None and minus is not None:
            est[name + " (two preparations)"] = {
                "cost": 3.0, "samples": (np.asarray(plus) - np.asarray(minus)) / (2 * k * h)}
    est.update(_windowed_rows(v, windowed))
    return {"h": h, "reference": ref, "reference_stderr": ref_se,
            "reference_kind": "mean of the forward and the backward quadratic (two preparations)",
            "reference_t": ref / ref_se if ref_se > 0 else math.inf,
            "centre_mean_J_per_cycle": fwd["centre_mean_J_per_cycle"],
            "centre_sd_seed_J_per_cycle": fwd["centre_sd_seed_J_per_cycle"],
            "sides": {"forward": {k: fwd[k] for k in ("reference", "reference_stderr", "means")},
                      "backward": {k: bwd[k] for k in ("reference", "reference_stderr", "means")}},
            "estimators": _scored(est, ref, sizes, wall_per_design)}


def summary(a):
    from gearpd_jax.design.objective import INDEX
    rows = [r for p in sorted(glob.glob(os.path.join(a.out, "rows_*.jsonl"))) for r in _read(p)]
    if not rows:
        raise SystemExit(f"no rows under {a.out}")
    M = len(rows[0]["per_seed_J_per_cycle"])
    sizes = [s for s in (1, 2, 4, 8, 16, 32, 64) if s <= M]
    centres = [r for r in rows if r["variable"] == "centre"]
    wall_per_design = float(np.mean([r["wall_s"] for r in rows]))
    out = {"case": {"design": _centre(a), "rpm": a.rpm, "load_class": a.load_class,
                    "gear_preset": a.gear_preset, "pool_seeds": M, "h_rel": a.h_rel,
                    "settle_s": rows[0]["settle_s"], "duration_s": rows[0]["duration_s"]},
           "centres": [{k: c[k] for k in ("mean_J_per_cycle", "stderr_J_per_cycle", "steady",
                                          "n_slots")} for c in centres],
           "not_steady": [(r["variable"], r["step"]) for r in rows if r["steady"] is False],
           "wall_s_per_design": wall_per_design, "variables": {}}
    windowed = _read(os.path.join(a.out, "windowed.jsonl"))
    groups = [_read(p) for p in sorted(glob.glob(os.path.join(a.out, "rows_*.jsonl")))]
    parts: dict = {}
    for group in groups:  # one preparation each: its own centre (common packings within it)
        c = np.asarray(next(r for r in group if r["variable"] == "centre")["per_seed_J_per_cycle"])
        for v in [v for v in INDEX if any(r["variable"] == v for r in group)]:
            parts.setdefault(v, []).append(_variable(a, v, group, c, windowed, sizes,
                                                     wall_per_design))
    for v, pv in parts.items():
        out["variables"][v] = pv[0] if len(pv) == 1 else _two_sides(v, pv, windowed, sizes,
                                                                    wall_per_design)
    out.update(command=" ".join(sys.argv), machine=platform.platform(), cpus=os.cpu_count(),
               date=time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()))
    with open(os.path.join(a.out, "summary.json"), "w") as fh:
        json.dump(out, fh, indent=2)
    print(f"settle {out['case']['settle_s']:.3f} s, window {out['case']['duration_s']} s, "
          f"{M} seeds; centres {[round(c['mean_J_per_cycle'], 9) for c in out['centres']]}; "
          f"not steady: {out['not_steady'] or 'none'}")
    print("| variable | reference ± s.e. | estimator | cost (sim-eq) | wall s | bias/|ref| | "
          "sd_seed/|ref| | " + " | ".join(f"rmse/|ref| S={s}" for s in sizes) + " | "
          + " | ".join(f"sim-eq for rmse {t}" for t in TARGETS) + " |")
    print("|" + "---|" * (7 + len(sizes) + len(TARGETS)))
    for v, r in out["variables"].items():
        if r["reference"] is None:
            print(f"| {v} | no reference: steps {r['capped_steps']} capped | | | | | | |")
            continue
        for name, e in r["estimators"].items():
            print(f"| {v} | {r['reference']:+.3e} ± {r['reference_stderr']:.1e} | {name} | "
                  f"{e['cost_simulation_equivalents']:.1f} | {e['wall_s']:.0f} | "
                  f"{e['relative_bias']:+.2f} | {e['relative_sd_seed']:.2f} | "
                  + " | ".join(f"{e['relative_rmse'][str(s)]:.2f}" for s in sizes) + " | "
                  + " | ".join("–" if e["frontier"][str(t)]["seeds"] is None else
                               f"{e['frontier'][str(t)]['cost_simulation_equivalents']:.0f}"
                               for t in TARGETS) + " |")


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--diameter-mm", type=float, default=3.0)
    p.add_argument("--fill", type=float, default=0.6)
    p.add_argument("--restitution", type=float, default=0.7)
    p.add_argument("--friction", type=float, default=0.3)
    p.add_argument("--rpm", type=float, default=1200.0)
    p.add_argument("--load-class", type=int, default=4)
    p.add_argument("--gear-preset", default="xiao2016")
    p.add_argument("--seeds", type=int, default=32, help="pool of packings (seeds 0 … M−1)")
    p.add_argument("--duration", type=float, default=0.05, help="measured window, s")
    p.add_argument("--h-rel", type=float, default=0.05, help="regression step h / |x|")
    p.add_argument("--vary", default="diameter,fill,restitution,friction")
    p.add_argument("--steps", default="-2,-1,1,2",
                   help="the steps s of the designs x + s·h·e_v (default both sides; one side, "
                        "e.g. --steps=-2,-1, runs in a preparation of its own, rows_<vars>_steps….jsonl, "
                        "where a stencil over both sides would cap the count)")
    p.add_argument("--stage", choices=("designs", "windowed"), default="designs")
    p.add_argument("--summary", action="store_true", help="only summarise the rows under --out")
    p.add_argument("--out", required=True, help="result folder")
    a = p.parse_args(argv)
    vary = tuple(a.vary.split(","))
    try:
        a.steps = tuple(int(v) for v in a.steps.split(","))
    except ValueError:
        p.error(f"--steps: expected comma-separated integers, got {a.steps!r}")
    if not set(a.steps) <= set(STEPS):
        p.error(f"--steps: expected a subset of {STEPS}")
    from gearpd_jax.design.objective import INDEX
    bad = [v for v in vary if v not in INDEX or INDEX[v] > 3]
    if bad:
        p.error(f"--vary: {bad[0]!r} is not one of diameter, fill, restitution, friction")
    if a.seeds < 2:
        p.error("--seeds: need at least 2 for a standard error")
    os.makedirs(a.out, exist_ok=True)
    if a.summary:
        summary(a)
    elif a.stage == "windowed":
        run_windowed(a, vary)
    else:
        run_designs(a, vary)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
