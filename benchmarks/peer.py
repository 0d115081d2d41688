"""Side-by-side benchmark: gearpd-jax and LIGGGHTS 3.8 (the peer) on the same cases, one run.

For each case (below) it runs, one after the other on this machine:

* ours: ``run_case`` of ``benchmarks/throughput.py`` in a subprocess (compile, one warm-up call of
  ``steps`` steps, then the timed call of ``steps`` steps), float64;
* the peer, when a LIGGGHTS binary is on PATH (``liggghts``, ``lmp_auto``, ``lmp_serial``,
  ``lmp_mpi`` or ``--peer-bin``): one process, 1 MPI rank, 1 thread, on the decks in
  ``benchmarks/liggghts/`` with the same packing (ours, from ``build``), the same dt, the same
  materials and excitation; it runs a warm-up of the same length as ours, then the timed run
  (LIGGGHTS' "Loop time"), so both measure the same stretch of simulated time. Two decks:
  ``frame`` (the hole frame with analytic walls and the frame's body forces: the same
  formulation as ours) and ``mesh`` (inertial frame, the hole as an STL cylinder turned by
  ``fix move/mesh``: the usual LIGGGHTS set-up).

particle-steps/s = N × timed steps / timed seconds. The ratio is ours / the faster peer deck.
Also a design-study estimate for the peer (``--study``, on by default): the peer's rate measured
at a few particle sizes of the study's geometry and dt, extrapolated by N × steps per case, run
one by one (see ``study_estimate``). Writes ``benchmarks/results/peer.json`` and prints a table.
Without LIGGGHTS it says so and reports ours only. LIGGGHTS is never a dependency of the library.

    python benchmarks/peer.py [--steps 3000] [--cases damper,N300,N3000] [--out FILE]
                              [--no-study] [--peer-bin PATH] [--keep DIR]
"""

from __future__ import annotations

import argparse
import itertools
import json
import math
import os
import platform
import re
import shutil
import subprocess
import sys
import tempfile
import time

from gearpd_jax import setup_jax  # noqa: E402

setup_jax()  # float64 and the XLA:CPU flag the engine was measured with

HERE = os.path.dirname(os.path.abspath(__file__))
DECKS = os.path.join(HERE, "liggghts")
THROUGHPUT = os.path.join(HERE, "throughput.py")

CASES = {  # name: (description, diameter_mm, hole_depth_mm, fill) — 15 mm hole, sine excitation
    "damper": ("3 mm, 15 × 10 mm, ψ 0.6 (the design study's damper case)", 3.0, 10.0, 0.6),
    "N300": ("2 mm, 15 × 20 mm, ψ 0.6", 2.0, 20.0, 0.6),
    "N3000": ("1 mm, 15 × 25 mm, ψ 0.6", 1.0, 25.0, 0.6),
}
PEER_NAMES = ("liggghts", "lmp_auto", "lmp_serial", "lmp_mpi")
VARIANTS = ("frame", "mesh")

# The design study (paper Figs. 18–19) as `gearpd sweep` runs it by default.
STUDY = dict(diameters_mm=(1, 2, 3, 4, 5, 6, 7, 8, 9), load_classes=(1, 2, 3, 4, 5, 6, 7), rpm_lc=600.0,
             rpms=(200, 400, 600, 800, 1000, 1200), lc_rpm=4, fill=0.6, hole_depth_mm=30.0,
             seeds=2, holes=1, settle_s=0.005, duration_s=0.01, excitation="gear")
STUDY_PROBES = (1.0, 2.0, 3.0, 5.0)  # diameters (mm) at which the peer's rate is measured
# (8–9 mm: ψ 0.6 of them does not fit the 15 mm bore, at most 6 / 4 spheres; docs/design.md)


# ----------------------------------------------------------------------------------------------
# Helper mode (subprocess, imports the library): packing, dt and parameters of one case.

def prepare(diameter, depth, fill, outdir, dt=None, mesh_segments=96):
    """Write atoms_frame.in, atoms_mesh.in and hole.stl under ``outdir``; return the parameters."""
    import numpy as np

    import gearpd_jax as gp

    sys.path.insert(0, DECKS)
    from make_mesh import cylinder_triangles, write_stl

    kw = {} if dt is None else {"dt": dt}
    cfg = gp.SimulationConfig(diameter_mm=diameter, hole_depth_mm=depth, fill=fill, excitation="sine", **kw)
    model, pos, _ = gp.build(cfg)
    pos = np.asarray(pos, dtype=float)
    pitch = cfg.hole_radius_mm * 1e-3
    for name, shift in (("atoms_frame.in", 0.0), ("atoms_mesh.in", pitch)):
        with open(os.path.join(outdir, name), "w") as fh:
            for x, y, z in pos:
                fh.write(f"create_atoms 1 single {x + shift:.15e} {y:.15e} {z:.15e} units box\n")
    hole_r, depth_m = cfg.hole_diameter_mm * 0.5e-3, cfg.hole_depth_mm * 1e-3
    write_stl(os.path.join(outdir, "hole.stl"),
              cylinder_triangles(hole_r, depth_m, (pitch, 0.0, 0.0), mesh_segments))
    if cfg.rolling_friction != 0.0:  # the decks have no rolling friction (ours' default is off)
        raise SystemExit("peer decks assume rolling_friction = 0")
    return {
        "n": int(model.n), "dt": float(model.dt), "rebuild_every": int(model.rebuild_every),
        "vars": {"dt": repr(float(model.dt)), "r": repr(cfg.diameter_mm * 0.5e-3), "rho": repr(cfg.density),
                 "E": repr(cfg.youngs_modulus), "nu": repr(cfg.poisson), "Ew": repr(cfg.wall_youngs_modulus),
                 "nuw": repr(cfg.wall_poisson), "e": repr(cfg.restitution), "mu": repr(cfg.friction),
                 "Rh": repr(hole_r), "L": repr(depth_m), "Rc": repr(pitch), "rpm": repr(cfg.rpm),
                 "g": repr(cfg.gravity), "ash": repr(cfg.sine_accel), "fsh": repr(cfg.sine_freq),
                 "skin": repr(float(model.skin))},
    }


def study_cases():
    """Every case of the study with N (slots, as the sweep allocates them), dt and steps per member.

    dt, rebuild cadence and block counts follow the library (``time_step_bounds`` with the gear
    excitation's characteristic speed, ``prepare`` of the design module); N = ⌊n⌋ + 1 slots."""
    from gearpd_jax import SimulationConfig
    from gearpd_jax.simulation import characteristic_speed, time_step_bounds

    try:
        from gearpd_jax.design.objective import continuous_count, slots_for
    except ImportError:  # the refactor may move them; same formulas
        def continuous_count(d, fill, hr, hd, bf=0.6):
            return fill * bf * hr**2 * hd * 6.0 / d**3

        def slots_for(n):
            return math.floor(n + 1e-12) + 1
    s = STUDY
    keys = [(d, s["rpm_lc"], lc) for d in s["diameters_mm"] for lc in s["load_classes"]]
    keys += [(d, float(r), s["lc_rpm"]) for d in s["diameters_mm"] for r in s["rpms"]
             if not (float(r) == s["rpm_lc"] and s["lc_rpm"] in s["load_classes"])]
    rows = []
    for d, rpm, lc in keys:
        cfg = SimulationConfig(diameter_mm=float(d), fill=s["fill"], hole_depth_mm=s["hole_depth_mm"],
                               rpm=rpm, load_class=lc, excitation=s["excitation"],
                               settle=s["settle_s"], duration=s["duration_s"])
        v = characteristic_speed(cfg)
        dt = time_step_bounds(cfg, v)[0]
        r = cfg.diameter_mm * 0.5e-3
        m = int(max(1, min(100, 0.1 * 2 * r / (4.0 * 2.0 * v * dt))))
        steps = (math.ceil(s["settle_s"] / dt / m) + math.ceil(s["duration_s"] / dt / m)) * m
        n_cont = continuous_count(2 * r, s["fill"], cfg.hole_diameter_mm * 0.5e-3, cfg.hole_depth_mm * 1e-3,
                                  cfg.bed_fraction)
        rows.append({"diameter_mm": d, "rpm": rpm, "load_class": lc, "n": slots_for(n_cont),
                     "n_continuous": n_cont, "dt_s": dt, "steps": steps,
                     # the packing generator cannot place 9 mm spheres at ψ 0.6 in the 15 mm hole;
                     # the sweep writes such cases as infeasible (ours and the peer skip them)
                     "feasible": d < 9})
    return rows


# ----------------------------------------------------------------------------------------------
# Driver side (no library import).

def _run_rusage(cmd, cwd=None, env=None, timeout=None):
    """Like subprocess.run, but returns the child's own rusage (peak RSS, CPU time) via wait4."""
    t0 = time.perf_counter()
    with tempfile.TemporaryFile("w+") as fo, tempfile.TemporaryFile("w+") as fe:
        p = subprocess.Popen(cmd, cwd=cwd, env=env, stdout=fo, stderr=fe, text=True)
        deadline = None if timeout is None else t0 + timeout
        while True:
            pid, status, ru = os.wait4(p.pid, os.WNOHANG)
            if pid:
                break
            if deadline is not None and time.perf_counter() > deadline:
                p.kill()
                pid, status, ru = os.wait4(p.pid, 0)
                break
            time.sleep(0.02)
        p.returncode = os.waitstatus_to_exitcode(status)
        wall = time.perf_counter() - t0
        fo.seek(0)
        fe.seek(0)
        return {"rc": p.returncode, "stdout": fo.read(), "stderr": fe.read(), "wall_s": wall,
                "cpu_s": ru.ru_utime + ru.ru_stime, "peak_rss_MB": ru.ru_maxrss / 1024}


def find_peer(explicit=None):
    if explicit:
        return explicit if shutil.which(explicit) or os.path.exists(explicit) else None
    for name in PEER_NAMES:
        path = shutil.which(name)
        if path:
            return path
    return None


def peer_version(binary):
    try:
        r = subprocess.run([binary, "-log", "none", "-h"], capture_output=True, text=True, timeout=30,
                           cwd=tempfile.gettempdir(),
                           stdin=subprocess.DEVNULL, check=False)
    except (OSError, subprocess.TimeoutExpired):
        return None
    m = re.search(r"LIGGGHTS \(Version ([^)]*)\)", r.stdout)
    return m.group(1).strip() if m else r.stdout.splitlines()[0].strip() if r.stdout else None


LOOP = re.compile(r"Loop time of ([0-9.eE+-]+) on (\d+) procs for (\d+) steps with (\d+) atoms")
BUILDS = re.compile(r"Neighbor list builds = (\d+)")
DANGER = re.compile(r"Dangerous builds = (\d+)")


def run_peer(binary, variant, params, workdir, warm, steps, extra=0):
    """One LIGGGHTS process on deck ``variant``; returns timings of its timed run."""
    deck = os.path.join(DECKS, f"in.damper_{variant}")
    v = dict(params["vars"], warm=str(warm), steps=str(steps), extra=str(extra),
             atoms=os.path.join(workdir, f"atoms_{variant}.in"))
    if variant == "mesh":
        v["mesh"] = os.path.join(workdir, "hole.stl")
    cmd = [binary, "-in", deck, "-log", "none", "-nocite", "-echo", "none"]
    for k, val in v.items():
        cmd += ["-var", k, val]
    env = dict(os.environ, OMP_NUM_THREADS="1")
    r = _run_rusage(cmd, cwd=workdir, env=env, timeout=900)
    loops = [(float(a), int(b), int(c), int(d)) for a, b, c, d in LOOP.findall(r["stdout"])]
    err = [ln for ln in (r["stdout"] + r["stderr"]).splitlines() if "ERROR" in ln]
    warn = sorted({ln.strip() for ln in r["stdout"].splitlines() if "WARNING" in ln})
    if r["rc"] != 0 or len(loops) < 2:
        return {"error": (err or [f"rc={r['rc']}"])[0][:300], "warnings": warn[:5]}
    (tw, _, _, _), (tt, procs, st, n_end) = loops[0], loops[1]
    builds = [int(x) for x in BUILDS.findall(r["stdout"])]
    danger = [int(x) for x in DANGER.findall(r["stdout"])]
    row = {"variant": variant, "n_particles": params["n"], "n_atoms_end": n_end, "procs": procs,
           "steps": st, "dt_s": params["dt"], "run_time_s": tt, "warmup_time_s": tw,
           "particle_steps_per_s": params["n"] * st / tt if tt > 0 else float("nan"),
           "setup_time_s": r["wall_s"] - sum(x[0] for x in loops),
           "process_wall_s": r["wall_s"], "process_cpu_s": r["cpu_s"], "cpu_share": r["cpu_s"] / r["wall_s"],
           "peak_rss_MB": r["peak_rss_MB"],
           "neighbor_builds_timed": builds[1] if len(builds) > 1 else None,
           "dangerous_builds": sum(danger), "warnings": warn[:5]}
    if extra and len(loops) > 2 and loops[2][0] > 0:
        row["sustained_particle_steps_per_s"] = params["n"] * loops[2][2] / loops[2][0]
        row["sustained_steps"] = loops[2][2]
    return row


def run_prepare(diameter, depth, fill, workdir, dt=None):
    cmd = [sys.executable, __file__, "--prepare", str(diameter), str(depth), str(fill), workdir]
    if dt is not None:
        cmd += ["--dt", repr(dt)]
    r = subprocess.run(cmd, capture_output=True, text=True, check=False)
    if r.returncode != 0:
        raise RuntimeError(r.stderr[-1500:])
    return json.loads(r.stdout.strip().splitlines()[-1])


def run_ours(diameter, depth, fill, steps, retries=1):
    """``run_case`` of throughput.py in its own process (float64); one retry after 20 s."""
    cmd = [sys.executable, THROUGHPUT, "--steps", str(steps), "--case", str(diameter), str(depth), str(fill), "64"]
    last = ""
    for attempt in range(retries + 1):
        r = _run_rusage(cmd, timeout=1800)
        if r["rc"] == 0:
            row = json.loads(r["stdout"].strip().splitlines()[-1])
            row["process_wall_s"], row["process_cpu_s"] = r["wall_s"], r["cpu_s"]
            row["cpu_share"] = r["cpu_s"] / r["wall_s"]
            return row
        last = r["stderr"][-1500:]
        if attempt < retries:
            time.sleep(20)
    return {"error": last}


def _interp_rate(points, n):
    """Log-log interpolation of the peer's particle-steps/s in N. Below the smallest measured N the
    time per step is taken as constant (it is per-step overhead there), above the largest the
    rate is held."""
    pts = sorted(points)
    if n <= pts[0][0]:
        return pts[0][1] * n / pts[0][0]
    if n >= pts[-1][0]:
        return pts[-1][1]
    for (n0, r0), (n1, r1) in itertools.pairwise(pts):
        if n0 <= n <= n1:
            w = (math.log(n) - math.log(n0)) / (math.log(n1) - math.log(n0))
            return math.exp((1 - w) * math.log(r0) + w * math.log(r1))
    return pts[-1][1]


def study_estimate(binary, steps, workdir, log):
    """Peer wall time for the whole study, run one case (and one ensemble member) at a time."""
    cases = json.loads(subprocess.run([sys.executable, __file__, "--study-cases"], capture_output=True,
                                      text=True, check=True).stdout.strip().splitlines()[-1])
    probes = []
    for d in STUDY_PROBES:
        c = next(x for x in cases if x["diameter_mm"] == d and x["rpm"] == STUDY["rpm_lc"])
        sub = os.path.join(workdir, f"study_{d:g}mm")
        os.makedirs(sub, exist_ok=True)
        try:
            params = run_prepare(d, STUDY["hole_depth_mm"], STUDY["fill"], sub, dt=c["dt_s"])
        except RuntimeError as e:
            log(f"  study probe {d:g} mm: no packing ({str(e).strip().splitlines()[-1][:120]})")
            continue
        runs = {v: run_peer(binary, v, params, sub, steps, steps) for v in VARIANTS}
        ok = {v: r for v, r in runs.items() if "error" not in r}
        if not ok:
            log(f"  study probe {d:g} mm: peer failed: {runs['frame']['error']}")
            probes.append({"diameter_mm": d, "error": runs["frame"]["error"], "runs": runs})
            continue
        best = max(ok, key=lambda v: ok[v]["particle_steps_per_s"])
        row = dict(ok[best], diameter_mm=d, best_variant=best, load_avg=os.getloadavg(),
                   rates_by_variant={v: r.get("particle_steps_per_s") for v, r in runs.items()})
        probes.append(row)
        log(f"  study probe {d:g} mm: N={row['n_particles']:5d} dt={c['dt_s']:.3g} s  peer "
            + "  ".join(f"{v} {r / 1e6:5.2f}" for v, r in row["rates_by_variant"].items() if r)
            + f" M particle-steps/s (best {best})  setup {row['setup_time_s']:.2f} s")
    good = [p for p in probes if "error" not in p]
    if not good:
        return {"error": "no probe ran", "probes": probes}
    points = [(p["n_particles"], p["particle_steps_per_s"]) for p in good]
    setup = sum(p["setup_time_s"] for p in good) / len(good)
    total, per_d = 0.0, {}
    for c in cases:
        if not c["feasible"]:
            c["peer_s"] = None
            continue
        rate = _interp_rate(points, c["n"])
        c["peer_rate"] = rate
        c["peer_s"] = STUDY["seeds"] * STUDY["holes"] * (c["n"] * c["steps"] / rate + setup)
        total += c["peer_s"]
        per_d[c["diameter_mm"]] = per_d.get(c["diameter_mm"], 0.0) + c["peer_s"]
    n_feas = sum(c["feasible"] for c in cases)
    return {
        "study": STUDY, "n_cases": len(cases), "n_feasible": n_feas,
        "runs_one_by_one": n_feas * STUDY["seeds"] * STUDY["holes"],
        "probes": probes, "mean_setup_s": setup,
        "peer_total_s": total, "peer_total_min": total / 60, "peer_s_by_diameter_mm": per_d,
        "peer_total_min_with_4_seeds": 2 * total / 60 if STUDY["seeds"] == 2 else None,
        "cases": cases,
        "assumptions": [
            ("Cases: diameters 1–9 mm × load classes 1–7 at 600 rpm, and × 200, 400, …, 1200 rpm at load "
            "class 4; the (600 rpm, class 4) case counted once; 9 mm is infeasible (the packing generator "
            "cannot place it at ψ 0.6 in the 15 mm hole; the sweep writes it as infeasible), so skipped."),
            ("Per case, as `gearpd sweep` runs it by default: 15 × 30 mm hole, ψ 0.6, e 0.7, 2 seeds, 1 hole, "
            "settle 5 ms + measurement 10 ms = 15 ms simulated per member; N = ⌊n⌋ + 1 slots; each member is "
            "one peer run (one by one, no batching) of (settle + measure) blocks × rebuild cadence steps."),
            ("dt: ours, min(t_c/20, 0.3 T_R), t_c the Hertz contact time at the gear excitation's "
            "characteristic speed (so dt ∝ d and depends weakly on rpm); the peer uses the same dt."),
            ("The peer's rate is the better of its two decks (sine shaker), measured at 600 rpm at "
            f"d = {', '.join(f'{d:g}' for d in STUDY_PROBES)} mm of the study's geometry, after a warm-up of "
            "the same length, and interpolated log-log in N (above the largest N the rate is held, below "
            "the smallest the time per step); the gear "
            "excitation would drive the peer through a tabulated ω(t) (fix move/mesh rotate/variable or "
            "the frame forces), assumed to cost the same as the shaker. The rate of the loose, freshly "
            "released bed in the probe window is taken for the whole 15 ms (a settled bed has more "
            "contacts: somewhat slower)."),
            "Each run also pays the peer's measured start-up (reading the deck, creating atoms).",
            "Load classes change only the excitation, so the 7 load classes at one diameter cost the same.",
        ],
    }


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=3000, help="timed steps per case (and as many to warm up)")
    ap.add_argument("--cases", default=",".join(CASES), help=f"comma-separated subset of {','.join(CASES)}")
    ap.add_argument("--out", default=os.path.join(HERE, "results", "peer.json"))
    ap.add_argument("--no-study", action="store_true", help="skip the peer's design-study estimate")
    ap.add_argument("--no-ours", action="store_true", help="peer only (ours' columns empty)")
    ap.add_argument("--peer-bin", default=None, help="LIGGGHTS binary (default: search PATH)")
    ap.add_argument("--peer-extra", type=int, default=0,
                    help="extra peer steps after the timed run, reported as a sustained rate")
    ap.add_argument("--keep", default=None, help="keep the generated peer inputs in this folder")
    ap.add_argument("--prepare", nargs=4, metavar=("D", "DEPTH", "FILL", "DIR"), help=argparse.SUPPRESS)
    ap.add_argument("--dt", type=float, default=None, help=argparse.SUPPRESS)
    ap.add_argument("--study-cases", action="store_true", help=argparse.SUPPRESS)
    a = ap.parse_args()
    if a.prepare:
        d, depth, fill, outdir = a.prepare
        print(json.dumps(prepare(float(d), float(depth), float(fill), outdir, a.dt)))
        return
    if a.study_cases:
        print(json.dumps(study_cases()))
        return

    names = [c.strip() for c in a.cases.split(",") if c.strip()]
    for c in names:
        if c not in CASES:
            ap.error(f"--cases: unknown case {c!r}; expected some of {','.join(CASES)}")
    log = lambda m: print(m, flush=True)
    binary = find_peer(a.peer_bin)
    version = peer_version(binary) if binary else None
    if binary:
        log(f"peer: {binary} (LIGGGHTS {version}), 1 MPI rank, 1 thread")
    else:
        log("peer: LIGGGHTS is NOT installed (no " + " / ".join(PEER_NAMES) + " on PATH, or --peer-bin "
            "missing): peer columns are empty; ours is reported alone. Install: apt-get install liggghts")
    workdir = a.keep or tempfile.mkdtemp(prefix="gearpd_peer_")
    os.makedirs(workdir, exist_ok=True)
    meta = {"date": time.strftime("%Y-%m-%d %H:%M"), "machine": platform.platform(),
            "cpu": _cpu_model(), "cpus": os.cpu_count(), "python": platform.python_version(),
            "steps": a.steps, "peer": binary and {"binary": binary, "version": version, "mpi_ranks": 1,
                                                    "threads": 1},
            "command": " ".join(["python", os.path.relpath(__file__)] + sys.argv[1:]),
            "load_avg_start": os.getloadavg()}
    try:
        import jax  # version only; the cases run in subprocesses

        meta["jax"] = jax.__version__
    except ImportError:
        pass
    rows = []
    hdr = (f"{'case':7s} {'N':>5s} {'dt (s)':>9s} {'steps':>6s} {'ours':>8s} {'frame':>8s} {'mesh':>8s} "
           f"{'ratio':>7s} {'compile':>8s} {'setup':>6s} {'RSS ours':>9s} {'RSS peer':>9s} {'cpu ours':>8s} "
           f"{'cpu peer':>8s} {'load':>5s}")
    log("particle-steps/s in millions: ours, peer 'frame' deck (hole frame, analytic walls), peer 'mesh' deck "
        "(inertial, moving STL); ratio = ours / the faster peer deck; compile = ours (s); setup = peer "
        "start-up (s); RSS = peak resident MB (peer: the faster deck); cpu = the process's CPU time over its "
        "wall time (below 1: it shared a core with other jobs); load = 1-min load average after")
    log(hdr)
    for name in names:
        desc, d, depth, fill = CASES[name]
        row = {"case": name, "description": desc, "diameter_mm": d, "hole_depth_mm": depth, "fill": fill}
        row["load_avg_before"] = os.getloadavg()
        ours = {"skipped": True} if a.no_ours else run_ours(d, depth, fill, a.steps)
        row["ours"] = ours
        steps = ours.get("steps") or (max(1, a.steps // 31) * 31)
        row["peer"] = {}
        if binary:
            sub = os.path.join(workdir, name)
            os.makedirs(sub, exist_ok=True)
            try:
                params = run_prepare(d, depth, fill, sub)
            except RuntimeError as e:
                params = None
                row["peer"] = {"error": f"could not build the packing: {e}"}
            if params:
                if "dt_s" in ours and abs(ours["dt_s"] - params["dt"]) > 1e-12 * params["dt"]:
                    log(f"  warning: dt differs (ours {ours['dt_s']}, peer {params['dt']})")
                for variant in VARIANTS:
                    row["peer"][variant] = run_peer(binary, variant, params, sub, steps, steps, a.peer_extra)
        row["load_avg_after"] = os.getloadavg()
        ok = {v: r for v, r in row["peer"].items() if isinstance(r, dict) and "particle_steps_per_s" in r}
        if ok:
            row["peer_best_variant"] = max(ok, key=lambda v: ok[v]["particle_steps_per_s"])
            row["peer_best_particle_steps_per_s"] = ok[row["peer_best_variant"]]["particle_steps_per_s"]
            if "particle_steps_per_s" in ours:
                row["ratio_ours_over_peer"] = ours["particle_steps_per_s"] / row["peer_best_particle_steps_per_s"]
        rows.append(row)
        _print_row(log, name, row)
    study = None
    if binary and not a.no_study:
        log("design study (peer, one by one): measuring the peer's rate at the study's sizes ...")
        study = study_estimate(binary, a.steps, workdir, log)
        if "error" not in study:
            log(f"  peer would need ≈ {study['peer_total_min']:.0f} min for the {study['n_feasible']} feasible "
                f"cases ({study['runs_one_by_one']} runs of 15 ms, 2 seeds each); "
                f"≈ {study['peer_total_min_with_4_seeds']:.0f} min with the design module's 4 seeds")
    meta["load_avg_end"] = os.getloadavg()
    os.makedirs(os.path.dirname(os.path.abspath(a.out)), exist_ok=True)
    with open(a.out, "w") as fh:
        json.dump({"meta": meta, "rows": rows, "study": study, "notes": NOTES}, fh, indent=2)
    log(f"wrote {a.out}")
    if not a.keep:
        shutil.rmtree(workdir, ignore_errors=True)


def _fmt(x, scale=1e6, w=8, p=2):
    return f"{x / scale:{w}.{p}f}" if isinstance(x, (int, float)) and math.isfinite(x) else f"{'—':>{w}s}"


def _print_row(log, name, row):
    o, pf, pm = row["ours"], row["peer"].get("frame", {}), row["peer"].get("mesh", {})
    pb = row["peer"].get(row.get("peer_best_variant"), {})
    n = o.get("n_particles") or pf.get("n_particles") or 0
    dt = o.get("dt_s") or pf.get("dt_s") or float("nan")
    steps = o.get("steps") or pf.get("steps") or 0
    ratio = row.get("ratio_ours_over_peer")
    log(f"{name:7s} {n:5d} {dt:9.3g} {steps:6d} {_fmt(o.get('particle_steps_per_s'))} "
        f"{_fmt(pf.get('particle_steps_per_s'))} {_fmt(pm.get('particle_steps_per_s'))} {_fmt(ratio, 1, 7, 3)} "
        f"{_fmt(o.get('compile_time_s'), 1, 8, 1)} {_fmt(pb.get('setup_time_s'), 1, 6, 2)} "
        f"{_fmt(o.get('peak_rss_MB'), 1, 9, 0)} {_fmt(pb.get('peak_rss_MB'), 1, 9, 0)} "
        f"{_fmt(o.get('cpu_share'), 1, 8, 2)} {_fmt(pb.get('cpu_share'), 1, 8, 2)} "
        f"{row['load_avg_after'][0]:5.2f}")
    for side, r in (("ours", o), ("peer frame", pf), ("peer mesh", pm)):
        if "error" in r:
            log(f"  {side} failed: {r['error'][-300:]}")


def _cpu_model():
    try:
        with open("/proc/cpuinfo") as fh:
            for ln in fh:
                if ln.startswith("model name"):
                    return ln.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor()


NOTES = [
    ("Same in both: packing (ours' build(), same seed), N, dt (ours' rule), steps and the stretch of "
    "simulated time that is timed (after a warm-up of equal length), Hertz normal force "
    "4/3 E* sqrt(R* δ) δ with damping −2 sqrt(5/6) β sqrt(S_n m*), tensile end kept (LIGGGHTS "
    "limitForce off), Mindlin k_t = 8 G* sqrt(R* δ) with history, μ 0.3, e 0.7, no rolling friction, "
    "E 206 GPa, ν 0.28, ρ 7850 kg/m³ for spheres and walls (gearpd-jax's defaults; the issue's ν 0.3 and "
    "7800 kg/m³ are not our defaults), walls of infinite radius and mass, velocity Verlet with forces "
    "at the half-step velocities, 600 rpm about the gear axis 30 mm from the hole centre (our default "
    "hole_radius_mm; the issue says 40 mm: the cost does not depend on it), gravity 9.81, shaker "
    "200 m/s² at 240 Hz along the rotating tangential direction, skin 0.1 d."),
    ("Differs: the peer caps only the tangential spring at μ F_n and drops the tangential damping while "
    "sliding; ours caps the whole trial force with a smoothed Coulomb limit (friction_smoothing 1e-3). "
    "Ours rebuilds its pair list every `rebuild_every` steps (31) with a fixed-capacity table; the peer "
    "rebuilds when a particle (or the mesh) has moved half the skin. Ours also integrates the energy "
    "ledger (work of every force category) every step; the peer computes no energies. Ours runs on "
    "XLA:CPU with its default threading (see process_cpu_s / process_wall_s); the peer on one core."),
    ("The ratio is ours over the faster peer deck. The frame deck pays ~100–160 ns per particle and step "
     "for its atom-style variables (fix addforce), so it loses to the mesh deck at N ≳ 3000; the mesh "
     "deck pays ~100 µs per step for moving its 384 triangles, so it loses at small N."),
    ("Peer decks: 'frame' = the hole frame exactly as ours (primitive zcylinder + 2 zplanes at rest, body "
    "forces g(θ) + ω² r⊥ − 2ω ẑ×v − a_hole via fix addforce with atom-style variables); 'mesh' = inertial "
    "frame, closed STL cylinder (96 mantle segments, inscribed, faces ≤ 4 µm inside the analytic wall) "
    "turned by fix move/mesh rotate, constant gravity, the shaker as the equivalent uniform body force "
    "−m a(t) (the frame translating with the shaker; exact since all masses are equal), spheres "
    "starting in co-rotation."),
]


if __name__ == "__main__":
    main()
